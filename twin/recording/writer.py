"""The MCAP writer behind ``twin/services/recorder.py``: :class:`Recorder` (rotated, crash-safe).

Payloads are stored as received, one channel per key; log time = the run's start epoch plus
the message's own sim time (``header.sim_time_s``); the open chunk is written out every
``flush_s``, so a SIGKILLed recorder loses at most that much; ``rotate_s`` of sim time makes
a new segment (see :mod:`twin.recording.files`), and so does a file deleted or renamed
mid-run. The layout is in :mod:`twin.recording`.
"""

from __future__ import annotations

import contextlib
import json
import os
import time
import zlib
from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from google.protobuf.message import Message
from mcap.data_stream import RecordBuilder
from mcap.records import Metadata
from mcap.writer import CompressionType, Writer

from twin.contract import msgs
from twin.recording.files import segment_path, whereabouts
from twin.recording.format import (
    BEFORE_METADATA,
    CHUNK_BYTES,
    FOXGLOVE_PREFIX,
    LIBRARY,
    LOST_METADATA,
    PROFILE,
    RECORDER_METADATA,
    RUN_METADATA,
    parse_header,
    plausible_time,
    schema_data,
)
from twin.recording.foxglove_scene import SCENE_HZ, Foxglove3D
from twin.recording.seqs import EarlySources, KeyCounts, SeqBook, SeqStats

FLUSH_S = 0.2
"""Default time between flushes of the open chunk (s, monotonic): what a SIGKILL can lose."""


class _File:
    """An unbuffered file for the MCAP writer that knows how much of it is whole on disk.

    Each ``write`` from the writer holds whole records; ``good`` is the size after the last
    one written completely, so a failed write (disk full) can be cut back to a record
    boundary.
    """

    def __init__(self, path: Path) -> None:
        self.fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self.good = 0

    def write(self, data: bytes) -> int:
        view = memoryview(data)
        done = 0
        while done < len(view):
            done += os.write(self.fd, view[done:])
        self.good += done
        return done

    def tell(self) -> int:
        return self.good

    def flush(self) -> None:
        """Nothing is buffered here."""

    def cut_back(self) -> None:
        """Drop whatever a failed write left after the last whole record."""
        os.ftruncate(self.fd, self.good)
        os.lseek(self.fd, self.good, os.SEEK_SET)

    def close(self) -> None:
        if self.fd >= 0:
            os.close(self.fd)
            self.fd = -1


def _metadata_record(name: str, data: dict[str, str]) -> bytes:
    builder = RecordBuilder()
    Metadata(name=name, metadata=data).write(builder)
    return builder.end()


