"""Recordings back onto Zenoh: MCAP -> Zenoh (``twin play``).

``twin play`` publishes a recording back onto Zenoh with its original timing (scaled by
``--speed``). ``--replace SERVICE`` leaves out that service's keys, starts a fresh process of
it (the code in this checkout) and, for a lockstep recording, paces the recorded clock by the
fresh service's acknowledgements, so it sees exactly the inputs it saw in the recorded run: a
deterministic service reproduces its recorded output bit for bit.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import queue
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from twin import recording
from twin.contract import msgs, scenario, topology
from twin.service.command import service_command
from twin.service.options import HOST, add_twin_options, renamed


def _matcher(patterns: list[str]) -> Any:
    import zenoh

    exprs = [zenoh.KeyExpr(f"x/{p}") for p in patterns]
    return lambda suffix: any(e.intersects(zenoh.KeyExpr(f"x/{suffix}")) for e in exprs)


@dataclass
class PlayOptions:
    """What ``twin play`` was asked for."""

    speed: float = 1.0
    loop: bool = False
    only: list[str] = field(default_factory=list)
    replace: list[str] = field(default_factory=list)
    twin_id: str | None = None
    connect: list[str] = field(default_factory=list)
    listen: list[str] = field(default_factory=list)
    start: bool = True
    record: str | None = None
    start_timeout_s: float = 60.0
    verbose: bool = True


@dataclass
class PlayResult:
    """What ``twin play`` did."""

    published: int = 0
    skipped: int = 0
    clocks: int = 0
    wall_s: float = 0.0
    completed: bool = False
    endpoint: str = ""
    exit_codes: dict[str, int | None] = field(default_factory=dict)
    recording: str | None = None


def played_scenario(run: dict[str, str], text: str | None) -> str:
    """The resolved scenario of a recording (ScenarioError if it has none that loads): as its
    recorder stored it, or, from older recordings, the attached file with the metadata's seed,
    clock mode and rate."""
    if run.get("scenario_resolved"):
        return run["scenario_resolved"]
    sc = scenario.loads(text or "", "the recording's scenario", run.get("scenario") or "custom")
    return sc.with_run(
        seed=int(run["seed"]) if run.get("seed") else None,
        clock=run.get("mode") or None,  # the metadata's name for it
        rate_hz=float(run["rate_hz"]) if run.get("rate_hz") else None,
    ).resolved_text()


class Player:
    """Publishes a recording onto Zenoh; owns the replacement processes it starts."""

    def __init__(self, path: str | Path, opts: PlayOptions) -> None:
        self.files = recording.recording_parts(path)
        if not self.files:
            raise FileNotFoundError(path)
        recording.require_mcap(self.files[0])
        recording.require_twin(self.files[0])
        self.opts = opts
        self.run, text = recording.run_info(self.files[0])
        self.twin_id = opts.twin_id or self.run.get("twin_id") or "default"
        self.lockstep = self.run.get("mode", "lockstep") == "lockstep"
        unknown = [s for s in opts.replace if s not in topology.SERVICES]
        if unknown:
            raise ValueError(f"--replace: unknown service(s) {unknown}; known {topology.SERVICES}")
        if opts.loop and opts.replace and self.lockstep:
            raise ValueError("--loop cannot drive a replacement in lockstep (ticks rewind)")
        self._tmp = Path(tempfile.mkdtemp(prefix="twin-play-"))
        self.scenario_path = self._tmp / "scenario.toml"  # as attached: the recorder's --attach
        self.scenario_path.write_text(text or "", encoding="utf-8")
        self.attached = bool(text)
        self.window = 16
        if text:
            with contextlib.suppress(scenario.ScenarioError):
                self.window = scenario.loads(text, str(self.scenario_path)).run.window
        self.resolved_path = self._tmp / "resolved.toml"  # what the children load
        if opts.replace or opts.record:
            self.resolved_path.write_text(played_scenario(self.run, text), encoding="utf-8")
        omit: set[str] = set()
        for s in opts.replace:
            omit |= {*topology.PROVIDES.get(s, ()), f"ack/{s}", f"health/{s}"}
        self.omit = omit
        self.only = _matcher(opts.only) if opts.only else None
        self.children: dict[str, subprocess.Popen] = {}
        self.recording_path: Path | None = None

    def keep(self, topic: str, payload: bytes) -> bool:
        """Whether a recorded message goes out (derived, replaced and --only filters)."""
        if topic.startswith(recording.FOXGLOVE_PREFIX) or topic in self.omit:
            return False
        if self.opts.replace and topic == "events":
            h = recording.parse_header(payload)
            if h is not None and h.source in self.opts.replace:
                return False
        if topic == "clock" and self.opts.replace:
            return True  # the replacement steps on it
        return self.only is None or self.only(topic)

    def _command(self, name: str, endpoint: str) -> list[str]:
        return service_command(
            name,
            str(self.resolved_path),
            connect=endpoint,
            twin_id=self.twin_id,
            without=[s for s in self.run.get("without", "").split(",") if s],
            parent_pid=os.getpid(),
        )

    def _start(self, endpoint: str) -> list[str]:
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        wanted = []
        if self.opts.record:
            name = f"{self.run.get('scenario', 'replay')}-replay"
            self.recording_path = recording.resolve_output(self.opts.record, name, self.twin_id)
            cmd = [*self._command("recorder", endpoint), "--record", str(self.recording_path)]
            if self.attached:
                cmd += ["--attach", str(self.scenario_path)]
            self.children["recorder"] = subprocess.Popen(cmd, env=env, stdin=subprocess.DEVNULL)
            wanted.append("alive/recorder")
        for name in self.opts.replace:
            cmd = self._command(name, endpoint)
            if self.opts.start:
                self.children[name] = subprocess.Popen(cmd, env=env, stdin=subprocess.DEVNULL)
            else:
                print(f"waiting for {name}; start it with:\n  {' '.join(cmd)}")
            wanted.append(f"alive/{name}")
        return wanted

    def play(self) -> PlayResult:
        """Publish the recording; returns what was done."""
        from twin.bus.config import BusConfig
        from twin.bus.endpoints import free_port
        from twin.bus.lifecycle import StopFlag
        from twin.bus.process import stop_processes
        from twin.bus.session import Bus, start_router
        from twin.contract.validate import InvalidMessage, decode

        stop = StopFlag()
        result = PlayResult()
        if self.opts.connect:
            bus = Bus(BusConfig(twin_id=self.twin_id, connect=self.opts.connect))
            endpoint = self.opts.connect[0]
        else:
            listen = self.opts.listen or [f"tcp/127.0.0.1:{free_port()}"]
            bus = start_router(listen, twin_id=self.twin_id)
            endpoint = listen[0]
        result.endpoint = endpoint
        started = time.monotonic()
        acks: queue.SimpleQueue[bytes] = queue.SimpleQueue()
        acked = {s: -1 for s in self.opts.replace}
        with bus:
            for s in self.opts.replace:
                bus.subscribe(f"ack/{s}", lambda _s, p: acks.put(p))
            try:
                wanted = self._start(endpoint)
                if self.opts.verbose:
                    replacing = ", ".join(self.opts.replace)
                    print(
                        f"playing {self.files[0]} ({len(self.files)} file(s)) as twin "
                        f"{self.twin_id} on {endpoint}"
                        + (f", replacing {replacing}" if replacing else "")
                    )
                if wanted and not bus.wait_alive(wanted, timeout_s=self.opts.start_timeout_s):
                    raise RuntimeError(f"not up after {self.opts.start_timeout_s} s: {wanted}")
                pubs: dict[str, Any] = {}
                timeout_s = 5.0

                def take_acks(until: int) -> None:
                    deadline = time.monotonic() + timeout_s
                    while not stop and any(v < until for v in acked.values()):
                        try:
                            payload = acks.get(timeout=0.05)
                        except queue.Empty:
                            dead = [n for n, p in self.children.items() if p.poll() is not None]
                            if dead:
                                raise RuntimeError(f"{', '.join(dead)} exited") from None
                            if time.monotonic() > deadline:
                                late = [s for s, v in acked.items() if v < until]
                                raise RuntimeError(f"no ack for tick {until} from {late}") from None
                            continue
                        try:
                            ack = decode(msgs.Ack, payload)
                        except InvalidMessage:
                            continue
                        if ack.service in acked:
                            acked[ack.service] = max(acked[ack.service], ack.tick)
                            deadline = time.monotonic() + timeout_s

                last_tick = -1
                while not stop:
                    t0: int | None = None
                    wall0 = time.monotonic()
                    for topic, log_time, payload in recording.iter_payloads(self.files):
                        if stop:
                            break
                        if not self.keep(topic, payload):
                            result.skipped += 1
                            continue
                        if t0 is None:
                            t0 = log_time
                        if self.opts.speed > 0:
                            target = wall0 + (log_time - t0) / 1e9 / self.opts.speed
                            while not stop and (dt := target - time.monotonic()) > 0:
                                time.sleep(min(dt, 0.05))
                        if topic == "clock" and self.lockstep and self.opts.replace:
                            try:
                                clock = decode(msgs.Clock, payload)
                            except InvalidMessage:  # damaged: the replacement cannot step on it
                                result.skipped += 1
                                continue
                            take_acks(clock.tick - self.window)
                            last_tick = clock.tick
                            result.clocks += 1
                        pub = pubs.get(topic)
                        if pub is None:
                            pub = pubs[topic] = bus.publisher(topic)
                        pub.put(payload)
                        result.published += 1
                    if not self.opts.loop:
                        break
                if self.lockstep and self.opts.replace and last_tick >= 0 and not stop:
                    take_acks(last_tick)
                result.completed = not stop or self.opts.loop  # Ctrl-C ends a loop
            finally:
                result.exit_codes = stop_processes(self.children, 5.0)
                result.wall_s = time.monotonic() - started
        shutil.rmtree(self._tmp, ignore_errors=True)
        result.recording = str(self.recording_path) if self.recording_path else None
        return result


def _play(args: argparse.Namespace) -> int:
    opts = PlayOptions(
        speed=args.speed,
        loop=args.loop,
        only=[k for item in args.only for k in item.split(",") if k],
        replace=args.replace,
        twin_id=args.twin_id,
        connect=args.connect,
        listen=args.listen,
        start=not args.no_start,
        record=args.record,
        start_timeout_s=args.start_timeout,
    )
    try:
        player = Player(args.file, opts)
        result = player.play()
    except (OSError, ValueError, RuntimeError) as exc:
        print(f"twin play: error: {exc}", file=sys.stderr)
        return 1
    print(
        f"published {result.published} messages ({result.skipped} left out) in "
        f"{result.wall_s:.2f} s" + (f"; recorded to {result.recording}" if result.recording else "")
    )
    bad = {n: c for n, c in result.exit_codes.items() if c not in (0, None)}
    if bad:
        print(f"exit codes: {bad}", file=sys.stderr)
    if not result.published + result.skipped:
        print(
            f"twin play: error: read no message of {args.file} (twin info {args.file} says why)",
            file=sys.stderr,
        )
        return 1
    return 0 if result.completed and not bad else 1


def add_play_cli(sub: argparse._SubParsersAction) -> None:
    """``twin play``."""
    p = sub.add_parser(
        "play",
        help="publish a recording back onto Zenoh (optionally replacing a service)",
        description=(
            "Publish every recorded message (not the derived Foxglove channels) onto Zenoh "
            "with its recorded timing: sim time, scaled by --speed (0: as fast as possible). "
            "It hosts a router on a free loopback port unless --connect is given. "
            "--replace SERVICE leaves that service's keys, acks, health and events out and "
            "starts a fresh process of it from this checkout (with the recorded scenario, "
            "seed and rate); for a lockstep recording the recorded clock is held back until "
            "the fresh service has acknowledged, so it steps on exactly the recorded inputs. "
            "--record PATH records the replay (e.g. to compare the new service's output)."
        ),
    )
    p.add_argument("file", metavar="FILE.mcap", help="the recording (its first file if rotated)")
    speed = p.add_argument(
        "--speed",
        type=float,
        default=1.0,
        metavar="X",
        help="playback factor (1: real time; 0: as fast as possible)",
    )
    renamed(p, "--rate", speed)
    p.add_argument("--loop", action="store_true", help="start over at the end (until Ctrl-C)")
    p.add_argument(
        "--only",
        action="append",
        default=[],
        metavar="KEYS",
        help="publish only these keys (comma-separated Zenoh patterns, e.g. 'tether/*,uav/state')",
    )
    p.add_argument(
        "--replace",
        action="append",
        default=[],
        metavar="SERVICE",
        help=f"run a fresh SERVICE instead of its recorded output ({', '.join(topology.SERVICES)})",
    )
    p.add_argument(
        "--no-start", action="store_true", help="do not start the replacement: wait for yours"
    )
    p.add_argument("--record", metavar="PATH", help="record the replay to this .mcap or directory")
    p.add_argument(
        "--start-timeout",
        type=float,
        default=60.0,
        metavar="S",
        help="wall time to wait for the replacement and recorder to come up (default 60)",
    )
    add_twin_options(p, HOST, twin_id=None, secure=False)
    p.set_defaults(func=_play)
