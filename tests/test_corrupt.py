"""Damaged recordings (issue 10, defect 7): recover keeps every intact chunk and names what was
lost; info, replay and play never raise, whatever the bytes (and exit 0 only if they read
something); a file that is not MCAP says so.

The chunks of a real recording (written by the recorder's writer) are counted independently
here, from the undamaged file's summary, and each mutation's surviving chunks are worked out
from the byte ranges it touched.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import time
import zlib
from pathlib import Path

import pytest
import zstandard
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Chunk

from tests.support import synthetic
from tests.support.cli import run_twin
from twin import recording
from twin.commands import info, play
from twin.commands import replay as replay_cli
from twin.viewers import scene as rerun_scene

pytestmark = pytest.mark.timeout(300)


class Original:
    """A recording and, per chunk, its byte range, its messages (topic, payload) and the
    channel ids it defines; the byte range of the summary; the chunk defining each channel
    (and, by negated id, each schema); the topic and schema id of each channel."""

    def __init__(self, path, raw, chunks, summary, defined_in, topics) -> None:
        self.path: Path = path
        self.raw: bytes = raw
        self.chunks: list[tuple[int, int, list[tuple[str, bytes]], set[int]]] = chunks
        self.summary: tuple[int, int] = summary
        self.defined_in: dict[int, int] = defined_in
        self.topics: dict[int, tuple[str, int]] = topics

    def __repr__(self) -> str:  # hypothesis prints the fixture with a failing example
        return f"Original({self.path.name}, {len(self.chunks)} chunks)"


def _chunk_records(raw: bytes, start: int) -> tuple[list[tuple[int, bytes]], set[int]]:
    """(channel id, payload) of the messages of the chunk at ``start``, and the channel ids
    whose Channel record it holds (schema ids negated): parsed here, not with twin.recording."""
    length = int.from_bytes(raw[start + 1 : start + 9], "little")
    chunk = Chunk.read(ReadDataStream(io.BytesIO(raw[start + 9 : start + 9 + length])))
    data = zstandard.ZstdDecompressor().decompress(
        chunk.data, max_output_size=chunk.uncompressed_size
    )
    assert zlib.crc32(data) == chunk.uncompressed_crc
    out, defined, off = [], set(), 0
    while off < len(data):
        op, n = data[off], int.from_bytes(data[off + 1 : off + 9], "little")
        body = data[off + 9 : off + 9 + n]
        if op == 0x05:
            out.append((int.from_bytes(body[:2], "little"), bytes(body[22:])))
        elif op == 0x04:
            defined.add(int.from_bytes(body[:2], "little"))
        elif op == 0x03:
            defined.add(-int.from_bytes(body[:2], "little"))  # a schema: its id negated
        off += 9 + n
    return out, defined


@pytest.fixture(scope="module")
def original(tmp_path_factory: pytest.TempPathFactory) -> Original:
    """6 s of a synthetic run through the recorder's writer, in small (16 kB) chunks."""
    path = tmp_path_factory.mktemp("corrupt") / "orig.mcap"
    rec = recording.Recorder(
        path, recording.run_metadata(scenario_name="syn"), chunk_size=16 * 1024
    )
    for suffix, payload in synthetic.synthetic_messages(6.0, 50.0):
        rec.write(suffix, payload)
    rec.close("synthetic")
    raw = path.read_bytes()
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
    footer = len(raw) - 8 - 29  # the footer record before the closing magic
    assert raw[footer] == 0x02
    summary_start = int.from_bytes(raw[footer + 9 : footer + 17], "little")
    topics = {cid: (ch.topic, ch.schema_id) for cid, ch in summary.channels.items()}
    chunks, defined_in = [], {}
    for i, ci in enumerate(summary.chunk_indexes):
        messages, defined = _chunk_records(raw, ci.chunk_start_offset)
        for cid in defined:
            defined_in.setdefault(cid, i)
        chunks.append(
            (
                ci.chunk_start_offset,
                ci.chunk_start_offset + ci.chunk_length,
                [(topics[c][0], p) for c, p in messages],
                defined,
            )
        )
    assert len(chunks) >= 20
    return Original(path, raw, chunks, (summary_start, len(raw)), defined_in, topics)


