"""Is a run's recording complete? :func:`audit` compares it with what the services published.

``twin launch`` audits its recording at the end of a run (the summary's ``recording`` and
exit code 4 when incomplete); ``twin info`` shows the same figures for any recording.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from rich.markup import escape

from twin.contract import topology
from twin.recording.reader import scan_recording
from twin.recording.seqs import SeqBook

#: Losses named in the one-line ``reason`` (the rest are in ``losses``).
REASON_LOSSES = 2


def audit(first: str | Path, health: dict[str, dict[str, float]] | None = None) -> dict[str, Any]:
    """A recording's figures for the run summary, over every segment, and what it lacks.

    ``health`` is the launcher's last ``health/<service>`` per service. A service's recorded
    output (its keys and events, by the header's source, without acks and health; a sample in
    two segments once) is compared with the ``published`` count it reports; ``missing`` is
    the sum of what is short. ``complete`` is True only when nothing is missing: no sequence
    gap on any key (from seq 0, but for what a source sent before the recording began), no
    file deleted or renamed mid-run, no unreadable part of a file, the last file finished,
    and every service's output all there. ``losses`` names each loss in one line,
    ``reason`` the first of them (what the run's outcome says); ``notes`` what is no loss
    (the sequences sent before the recording began).
    """
    rs = scan_recording(first)
    keys: dict[str, dict[str, int]] = {}
    missing_seq = rs.missing()
    for (topic, source), r in rs.seqs.items():
        k = keys.setdefault(topic, {"messages": 0, "gaps": 0})
        k["messages"] += r.count
        k["gaps"] += sum(b - a + 1 for a, b in missing_seq.get(topic, {}).get(source, []))
    owner = _owners(rs.seqs)
    per_source = _by_service({k: r.count for k, r in rs.seqs.items()}, owner)
    early = _by_service(
        {
            (topic, src): sum(b - a + 1 for a, b in ranges)
            for topic, srcs in rs.before_recording().items()
            for src, ranges in srcs.items()
        },
        owner,
    )
    services = {}
    missing = 0
    losses = rs.losses()
    for name, h in sorted((health or {}).items()):
        if name == "recorder":
            continue
        published = int(h.get("published", 0))
        recorded = per_source.get(name, 0)
        services[name] = {"published": published, "recorded": recorded}
        if published > recorded + early.get(name, 0):
            missing += published - recorded - early.get(name, 0)
            losses.append(f"{name}: published {published}, recorded {recorded}")
    files = rs.files
    losses = losses if files else [f"{first}: no recording (no such file, nor a segment of it)"]
    return {
        "path": str(first),
        "files": [str(f) for f in files],
        "bytes": sum(f.stat().st_size for f in files),
        "complete": bool(files) and not losses,
        "errors": [f"{s.path.name}: {s.error}" for s in rs.scans if s.error],
        "losses": losses,
        "reason": "; ".join(losses[:REASON_LOSSES])
        + (f"; and {len(losses) - REASON_LOSSES} more" if len(losses) > REASON_LOSSES else ""),
        "notes": rs.notes(),
        "missing_seq": missing_seq,
        "messages": rs.messages,
        "duplicates": rs.duplicates,
        "derived": rs.derived,
        "gaps": rs.gaps,
        "missing": missing,
        "services": services,
        "keys": keys,
    }


_PROVIDER = {k: name for name, ks in topology.PROVIDES.items() for k in ks}


def recorded_per_service(seqs: SeqBook) -> dict[str, int]:
    """Messages recorded per service, by who provides the key, never by the name in
    ``header.source`` (a device may call itself anything): a data key counts for its
    provider (:data:`twin.contract.topology.PROVIDES`), ``state/<name>`` for ``<name>``, an event
    for the service whose data keys carry its source (else the source up to ``#``, the name of
    a restarted process ``<name>#<n>``). Clock, acks and health are not counted."""
    return _by_service({k: r.count for k, r in seqs.items()}, _owners(seqs))


def _owners(seqs: SeqBook) -> dict[str, str]:
    """The service of each source that publishes one of its data keys."""
    return {src: _PROVIDER[topic] for topic, src in seqs if topic in _PROVIDER}


def _by_service(counts: Mapping[tuple[str, str], int], owner: dict[str, str]) -> dict[str, int]:
    """Counts by (topic, source) summed per service (see :func:`recorded_per_service`)."""
    out: dict[str, int] = {}
    for (topic, source), n in counts.items():
        if topic in _PROVIDER:
            service = _PROVIDER[topic]
        elif topic.startswith("state/"):
            service = topic.partition("/")[2]
        elif topic == "events":
            service = owner.get(source, source.split("#")[0])
        else:
            continue
        out[service] = out.get(service, 0) + n
    return out


def describe_audit(rec: dict[str, Any]) -> str:
    """One line (rich markup) about :func:`audit`'s result, for the run summary, and the
    losses below it (the first few)."""
    files = rec["files"]
    where = rec["path"] + (f" (+{len(files) - 1} more segment(s))" if len(files) > 1 else "")
    published = sum(s["published"] for s in rec["services"].values())
    recorded = sum(s["recorded"] for s in rec["services"].values())
    state = "complete" if rec["complete"] else "[red]INCOMPLETE[/]"
    text = (
        f"[{'green' if rec['complete'] else 'red'}]recording[/] {where}: {rec['messages']} "
        f"messages (+{rec['derived']} Foxglove), {rec['bytes'] / 1e6:.1f} MB, {state}; services "
        f"published {published}, recorded {recorded}, missing {rec['missing']}; "
        f"sequence gaps {rec['gaps']}"
    )
    losses = rec.get("losses", [])
    for line in losses[:8]:
        text += f"\n  [red]lost:[/] {escape(line)}"
    if len(losses) > 8:
        text += f"\n  [red]... and {len(losses) - 8} more[/] (twin info {rec['path']})"
    for line in rec.get("notes", []):
        text += f"\n  note: {escape(line)}"
    return text
