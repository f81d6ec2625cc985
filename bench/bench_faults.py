#!/usr/bin/env python3
"""Faults: how fast a lost service is reported and replaced, and what a run loses.

One recorded lockstep run of ``sea-state-4`` (default 10 simulated minutes). Every
``--every`` simulated seconds one fault, in turn: SIGKILL then SIGSTOP (for ``--stop-s``)
of each service, and once a rogue client floods ``winch/command`` and ``tether/state`` with
garbage. For each loss: signal to the ``service-lost`` event on the bus (the report) and the
supervisor's figure from the loss to the new process's token (the recovery). At the end:
faults injected and survived, messages lost (sequence gaps and messages short in the
recording, against what the services say they published), bad inputs sent and rejected.

    python -m bench.bench_faults [--minutes 10] [--every 60] [--json PATH]

It drives the twin with the tests' fault injector (``tests/support/faults.py``): one tool for both.
"""

from __future__ import annotations

import argparse
import json
import signal
import statistics
import sys
import tempfile
from pathlib import Path

from rich.console import Console
from rich.table import Table

from tests.support.faults import TwinUnderTest
from twin.bus.endpoints import loopback_endpoint
from twin.bus.session import start_router
from twin.contract.topology import SERVICES
from twin.coordinator.liveness import STOPPED_AFTER_S

FLOOD = 5000


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--minutes", type=float, default=10.0, help="simulated minutes")
    ap.add_argument("--every", type=float, default=60.0, help="sim seconds between faults")
    ap.add_argument(
        "--stop-s",
        type=float,
        default=3.0,
        help=f"how long a SIGSTOP lasts (more than the {STOPPED_AFTER_S:g} s that make a loss)",
    )
    ap.add_argument("--json", metavar="PATH", help="write the figures as JSON")
    args = ap.parse_args()
    if args.stop_s <= STOPPED_AFTER_S:
        ap.error(f"--stop-s must exceed {STOPPED_AFTER_S:g} s: a shorter stop is only slowness")
    schedule = [(sig, name) for sig in ("kill", "stop") for name in SERVICES] + [("flood", "")]
    n_faults = int(args.minutes * 60 / args.every) - 1
    if n_faults < 1:
        ap.error("the run is too short for one fault: raise --minutes or lower --every")
    console = Console()
    endpoint = loopback_endpoint()
    twin_id = "bench-faults"
    rows = []
    with tempfile.TemporaryDirectory() as tmp, start_router([endpoint], twin_id=twin_id):
        rec = Path(tmp) / "run.mcap"
        duration = str(args.minutes * 60)
        twin = TwinUnderTest(
            endpoint, twin_id, Path(tmp), "--duration", duration, "--record", str(rec)
        )
        for i in range(n_faults):
            kind, name = schedule[i % len(schedule)]
            twin.wait_sim(args.every * (i + 1), timeout_s=600)
            if kind == "flood":
                for key in ("winch/command", "tether/state"):
                    pub = twin.bus.publisher(key)
                    for j in range(FLOOD):
                        pub.put(b"\x08" + bytes([j % 256]) * (j % 9))  # no header
                console.print(f"t={twin.sim_time_s:7.1f} s  flood of {2 * FLOOD} bad messages")
                continue
            if kind == "kill":
                _, at = twin.signal(name, signal.SIGKILL)
            else:
                _, at = twin.stop_for(name, args.stop_s)
            reported = twin.wait_lost_and_back(name, at)
            rows.append({"fault": kind, "service": name, "reported_s": reported})
            console.print(f"t={twin.sim_time_s:7.1f} s  {kind} {name}: reported {reported:.3f} s")
        code, out, summary = twin.finish(timeout_s=600)
    if code != 0:
        console.print(out[-4000:])
        return 1
    for row, fault in zip(rows, summary["faults"], strict=True):
        row.update(
            action=fault["action"], reason=fault["reason"], recovered_s=fault["recovered_after_s"]
        )
    check = summary["recording"]
    services = summary["services"]
    floods = sum(schedule[i % len(schedule)][0] == "flood" for i in range(n_faults))
    figures = {
        "sim_minutes": args.minutes,
        "wall_s": summary["wall_time_s"],
        "faults_injected": n_faults,
        "losses": len(rows),
        "restarted": sum(r["action"] == "restarted" for r in rows),
        "outcome": summary["outcome"]["status"],
        "bad_inputs_sent": 2 * FLOOD * floods,
        "bad_inputs_rejected": services["winch"]["rejected"] + services["uav"]["rejected"],
        "sequence_gaps": check["gaps"],
        "messages_missing": check["missing"],
        "messages_recorded": check["messages"],
        "time_taut_s": summary["time_taut_s"],
        "time_fouled_s": summary["time_fouled_s"],
        "faults": rows,
    }
    t = Table(title=f"faults over {args.minutes:g} simulated minutes")
    for col in ("fault", "service", "reported (s)", "recovered (s)", "why", "action"):
        t.add_column(col)
    for r in rows:
        reported, recovered = f"{r['reported_s']:.3f}", f"{r['recovered_s']:.2f}"
        t.add_row(r["fault"], r["service"], reported, recovered, r["reason"], r["action"])
    console.print(t)
    for kind in ("kill", "stop"):
        rep = [r["reported_s"] for r in rows if r["fault"] == kind]
        rec_s = [r["recovered_s"] for r in rows if r["fault"] == kind]
        if rep:
            console.print(
                f"{kind}: reported after median {statistics.median(rep):.3f} s "
                f"(max {max(rep):.3f}), replaced after median {statistics.median(rec_s):.2f} s"
            )
    console.print({k: v for k, v in figures.items() if k != "faults"})
    if args.json:
        Path(args.json).write_text(json.dumps(figures, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
