"""MCAP files record by record, whole, cut off or damaged: :class:`FastReader`.

The layer under :mod:`twin.recording.reader` (as ``mcap``'s stream reader is under its
readers): it walks the records itself, past a bad chunk or broken bytes, and reports each
problem as a :class:`Damage`.
"""

from __future__ import annotations

import io
import struct
import zlib
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import zstandard
from mcap.data_stream import ReadDataStream
from mcap.records import (
    Attachment,
    Channel,
    Chunk,
    Footer,
    MessageIndex,
    Metadata,
    Schema,
    Statistics,
)
from mcap.records import Header as McapHeader

MAGIC = b"\x89MCAP0\r\n"
_OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK = 0x03, 0x04, 0x05, 0x06
_OP_FOOTER, _OP_MESSAGE_INDEX = 0x02, 0x07
_RECORD_TYPES: dict[int, Any] = {
    0x01: McapHeader,
    0x02: Footer,
    0x03: Schema,
    0x04: Channel,
    0x05: None,  # read in place (_message): mcap's Message.read needs the record's length
    0x06: Chunk,
    0x07: MessageIndex,
    0x08: None,  # chunk index, attachment index, ...: rebuilt by any writer, not needed here
    0x09: Attachment,
    0x0A: None,
    0x0B: Statistics,
    0x0C: Metadata,
    0x0D: None,
    0x0E: None,
    0x0F: None,
}
#: The compression names after a chunk's fixed fields; a resync looks for them to find a
#: chunk (an uncompressed chunk's empty name, four zero bytes, would match anywhere).
_CHUNK_NAMES = tuple(struct.pack("<I", len(n)) + n for n in (b"zstd", b"lz4"))
_CHUNK_HEAD = 9 + 8 + 8 + 8 + 4  # opcode, length, start, end, uncompressed size, CRC
_RECORD = struct.Struct("<BQ")
_MESSAGE = struct.Struct("<HIQQ")


class NotMcapError(ValueError):
    """The file does not start with the MCAP magic: empty, text, or another format."""


@dataclass
class Damage:
    """A part of a file that could not be read.

    ``kind``: ``chunk`` (a chunk whose CRC, size or compression is bad), ``bytes`` (framing
    broken: skipped up to the next intact chunk), ``tail`` (the file ends mid-record, as a
    killed writer leaves it), ``index`` (a message index that does not match its chunk;
    nothing lost, ``twin recover`` rebuilds indexes), ``summary`` (summary CRC mismatch).
    ``messages``: how many it held as the message index after it says (-1: unknown);
    ``start_ns``/``end_ns``: its log-time range when known (0: unknown).
    """

    kind: str
    offset: int
    end: int
    error: str
    chunk: int = -1
    messages: int = -1
    start_ns: int = 0
    end_ns: int = 0

    @property
    def loses_data(self) -> bool:
        """Whether messages were lost with it (a bad index or summary loses none)."""
        return self.kind in ("chunk", "bytes", "tail") and self.messages != 0

    def describe(self, epoch_ns: int = 0) -> str:
        """One line: what, where, how many messages, when in sim time (from ``epoch_ns``)."""
        what = {
            "chunk": f"chunk {self.chunk}",
            "bytes": "unreadable bytes",
            "tail": "cut-off end",
            "index": f"message index after chunk {self.chunk}",
            "summary": "summary",
        }[self.kind]
        text = f"{what} at bytes {self.offset}..{self.end}"
        if self.messages >= 0 and self.kind != "index":
            text += f", {self.messages} messages"
        if epoch_ns <= self.start_ns <= self.end_ns and self.start_ns:
            t0, t1 = (self.start_ns - epoch_ns) / 1e9, (self.end_ns - epoch_ns) / 1e9
            text += f", sim time {t0:.2f}..{t1:.2f} s"
        return f"{text}: {self.error}"


