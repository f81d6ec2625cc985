"""The services' own cost per tick, in process: model step, serialisation, decoding.

    python -m bench.bench_steps [--ticks 2000] [--repeats 3] [--scenario NAME] [--json PATH]

Runs the lockstep twin without a bus: the four simulated services (disturbance, winch, uav,
planner) step in one process, each on the others' outputs of the previous tick, as the
runner would give them. Per tick it times each service's ``step()`` (the model code on the
critical path of every lockstep tick), the ``SerializeToString()`` of its outputs with
their headers filled in, and the decode and validation (``twin.contract.validate.decode``) of each
output once per service that reads it (charged to the producer). Times are this process's
CPU time (``time.process_time``: other load on a shared machine does not count, its cache
misses do). A reading costs ~2 us here (a system call): the median of back-to-back readings
is taken off every timed interval. Figures are microseconds per tick, the mean over
the ticks of the run with the lowest total step time of ``--repeats`` (the least disturbed
by other load), with the step's median and 99th percentile over its ticks. Tick 0 (the
initial step) is left out.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from collections import defaultdict
from pathlib import Path

from google.protobuf.message import Message
from rich.console import Console
from rich.table import Table

from twin.contract import msgs, scenario
from twin.contract.validate import decode
from twin.services.disturbance import Disturbance
from twin.services.planner import Planner
from twin.services.uav import Uav
from twin.services.winch import Winch

SERVICES = (Disturbance, Winch, Uav, Planner)


def clock_overhead_s(samples: int = 2001) -> float:
    """What ``time.process_time`` shows between two back-to-back readings (s), the median."""
    clock = time.process_time
    return statistics.median(-clock() + clock() for _ in range(samples))


def run(sc: scenario.Scenario, ticks: int) -> dict[str, dict[str, object]]:
    """One in-process run of ``ticks`` ticks: per service, per-tick step times (s) and the
    summed serialise and decode times (s)."""
    services = [cls(sc) for cls in SERVICES]
    readers = {key: sum(key in s.inputs for s in services) for s in services for key in s.outputs}
    steps: dict[str, list[float]] = defaultdict(list)
    serialise: dict[str, float] = defaultdict(float)
    decoding: dict[str, float] = defaultdict(float)
    latest: dict[str, Message] = {}
    dt = sc.run.dt_s
    c = clock_overhead_s()
    for k in range(ticks):
        payloads: dict[str, tuple[str, bytes]] = {}
        for s in services:
            inputs = {key: latest[key] for key in s.inputs if key in latest} if k else {}
            t0 = time.process_time()
            out = s.step(k, k * dt, dt, inputs)
            t1 = time.process_time()
            for key, m in out.items():
                h = m.header
                h.seq, h.tick, h.sim_time_s, h.source = k, k, k * dt, s.name
                payloads[key] = (s.name, m.SerializeToString())
            t2 = time.process_time()
            s.take_events()
            if k:
                steps[s.name].append(t1 - t0 - c)
                serialise[s.name] += t2 - t1 - c
        for key, (name, payload) in payloads.items():
            t0 = time.process_time()
            latest[key] = decode(msgs.message_type_for(key), payload)
            if k:
                # Each reader decodes its own copy off the bus.
                decoding[name] += (time.process_time() - t0 - c) * readers[key]
    return {
        s.name: {"step": steps[s.name], "ser": serialise[s.name], "dec": decoding[s.name]}
        for s in services
    }


def figures(runs: list[dict[str, dict[str, object]]]) -> dict[str, dict[str, float]]:
    """Per service, microseconds per tick from the run with the lowest total step time."""
    best = min(runs, key=lambda r: sum(sum(v["step"]) for v in r.values()))
    out = {}
    for name, v in best.items():
        steps = v["step"]
        n = len(steps)
        q = statistics.quantiles(steps, n=100)
        out[name] = {
            "step_us": 1e6 * sum(steps) / n,
            "step_p50_us": 1e6 * q[49],
            "step_p99_us": 1e6 * q[98],
            "serialise_us": 1e6 * v["ser"] / n,
            "decode_us": 1e6 * v["dec"] / n,
        }
    return out


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--ticks", type=int, default=2000, help="ticks per run (>= 2)")
    p.add_argument("--repeats", type=int, default=3, help="runs; the least disturbed is shown")
    p.add_argument("--scenario", default="sea-state-4")
    p.add_argument("--json", metavar="PATH", help="write the figures as JSON")
    args = p.parse_args()
    if args.ticks < 2 or args.repeats < 1:
        p.error("--ticks must be >= 2 and --repeats >= 1")
    sc = scenario.load(args.scenario)
    result = figures([run(sc, args.ticks) for _ in range(args.repeats)])
    total = {
        k: sum(f[k] for f in result.values()) for k in ("step_us", "serialise_us", "decode_us")
    }
    columns = {
        "step mean": "step_us",
        "step p50": "step_p50_us",
        "step p99": "step_p99_us",
        "serialise": "serialise_us",
        "decode x readers": "decode_us",
    }
    t = Table(title=f"in-process cost per tick, us ({args.scenario}, {args.ticks} ticks)")
    t.add_column("service")
    for col in columns:
        t.add_column(col, justify="right")
    for name, f in result.items():
        t.add_row(name, *(f"{f[k]:.1f}" for k in columns.values()))
    t.add_row("total", *(f"{total[k]:.1f}" if k in total else "" for k in columns.values()))
    Console().print(t)
    if args.json:
        out = {"scenario": args.scenario, "ticks": args.ticks, "services": result, "total": total}
        Path(args.json).write_text(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
