"""Reading recordings, whole, truncated or damaged, every segment as one: the one reader.

Everything that reads a recording goes through :class:`~twin.recording.stream.FastReader`
by one of three doors:

- :func:`scan` (one file) and :func:`scan_recording` (every segment, a message in two of
  them once): channels, counts, sequence gaps, damage (``twin info``, the run's audit);
- :func:`iter_payloads`: the messages themselves, segment after segment, each once
  (``twin replay``, ``twin play``);
- :func:`run_info`: the ``tethertwin.run`` record and the scenario a file starts with.

:func:`recording_parts` says which files those are: the segments, and a file renamed mid-run
where it is now.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

from mcap.records import Attachment, Channel, Metadata, Schema, Statistics

from twin.contract import msgs
from twin.recording.files import recording_files
from twin.recording.format import (
    BEFORE_METADATA,
    FOXGLOVE_PREFIX,
    LOST_METADATA,
    RUN_METADATA,
    describe_lost,
    epoch_of,
    parse_header,
    plausible_time,
)
from twin.recording.seqs import SeqBook, SeqRanges, SeqStats
from twin.recording.stream import Damage, FastReader, merged_metadata

#: Bytes of a file read for what the recorder writes before the first message (the run
#: record, the scenario, the lost files): a few kB, in a recording of any size.
OPENING_BYTES = 1 << 20


def _opening(path: str | Path) -> FastReader:
    """A reader that has read a file's opening records, up to its first message."""
    reader = FastReader(path, head=OPENING_BYTES)
    next(reader.messages(), None)
    return reader


def run_info(path: str | Path) -> tuple[dict[str, str], str | None]:
    """The ``tethertwin.run`` metadata and the scenario TOML of a recording's file.

    The recorder writes both before the first message, so reading stops at the first one.
    Raises :class:`twin.recording.NotMcapError` for a file that is not MCAP.
    """
    reader = _opening(path)
    run = merged_metadata(reader.metadata, RUN_METADATA)
    tomls = [a for a in reader.attachments if a.media_type == "application/toml"]
    return run, tomls[0].data.decode("utf-8", errors="replace") if tomls else None


def recording_epoch_ns(first: str | Path) -> int | None:
    """The ``start_epoch_ns`` of a recording's first file (None if it has none or is unreadable)."""
    try:
        run, _ = run_info(first)
    except (OSError, ValueError):
        return None
    return epoch_of(run) or None


@dataclass
class ChannelScan:
    """What a scan found on one channel."""

    topic: str
    schema: str
    encoding: str
    messages: int = 0
    first_ns: int = 0
    last_ns: int = 0
    no_header: int = 0
    bad_time: int = 0
    sources: dict[str, SeqStats] = field(default_factory=dict)
    check_seq: bool = False

    @property
    def gaps(self) -> int:
        """Sequence gaps over all publishers on the channel."""
        return sum(s.gaps for s in self.sources.values())

    @property
    def repeats(self) -> int:
        """Duplicated or out-of-order sequence numbers."""
        return sum(s.repeats for s in self.sources.values())


@dataclass
class Scan:
    """A recording file read from start to end, past any damage.

    ``complete`` is True when the file ends with its footer and closing magic and nothing in
    it is damaged. ``damage`` lists what could not be read; ``error`` is the first of it as
    one line (``""`` when none).
    """

    path: Path
    size: int
    library: str = ""
    profile: str = ""
    complete: bool = False
    finished: bool = False
    has_summary: bool = False
    error: str = ""
    messages: int = 0
    chunks_ok: int = 0
    chunks_seen: int = 0
    damage: list[Damage] = field(default_factory=list)
    channels: dict[int, ChannelScan] = field(default_factory=dict)
    schemas: dict[int, Schema] = field(default_factory=dict)
    channel_records: dict[int, Channel] = field(default_factory=dict)
    metadata: list[Metadata] = field(default_factory=list)
    attachments: list[Attachment] = field(default_factory=list)
    statistics: Statistics | None = None

    def meta(self, name: str) -> dict[str, str]:
        """The metadata records called ``name``, merged in file order, or {}."""
        return merged_metadata(self.metadata, name)

    @property
    def by_topic(self) -> dict[str, ChannelScan]:
        """Channel scans keyed by topic."""
        return {c.topic: c for c in self.channels.values()}

    @property
    def first_ns(self) -> int:
        """Earliest log time over every channel (0 without messages)."""
        times = [c.first_ns for c in self.channels.values() if c.messages]
        return min(times) if times else 0

    @property
    def last_ns(self) -> int:
        """Latest log time over every channel (0 without messages)."""
        times = [c.last_ns for c in self.channels.values() if c.messages]
        return max(times) if times else 0

    @property
    def lost(self) -> list[Damage]:
        """The damage that lost messages (not a bad index or summary, which lose none)."""
        return [d for d in self.damage if d.loses_data]


