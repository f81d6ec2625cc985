"""Recordings written by other tools, and files from other systems (issue 25).

A twin recording re-written by two independent writers, foxglove-sdk's ``MCAPWriter`` and the
``mcap`` library's ``Writer``, in every layout the MCAP spec allows them (chunked or not;
zstd, lz4 or no compression; small chunks; no indexes, statistics, summary offsets, repeated
channels or CRCs), reads back whole in ``twin info`` and ``twin replay``. A file from
another system (a robot's JSON poses) is said to be no twin recording, with what it holds;
a replay or play that reads no message of a file never exits 0.
"""

from __future__ import annotations

import json
from pathlib import Path

import foxglove
import pytest
from foxglove.mcap import MCAPCompression, MCAPWriteOptions
from mcap.writer import CompressionType, IndexType, Writer

from tests.support import synthetic
from tests.support.cli import run_twin
from twin import recording
from twin.commands import info
from twin.viewers import rrd as replay

pytestmark = pytest.mark.timeout(300)

FOXGLOVE_SDK = {
    "zstd": {},
    "lz4": {"compression": MCAPCompression.Lz4},
    "none": {"compression": None},
    "4kB-chunks": {"chunk_size": 4096},
    "no-index-no-statistics": {
        "emit_statistics": False,
        "emit_summary_offsets": False,
        "emit_message_indexes": False,
        "emit_chunk_indexes": False,
    },
    "no-repeats-no-crcs": {
        "repeat_channels": False,
        "repeat_schemas": False,
        "calculate_chunk_crcs": False,
        "calculate_data_section_crc": False,
        "calculate_summary_section_crc": False,
        "calculate_attachment_crcs": False,
    },
    "unchunked": {"use_chunks": False},
}
MCAP_LIBRARY = {
    "unchunked": {"use_chunking": False},
    "lz4-bare": {
        "compression": CompressionType.LZ4,
        "index_types": IndexType.NONE,
        "repeat_channels": False,
        "repeat_schemas": False,
        "use_statistics": False,
        "use_summary_offsets": False,
        "enable_crcs": False,
    },
    "none": {"compression": CompressionType.NONE},
}