def _messages(path: Path) -> list[tuple[str, bytes]]:
    reader = recording.FastReader(path)
    return [(reader.channels[c].topic, d) for c, _lt, _pt, _s, d in reader.messages()]


def _must_survive(orig: Original, touched: list[tuple[int, int]], cut: int) -> list:
    """The messages of every chunk no mutation touched (and whose channel can be known)."""

    def intact(a: int, b: int) -> bool:
        return b <= cut and all(e <= a or s >= b for s, e in touched)

    ok = [intact(a, b) for a, b, _m, _d in orig.chunks]
    keep = [m for i, (_a, _b, messages, _d) in enumerate(orig.chunks) if ok[i] for m in messages]
    if intact(*orig.summary):
        return keep
    # Without the summary a channel is known only from the chunks that defined it and its
    # schema.
    ok_ids = {cid for cid, i in orig.defined_in.items() if ok[i]}
    known = {t for cid, (t, sid) in orig.topics.items() if cid in ok_ids and -sid in ok_ids}
    return [m for m in keep if m[0] in known]


def _cli(func, **kw) -> int:
    rc = func(argparse.Namespace(**kw))
    assert isinstance(rc, int)
    return rc


def _play(path: Path) -> int:
    return _cli(
        play._play,
        file=str(path),
        speed=0.0,
        loop=False,
        only=["nothing/at/all"],
        replace=[],
        twin_id=None,
        connect=[],
        listen=[],
        no_start=False,
        record=None,
        start_timeout=60.0,
    )


def _readers_never_raise(path: Path, tmp: Path) -> dict[str, int]:
    """Exit codes of info, recover, replay --save and play on a file, run in-process."""
    codes = {
        "info": _cli(info._info, files=[str(path)], json=True),
        "recover": _cli(info._recover, file=str(path), output=str(tmp / "rec.mcap")),
        "replay": _cli(
            replay_cli._replay,
            file=str(path),
            save=str(tmp / "out.rrd"),
            web=False,
            connect=None,
            spawn=False,
            web_port=0,
            grpc_port=0,
        ),
    }
    codes["play"] = _play(path)
    return codes


def _swap(raw: bytearray, a: tuple[int, int], b: tuple[int, int]) -> bytes:
    (s1, e1), (s2, e2) = sorted([a, b])
    return bytes(raw[:s1] + raw[s2:e2] + raw[e1:s2] + raw[s1:e1] + raw[e2:])


@st.composite
def mutations(draw, n: int, n_chunks: int):
    kind = draw(st.sampled_from(["flips", "truncate", "swap"]))
    if kind == "flips":
        flips = draw(
            st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, 7)), min_size=1, max_size=20)
        )
        return kind, flips
    if kind == "truncate":
        return kind, draw(st.integers(0, n - 1))
    i = draw(st.integers(0, n_chunks - 1))
    j = draw(st.integers(0, n_chunks - 1).filter(lambda j: j != i))
    return kind, (i, j)


