"""``twin launch``: one run of the twin, its summary printed and written.

The work is the :class:`~twin.coordinator.supervisor.Supervisor`'s; this module is the entry
point and the console summary (physics, messages per service, faults, recording, outcome).
"""

from __future__ import annotations

import json
from pathlib import Path

from rich.console import Console
from rich.markup import escape
from rich.table import Table

from twin import recording
from twin.contract import scenario
from twin.coordinator.options import LaunchOptions, LaunchResult
from twin.coordinator.summary import recording_complete
from twin.coordinator.supervisor import Supervisor

__all__ = ["LaunchOptions", "LaunchResult", "launch", "print_summary"]


def _envelope_rows(summary: dict[str, object]) -> list[tuple[str, str]]:
    """Rows for where the run left a model's envelope, only when it did."""
    rows = []
    if (t := summary.get("outside_model_from_s")) is not None:
        rows.append(("outside the model from", f"{t:.2f} s (the line met the sea: air here)"))
    if summary.get("time_winch_overload_s"):
        rows.append(("winch back-driven (overload)", f"{summary['time_winch_overload_s']:.2f} s"))
    if summary.get("time_tether_chain_s"):
        chain = f"{summary['time_tether_chain_s']:.2f} s"
        if summary.get("time_tether_unsettled_s"):
            chain += f", {summary['time_tether_unsettled_s']:.2f} s short of equilibrium"
        rows.append(("tether on its chain (slack line)", chain))
    return rows


def print_summary(summary: dict[str, object], console: Console) -> None:
    """The run summary as two tables: physics, then messages per service."""
    t = Table(title=f"run summary: {summary['scenario']} (seed {summary['seed']})")
    t.add_column("quantity")
    t.add_column("value", justify="right")
    rows = [
        ("simulated time", f"{summary['sim_time_s']:.1f} s"),
        ("time fouled", f"{summary['time_fouled_s']:.2f} s"),
        ("time taut", f"{summary['time_taut_s']:.2f} s"),
        ("time slack (dipping)", f"{summary['time_slack_s']:.2f} s"),
        (
            "UAV-end tension max / mean",
            f"{summary['tension_b_max_n']:.1f} / {summary['tension_b_mean_n']:.1f} N",
        ),
        (
            "winch-end tension max / slack-segment time",
            f"{summary['tension_a_max_n']:.1f} N / {summary['time_segment_slack_s']:.2f} s",
        ),
        (
            "length tracking error max / rms",
            f"{summary['length_error_max_m']:.3f} / {summary['length_error_rms_m']:.3f} m",
        ),
        ("max heave", f"{summary['heave_max_m']:.2f} m"),
        (
            "heave tolerance (mean) / used",
            f"{summary['heave_tolerance_mean_m']:.2f} m / "
            + (f"{used:.2f}" if (used := summary["heave_tolerance_used"]) is not None else "-"),
        ),
        (
            "UAV energy / peak power",
            f"{summary['uav_energy_wh']:.1f} Wh / {summary['uav_power_max_w']:.0f} W",
        ),
        ("winch energy", f"{summary['winch_energy_wh']:.2f} Wh"),
        *_envelope_rows(summary),
        ("events", ", ".join(f"{k} x{v}" for k, v in summary["events"].items()) or "none"),
    ]
    for row in rows:
        t.add_row(*row)
    console.print(t)
    m = Table(title="messages per service")
    for col in (
        "service",
        "published",
        "received",
        "dropped",
        "rejected",
        "stale",
        "loop ms mean/max",
    ):
        m.add_column(col, justify="right")
    for name, h in summary["services"].items():
        m.add_row(
            name,
            str(h["published"]),
            str(h["received"]),
            str(h["dropped"]),
            str(h["rejected"]),
            str(h["stale"]),
            f"{h['loop_time_mean_ms']:.2f} / {h['loop_time_max_ms']:.1f}",
        )
    console.print(m)
    if summary.get("faults"):
        f = Table(title="faults and recoveries")
        columns = ("service", "lost at", "why", "action", "resumed at tick", "from checkpoint")
        for col in (*columns, "after"):
            f.add_column(col, justify="right")
        for fault in summary["faults"]:
            after = fault["recovered_after_s"]
            f.add_row(
                fault["service"],
                f"{fault['sim_time_s']:.2f} s (tick {fault['tick']})",
                fault["reason"],
                fault["action"],
                str(fault["resumed_tick"] if fault["resumed_tick"] is not None else "-"),
                str(fault["checkpoint_tick"] if fault["checkpoint_tick"] is not None else "-"),
                f"{after:.2f} s" if after is not None else "-",
            )
        console.print(f)
    if summary.get("stopped_by"):
        console.print(f"[red]run stopped early: {summary['stopped_by']}")
    rejected = summary.get("supervisor_rejected")
    if rejected:
        what = ", ".join(f"{why} x{n}" for why, n in rejected.items())
        console.print(f"[yellow]supervisor rejected: {what}")
    if summary.get("recording"):
        console.print(recording.describe_audit(summary["recording"]))
        if not recording_complete(summary["recording"]):
            console.print("[bold red]the recording is INCOMPLETE (twin info FILE says what)")
    _print_outcome(summary["outcome"], console)


def _print_outcome(result: dict[str, object], console: Console) -> None:
    """The run's status and exit code, and each reason, in red unless complete."""
    color = "green" if result["status"] == "complete" else "red"
    console.print(f"[bold {color}]run {result['status']} (exit code {result['exit_code']})")
    for reason in result["reasons"]:
        console.print(f"[{color}]  {escape(reason)}")


def launch(
    sc: scenario.Scenario, opts: LaunchOptions, console: Console | None = None
) -> LaunchResult:
    """Run the twin; prints progress and the summary, writes ``opts.summary_json``."""
    console = console or Console(stderr=False)
    result = Supervisor(sc, opts, console).run()
    print_summary(result.summary, console)
    if opts.summary_json:
        Path(opts.summary_json).parent.mkdir(parents=True, exist_ok=True)
        Path(opts.summary_json).write_text(json.dumps(result.summary, indent=2))
    return result
