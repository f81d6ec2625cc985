"""``twin info`` and ``twin recover``: what is in a recording, and making a damaged one whole.

Both read the file from start to end past any damage (:class:`twin.recording.FastReader`), so
they work on a recording whose recorder was killed (no summary, no index, a chunk cut off
at the end) and on one with bad bytes in it: every intact chunk is read, and ``info`` says
what could not be. ``info`` on the first file of a recording with several segments (rotated,
or written by a restarted recorder) also gives the totals over all of them, a message in
two segments counted once, and exactly which sequence numbers no segment holds.

A file whose last segment some live process still writes (the recorder of a run under
way) is said to be so, and read as far as it is. A file from another system (no twin
channel, no run record) is refused, saying what it holds.

Exit codes, both commands: 0 everything is there (info: complete, nothing missing;
recover: nothing was lost), 1 readable but something is missing or damaged (recover: the
new file was written without it), 2 not readable at all (no such file, not an MCAP file,
not a twin recording, the output cannot be written); info: 3 still being written, nothing
missing so far.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from rich import box
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from twin import recording


def _sim_s(ns: int, epoch_ns: int) -> float:
    return (ns - epoch_ns) / 1e9


def _as_lists(ranges: dict[str, dict[str, list[tuple[int, int]]]]) -> dict[str, Any]:
    """Sequence ranges per topic and source, as JSON has them."""
    return {
        t: {src: [list(r) for r in rs] for src, rs in srcs.items()} for t, srcs in ranges.items()
    }


def _recording(rs: recording.RecordingScan) -> dict[str, Any]:
    """The recording as a set of segments: totals, what is missing, every loss."""
    return {
        "segments": [
            {
                "path": str(s.path),
                "messages": s.messages,
                "complete": s.complete,
                "finished": s.finished,
                "error": s.error,
            }
            for s in rs.scans
        ],
        "messages": rs.messages,
        "derived_messages": rs.derived,
        "duplicates": rs.duplicates,
        "missing": _as_lists(rs.missing()),
        "gaps": rs.gaps,
        "before_recording": _as_lists(rs.before_recording()),
        "losses": rs.losses(),
        "notes": rs.notes(),
        "writing": rs.writing,
    }


def describe(path: str | Path) -> dict[str, Any]:
    """Everything ``twin info`` shows, as plain data (what ``--json`` prints).

    ``path`` is the recording's first file; if it is gone, its other files are described
    (a file deleted or renamed mid-run). Raises :class:`twin.recording.NotMcapError` for a
    file that is not MCAP, :class:`twin.recording.NotTwinRecordingError` for one from another
    system (both ValueErrors).
    """
    rs = recording.scan_recording(path)
    if not rs.files:
        recording.require_mcap(path)  # no such file
    s = rs.scans[0]
    if recording.is_foreign(s):
        raise recording.NotTwinRecordingError(recording.holdings(s))
    if not rs.scans[-1].finished:
        rs.writing = recording.being_written(rs.scans[-1].path)
    run = s.meta(recording.RUN_METADATA)
    end = s.meta(recording.RECORDER_METADATA)
    epoch = recording.epoch_of(run) or s.first_ns
    channels = []
    for ch in sorted(s.channels.values(), key=lambda c: c.topic):
        span = (ch.last_ns - ch.first_ns) / 1e9
        channels.append(
            {
                "topic": ch.topic,
                "schema": ch.schema,
                "messages": ch.messages,
                "rate_hz": (ch.messages - 1) / span if span > 0 else 0.0,
                "first_s": _sim_s(ch.first_ns, epoch) if ch.messages else None,
                "last_s": _sim_s(ch.last_ns, epoch) if ch.messages else None,
                "gaps": ch.gaps,
                "repeats": ch.repeats,
                "no_header": ch.no_header,
                "first_seq": {k: v.first_seq for k, v in sorted(ch.sources.items())},
                "derived": ch.topic.startswith(recording.FOXGLOVE_PREFIX),
            }
        )
    twin = [c for c in channels if not c["derived"]]
    files = rs.files
    return {
        "path": str(s.path),
        "bytes": s.size,
        "library": s.library,
        "complete": s.complete,
        "has_summary": s.has_summary,
        "error": s.error,
        "chunks": s.chunks_seen,
        "damage": [d.describe(epoch) for d in s.damage],
        "messages": sum(c["messages"] for c in twin),
        "derived_messages": sum(c["messages"] for c in channels if c["derived"]),
        "gaps": sum(c["gaps"] for c in twin),
        "start_s": _sim_s(s.first_ns, epoch) if s.messages else None,
        "end_s": _sim_s(s.last_ns, epoch) if s.messages else None,
        "duration_s": (s.last_ns - s.first_ns) / 1e9 if s.messages else 0.0,
        "channels": channels,
        "run": run,
        "recorder": {k: v for k, v in end.items() if k != "keys"},
        "recovered": s.meta(recording.RECOVERED_METADATA),
        "attachments": [
            {"name": a.name, "media_type": a.media_type, "bytes": len(a.data)}
            for a in s.attachments
        ],
        "segments": [str(f) for f in files] if len(files) > 1 else [],
        "recording": _recording(rs),
    }


def print_info(d: dict[str, Any], console: Console) -> None:
    """The human form of :func:`describe`."""
    if d["complete"]:
        state = "[green]complete[/] (summary and index present)"
    elif d["recording"]["writing"] and len(d["recording"]["segments"]) == 1:
        state = f"[yellow]still being written[/] ({escape(d['recording']['writing'])})"
    elif d["damage"]:
        state = (
            f"[red]damaged[/]: {len(d['damage'])} unreadable part(s), read past them; "
            "`twin recover` writes what is intact into a new file"
        )
    else:
        state = "[red]unfinished[/] (no footer: its recorder was stopped); `twin recover` ends it"
    run = d["run"]
    console.print(f"[bold]{d['path']}[/]  {d['bytes'] / 1e6:.2f} MB  {state}")
    if run:
        console.print(
            f"scenario {run.get('scenario', '?')} (seed {run.get('seed', '?')}, "
            f"{run.get('mode', '?')}, {run.get('rate_hz', '?')} Hz), twin "
            f"{run.get('twin_id', '?')}, started {run.get('started_utc', '?')}, tethertwin "
            f"{run.get('tethertwin_version', '?')} ({run.get('git_revision') or 'no git'}), "
            f"zenoh {run.get('zenoh_version', '?')}, mcap {run.get('mcap_version', '?')}"
        )
    if d["start_s"] is not None:
        console.print(
            f"sim time {d['start_s']:.2f} .. {d['end_s']:.2f} s ({d['duration_s']:.2f} s); "
            f"{d['messages']} messages (+{d['derived_messages']} derived Foxglove); "
            f"sequence gaps {d['gaps']}"
        )
    if d["recorder"]:
        r = d["recorder"]
        console.print(
            f"recorder ended: {r.get('reason', '?')} (received {r.get('received', '?')}, "
            f"written {r.get('written', '?')}, lost by sequence gaps {r.get('dropped', '?')})"
        )
    if d["recovered"]:
        console.print(
            f"recovered from {d['recovered'].get('source')}: "
            f"{d['recovered'].get('source_error') or 'source was complete'}"
        )
    for line in d["damage"]:
        console.print(f"[red]unreadable:[/] {line}")
    console.print(_channel_table(d["channels"], console.width))
    if not any(c["first_seq"].get(k) for c in d["channels"] for k in c["first_seq"]):
        console.print("every channel starts at sequence number 0")
    for a in d["attachments"]:
        console.print(f"attachment {a['name']} ({a['media_type']}, {a['bytes']} bytes)")
    _print_recording(d["recording"], console)


def _channel_table(channels: list[dict[str, Any]], width: int) -> Table:
    """One row per channel, fitted to ``width`` columns. At 80 the names wrap ("fold" breaks
    between characters) rather than being cut to "foxglove/…", and the numbers keep their
    line; the first-sequence column is there only when a channel does not start at 0:
    nothing is lost. (Rich, left to itself, drops the last column that does not fit.)"""
    firsts = [", ".join(f"{k}:{v}" for k, v in c["first_seq"].items() if v) for c in channels]
    rows = []
    for c, first in zip(channels, firsts, strict=True):
        span = "" if c["first_s"] is None else f"{c['first_s']:.2f}..{c['last_s']:.2f}"
        row = [c["topic"], c["schema"].removeprefix("tethertwin.v1."), str(c["messages"])]
        row += [f"{c['rate_hz']:.1f}", span, str(c["gaps"])]
        rows.append(row + ([first or "0"] if any(firsts) else []))
    heads = ["topic", "schema", "msgs", "Hz", "sim time s", "gaps"]
    heads += ["1st seq"] if any(firsts) else []
    natural = [max([len(h), *(len(r[i]) for r in rows)]) for i, h in enumerate(heads)]
    # Content widths: between two columns a space of padding each side and the box's
    # (blank) divider; the edges have the divider only.
    names = max(width - sum(natural[2:]) - 3 * (len(heads) - 1) - 2, 14)
    topic_w = min(natural[0], max(names * 3 // 5, names - natural[1]))
    widths = [topic_w, min(natural[1], max(names - topic_w, 7)), *natural[2:]]
    t = Table(box=box.SIMPLE_HEAD, pad_edge=False, padding=(0, 1))
    for head, w in zip(heads, widths, strict=True):
        left = head in ("topic", "schema")
        t.add_column(head, justify="left" if left else "right", overflow="fold", width=w)
    for row, c in zip(rows, channels, strict=True):
        if c["gaps"]:
            row[5] = f"[red]{row[5]}[/]"
        t.add_row(*row)
    return t


def _print_recording(r: dict[str, Any], console: Console) -> None:
    """Totals over the segments and every loss."""
    if len(r["segments"]) > 1:
        console.print(
            f"[bold]recording of {len(r['segments'])} segments[/]: {r['messages']} messages "
            f"(+{r['derived_messages']} derived), {r['duplicates']} duplicate(s) counted once"
        )
        for seg in r["segments"]:
            state = "complete" if seg["complete"] else seg["error"] or "no footer"
            console.print(f"  {seg['path']}: {seg['messages']} messages, {state}")
    for line in r["notes"]:
        console.print(f"[yellow]note:[/] {escape(line)}")
    if not r["losses"]:
        so_far = " so far" if r["writing"] else ""
        early = (
            ", but for what went out before the recording began" if r["before_recording"] else ""
        )
        console.print(
            f"[green]nothing missing{so_far}[/]: every sequence from 0{early}, on every key "
            "and source"
        )
        return
    console.print(f"[red]missing[/] ({r['gaps']} by sequence numbers):")
    for line in r["losses"]:
        console.print(f"  {escape(line)}")


#: ``twin info``'s exit code for a recording still being written with nothing missing so far.
STILL_WRITTEN = 3
#: Exit codes from the least to the most severe, for several files (not their numeric order).
SEVERITY = (0, STILL_WRITTEN, 1, 2)


def exit_code(d: dict[str, Any]) -> int:
    """``twin info``'s exit code for one description: 0 complete and nothing missing, 3
    still being written and nothing missing so far, else 1."""
    r = d["recording"]
    if r["losses"]:
        return 1
    if r["writing"]:
        return STILL_WRITTEN
    last_finished = r["segments"][-1]["finished"]
    damaged = any(seg["error"] for seg in r["segments"])
    return 0 if last_finished and not damaged else 1


def _info(args: argparse.Namespace) -> int:
    console = Console(highlight=False)
    status = 0
    for path in args.files:
        try:
            d = describe(path)
        except (OSError, ValueError) as exc:  # no such file, not MCAP, not a twin recording
            console.print(f"[red]twin info:[/] {escape(str(exc))}")
            status = max(status, 2, key=SEVERITY.index)
            continue
        if args.json:
            print(json.dumps(d, indent=2))
        else:
            print_info(d, console)
        status = max(status, exit_code(d), key=SEVERITY.index)
    return status


def recover_cli(path: str | Path, output: str | Path | None, console: Console) -> int:
    """``twin recover``: write the intact part; 0 nothing lost, 1 losses, 2 unreadable."""
    try:
        out, source = recording.recover(path, output)
    except (OSError, ValueError) as exc:  # no such file, not MCAP, cannot write
        console.print(f"[red]twin recover: {exc}")
        return 2
    written = recording.scan(out)
    epoch = recording.epoch_of(source.meta(recording.RUN_METADATA))
    lost = source.lost
    console.print(
        f"{path}: read {source.messages} messages from {source.chunks_ok} of "
        f"{source.chunks_seen} chunk(s); wrote {out}: {written.messages} messages, "
        + ("[green]nothing lost[/]" if not lost else f"[red]{len(lost)} part(s) LOST[/]:")
    )
    for d in lost:
        console.print(f"  [red]lost:[/] {d.describe(epoch)}")
    return 1 if lost or not written.complete else 0


def _recover(args: argparse.Namespace) -> int:
    return recover_cli(args.file, args.output, Console(highlight=False))


def add_info_cli(sub: argparse._SubParsersAction) -> None:
    """``twin info`` and ``twin recover``."""
    p = sub.add_parser(
        "info",
        help="what is in a recording: channels, counts, rates, gaps, completeness",
        description=(
            "Read MCAP recordings from start to end and show, per channel, the schema, "
            "message count, rate, sim-time span and sequence gaps (per publisher, from each "
            "message's header), the run's metadata (scenario, seed, versions, git revision), "
            "attachments, and whether the file is complete (summary and index present). A "
            "recording whose recorder was killed is read up to where it breaks off."
        ),
    )
    p.add_argument("files", nargs="+", metavar="FILE.mcap", help="recording(s) to describe")
    p.add_argument("--json", action="store_true", help="print the description as JSON")
    p.set_defaults(func=_info)
    r = sub.add_parser(
        "recover",
        help="rewrite a damaged recording's readable messages into a complete file",
        description=(
            "Read a recording up to where it breaks off (a recorder killed mid-run leaves no "
            "summary or index, and perhaps half a chunk) and write every readable message, "
            "schema, channel, metadata record and attachment into a new, complete file, "
            "with a tethertwin.recovered metadata record saying where it came from."
        ),
    )
    r.add_argument("file", metavar="FILE.mcap", help="the damaged recording")
    r.add_argument(
        "-o", "--output", metavar="OUT.mcap", help="where to write (default FILE.recovered.mcap)"
    )
    r.set_defaults(func=_recover)


if __name__ == "__main__":  # pragma: no cover
    _p = argparse.ArgumentParser(prog="twin")
    add_info_cli(_p.add_subparsers(dest="command", required=True))
    _a = _p.parse_args()
    sys.exit(_a.func(_a))