@settings(
    max_examples=15,
    deadline=None,
    derandomize=True,
    phases=[Phase.explicit, Phase.generate],  # no shrinking: it reruns the readers for minutes
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(data=st.data())
def test_fuzz_recover_keeps_every_intact_chunk(original: Original, tmp_path: Path, data) -> None:
    orig = original
    kind, arg = data.draw(mutations(len(orig.raw), len(orig.chunks)))
    raw = bytearray(orig.raw)
    touched: list[tuple[int, int]] = []
    cut = len(raw)
    if kind == "flips":
        for pos, bit in arg:
            raw[pos] ^= 1 << bit
            touched.append((pos, pos + 1))
        mutated = bytes(raw)
    elif kind == "truncate":
        cut = arg
        mutated = bytes(raw[:cut])
    else:
        i, j = arg
        mutated = _swap(raw, orig.chunks[i][:2], orig.chunks[j][:2])
        touched.append(orig.summary)  # its chunk offsets are wrong now; nothing else moved in
    path = tmp_path / f"m-{time.monotonic_ns()}.mcap"
    path.write_bytes(mutated)
    codes = _readers_never_raise(path, tmp_path)
    if not mutated.startswith(recording.MAGIC):
        assert codes == {"info": 2, "recover": 2, "replay": 2, "play": 1}
        return
    got = _messages(tmp_path / "rec.mcap")
    want = _must_survive(orig, touched, cut)
    missing = set(want) - set(got)
    damage = [d.describe() for d in recording.scan(path).damage]
    assert not missing, (kind, arg, len(missing), damage)
    assert codes["info"] in (0, 1)
    # What survived is replayed and played; with nothing to read, neither says 0.
    assert codes["replay"] == (0 if any(t in rerun_scene.WANTED for t, _p in got) else 1)
    assert codes["play"] == (0 if got else 1)
    if len(got) < sum(len(m) for _a, _b, m, _d in orig.chunks):
        assert codes["recover"] == 1 and codes["info"] == 1  # never "nothing lost"


@pytest.mark.parametrize(
    "content",
    [b"", b"hello, this is text\n" * 10, os.urandom(4096)],
    ids=["empty", "text", "random"],
)
def test_not_an_mcap_file_is_said_so(content: bytes, tmp_path: Path) -> None:
    path = tmp_path / "x.mcap"
    path.write_bytes(content)
    for args, rc in (
        (("info", str(path)), 2),
        (("recover", str(path)), 2),
        (("replay", str(path), "--save", str(tmp_path / "x.rrd")), 2),
        (("play", str(path), "--speed", "0"), 1),
    ):
        done = run_twin(*args, check_rc=rc)
        text = done.stdout + done.stderr
        assert "not an MCAP file" in text and "Traceback" not in text, (args, text)
        if args[0] == "info":
            assert "recover" not in text  # no advice to recover what is not a recording


def test_one_bad_chunk_is_skipped_and_named(original: Original, tmp_path: Path) -> None:
    """Issue 10's case: one flipped bit in the middle chunk; the rest is kept, rc 1."""
    raw = bytearray(original.raw)
    mid = len(original.chunks) // 2
    a, b, lost_messages, _d = original.chunks[mid]
    raw[(a + b) // 2] ^= 0x10
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(raw))
    done = run_twin("info", "--json", str(bad), check_rc=1)
    d = json.loads(done.stdout)
    assert not d["complete"] and len(d["damage"]) == 1 and f"chunk {mid}" in d["damage"][0]
    out = tmp_path / "fixed.mcap"
    done = run_twin("recover", str(bad), "-o", str(out), check_rc=1)
    text = " ".join(done.stdout.split())
    assert "LOST" in text and f"chunk {mid}" in text and f"{len(lost_messages)} messages" in text
    assert "nothing lost" not in text
    total = sum(len(m) for _a, _b, m, _d in original.chunks)
    assert len(_messages(out)) == total - len(lost_messages)
    s = recording.scan(out)
    assert s.complete
    meta = s.meta(recording.RECOVERED_METADATA)
    assert meta["lost_chunks"] == "1" and meta["lost_messages"] == str(len(lost_messages))


def _index_entries(raw: bytes, off: int) -> tuple[int, int]:
    """Byte range of the entries of the first message index after ``off`` with 4 or more."""
    while raw[off] == 0x07:
        length = int.from_bytes(raw[off + 1 : off + 9], "little")
        entry_bytes = int.from_bytes(raw[off + 11 : off + 15], "little")  # 16 an entry
        if entry_bytes >= 64:
            return off + 15, off + 15 + entry_bytes
        off += 9 + length
    return -1, -1


def test_damaged_message_index_is_detected(original: Original, tmp_path: Path) -> None:
    raw = bytearray(original.raw)
    # A chunk's message indexes follow it: flip 64 bytes of entries (not the framing).
    start = next(s for _a, b, _m, _d in original.chunks if (s := _index_entries(raw, b)[0]) > 0)
    for i in range(64):
        raw[start + i] ^= 0x5A
    bad = tmp_path / "index.mcap"
    bad.write_bytes(bytes(raw))
    s = recording.scan(bad)
    assert not s.complete and [d.kind for d in s.damage] == ["index"]
    assert not s.lost  # the messages are all there
    done = run_twin("recover", str(bad), "-o", str(tmp_path / "ok.mcap"))
    assert "nothing lost" in done.stdout
    assert recording.scan(tmp_path / "ok.mcap").complete
