"""``twin recover``: every readable message of a damaged recording into a complete file."""

from __future__ import annotations

import json
from datetime import UTC, datetime
from pathlib import Path

from mcap.records import Header as McapHeader
from mcap.writer import CompressionType, Writer

from twin.recording.format import (
    CHUNK_BYTES,
    LIBRARY,
    PROFILE,
    RECOVERED_METADATA,
    RUN_METADATA,
    epoch_of,
)
from twin.recording.reader import Scan, scan
from twin.recording.stream import FastReader, require_mcap


def _start(writer: Writer, header: McapHeader | None) -> None:
    """Start the new file with the source's profile and library (tethertwin's if unknown)."""
    writer.start(
        profile=header.profile if header else PROFILE,
        library=header.library if header else LIBRARY,
    )


def recover(path: str | Path, out: str | Path | None = None) -> tuple[Path, Scan]:
    """Rewrite every readable message of a (damaged) recording into a complete file.

    Bad chunks are skipped and reading resyncs after broken bytes (see :class:`FastReader`),
    so everything intact is kept. Schemas, channels, metadata and attachments are kept; a
    ``tethertwin.recovered`` metadata record says where the data came from and what was lost
    (``lost_chunks``, ``lost_messages``, ``lost``: one line per damage). Returns the new
    file's path and the scan of the source (its ``lost`` is what the new file lacks).
    """
    path = require_mcap(path)
    out = Path(out) if out is not None else path.with_name(f"{path.stem}.recovered.mcap")
    if out.resolve() == path.resolve():
        raise ValueError("recover writes a new file: give -o a different path")
    source = scan(path)
    epoch = epoch_of(source.meta(RUN_METADATA))
    out.parent.mkdir(parents=True, exist_ok=True)
    reader = FastReader(path)
    messages = 0
    with open(out, "wb") as stream:
        writer = Writer(stream, chunk_size=CHUNK_BYTES, compression=CompressionType.ZSTD)
        schema_ids: dict[int, int] = {}
        channel_ids: dict[int, int] = {}
        started = False
        for cid, log_time, pub_time, seq, data in reader.messages():
            if not started:  # the source's header is known once its first record is read
                _start(writer, reader.header)
                started = True
            new = channel_ids.get(cid)
            if new is None:
                ch = reader.channels.get(cid)
                if ch is None:
                    continue
                sid = 0
                if ch.schema_id:
                    sch = reader.schemas.get(ch.schema_id)
                    if sch is None:
                        continue
                    if ch.schema_id not in schema_ids:
                        schema_ids[ch.schema_id] = writer.register_schema(
                            sch.name, sch.encoding, sch.data
                        )
                    sid = schema_ids[ch.schema_id]
                new = channel_ids[cid] = writer.register_channel(
                    ch.topic, ch.message_encoding, sid, dict(ch.metadata)
                )
            writer.add_message(new, log_time, data, pub_time, seq)
            messages += 1
        if not started:
            _start(writer, reader.header)
        for m in reader.metadata:
            writer.add_metadata(m.name, dict(m.metadata))
        for a in reader.attachments:
            writer.add_attachment(a.create_time, a.log_time, a.name, a.media_type, a.data)
        lost = source.lost
        writer.add_metadata(
            RECOVERED_METADATA,
            {
                "source": str(path),
                "messages": str(messages),
                "source_complete": str(source.complete).lower(),
                "source_error": source.error,
                "lost_chunks": str(sum(d.kind == "chunk" for d in lost)),
                "lost_messages": str(sum(max(d.messages, 0) for d in lost)),
                "lost_unknown": str(sum(d.messages < 0 for d in lost)),
                "lost": json.dumps([d.describe(epoch) for d in lost]),
                "recovered_utc": datetime.now(UTC).isoformat(),
            },
        )
        writer.finish()
    return out, source
