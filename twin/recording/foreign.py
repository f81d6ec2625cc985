"""MCAP files from other systems: telling them from a twin recording, and saying what they hold.

``twin info``, ``twin replay`` and ``twin play`` read any MCAP file, but only a twin's
recording means anything to them: a file from another system (a robot's JSON poses, a ROS
bag) has no ``header.seq`` to account for and no key the twin's views show. Such a file is
refused with :class:`NotTwinRecordingError`, whose message says what the file holds and
that Rerun opens it as it is.
"""

from __future__ import annotations

from pathlib import Path

from twin.contract import msgs
from twin.recording.format import LIBRARY, RUN_METADATA
from twin.recording.reader import Scan, run_info, scan

#: The package of the twin's messages (``tethertwin.v1``): a channel with such a schema is
#: the twin's, whoever wrote the file (a recording re-written by another tool keeps them).
TWIN_PACKAGE = msgs.Header.DESCRIPTOR.file.package
#: What the MCAP header's ``library`` of a file the twin wrote starts with (any version).
TWIN_LIBRARY = LIBRARY.partition("/")[0] + "/"


class NotTwinRecordingError(ValueError):
    """An MCAP file that is not a tethertwin recording; the message says what it holds."""


def is_foreign(s: Scan) -> bool:
    """Whether a scanned file is from another system: written by another library, with
    neither the ``tethertwin.run`` record nor a channel of the twin's message types, and
    nothing lost (damage may have taken what would tell)."""
    if s.lost or s.library.startswith(TWIN_LIBRARY) or s.meta(RUN_METADATA):
        return False
    return not any(c.schema.startswith(f"{TWIN_PACKAGE}.") for c in s.channels.values())


def holdings(s: Scan) -> str:
    """What a file that is not a twin recording holds, in a few lines."""
    name = s.path.name
    chans = sorted(s.channels.items(), key=lambda item: item[1].topic)
    span = (s.last_ns - s.first_ns) / 1e9
    head = (
        f"{name} is not a tethertwin recording (no {RUN_METADATA} metadata, no "
        f"{TWIN_PACKAGE} channel): written by {s.library or 'an unnamed library'!r}, "
        f"{s.messages} messages on {len(chans)} channel(s) over {span:.2f} s of log time"
    )
    lines = [head + (":" if chans else "")]
    for cid, c in chans:
        sch = s.schemas.get(s.channel_records[cid].schema_id) if cid in s.channel_records else None
        schema = f", schema {sch.name} ({sch.encoding})" if sch else ", no schema"
        lines.append(f"  {c.topic}: {c.messages} messages, {c.encoding or 'no encoding'}{schema}")
    if names := sorted({m.name for m in s.metadata}):
        lines.append(f"  metadata: {', '.join(names)}")
    lines.append(f"open it as it is with: rerun {s.path}   (or in Foxglove)")
    return "\n".join(lines)


def require_twin(path: str | Path) -> None:
    """Raise :class:`NotTwinRecordingError` unless the MCAP file at ``path`` is a twin
    recording. The run record the recorder writes first settles it at once; only a file
    without one is read through."""
    run, _ = run_info(path)
    if run:
        return
    s = scan(path)
    if is_foreign(s):
        raise NotTwinRecordingError(holdings(s))
