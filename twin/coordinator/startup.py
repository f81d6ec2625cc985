"""A launch's start: its router (or, with ``--connect``, a client session), the endpoint file,
and the children started and waited for until every service's liveliness token is up."""

from __future__ import annotations

import time
from pathlib import Path

import zenoh
from rich.console import Console
from rich.markup import escape

from twin.bus.config import BusConfig
from twin.bus.endpoints import loopback_endpoint, write_endpoint
from twin.bus.lifecycle import DEFAULT_ENDPOINT, StopFlag
from twin.bus.session import Bus, start_router
from twin.contract import scenario, topology
from twin.coordinator.children import Children
from twin.coordinator.options import LaunchOptions


def open_bus(opts: LaunchOptions, children: Children, console: Console) -> Bus:
    """The router (or, with --connect, a client session) the supervisor runs on; sets
    ``children.endpoint``, where the children connect."""
    if opts.connect:
        secure = opts.secure
        children.endpoint = opts.connect[0]
        return Bus(
            BusConfig(
                twin_id=opts.twin_id,
                connect=opts.connect,
                lease_ms=opts.lease_ms,
                tls_dir=secure,
                identity="supervisor" if secure else None,
            )
        )
    if opts.listen:
        children.endpoint = opts.listen[0]
        return _router(opts, opts.listen)
    return _default_router(opts, children, console)


def _router(opts: LaunchOptions, listen: list[str]) -> Bus:
    return start_router(listen, twin_id=opts.twin_id, lease_ms=opts.lease_ms, tls_dir=opts.secure)


def _default_router(opts: LaunchOptions, children: Children, console: Console) -> Bus:
    """No --listen: Zenoh's usual tcp/127.0.0.1:7447 when it is free, else a free port,
    said in one line (another twin or zenohd may hold 7447)."""
    try:
        bus = _router(opts, [DEFAULT_ENDPOINT])
        children.endpoint = DEFAULT_ENDPOINT
        return bus
    except zenoh.ZError as exc:
        if "Address already in use" not in str(exc):
            raise
    for attempt in range(3):  # a free port may be taken between probing and binding
        children.endpoint = loopback_endpoint()
        try:
            bus = _router(opts, [children.endpoint])
            break
        except zenoh.ZError:
            if attempt == 2:
                raise
    console.print(
        f"[yellow]{DEFAULT_ENDPOINT} is taken (another twin or a zenohd?): this twin's "
        f"router listens on {children.endpoint} instead"
    )
    return bus


def publish_endpoint(opts: LaunchOptions, endpoint: str, console: Console) -> Path | None:
    """Write the endpoint file that the providers and twin check/service/viewer read; returns
    its path, or None when it could not be written (said on the console)."""
    try:
        path = write_endpoint(opts.twin_id, endpoint)
    except OSError as exc:
        console.print(f"[yellow]could not write the endpoint file: {exc}")
        return None
    console.print(
        f"twin [bold]{opts.twin_id}[/] listening on [bold]{endpoint}[/] "
        f"(written to {path}: providers and twin check/service/viewer/foxglove find it there)"
    )
    return path


def start_children(
    bus: Bus,
    sc: scenario.Scenario,
    opts: LaunchOptions,
    children: Children,
    console: Console,
    stop: StopFlag,
) -> str | None:
    """Start the children and wait for every service (and the recorder) to be up; None once
    they are, else why the run cannot start."""
    refused = children.check_recording_target()
    if refused is not None:
        console.print(f"[red]{escape(refused)}")
        return refused
    children.start_all()
    wanted = [f"alive/{s}" for s in children.clocked()]
    if children.recording_path is not None:  # nothing is missed: it is up at tick 0
        wanted.append("alive/recorder")
    console.print(
        f"twin [bold]{opts.twin_id}[/] on {children.endpoint}: waiting for "
        f"{', '.join(children.clocked())}"
    )
    not_started = _wait_started(bus, sc, opts, children, console, wanted, stop)
    if not_started is not None:
        return f"failed to start: {not_started}"
    return None


def _wait_started(
    bus: Bus,
    sc: scenario.Scenario,
    opts: LaunchOptions,
    children: Children,
    console: Console,
    wanted: list[str],
    stop: StopFlag,
) -> str | None:
    """Wait for every service; give up early when a child exits or on Ctrl-C.

    A simulated service is up when its liveliness token is. An external one (a device,
    another machine) likewise; in real time its first message on one of its keys will do.
    Returns None once all are up, else why not.
    """
    lockstep = sc.run.clock == "lockstep"
    external = [s for s in children.clocked() if s in sc.services.external]
    heard: set[str] = set()
    if not lockstep:
        for name in external:
            for key in topology.PROVIDES[name]:
                bus.subscribe(key, lambda _s, _p, name=name: heard.add(name))
    for name in external:
        keys = ", ".join(topology.PROVIDES[name])
        how = (
            "and acknowledge granted ticks on ack/" + name
            if lockstep
            else (f"or publish one of {keys}")
        )
        console.print(
            f"waiting for external [bold]{name}[/]: declare liveliness alive/{name} {how}"
        )
    deadline = time.monotonic() + opts.start_timeout_s
    while not stop and time.monotonic() < deadline:
        pending = [w for w in wanted if w.split("/")[-1] not in heard]
        if bus.wait_alive(pending, timeout_s=0.5):
            return None
        dead = children.exited()
        if dead:
            why = f"{', '.join(dead)} exited during start-up (see above)"
            console.print(f"[red]{why}")
            return why
    if stop:
        return "interrupted during start-up"
    alive = set(bus.alive("alive/*"))
    missing = sorted(w for w in wanted if w not in alive and w.split("/")[-1] not in heard)
    why = f"not up after {opts.start_timeout_s} s: {', '.join(missing)}"
    console.print(f"[red]{why}")
    for name in (m.split("/")[-1] for m in missing):
        if name in external:
            console.print(
                f"[red]  external {name} publishes {', '.join(topology.PROVIDES[name])}; "
                f"check it with: twin check {name} --connect {children.endpoint}"
            )
    return why
