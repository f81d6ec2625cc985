#!/usr/bin/env python3
"""Bus benchmark: round-trip latency and throughput through the embedded router.

Two processes, as in ``twin launch``: this one hosts the router (and a client session on it),
a fresh subprocess runs an echo service (a client). Nothing is mocked; loopback TCP only.

- Latency: ping -> router -> echo -> router -> pong, one message in flight. The echo hands
  each ping from its Zenoh callback to its main thread through a queue, as every service
  must (no Zenoh calls in callbacks), so the figure includes that hop.
- Throughput: a burst of small messages with congestion control BLOCK, counted by the echo's
  callback; rate = messages / (first put -> echo received the last one). Once through plain
  publishers (``cache_samples=0``: explicit source info) and once through zenoh.ext advanced
  publishers (the default: cache, publisher detection, heartbeat), with the CPU time per
  message on each side: this process (router + publisher) and the echo (subscriber).

Usage: python -m bench.bench_bus [--pings 5000] [--flood 200000]
"""

from __future__ import annotations

import argparse
import os
import queue
import signal
import statistics
import subprocess
import sys
import time
import uuid

from twin.bus.config import BusConfig
from twin.bus.endpoints import loopback_endpoint
from twin.bus.lifecycle import StopFlag
from twin.bus.session import Bus, start_router
from twin.contract.msgs import Ack, Clock, Header


def echo_main(endpoint: str, twin_id: str, flood: int) -> int:
    """The echo service: returns pings as pongs, counts the flood, reports when complete."""
    stop = StopFlag()
    pings: queue.SimpleQueue[bytes | Ack] = queue.SimpleQueue()
    counts: dict[str, int] = {}
    started: dict[str, tuple[float, float]] = {}  # flood key -> (wall, CPU) at its first

    def on_flood(suffix: str, payload: bytes) -> None:
        n = counts[suffix] = counts.get(suffix, 0) + 1
        if n == 1:
            started[suffix] = (time.perf_counter(), time.process_time())
        if n == flood:
            wall, cpu = started[suffix]
            done = Ack(header=Header(seq=n, sim_time_s=time.perf_counter() - wall), service=suffix)
            done.tick = round(1e6 * (time.process_time() - cpu))  # CPU µs of the echo
            pings.put(done)  # wake the main thread: it reports (no Zenoh call here)

    with Bus(BusConfig(twin_id=twin_id, connect=[endpoint])) as bus:
        bus.subscribe("bench/ping", lambda suffix, payload: pings.put(payload))
        bus.subscribe("bench/flood/*", on_flood)
        pong = bus.publisher("bench/pong")
        bus.declare_token("bench/echo")  # after the subscriptions: they are in place
        while not stop:
            try:
                item = pings.get(timeout=0.05)
            except queue.Empty:
                continue
            if isinstance(item, Ack):
                bus.put("bench/done", item.SerializeToString())
            else:
                pong.put(item)
    return 0


def percentile(sorted_values: list[float], p: float) -> float:
    """Nearest-rank percentile of an ascending list (p in 0..100)."""
    idx = min(len(sorted_values) - 1, max(0, round(p / 100 * len(sorted_values)) - 1))
    return sorted_values[idx]


