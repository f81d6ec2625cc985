"""The running twin: lockstep real-time factor vs exchange rate, real-time jitter and latency.

    python -m bench.bench_twin [--repeats 3] [--json out.json]

Lockstep: 4000 ticks at each rate; the supervisor times its clock loop (tick 0 granted to
the last acknowledgement), so start-up is not in the real-time factor.

Real time: a client on the launcher's router stamps the arrival of every ``clock``,
``usv/state`` and ``winch/command``. Tick jitter is a clock's arrival minus its ideal wall
time (on the best-fitting schedule). Boat-to-command latency is the arrival of the winch
command of tick k minus that of the boat state of tick k-1, the sample the planner used
(about one tick: the planner steps on the next clock). Tick-to-command is the command's
arrival minus its own tick's clock.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

from rich.console import Console
from rich.table import Table

from tests.support.cli import twin_cmd
from twin.bus.endpoints import loopback_endpoint
from twin.bus.session import start_router
from twin.contract import msgs


def _launch(twin_id: str, args: list[str]) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "summary.json"
        cmd = twin_cmd("launch", "--twin-id", twin_id)
        cmd += ["--no-progress", "--summary-json", str(out), *args]
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        return json.loads(out.read_text())


def lockstep_rtf(rate_hz: float, duration_s: float, record: bool = False) -> float:
    """Real-time factor at ``rate_hz``: sim seconds per wall second of the clock loop.

    Measured by the supervisor from granting tick 0 to the last acknowledgement, so process
    start-up is not in it.
    """
    twin_id = f"bench-{uuid.uuid4().hex[:6]}"
    args = ["--scenario", "sea-state-4", "--rate-hz", str(rate_hz), "--duration", str(duration_s)]
    with tempfile.TemporaryDirectory() as tmp:
        args += ["--record", tmp] if record else ["--no-record"]
        return _launch(twin_id, args)["real_time_factor"]


def realtime_latency(duration_s: float) -> dict[str, float]:
    """Tick jitter and boat-to-winch latency (ms) of a real-time run."""
    twin_id = f"bench-{uuid.uuid4().hex[:6]}"
    endpoint = loopback_endpoint()
    arrivals: dict[str, dict[int, float]] = {"clock": {}, "usv/state": {}, "winch/command": {}}
    with start_router([endpoint], twin_id=twin_id) as bus:
        for key, table in arrivals.items():
            cls = msgs.message_type_for(key)

            def on(_s: str, p: bytes, table=table, cls=cls) -> None:
                table[cls.FromString(p).header.tick] = time.monotonic()

            bus.subscribe(key, on)
        time.sleep(0.3)
        _launch(
            twin_id,
            [
                "--connect",
                endpoint,
                "--clock",
                "realtime",
                "--duration",
                str(duration_s),
                "--no-record",
            ],
        )
    clock = arrivals["clock"]
    ticks = sorted(clock)
    dt = 1.0 / 50.0
    # Against the schedule that fits best (the median offset), not the first tick's arrival.
    offsets = [clock[k] - k * dt for k in ticks]
    t0 = statistics.median(offsets)
    jitter = [1e3 * abs(o - t0) for o in offsets]
    usv, cmd = arrivals["usv/state"], arrivals["winch/command"]
    latency = [1e3 * (cmd[k] - usv[k - 1]) for k in cmd if k - 1 in usv]
    # The planner steps on the clock: from the tick's clock to the command it publishes.
    reaction = [1e3 * (cmd[k] - clock[k]) for k in cmd if k in clock]
    q = statistics.quantiles
    return {
        "jitter_p50_ms": q(jitter, n=100)[49],
        "jitter_p99_ms": q(jitter, n=100)[98],
        "latency_p50_ms": q(latency, n=100)[49],
        "latency_p99_ms": q(latency, n=100)[98],
        "tick_to_command_p50_ms": q(reaction, n=100)[49],
        "tick_to_command_p99_ms": q(reaction, n=100)[98],
        "samples": len(latency),
    }


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--repeats", type=int, default=3, help="lockstep runs per rate (median)")
    p.add_argument("--rates", type=float, nargs="+", default=[10.0, 25.0, 50.0, 100.0])
    p.add_argument("--realtime-s", type=float, default=30.0, help="real-time run length")
    p.add_argument("--json", metavar="PATH", help="write the figures as JSON")
    args = p.parse_args()
    console = Console()
    results: dict[str, object] = {"lockstep": {}}
    t = Table(title="lockstep real-time factor (sea-state-4)")
    for col in ("rate Hz", "RTF median", "RTF runs", "ticks/s"):
        t.add_column(col, justify="right")
    for rate in args.rates:
        # The same number of ticks at every rate: a steady figure, comparable across rates.
        runs = [lockstep_rtf(rate, 4000.0 / rate) for _ in range(args.repeats)]
        med = statistics.median(runs)
        results["lockstep"][str(rate)] = {"rtf_median": med, "rtf_runs": runs}
        t.add_row(
            f"{rate:g}", f"{med:.1f}", " ".join(f"{r:.1f}" for r in runs), f"{med * rate:.0f}"
        )
    recorded = [lockstep_rtf(50.0, 80.0, record=True) for _ in range(args.repeats)]
    results["lockstep_recorded_50hz"] = {
        "rtf_median": statistics.median(recorded),
        "rtf_runs": recorded,
    }
    t.add_row(
        "50 + recorder",
        f"{statistics.median(recorded):.1f}",
        " ".join(f"{r:.1f}" for r in recorded),
        f"{statistics.median(recorded) * 50:.0f}",
    )
    console.print(t)
    rt = realtime_latency(args.realtime_s)
    results["realtime"] = rt
    r = Table(title=f"real time, 50 Hz, {args.realtime_s:g} s")
    for col in ("tick jitter p50/p99 ms", "boat->command p50/p99 ms", "tick->command p50/p99 ms"):
        r.add_column(col, justify="right")
    r.add_row(
        f"{rt['jitter_p50_ms']:.2f} / {rt['jitter_p99_ms']:.2f}",
        f"{rt['latency_p50_ms']:.2f} / {rt['latency_p99_ms']:.2f}",
        f"{rt['tick_to_command_p50_ms']:.2f} / {rt['tick_to_command_p99_ms']:.2f}",
    )
    console.print(r)
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