def _describe(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__


def _decompress(chunk: Chunk) -> bytes:
    if chunk.compression == "zstd":
        data = zstandard.ZstdDecompressor().decompress(
            chunk.data, max_output_size=chunk.uncompressed_size
        )
    elif chunk.compression == "lz4":
        import lz4.frame  # only for files from other writers

        data = lz4.frame.decompress(chunk.data)
    elif chunk.compression == "":
        data = chunk.data
    else:
        raise ValueError(f"unknown chunk compression {chunk.compression!r}")
    if len(data) != chunk.uncompressed_size:
        raise ValueError("chunk size mismatch")
    if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
        raise ValueError("chunk CRC mismatch")
    return data


def _parse(op: int, body: bytes | memoryview) -> Any:
    """The record of opcode ``op`` from its body (None for records not needed to read)."""
    cls = _RECORD_TYPES[op]
    if cls is None:
        return None
    stream = ReadDataStream(io.BytesIO(body))
    rec = cls.read(stream)
    if stream.count != len(body):
        raise ValueError(f"{len(body) - stream.count} stray bytes in a {cls.__name__} record")
    return rec


def _message(raw: bytes, off: int, end: int) -> tuple[int, int, int, int, bytes]:
    """(channel id, log_time, publish_time, sequence, data) of the message record at ``off``
    (a file written without chunks holds its messages so)."""
    if end - off < 9 + _MESSAGE.size:
        raise ValueError("message record too short")
    cid, seq, log_time, pub_time = _MESSAGE.unpack_from(raw, off + 9)
    return cid, log_time, pub_time, seq, raw[off + 9 + _MESSAGE.size : end]


def _index_matches(index: MessageIndex, chunk: dict[int, dict[int, int]]) -> bool:
    """Whether a message index lists exactly its channel's messages of the chunk before it."""
    have = chunk.get(index.channel_id, {})
    return len(index.records) == len(have) and all(have.get(o) == t for t, o in index.records)


class FastReader:
    """Reads one MCAP file, whole, cut off or damaged: messages as plain tuples.

    It walks the records itself rather than through a reader that gives up at the first
    bad byte:

    - a chunk whose CRC, size or compression is bad is skipped (its message index says
      how many messages it held);
    - a record whose framing is broken (opcode 0, fields that do not parse, a length past
      the end) makes it resync on the next chunk that frames;
    - a record of an opcode it does not know is skipped (the spec's rule for a later
      version's records and an application's own), unless message indexes follow it;
    - messages are read inside chunks (zstd, lz4 or none) and outside (a file written
      without chunks), with or without CRCs, indexes, statistics or a summary;
    - message indexes, which have no CRC, are checked against the chunk before them;
    - a file cut off mid-record (a killed recorder) ends there;
    - the summary (checked against its CRC) supplies channels and schemas that only a lost
      chunk held.

    Each problem is a :class:`Damage` in :attr:`damage`. A file without the MCAP magic
    raises :class:`NotMcapError`. Channels, schemas, metadata, attachments, statistics and
    the footer met on the way are collected on the reader. ``head`` reads only that many
    bytes from the start (the opening records of a big file).
    """

    def __init__(self, path: str | Path, head: int | None = None) -> None:
        self.path = Path(path)
        self.head = head
        self.header: McapHeader | None = None
        self.channels: dict[int, Channel] = {}
        self.schemas: dict[int, Schema] = {}
        self.metadata: list[Metadata] = []
        self.attachments: list[Attachment] = []
        self.statistics: Statistics | None = None
        self.footer: Footer | None = None
        self.chunks = 0
        self.chunks_seen = 0
        self.damage: list[Damage] = []
        self.orphans = 0
        self._wanted: set[int] | None = None
        self._topics: set[str] | None = None

    @property
    def error(self) -> str:
        """The first problem met, as one line ("" when none)."""
        if not self.damage:
            return ""
        more = f" (+{len(self.damage) - 1} more)" if len(self.damage) > 1 else ""
        return self.damage[0].describe() + more

    @property
    def complete(self) -> bool:
        """True once a footer and the closing magic were read without any damage."""
        return self.footer is not None and not self.damage

    def _keep(self, rec: Any) -> None:
        """Collect a record that is not a message."""
        if isinstance(rec, Channel):
            self.channels.setdefault(rec.id, rec)
            if self._wanted is not None and rec.topic in self._topics:
                self._wanted.add(rec.id)
        elif isinstance(rec, Schema):
            self.schemas.setdefault(rec.id, rec)
        elif isinstance(rec, Metadata):
            if rec not in self.metadata:
                self.metadata.append(rec)
        elif isinstance(rec, Attachment):
            self.attachments.append(rec)
        elif isinstance(rec, McapHeader):
            self.header = rec
        elif isinstance(rec, Statistics):
            self.statistics = rec
        elif isinstance(rec, Footer):
            self.footer = rec

    def _chunk(self, data: bytes) -> tuple[list[tuple[int, int, int, int, bytes]], dict]:
        """The wanted messages of a decompressed chunk, and its messages' offsets by channel."""
        view = memoryview(data)
        off, n = 0, len(data)
        rec_unpack, msg_unpack = _RECORD.unpack_from, _MESSAGE.unpack_from
        out = []
        offsets: dict[int, dict[int, int]] = {}
        while off < n:
            op, length = rec_unpack(data, off)
            body, end = off + 9, off + 9 + length
            if end > n:
                raise ValueError("record runs past the end of its chunk")
            if op == _OP_MESSAGE:
                cid, seq, log_time, pub_time = msg_unpack(data, body)
                offsets.setdefault(cid, {})[off] = log_time
                if self._wanted is None or cid in self._wanted or cid not in self.channels:
                    out.append((cid, log_time, pub_time, seq, view[body + 22 : end]))
            elif op in (_OP_CHANNEL, _OP_SCHEMA):
                self._keep(_parse(op, view[body:end]))
            off = end
        return [(c, lt, pt, s, bytes(d)) for c, lt, pt, s, d in out], offsets

    def _summary(self, raw: bytes) -> None:
        """Channels and schemas from the summary section, if the footer and its CRC hold."""
        foot = len(raw) - len(MAGIC) - 29  # the footer record: 9 + 8 + 8 + 4 bytes
        if foot < len(MAGIC) or not raw.endswith(MAGIC) or raw[foot] != _OP_FOOTER:
            return
        footer = _parse(_OP_FOOTER, raw[foot + 9 : foot + 29])
        start = footer.summary_start
        if not len(MAGIC) <= start < foot:
            return
        # The CRC covers the summary and the footer up to its own CRC field.
        if footer.summary_crc and zlib.crc32(raw[start : foot + 25]) != footer.summary_crc:
            self.damage.append(Damage("summary", start, foot, "summary CRC mismatch"))
            return
        off = start
        while off + 9 <= foot:
            op, length = _RECORD.unpack_from(raw, off)
            end = off + 9 + length
            if end > foot:
                return
            if op in (_OP_CHANNEL, _OP_SCHEMA):
                self._keep(_parse(op, raw[off + 9 : end]))
            off = end

    @staticmethod
    def _next_chunk(raw: bytes, start: int) -> int:
        """Offset of the next chunk record at or after ``start`` that fits the file, or -1."""
        found = [FastReader._next_named(raw, start, name) for name in _CHUNK_NAMES]
        return min((f for f in found if f >= 0), default=-1)

    @staticmethod
    def _next_named(raw: bytes, start: int, name: bytes) -> int:
        """Offset of the next chunk compressed with ``name`` that fits the file, or -1."""
        pos = start + _CHUNK_HEAD
        while (pos := raw.find(name, pos)) >= 0:
            off = pos - _CHUNK_HEAD
            if raw[off] == _OP_CHUNK and off + 9 + _RECORD.unpack_from(raw, off)[1] <= len(raw):
                return off
            pos += 1
        return -1

    def _unknown(self, raw: bytes, off: int, end: int, op: int) -> Damage | None:
        """A record of an opcode this reader does not know, which frames: skipped, as the
        spec asks of a later version's records and an application's own (0x80-0xFF). One
        that message indexes follow was a chunk (a bit flipped in its opcode): its messages
        are lost, and the Damage returned counts them."""
        if end >= len(raw) or raw[end] != _OP_MESSAGE_INDEX:
            return None
        self.chunks_seen += 1
        lost = Damage(
            "chunk",
            off,
            end,
            f"record opcode 0x{op:02x} where a chunk was (message indexes follow it)",
            chunk=self.chunks_seen - 1,
        )
        self.damage.append(lost)
        return lost

    def messages(
        self, topics: Iterable[str] | None = None
    ) -> Iterator[tuple[int, int, int, int, bytes]]:
        """(channel id, log_time, publish_time, sequence, data) in file order.

        ``topics`` keeps only those channels. A message whose channel or schema record is
        not known yet (it was in a lost chunk) is held back and comes at the end if a later
        record (the summary's) defines it; :attr:`orphans` counts those that never get one.
        """
        self._topics = set(topics) if topics is not None else None
        self._wanted = set() if topics is not None else None
        with open(self.path, "rb") as f:
            raw = f.read() if self.head is None else f.read(self.head)
        if not raw.startswith(MAGIC):
            raise NotMcapError(f"{self.path}: not an MCAP file")
        self._summary(raw)
        held: list[tuple[int, int, int, int, bytes]] = []
        for item in self._walk(raw):
            if self._known(item[0]):
                yield item
            else:
                held.append(item)
        for item in held:
            if not self._known(item[0]):
                self.orphans += 1
            elif self._wanted is None or item[0] in self._wanted:
                yield item

    def _known(self, cid: int) -> bool:
        """Whether the channel and its schema are known (both are needed to read a message)."""
        ch = self.channels.get(cid)
        return ch is not None and (ch.schema_id == 0 or ch.schema_id in self.schemas)

    def _walk(self, raw: bytes) -> Iterator[tuple[int, int, int, int, bytes]]:
        """The records of the file in order, past damage (see the class docstring)."""
        n, off = len(raw), len(MAGIC)
        chunk: dict[int, dict[int, int]] | None = None  # the last good chunk's messages
        lost: Damage | None = None  # the last bad chunk
        while off < n:
            op, length = _RECORD.unpack_from(raw, off) if off + 9 <= n else (0, n)
            end = off + 9 + length
            if op and op not in _RECORD_TYPES and end <= n:
                chunk, lost = None, self._unknown(raw, off, end, op)
                off = end
                continue
            try:
                if not op:
                    raise ValueError("record opcode 0x00")
                if end > n:
                    raise ValueError("file ends mid-record")
                rec = (
                    _message(raw, off, end) if op == _OP_MESSAGE else _parse(op, raw[off + 9 : end])
                )
            except Exception as exc:  # framing broken: resync on the next chunk
                nxt = self._next_chunk(raw, off + 1)
                kind = "tail" if nxt < 0 and end > n else "bytes"
                self.damage.append(Damage(kind, off, nxt if nxt >= 0 else n, _describe(exc)))
                if nxt < 0:
                    return
                off, chunk, lost = nxt, None, None
                continue
            if op == _OP_CHUNK:
                self.chunks_seen += 1
                chunk = lost = None
                try:
                    batch, chunk = self._chunk(_decompress(rec))
                except Exception as exc:  # CRC, zstd, framing inside the chunk
                    lost = Damage(
                        "chunk",
                        off,
                        end,
                        _describe(exc),
                        chunk=self.chunks_seen - 1,
                        start_ns=rec.message_start_time,
                        end_ns=rec.message_end_time,
                    )
                    self.damage.append(lost)
                else:
                    self.chunks += 1
                    yield from batch
            elif op == _OP_MESSAGE_INDEX:
                if lost is not None:
                    lost.messages = max(lost.messages, 0) + len(rec.records)
                elif chunk is not None and not _index_matches(rec, chunk):
                    self.damage.append(
                        Damage(
                            "index", off, end, "does not match its chunk", self.chunks_seen - 1, 0
                        )
                    )
            else:
                chunk = lost = None
                if op != _OP_MESSAGE:
                    self._keep(rec)
                elif self._wanted is None or rec[0] in self._wanted or rec[0] not in self.channels:
                    yield rec
                if op == _OP_FOOTER:
                    if raw[end:] != MAGIC:
                        self.damage.append(Damage("tail", end, n, "no closing magic", messages=0))
                    return
            off = end


def merged_metadata(records: list[Metadata], name: str) -> dict[str, str]:
    """The metadata records called ``name``, merged in file order, or {}."""
    merged: dict[str, str] = {}
    for m in records:
        if m.name == name:
            merged.update(m.metadata)
    return merged


def require_mcap(path: str | Path) -> Path:
    """``path`` if it is an MCAP file (by its magic); :class:`NotMcapError` if not."""
    path = Path(path)
    with open(path, "rb") as f:
        if f.read(len(MAGIC)) != MAGIC:
            raise NotMcapError(f"{path}: not an MCAP file")
    return path