def measure_latency(bus: Bus, n: int, express: bool) -> list[float]:
    """Round-trip times (s) of n pings, after a warm-up."""
    pongs: queue.SimpleQueue[bytes] = queue.SimpleQueue()
    sub = bus.subscribe("bench/pong", lambda suffix, payload: pongs.put(payload))
    ping = bus.publisher("bench/ping", express=express)
    rtts: list[float] = []
    warmup = min(500, n // 10)
    try:
        for i in range(warmup + n):
            msg = Clock(header=Header(seq=i, source="bench"), tick=i, dt_s=0.01)
            t0 = time.perf_counter()
            ping.put(msg.SerializeToString())
            reply = pongs.get(timeout=2.0)
            dt = time.perf_counter() - t0
            if Clock.FromString(reply).tick != i:
                raise RuntimeError(f"pong out of order at {i}")
            if i >= warmup:
                rtts.append(dt)
    finally:
        sub.undeclare()
        ping.undeclare()
    return rtts


def measure_throughput(bus: Bus, done: queue.SimpleQueue[bytes], n: int, mode: str) -> dict:
    """Flood ``n`` messages through ``bus``'s publisher kind: rates and CPU per message."""
    pub = bus.publisher(f"bench/flood/{mode}")
    time.sleep(0.2)  # an advanced publisher's token and queryable reach the router
    payloads = [
        Ack(header=Header(seq=i, source="bench"), tick=i, service="bench").SerializeToString()
        for i in range(n)
    ]
    cpu0, t0 = time.process_time(), time.perf_counter()
    for p in payloads:
        pub.put(p)
    t_put = time.perf_counter() - t0
    report = Ack.FromString(done.get(timeout=120.0))
    t_all, cpu = time.perf_counter() - t0, time.process_time() - cpu0
    pub.undeclare()
    return {
        "put_rate": n / t_put,
        "rate": n / t_all,
        "counted": report.header.seq,
        "cpu_us": 1e6 * cpu / n,  # this process: publisher and router
        "echo_cpu_us": report.tick / n,
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pings", type=int, default=5000)
    parser.add_argument("--flood", type=int, default=200_000)
    parser.add_argument("--echo", nargs=2, metavar=("ENDPOINT", "TWIN_ID"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.echo:
        return echo_main(args.echo[0], args.echo[1], args.flood)

    twin_id = f"bench-{uuid.uuid4().hex[:6]}"
    endpoint = loopback_endpoint()
    with (
        start_router([endpoint], twin_id=twin_id),
        Bus(BusConfig(twin_id=twin_id, connect=[endpoint])) as bus,
        Bus(BusConfig(twin_id=twin_id, connect=[endpoint], cache_samples=0)) as plain,
    ):
        echo = subprocess.Popen(
            [sys.executable, __file__, "--echo", endpoint, twin_id, "--flood", str(args.flood)]
        )
        try:
            if not bus.wait_alive(["bench/echo"], timeout_s=15.0):
                raise RuntimeError("echo process did not come up")
            load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
            print(
                f"python {sys.version.split()[0]}, {os.cpu_count()} CPUs (load {load}), "
                "loopback TCP"
            )
            for express in (False, True):
                rtts = sorted(measure_latency(bus, args.pings, express))
                us = [r * 1e6 for r in rtts]
                print(
                    f"round trip (express={express!s:5}, n={len(us)}): "
                    f"p50 {percentile(us, 50):6.0f} us  p90 {percentile(us, 90):6.0f} us  "
                    f"p99 {percentile(us, 99):6.0f} us  max {us[-1]:7.0f} us  "
                    f"mean {statistics.fmean(us):6.0f} us"
                )
            done: queue.SimpleQueue[bytes] = queue.SimpleQueue()
            bus.subscribe("bench/done", lambda suffix, payload: done.put(payload))
            time.sleep(0.05)  # let the subscription reach the echo's side of the router
            figures = {}
            for mode, pub_bus in (("plain", plain), ("advanced", bus)):
                f = figures[mode] = measure_throughput(pub_bus, done, args.flood, mode)
                print(
                    f"throughput {mode:8} (BLOCK, {args.flood} msgs of ~16 B, Python -> Python): "
                    f"{f['rate'] / 1e3:5.0f} k msg/s delivered ({f['put_rate'] / 1e3:.0f} k put), "
                    f"CPU {f['cpu_us']:5.1f} us/msg here + {f['echo_cpu_us']:4.1f} in the echo, "
                    f"{f['counted']} of {args.flood} received"
                )
            ratio = figures["advanced"]["cpu_us"] / figures["plain"]["cpu_us"]
            print(f"advanced / plain publisher-side CPU per message: {ratio:.2f}x")
        finally:
            echo.send_signal(signal.SIGTERM)
            try:
                echo.wait(timeout=5)
            except subprocess.TimeoutExpired:
                echo.kill()
                print("echo did not exit on SIGTERM", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