@pytest.fixture(scope="module")
def original(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """3 s of a synthetic run through the recorder's own writer."""
    path = tmp_path_factory.mktemp("foreign") / "twin.mcap"
    synthetic.write_synthetic(path, duration_s=3.0)
    return path


@pytest.fixture(scope="module")
def replayed(original: Path) -> tuple[int, dict[str, int]]:
    """The original's replay: messages shown, rows per entity."""
    cols, rows, _wall = replay.convert(original, save=original.with_suffix(".rrd"))
    return cols.messages, rows


def _records(path: Path):
    """The original's messages with their channel and schema, and its metadata."""
    reader = recording.FastReader(path)
    out = []
    for cid, log_time, _pub, _seq, data in reader.messages():
        ch = reader.channels[cid]
        out.append((ch, reader.schemas.get(ch.schema_id), log_time, data))
    return out, reader.metadata


def _foxglove_sdk(src: Path, out: Path, options: dict) -> None:
    records, metadata = _records(src)
    ctx = foxglove.Context()  # its own: nothing else logged goes in
    writer = foxglove.open_mcap(out, context=ctx, writer_options=MCAPWriteOptions(**options))
    channels = {}
    for ch, sch, log_time, data in records:
        if ch.id not in channels:
            schema = sch and foxglove.Schema(name=sch.name, encoding=sch.encoding, data=sch.data)
            channels[ch.id] = foxglove.Channel(
                ch.topic, schema=schema, message_encoding=ch.message_encoding, context=ctx
            )
        channels[ch.id].log(data, log_time=log_time)
    for m in metadata:
        writer.write_metadata(m.name, dict(m.metadata))
    writer.close()


def _mcap_library(src: Path, out: Path, options: dict, with_metadata: bool) -> None:
    records, metadata = _records(src)
    with out.open("wb") as f:
        writer = Writer(f, **options)
        writer.start(profile="", library="a re-writer")
        schemas, channels = {}, {}
        for ch, sch, log_time, data in records:
            if sch and sch.name not in schemas:
                schemas[sch.name] = writer.register_schema(sch.name, sch.encoding, sch.data)
            if ch.id not in channels:
                sid = schemas[sch.name] if sch else 0
                channels[ch.id] = writer.register_channel(ch.topic, ch.message_encoding, sid)
            writer.add_message(channels[ch.id], log_time, data, log_time)
        if with_metadata:
            for m in metadata:
                writer.add_metadata(m.name, dict(m.metadata))
        writer.finish()


def _rewritten(original: Path, tmp_path: Path, writer: str, variant: str) -> Path:
    out = tmp_path / f"{writer}-{variant}.mcap"
    if writer == "foxglove-sdk":
        _foxglove_sdk(original, out, FOXGLOVE_SDK[variant])
    else:  # one without the run record: the twin's channels alone say it is a twin's
        _mcap_library(original, out, MCAP_LIBRARY[variant], with_metadata=variant != "none")
    return out


CASES = [("foxglove-sdk", v) for v in FOXGLOVE_SDK] + [("mcap", v) for v in MCAP_LIBRARY]


@pytest.mark.parametrize(("writer", "variant"), CASES, ids=[f"{w}-{v}" for w, v in CASES])
def test_a_rewritten_recording_reads_back_whole(
    original: Path, replayed, tmp_path: Path, writer: str, variant: str
) -> None:
    path = _rewritten(original, tmp_path, writer, variant)
    want = info.describe(original)
    got = info.describe(path)
    assert got["damage"] == [] and got["recording"]["losses"] == []
    assert info.exit_code(got) == 0
    assert got["messages"] == want["messages"] and got["gaps"] == 0
    assert got["derived_messages"] == want["derived_messages"]
    counts = {c["topic"]: c["messages"] for c in got["channels"]}
    assert counts == {c["topic"]: c["messages"] for c in want["channels"]}
    cols, rows, _wall = replay.convert(path, save=tmp_path / "got.rrd")
    assert (cols.messages, rows) == replayed


def test_the_unchunked_file_in_the_commands(original: Path, replayed, tmp_path: Path) -> None:
    """The issue's case through the command line: exit 0 all, every message read."""
    path = _rewritten(original, tmp_path, "foxglove-sdk", "unchunked")
    done = run_twin("info", "--json", str(path))
    assert json.loads(done.stdout)["messages"] == info.describe(original)["messages"]
    messages, rows = replayed
    done = run_twin("replay", str(path), "--save", str(tmp_path / "u.rrd"))
    assert f"{messages} messages -> {sum(rows.values())} rows" in done.stdout
    done = run_twin("play", str(path), "--speed", "0")
    assert f"published {info.describe(original)['messages']} messages" in done.stdout


@pytest.fixture
def robot(tmp_path: Path) -> Path:
    """Another system's file: 100 JSON poses on /robot/pose, the mcap library's writer."""
    path = tmp_path / "robot.mcap"
    with path.open("wb") as f:
        writer = Writer(f)
        writer.start(profile="", library="robot-logger 2.1")
        sid = writer.register_schema("Pose", "jsonschema", json.dumps({"type": "object"}).encode())
        cid = writer.register_channel("/robot/pose", "json", sid)
        for i in range(100):
            pose = json.dumps({"x": i * 0.1, "y": 0.0, "yaw": 0.01 * i}).encode()
            writer.add_message(cid, 1_000_000_000 + i * 10_000_000, pose, 0, sequence=i)
        writer.finish()
    return path


def test_a_file_from_another_system_is_said_to_be_one(robot: Path, tmp_path: Path) -> None:
    rrd = tmp_path / "robot.rrd"
    for args, rc in (
        (("info", str(robot)), 2),
        (("info", "--json", str(robot)), 2),
        (("replay", str(robot), "--save", str(rrd)), 2),
        (("play", str(robot), "--speed", "0"), 1),
    ):
        done = run_twin(*args, check_rc=rc)
        text = " ".join((done.stdout + done.stderr).split())
        assert "robot.mcap is not a tethertwin recording" in text, (args, text)
        assert "/robot/pose: 100 messages, json, schema Pose (jsonschema)" in text
        assert "robot-logger 2.1" in text and f"rerun {robot}" in text
        assert "nothing missing" not in text and "every sequence" not in text
    assert not rrd.exists()


def test_replay_and_play_that_read_nothing_fail(original: Path, tmp_path: Path) -> None:
    """A twin recording cut off after its opening records: nothing to read, never exit 0."""
    raw = original.read_bytes()
    first_chunk = raw.index(b"\x04\x00\x00\x00zstd") - 37  # the fixed fields before its name
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(raw[: first_chunk + 50])
    rrd = tmp_path / "cut.rrd"
    done = run_twin("replay", str(cut), "--save", str(rrd), check_rc=1)
    assert "no message to show" in done.stderr and not rrd.exists()
    done = run_twin("play", str(cut), "--speed", "0", check_rc=1)
    assert "read no message" in done.stderr