def _channel_scan(reader: FastReader, cid: int, log_time: int) -> ChannelScan | None:
    rec = reader.channels.get(cid)
    if rec is None:
        return None  # a message without its channel record cannot be read
    schema = reader.schemas.get(rec.schema_id)
    ch = ChannelScan(
        topic=rec.topic,
        schema=schema.name if schema else "",
        encoding=rec.message_encoding,
        first_ns=log_time,
        last_ns=log_time,
    )
    ch.check_seq = rec.message_encoding == "protobuf" and not rec.topic.startswith(FOXGLOVE_PREFIX)
    return ch


def scan(path: str | Path, on_message: Callable[[str, msgs.Header], None] | None = None) -> Scan:
    """Read a recording through to its end, past damage: channels, counts, gaps, damage.

    Works on truncated and damaged files. ``on_message(topic, header)`` is called for every
    twin message whose header is usable (what :func:`scan_recording` builds its sets from).
    """
    path = Path(path)
    result = Scan(path=path, size=path.stat().st_size)
    reader = FastReader(path)
    chans = result.channels
    for cid, log_time, _pub, _seq, data in reader.messages():
        ch = chans.get(cid)
        if ch is None:
            ch = _channel_scan(reader, cid, log_time)
            if ch is None:
                continue
            chans[cid] = ch
        result.messages += 1
        ch.messages += 1
        ch.first_ns = min(ch.first_ns, log_time)
        ch.last_ns = max(ch.last_ns, log_time)
        if ch.check_seq:
            header = parse_header(data)
            if header is None:
                ch.no_header += 1
            elif not plausible_time(header.sim_time_s):
                ch.bad_time += 1
            else:
                src = ch.sources.get(header.source)
                if src is None:
                    src = ch.sources[header.source] = SeqStats()
                src.see(header.seq)
                if on_message is not None:
                    on_message(ch.topic, header)
    for cid, rec in reader.channels.items():  # channels without messages
        if cid not in chans:
            schema = reader.schemas.get(rec.schema_id)
            chans[cid] = ChannelScan(
                topic=rec.topic, schema=schema.name if schema else "", encoding=rec.message_encoding
            )
    result.schemas = dict(reader.schemas)
    result.channel_records = dict(reader.channels)
    result.metadata = reader.metadata
    result.attachments = reader.attachments
    result.statistics = reader.statistics
    result.chunks_ok = reader.chunks
    result.chunks_seen = reader.chunks_seen
    result.damage = reader.damage
    if reader.header is not None:
        result.library, result.profile = reader.header.library, reader.header.profile
    result.error = reader.error
    result.complete = reader.complete
    result.finished = reader.footer is not None
    result.has_summary = reader.statistics is not None or (
        reader.footer is not None and reader.footer.summary_start != 0
    )
    return result


Ranges = list[tuple[int, int]]


def _seq_text(ranges: Ranges) -> str:
    return ", ".join(f"{a}" if a == b else f"{a}-{b}" for a, b in ranges)


