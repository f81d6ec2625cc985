"""Reading recordings, whole, truncated or damaged, every segment as one: the one reader.

Everything that reads a recording goes through :class:`~twin.recording.stream.FastReader`
by one of three doors:

- :func:`scan` (one file) and :func:`scan_recording` (every segment, a message in two of
  them once): channels, counts, sequence gaps, damage (``twin info``, the run's audit);
- :func:`iter_payloads`: the messages themselves, segment after segment, each once
  (``twin replay``, ``twin play``);
- :func:`run_info`: the ``tethertwin.run`` record and the scenario a file starts with.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

from mcap.records import Attachment, Channel, Metadata, Schema, Statistics

from twin import msgs
from twin.recording.files import recording_files
from twin.recording.format import (
    FOXGLOVE_PREFIX,
    RUN_METADATA,
    epoch_of,
    parse_header,
    plausible_time,
)
from twin.recording.seqs import SeqBook, SeqStats
from twin.recording.stream import Damage, FastReader, merged_metadata


def run_info(path: str | Path) -> tuple[dict[str, str], str | None]:
    """The ``tethertwin.run`` metadata and the scenario TOML of a recording's file.

    The recorder writes both before the first message, so reading stops at the first one.
    Raises :class:`twin.recording.NotMcapError` for a file that is not MCAP.
    """
    reader = FastReader(path)
    next(reader.messages(), None)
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


@dataclass
class RecordingScan:
    """Every segment of a recording read as one set of messages.

    ``seqs`` holds, per (topic, source), the sequence numbers recorded; a message in two
    segments (a restarted recorder recovers what publishers cached, some of which the old
    one had written) counts once, and ``duplicates`` says how many were dropped so.
    """

    files: list[Path]
    scans: list[Scan]
    seqs: SeqBook
    duplicates: int = 0
    derived: int = 0
    no_header: int = 0

    @property
    def messages(self) -> int:
        """Distinct twin messages with a usable header, plus those without one."""
        return sum(r.count for r in self.seqs.values()) + self.no_header

    def missing(self) -> dict[str, dict[str, list[tuple[int, int]]]]:
        """Per topic and source, the sequence ranges no segment holds."""
        out: dict[str, dict[str, list[tuple[int, int]]]] = {}
        for (topic, source), r in sorted(self.seqs.items()):
            if gaps := r.missing():
                out.setdefault(topic, {})[source] = gaps
        return out

    @property
    def gaps(self) -> int:
        """How many sequence numbers are missing over every topic and source."""
        return sum(
            b - a + 1 for srcs in self.missing().values() for rs in srcs.values() for a, b in rs
        )

    def losses(self) -> list[str]:
        """Every loss as one line: missing sequence ranges, unreadable parts of a file."""
        lines = []
        for topic, srcs in self.missing().items():
            for source, ranges in srcs.items():
                text = ", ".join(f"{a}" if a == b else f"{a}-{b}" for a, b in ranges)
                n = sum(b - a + 1 for a, b in ranges)
                lines.append(f"{topic} from {source or '?'}: seq {text} missing ({n})")
        last = len(self.scans) - 1
        for i, s in enumerate(self.scans):
            epoch = epoch_of(s.meta(RUN_METADATA))
            for d in s.lost:
                if d.kind == "tail" and i < last:
                    continue  # a killed segment's cut-off end: what it held shows as seqs
                lines.append(f"{s.path.name}: {d.describe(epoch)}")
        if self.scans and not self.scans[-1].finished and not self.scans[-1].lost:
            lines.append(f"{self.scans[-1].path.name}: ends without a footer (recorder killed?)")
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


def scan_recording(first: str | Path) -> RecordingScan:
    """Scan every segment of the recording that starts at ``first``, as one set."""
    files = recording_files(first)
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
