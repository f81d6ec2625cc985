"""What a tethertwin recording holds, as data: names, the message header, the run record.

- the metadata record names (``tethertwin.run``, ``tethertwin.recorder``,
  ``tethertwin.recovered``, ``tethertwin.before_recording``, ``tethertwin.lost``) and the
  prefix of the derived Foxglove topics;
- :func:`parse_header`: the ``Header`` of any twin message without decoding the rest (the
  recorder stamps each message's log time from it), and :func:`plausible_time`;
- :func:`schema_data`: a channel's protobuf schema (a serialised ``FileDescriptorSet``);
- :func:`run_metadata`: the ``tethertwin.run`` record (what a run was and what it ran on),
  and :func:`epoch_of`, the epoch its log times count from.
"""

from __future__ import annotations

import functools
import platform
import subprocess
from collections.abc import Iterable
from datetime import UTC, datetime
from importlib import metadata as importlib_metadata
from pathlib import Path

from google.protobuf.message import DecodeError, Message
from mcap_protobuf.schema import build_file_descriptor_set

from twin import __version__
from twin.contract import msgs

RUN_METADATA = "tethertwin.run"
RECORDER_METADATA = "tethertwin.recorder"
RECOVERED_METADATA = "tethertwin.recovered"
BEFORE_METADATA = "tethertwin.before_recording"
"""One record per source whose first sequence numbers went out before the recording began
(:class:`twin.recording.seqs.EarlySources`): ``key``, ``source``, ``first_seq``."""
LOST_METADATA = "tethertwin.lost"
"""One record per file of the recording deleted or renamed mid-run (``path``, ``what``,
``now``, ``messages``, ``first_s``, ``last_s``), in every segment written after it."""
PROFILE = ""  # protobuf has no MCAP profile of its own
LIBRARY = f"tethertwin/{__version__}"
"""The MCAP header's ``library`` of the files tethertwin writes."""
#: Prefix of the derived (non-twin) topics; ``twin play`` never publishes them.
FOXGLOVE_PREFIX = "foxglove/"
CHUNK_BYTES = 512 * 1024
MAX_SIM_S = 1e9
"""Largest header sim time taken as a time (s, ~32 years): a log time stays in uint64 and a
forged far-future stamp cannot move the recording's clock."""


# -- headers without decoding the message ---------------------------------------------------


def _varint(buf: bytes, i: int) -> tuple[int, int]:
    result = shift = 0
    while True:
        b = buf[i]
        i += 1
        result |= (b & 0x7F) << shift
        if b < 0x80:
            return result, i
        shift += 7
        if shift > 63:
            raise ValueError("varint too long")


def _header_span(payload: bytes) -> tuple[int, int] | None:
    """Byte range of field 1 (the Header) of a serialised tethertwin message, or None."""
    i, n = 0, len(payload)
    while i < n:
        tag, i = _varint(payload, i)
        number, wire = tag >> 3, tag & 7
        if wire == 0:
            _, i = _varint(payload, i)
        elif wire == 1:
            i += 8
        elif wire == 2:
            length, i = _varint(payload, i)
            if number == 1:
                return (i, i + length) if i + length <= n else None
            i += length
        elif wire == 5:
            i += 4
        else:
            return None
    return None


def parse_header(payload: bytes) -> msgs.Header | None:
    """The ``Header`` (field 1) of any tethertwin message, parsing nothing else; None if absent.

    About 0.6 us a message, against several for a full decode of a TetherState: this is what
    lets the recorder stamp every message with its sim time at tens of thousands a second.
    """
    try:
        if len(payload) > 1 and payload[0] == 0x0A and payload[1] < 0x80:  # the usual layout
            start, end = 2, 2 + payload[1]
            if end > len(payload):
                return None
        else:
            span = _header_span(payload)
            if span is None:
                return None
            start, end = span
        return msgs.Header.FromString(payload[start:end])
    except (IndexError, ValueError, DecodeError):
        return None


def plausible_time(sim_time_s: float) -> bool:
    """Whether a header's sim time can stamp a message (finite, >= 0, <= MAX_SIM_S)."""
    return 0.0 <= sim_time_s <= MAX_SIM_S  # False for NaN


def schema_data(cls: type[Message]) -> bytes:
    """The protobuf schema data (a serialised ``FileDescriptorSet``) of a message class:
    the whole of tethertwin.proto for the twin's messages, else the class's own file and its
    imports (Foxglove's). The MCAP writer and the live bridge (twin/viewers/foxglove_live.py)
    use it."""
    if cls.DESCRIPTOR.file.package == msgs.Header.DESCRIPTOR.file.package:
        return _twin_fd_set()
    return build_file_descriptor_set(cls).SerializeToString()


@functools.cache
def _twin_fd_set() -> bytes:
    return msgs.file_descriptor_set()


# -- run description ------------------------------------------------------------------------


def _version(dist: str) -> str:
    try:
        return importlib_metadata.version(dist)
    except importlib_metadata.PackageNotFoundError:
        return "unknown"


def git_revision(start: Path | None = None) -> str:
    """``git rev-parse HEAD`` of the checkout tethertwin runs from (+ "-dirty"), or ""."""
    where = start or Path(__file__).resolve().parent
    try:
        rev = subprocess.run(
            ["git", "-C", str(where), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=2.0,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(where), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=2.0,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return ""
    return rev + ("-dirty" if dirty else "")


def run_metadata(
    *,
    scenario_name: str = "",
    scenario_path: str = "",
    scenario_digest: str = "",
    seed: int | None = None,
    mode: str = "",
    rate_hz: float | None = None,
    duration_s: float | None = None,
    twin_id: str = "default",
    without: Iterable[str] = (),
    start_epoch_ns: int = 0,
) -> dict[str, str]:
    """The ``tethertwin.run`` metadata record: what a run was and what it ran on."""
    return {
        "scenario": scenario_name,
        "scenario_path": scenario_path,
        "scenario_digest": scenario_digest,
        "seed": "" if seed is None else str(seed),
        "mode": mode,
        "rate_hz": "" if rate_hz is None else repr(float(rate_hz)),
        "duration_s": "" if duration_s is None else repr(float(duration_s)),
        "twin_id": twin_id,
        "without": ",".join(without),
        "start_epoch_ns": str(start_epoch_ns),
        "started_utc": datetime.fromtimestamp(start_epoch_ns / 1e9, UTC).isoformat(),
        "tethertwin_version": __version__,
        "zenoh_version": _version("eclipse-zenoh"),
        "mcap_version": _version("mcap"),
        "protobuf_version": _version("protobuf"),
        "python_version": platform.python_version(),
        "git_revision": git_revision(),
        "host": platform.node(),
    }


def epoch_of(run: dict[str, str]) -> int:
    """The ``start_epoch_ns`` of a ``tethertwin.run`` record (0 if absent or damaged)."""
    value = run.get("start_epoch_ns", "")
    return int(value) if value.isdigit() and len(value) < 20 else 0


def describe_lost(lost: dict[str, str]) -> str:
    """One line about a ``tethertwin.lost`` record: which file, what became of it, what it held."""
    held = f"its {lost.get('messages', '?')} messages, sim time {lost.get('first_s', '?')}.."
    held += f"{lost.get('last_s', '?')} s"
    name = Path(lost.get("path", "?")).name
    if lost.get("what") == "deleted":
        return f"{name} was deleted mid-run (or moved to another file system) with {held}"
    return f"{name} was renamed mid-run to {lost.get('now') or '?'}, with {held}"