@dataclass
class RecordingScan:
    """Every segment of a recording read as one set of messages.

    ``seqs`` holds, per (topic, source), the sequence numbers recorded; a message in two
    segments (a restarted recorder recovers what publishers cached, some of which the old
    one had written) counts once, and ``duplicates`` says how many were dropped so.
    ``early`` holds the recorder's ``tethertwin.before_recording`` verdicts by (topic,
    source): the seqs below ``first_seq`` went out before the recording began, and are no
    loss. ``lost_files`` are the ``tethertwin.lost`` records: files deleted or renamed
    mid-run. ``writing`` (set by ``twin info``) says why the last file is still being
    written: its missing end is then no loss.
    """

    files: list[Path]
    scans: list[Scan]
    seqs: SeqBook
    duplicates: int = 0
    derived: int = 0
    no_header: int = 0
    early: dict[tuple[str, str], dict[str, str]] = field(default_factory=dict)
    lost_files: list[dict[str, str]] = field(default_factory=list)
    writing: str = ""

    @property
    def messages(self) -> int:
        """Distinct twin messages with a usable header, plus those without one."""
        return sum(r.count for r in self.seqs.values()) + self.no_header

    def _split(self, key: tuple[str, str], r: SeqRanges) -> tuple[Ranges, Ranges]:
        """The ranges a key and source lacks from seq 0: (sent before the recording began,
        missing)."""
        first = self.early.get(key, {}).get("first_seq", "0")
        below = int(first) if first.isdigit() else 0
        early, missing = [], []
        for a, b in r.missing():
            if a < below:
                early.append((a, min(b, below - 1)))
            if b >= below:
                missing.append((max(a, below), b))
        return early, missing

    def missing(self) -> dict[str, dict[str, Ranges]]:
        """Per topic and source, the sequence ranges no segment holds (those sent before the
        recording began aside)."""
        out: dict[str, dict[str, Ranges]] = {}
        for (topic, source), r in sorted(self.seqs.items()):
            if gaps := self._split((topic, source), r)[1]:
                out.setdefault(topic, {})[source] = gaps
        return out

    def before_recording(self) -> dict[str, dict[str, Ranges]]:
        """Per topic and source, the sequence ranges sent before the recording began."""
        out: dict[str, dict[str, Ranges]] = {}
        for (topic, source), r in sorted(self.seqs.items()):
            if early := self._split((topic, source), r)[0]:
                out.setdefault(topic, {})[source] = early
        return out

    @property
    def gaps(self) -> int:
        """How many sequence numbers are missing over every topic and source."""
        return sum(
            b - a + 1 for srcs in self.missing().values() for rs in srcs.values() for a, b in rs
        )

    def losses(self) -> list[str]:
        """Every loss as one line: missing sequence ranges, files deleted or renamed mid-run,
        unreadable parts of a file, a last file without its end."""
        lines = []
        for lost in self.lost_files:  # first: the cause of what is missing after it
            where = ""
            if lost.get("what") == "renamed":
                read = Path(lost.get("now", "")) in self.files
                where = ": read from there" if read else ", which is not there now"
            lines.append(describe_lost(lost) + where)
        for topic, srcs in self.missing().items():
            for source, ranges in srcs.items():
                n = sum(b - a + 1 for a, b in ranges)
                lines.append(f"{topic} from {source or '?'}: seq {_seq_text(ranges)} missing ({n})")
        last = len(self.scans) - 1
        for i, s in enumerate(self.scans):
            epoch = epoch_of(s.meta(RUN_METADATA))
            for d in s.lost:
                if d.kind == "tail" and (i < last or self.writing):
                    continue  # a killed segment's cut-off end (what it held shows as seqs),
                    # or the last chunk of a file still being written
                lines.append(f"{s.path.name}: {d.describe(epoch)}")
        if self.scans and not self.scans[-1].finished and not self.writing:
            if not self.scans[-1].lost:
                lines.append(
                    f"{self.scans[-1].path.name}: ends without a footer (recorder killed?)"
                )
        return lines

    def notes(self) -> list[str]:
        """What is not where it might be expected but is no loss, one line each: sequences
        sent before the recording began, a last file still being written."""
        lines = []
        for topic, srcs in self.before_recording().items():
            for source, ranges in srcs.items():
                v = self.early[(topic, source)]
                lines.append(
                    f"{topic} from {source or '?'}: seq {_seq_text(ranges)} went out before the "
                    f"recording began (its first recorded one came {v.get('after_s', '?')} s "
                    f"after the recorder subscribed, within its {v.get('interval_s', '?')} s "
                    "interval): not a loss"
                )
        if self.writing and self.scans:
            lines.append(
                f"{self.scans[-1].path.name}: still being written ({self.writing}): read as far "
                "as it is now"
            )
        return lines