class Recorder:
    """Writes received payloads into an MCAP recording (rotated, crash-safe).

    ``write(suffix, payload)`` is the hot path: one header parse, one ``add_message``. Call
    :meth:`tick` regularly (the recorder's loop does, every 50 ms at most): it closes the open
    chunk and flushes every ``flush_s``. :meth:`close` writes the summary and index.

    ``run_info`` is the ``tethertwin.run`` metadata (see :func:`run_metadata`); its
    ``start_epoch_ns`` is the epoch log times count from. ``rotate_s`` starts a new file
    every that many seconds of sim time (see :func:`segment_path`); ``first_segment`` is the
    index of the first file written (a restarted recorder continues with the next one).

    A message whose header is missing or whose sim time is not plausible (NaN, negative,
    beyond :data:`MAX_SIM_S`) is still written, at the last good log time, and counted
    (``no_header``, ``bad_time``). If writing fails (disk full, I/O error) the file is cut
    back to its last whole record and closed; :attr:`failure` says why and
    :attr:`failed_at_s` up to which sim time the file holds; messages are still counted.

    Every ``flush_s`` :meth:`tick` also looks whether the open file is still where it was
    written. Deleted (or moved to another file system), it is given up; renamed, it is
    finished where it is now (complete, with all it held). Either way the recording goes on
    in the next free segment, which, like every one after it, carries a ``tethertwin.lost``
    record of the file; :attr:`lost` lists them. Given ``started`` (when the live
    subscription came up, Unix s), it judges which sources' first sequence numbers
    went out before then (:class:`EarlySources`) and writes each verdict as a
    ``tethertwin.before_recording`` record, also repeated in every later segment.
    """

    def __init__(
        self,
        path: str | Path,
        run_info: dict[str, str] | None = None,
        *,
        scenario_text: str | None = None,
        scenario_name: str = "scenario.toml",
        rotate_s: float | None = None,
        flush_s: float = FLUSH_S,
        chunk_size: int = CHUNK_BYTES,
        foxglove: bool = True,
        scene_period_s: float = 1.0 / SCENE_HZ,
        first_segment: int = 0,
        clock: Callable[[], float] = time.monotonic,
        started: float | None = None,
    ) -> None:
        if rotate_s is not None and not rotate_s > 0:
            raise ValueError(f"rotate_s must be > 0, got {rotate_s!r}")
        self.first_path = Path(path)
        self.first_path.parent.mkdir(parents=True, exist_ok=True)
        info = dict(run_info or {})
        if info.get("start_epoch_ns", "0") == "0":
            info["start_epoch_ns"] = str(time.time_ns())
        self.run_info = info
        self.epoch_ns = int(info["start_epoch_ns"])
        self.scenario_text = scenario_text
        self.scenario_name = scenario_name
        self.rotate_s = rotate_s
        self.flush_s = flush_s
        self.chunk_size = chunk_size
        self.foxglove = Foxglove3D(scene_period_s) if foxglove else None
        self._clock = clock
        self.keys: dict[str, KeyCounts] = {}
        self.files: list[Path] = []
        self.written = 0
        self.derived = 0
        self.derived_late = 0
        self.finished = False
        self.failure = ""
        self.failed_at_s: float | None = None
        self._last_log_ns = self.epoch_ns
        self._flushed_log_ns = self.epoch_ns
        self._derived_ns: dict[str, int] = {}
        self._seen = SeqBook()
        # Written from the cache subscription and not (yet) met live: crc32 of the bytes.
        self._via_cache: dict[tuple[str, str, int], int] = {}
        self.duplicates = 0
        self._segment = -1  # the rotate_s slot of the open file: set by its first message
        self._dirty = False
        self._last_flush = self._last_look = clock()
        self._early = EarlySources(started)
        #: Records every later segment repeats: sources judged early, files lost.
        self._notes: list[tuple[str, dict[str, str]]] = []
        self.lost: list[dict[str, str]] = []
        self.first_segment = first_segment
        self._guarded(self._open, first_segment)

    # -- files ---------------------------------------------------------------------------

    def _open(self, index: int) -> None:
        path = segment_path(self.first_path, index)
        self._file_index = index
        self._file_messages = 0
        self._file_ns = [self._last_log_ns] * 2  # the log times of its first and last message
        self.files.append(path)
        path.parent.mkdir(parents=True, exist_ok=True)  # it may have gone with a lost file
        self._stream = _File(path)  # closed in _finish_file, _look or _fail
        self._writer = Writer(
            self._stream, chunk_size=self.chunk_size, compression=CompressionType.ZSTD
        )
        self._writer.start(profile=PROFILE, library=LIBRARY)
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        info = dict(self.run_info, segment=str(index))
        if self.rotate_s:
            info["rotate_s"] = repr(self.rotate_s)
        self._writer.add_metadata(RUN_METADATA, info)
        if self.scenario_text is not None:
            self._writer.add_attachment(
                create_time=self.epoch_ns,
                log_time=self._last_log_ns,
                name=self.scenario_name,
                media_type="application/toml",
                data=self.scenario_text.encode("utf-8"),
            )
        for name, data in self._notes:
            self._writer.add_metadata(name, data)

    def _stats(self, reason: str) -> dict[str, str]:
        return {
            "reason": reason,
            "segment": str(self._file_index),
            "files": json.dumps([str(p) for p in self.files]),
            "received": str(sum(k.received for k in self.keys.values())),
            "written": str(self.written),
            "dropped": str(self.dropped),
            "rejected": str(self.rejected),
            "derived": str(self.derived),
            "derived_late": str(self.derived_late),
            "recovered": str(self.recovered),
            "keys": json.dumps({k: v.as_dict() for k, v in sorted(self.keys.items())}),
            "finished_utc": datetime.now(UTC).isoformat(),
        }

    def _finish_file(self, reason: str) -> None:
        self._writer.add_metadata(RECORDER_METADATA, self._stats(reason))
        self._writer.finish()
        self._stream.close()

    def _rotate(self, segment: int) -> None:
        self._finish_file("rotated")
        self._segment = segment
        self._open(self._free_index())

    def _free_index(self) -> int:
        """The next segment index with no file (one lost file's new name may be taken)."""
        index = self._file_index + 1
        while segment_path(self.first_path, index).exists():
            index += 1
        return index

    def _note(self, name: str, data: dict[str, str]) -> None:
        """A record for the open file and every later segment."""
        self._notes.append((name, data))
        self._guarded(self._writer.add_metadata, name, data)

    def _look(self) -> None:
        """If the open file was deleted or renamed, note it and write on in a new segment."""
        now = whereabouts(self._stream.fd, self.files[-1])
        if now is None:
            return
        t0, t1 = ((ns - self.epoch_ns) / 1e9 for ns in self._file_ns)
        lost = {
            "path": str(self.files[-1]),
            "what": "deleted" if now == "" else "renamed",
            "now": now,
            "segment": str(self._file_index),
            "messages": str(self._file_messages),
            "first_s": f"{t0:.2f}",
            "last_s": f"{t1:.2f}",
            "detected_utc": datetime.now(UTC).isoformat(),
        }
        if now:  # renamed: the file is whole where it is now
            if now != "?":
                self.files[-1] = Path(now)
            self._finish_file(f"renamed mid-run to {now}")
        else:  # nothing can read it any more
            self._stream.close()
            self.files.pop()
        self.lost.append(lost)
        self._notes.append((LOST_METADATA, lost))
        self._open(self._free_index())

    def _guarded(self, action: Callable[..., Any], *args: Any) -> None:
        """Run a writing step; a failure (disk full, ...) ends the file instead of raising."""
        if self.failure:
            return
        try:
            action(*args)
        except OSError as exc:
            self._fail(exc)

    def _fail(self, exc: OSError) -> None:
        """Cut the file back to its last whole record, note why there, close it."""
        self.failed_at_s = (self._flushed_log_ns - self.epoch_ns) / 1e9
        reason = os.strerror(exc.errno) if exc.errno else str(exc)
        self.failure = (
            f"recording failed: {reason} ({self.files[-1]}); the file holds sim time up to "
            f"{self.failed_at_s:.2f} s"
        )
        stream = getattr(self, "_stream", None)
        if stream is None:
            return
        with contextlib.suppress(OSError):
            stream.cut_back()
            # The reason, where the file ends, if the disk takes that much (no footer: the
            # file reads as unfinished, which it is).
            try:
                stream.write(_metadata_record(RECORDER_METADATA, self._stats(self.failure)))
            except OSError:
                stream.cut_back()
        stream.close()

    # -- channels ------------------------------------------------------------------------

    def _schema_id(self, cls: type[Message] | None) -> int:
        if cls is None:
            return 0
        name = cls.DESCRIPTOR.full_name
        sid = self._schemas.get(name)
        if sid is None:
            data = schema_data(cls)
            sid = self._writer.register_schema(name=name, encoding="protobuf", data=data)
            self._schemas[name] = sid
        return sid

    def _channel_id(self, topic: str, cls: type[Message] | None) -> int:
        cid = self._channels.get(topic)
        if cid is None:
            sid = self._schema_id(cls)
            # A key no schema is known for is kept as opaque bytes.
            encoding = "protobuf" if sid else ""
            meta = {"key": topic} if not topic.startswith(FOXGLOVE_PREFIX) else {"derived": "1"}
            cid = self._writer.register_channel(topic, encoding, sid, meta)
            self._channels[topic] = cid
        return cid

    # -- writing -------------------------------------------------------------------------

    def _stamp(
        self, suffix: str, stats: KeyCounts, header: msgs.Header | None, sent_s: float | None
    ) -> int | None:
        """The log time of a message (None if its header cannot give one), counting it."""
        if header is None:
            stats.no_header += 1
            return None
        t = header.sim_time_s
        if not plausible_time(t):
            stats.bad_time += 1
            return None
        src = stats.sources.get(header.source)
        if src is None:
            src = stats.sources[header.source] = SeqStats()
            self._early.first(suffix, header.source, header.seq, sent_s or time.time())
        elif self._early.pending:
            verdict = self._early.later(suffix, header.source, header.seq, sent_s or time.time())
            if verdict is not None:
                self._note(BEFORE_METADATA, verdict)
        src.see(header.seq)
        if self.rotate_s is not None:
            segment = int(t // self.rotate_s)
            if self._segment < 0:
                self._segment = segment
            elif segment > self._segment:
                self._guarded(self._rotate, segment)
        log_ns = self.epoch_ns + round(t * 1e9)
        self._last_log_ns = max(self._last_log_ns, log_ns)
        return log_ns

    def _first_time(self, suffix: str, header: msgs.Header) -> bool:
        """Note (key, source, seq); False if it was met before."""
        return self._seen.add(suffix, header.source, header.seq)

    def write(
        self, suffix: str, payload: bytes, *, recovered: bool = False, sent_s: float | None = None
    ) -> None:
        """Record one payload received on key ``suffix`` (bytes stored as they are).

        ``sent_s``: when it was sent (Unix s; the router's stamp), for judging early sources;
        None: now.

        ``recovered``: it came through the subscription to the publishers' caches (history,
        recovery of a missed sample, and every live sample too), so it is written only if no
        message with its key, source and seq was met yet, and only with a usable header. A
        live message is always written, unless it is the same bytes as one written so.
        """
        header = parse_header(payload)
        usable = header is not None and plausible_time(header.sim_time_s)
        if recovered:
            if not usable or not self._first_time(suffix, header):
                self.duplicates += 1
                return
            self._via_cache[(suffix, header.source, header.seq)] = zlib.crc32(payload)
        elif usable and not self._first_time(suffix, header) and self._via_cache:
            crc = self._via_cache.pop((suffix, header.source, header.seq), None)
            if crc == zlib.crc32(payload):
                self.duplicates += 1
                return
        stats = self.keys.get(suffix)
        if stats is None:
            stats = self.keys[suffix] = KeyCounts()
        stats.received += 1
        log_ns = self._stamp(suffix, stats, header, sent_s)
        if self.failure:
            return
        try:
            self._add(suffix, payload, header, log_ns)
        except OSError as exc:
            self._fail(exc)
            return
        stats.written += 1

    def _add(self, suffix: str, payload: bytes, header: msgs.Header | None, log_ns: int | None):
        seq = header.seq if header is not None else 0
        at = self._last_log_ns if log_ns is None else log_ns
        cid = self._channels.get(suffix)
        if cid is None:
            cid = self._channel_id(suffix, msgs.message_type_for(suffix))
        self._writer.add_message(cid, at, payload, at, seq & 0xFFFFFFFF)
        self.written += 1
        if not self._file_messages:
            self._file_ns[0] = at
        self._file_messages += 1
        self._file_ns[1] = max(self._file_ns[1], at)
        self._dirty = True
        if self.foxglove is None or log_ns is None:
            return  # nothing is derived from a message without a time of its own
        for topic, derived in self.foxglove.feed(suffix, payload, log_ns):
            if log_ns < self._derived_ns.get(topic, 0):
                self.derived_late += 1  # a derived channel's log times only go forward
                continue
            self._derived_ns[topic] = log_ns
            dcid = self._channels.get(topic) or self._channel_id(topic, type(derived))
            self._writer.add_message(dcid, log_ns, derived.SerializeToString(), log_ns, 0)
            self.derived += 1

    def tick(self, now: float | None = None) -> bool:
        """Flush if ``flush_s`` passed since the last flush; returns True when it flushed."""
        now = self._clock() if now is None else now
        if now - self._last_look >= self.flush_s and not self.finished:
            self._last_look = now
            self._guarded(self._look)
        if self._dirty and now - self._last_flush >= self.flush_s:
            self.flush()
            self._last_flush = now
            return True
        return False

    def flush(self) -> None:
        """Close the open chunk and write everything out (survives a SIGKILL after this)."""
        log_ns = self._last_log_ns
        self._guarded(self._writer.flush)
        if not self.failure:
            self._flushed_log_ns = log_ns
        self._dirty = False

    def close(self, reason: str = "stopped") -> list[Path]:
        """Write the summary and index of the current file; returns every file written."""
        if not self.finished:
            for verdict in self._early.rest():
                self._note(BEFORE_METADATA, verdict)
            self._guarded(self._finish_file, reason)
            self.finished = True
        return list(self.files)

    @property
    def dropped(self) -> int:
        """Sequence numbers not met between the first and last met, over every key and
        publisher so far (what was lost in transit and not recovered)."""
        return sum(r.interior_gaps for r in self._seen.values())

    @property
    def lacking(self) -> bool:
        """True if some publisher's sequence numbers from 0 up to its last one met are not
        all there (in this process's segments: a continued recording's earlier ones are not
        looked at)."""
        return any(r.missing() for r in self._seen.values())

    @property
    def recovered(self) -> int:
        """Messages written that only the publishers' caches gave (never met live)."""
        return len(self._via_cache)

    @property
    def segment_index(self) -> int:
        """The index of the file being written (see :func:`segment_path`)."""
        return self._file_index

    @property
    def rejected(self) -> int:
        """Messages without a usable header or time, and those no scene could be made of."""
        bad = sum(k.no_header + k.bad_time for k in self.keys.values())
        return bad + (self.foxglove.skipped if self.foxglove is not None else 0)

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close("closed" if exc[0] is None else f"error: {exc[0].__name__}")