class Dedup:
    """Drops the second copy of a message met while reading a recording's segments.

    A twin message counts once by (topic, source, seq); a derived one is dropped when its
    log time is not after what earlier files held on its topic. Call :meth:`next_file`
    between files.
    """

    def __init__(self) -> None:
        self._seqs = SeqBook()
        self._derived: dict[str, int] = {}
        self._derived_before: dict[str, int] = {}
        self.dropped = 0

    def next_file(self) -> None:
        """The messages from now on come from the next file."""
        self._derived_before = dict(self._derived)

    def fresh(self, topic: str, log_time: int, payload: bytes) -> bool:
        """Whether this message was not met before (and count it)."""
        if topic.startswith(FOXGLOVE_PREFIX):
            new = log_time > self._derived_before.get(topic, -1)
            if new:
                self._derived[topic] = max(self._derived.get(topic, -1), log_time)
        else:
            header = parse_header(payload)
            if header is None:
                return True
            new = self._seqs.add(topic, header.source, header.seq)
        self.dropped += not new
        return new


def recording_parts(first: str | Path) -> list[Path]:
    """Every file of the recording that starts at ``first``, in order: its segments
    (:func:`recording_files`) and, before the first segment that names it in a
    ``tethertwin.lost`` record, a file renamed mid-run, if it is still where it went and
    holds the same run (the same start epoch)."""
    segments = recording_files(first)
    parts: list[Path] = []
    for f in segments:
        try:
            opening = _opening(f)
        except (OSError, ValueError):
            parts.append(f)  # unreadable: the scan says so
            continue
        epoch = epoch_of(merged_metadata(opening.metadata, RUN_METADATA))
        for m in opening.metadata:
            moved = Path(m.metadata.get("now", "")) if m.name == LOST_METADATA else None
            if moved is None or m.metadata.get("what") != "renamed" or not moved.is_file():
                continue
            if moved not in parts and moved not in segments and recording_epoch_ns(moved) == epoch:
                parts.append(moved)
        parts.append(f)
    return parts


def scan_recording(first: str | Path) -> RecordingScan:
    """Scan every file of the recording that starts at ``first`` (:func:`recording_parts`),
    as one set."""
    files = recording_parts(first)
    result = RecordingScan(files=files, scans=[], seqs=SeqBook())

    def count(topic: str, header: msgs.Header) -> None:
        if not result.seqs.add(topic, header.source, header.seq):
            result.duplicates += 1

    for f in files:
        s = scan(f, on_message=count)
        result.scans.append(s)
        for ch in s.channels.values():
            if ch.topic.startswith(FOXGLOVE_PREFIX):
                result.derived += ch.messages
            result.no_header += ch.no_header + ch.bad_time
        for m in s.metadata:
            if m.name == BEFORE_METADATA:
                key = (m.metadata.get("key", ""), m.metadata.get("source", ""))
                result.early[key] = dict(m.metadata)
            elif m.name == LOST_METADATA and dict(m.metadata) not in result.lost_files:
                result.lost_files.append(dict(m.metadata))
    return result


def iter_payloads(
    files: list[Path],
    *,
    time_order: bool = True,
    topics: set[str] | None = None,
    dedup: Dedup | None = None,
) -> Iterator[tuple[str, int, bytes]]:
    """(topic, log_time ns, payload) of the messages of the files, file after file.

    ``time_order``: in log-time order within each file (ties in file order; sorted in
    memory, one file at a time), else as stored. ``topics`` keeps only those. Every file is
    read past damage (see :class:`FastReader`); a message in two segments comes
    once (``dedup``, a fresh one if not given).
    """
    dedup = dedup if dedup is not None else Dedup()
    for f in files:
        fast = FastReader(f)
        items = (
            (log_time, ch.topic, data)
            for cid, log_time, _pub, _seq, data in fast.messages(topics)
            if (ch := fast.channels.get(cid)) is not None  # a message needs its channel
            and dedup.fresh(ch.topic, log_time, data)
        )
        if time_order:
            items = iter(sorted(items, key=lambda it: it[0]))
        yield from ((t, lt, d) for lt, t, d in items)
        dedup.next_file()
