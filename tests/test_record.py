"""Recording: a real ``twin launch`` run recorded to MCAP, read back with the mcap library."""

from __future__ import annotations

import math
import os
import subprocess
from pathlib import Path

import pytest
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.PointCloud_pb2 import PointCloud
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from tests.support import synthetic
from tests.support.cli import launch_recorded
from tests.support.recorder import uav_state
from twin import recording
from twin.contract import msgs, scenario, topology
from twin.contract.topology import OPTIONAL
from twin.viewers import rerun_process

pytestmark = [pytest.mark.timeout(300), pytest.mark.usefixtures("busy_machine")]


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    """One 5-s calm run recorded by ``twin launch``: (file, summary)."""
    out = tmp_path_factory.mktemp("rec") / "run.mcap"
    summary = launch_recorded("test-record", out)
    return out, summary


def test_launch_summary_reports_a_complete_lossless_recording(recorded) -> None:
    path, summary = recorded
    rec = summary["recording"]
    assert summary["completed"]
    assert rec["path"] == str(path) and rec["files"] == [str(path)]
    assert rec["missing"] == 0, rec
    for name in topology.SERVICES:
        assert rec["services"][name]["published"] == rec["services"][name]["recorded"] > 0
    # Complete, or every loss named. Only health reports published before the recorder was
    # up can be missing (until the services' publishers keep a cache the recorder reads).
    assert rec["complete"] == (not rec["losses"]), rec["losses"]
    assert all(loss.startswith("health/") for loss in rec["losses"]), rec["losses"]
    assert sum(rec["keys"][k]["gaps"] for k in rec["keys"] if not k.startswith("health/")) == 0


def test_channels_schemas_and_counts_match_the_run(recorded) -> None:
    path, summary = recorded
    ticks = summary["ticks"]
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        s = reader.get_summary()
        assert s is not None and s.statistics is not None and s.chunk_indexes
        counts = {
            s.channels[cid].topic: n for cid, n in s.statistics.channel_message_counts.items()
        }
        fds = msgs.file_descriptor_set()
        for ch in s.channels.values():
            schema = s.schemas[ch.schema_id]
            assert ch.message_encoding == "protobuf" and schema.encoding == "protobuf"
            if ch.topic.startswith(recording.FOXGLOVE_PREFIX):
                assert schema.name.startswith("foxglove.")
                continue
            cls = msgs.message_type_for(ch.topic)
            assert cls is not None, ch.topic
            assert schema.name == cls.DESCRIPTOR.full_name
            assert schema.data == fds  # the full FileDescriptorSet
        # Every key of every simulated service, the clock and the acks are there.
        for name, keys in topology.PROVIDES.items():
            for key in keys:
                if key in OPTIONAL:  # not asked for in this run
                    assert key not in counts, key
                    continue
                assert counts[key] == ticks + 1, key  # ticks 0..N
            assert counts[f"ack/{name}"] >= 1 and counts[f"health/{name}"] >= 1
        assert counts["clock"] >= 1 and counts["health/recorder"] >= 1
        # Decode everything back; sequences per (key, source) have no gaps nor repeats.
        seqs: dict[tuple[str, str], list[int]] = {}
        epoch = None
        twin_messages = 0
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            assert type(decoded).DESCRIPTOR.full_name == schema.name
            if channel.topic.startswith(recording.FOXGLOVE_PREFIX):
                continue
            twin_messages += 1
            h = decoded.header
            seqs.setdefault((channel.topic, h.source), []).append(h.seq)
            assert message.sequence == h.seq
            assert message.publish_time == message.log_time
            offset = message.log_time - round(h.sim_time_s * 1e9)
            epoch = offset if epoch is None else epoch
            assert abs(offset - epoch) <= 1, channel.topic  # log_time = epoch + sim time
        for (topic, source), seq in seqs.items():
            # A sample only a cache held (a first health, published before the recorder
            # subscribed) is written when it comes, maybe after newer live ones: sorted.
            seq.sort()
            assert seq == list(range(seq[0], seq[0] + len(seq))), (topic, source)
            if not topic.startswith("health/"):
                assert seq[0] == 0, (topic, source)  # nothing missed before tick 0
        # What the services say they published is what the file holds, by source.
        by_source: dict[str, int] = {}
        for (topic, source), seq in seqs.items():
            if topic != "clock" and not topic.startswith(("ack/", "health/")):
                by_source[source] = by_source.get(source, 0) + len(seq)
        for name in topology.SERVICES:
            assert by_source[name] == summary["services"][name]["published"], name
        # The recorder's own last health: everything it received was written (and then that
        # health itself, which the recorder records as it publishes it).
        assert summary["services"]["recorder"]["published"] == twin_messages - 1
        assert summary["services"]["recorder"]["dropped"] == 0
        run = {m.name: m.metadata for m in reader.iter_metadata()}
    meta = run[recording.RUN_METADATA]
    assert meta["scenario"] == "calm" and meta["seed"] == "1" and meta["mode"] == "lockstep"
    assert meta["twin_id"] == "test-record" and int(meta["start_epoch_ns"]) == epoch
    for key in ("tethertwin_version", "zenoh_version", "mcap_version", "git_revision"):
        assert key in meta
    assert run[recording.RECORDER_METADATA]["reason"] == "clock-stop"


def test_scenario_is_attached(recorded) -> None:
    path, _ = recorded
    with open(path, "rb") as f:
        attachments = list(make_reader(f).iter_attachments())
    assert [a.name for a in attachments] == ["calm.toml"]
    assert attachments[0].media_type == "application/toml"
    assert attachments[0].data.decode() == scenario.load("calm").text


def test_foxglove_channels_decode_and_match_the_twin(recorded) -> None:
    path, summary = recorded
    with open(path, "rb") as f:
        reader = make_reader(f)
        topics = {
            f"{recording.TOPIC_TRANSFORMS}/winch": [],
            f"{recording.TOPIC_TRANSFORMS}/uav": [],
            recording.TOPIC_SCENE: [],
            recording.TOPIC_TETHER_POINTS: [],
        }
        shapes = {}
        for _schema, channel, message in reader.iter_messages(log_time_order=False):
            if channel.topic in topics:
                topics[channel.topic].append(message)
            elif channel.topic == "tether/state":
                shapes[message.log_time] = msgs.TetherState.FromString(message.data)
    for child in ("winch", "uav"):
        transforms = topics[f"{recording.TOPIC_TRANSFORMS}/{child}"]
        assert len(transforms) == summary["ticks"] + 1
        for m in transforms:
            (tf,) = FrameTransforms.FromString(m.data).transforms
            assert tf.parent_frame_id == "world" and tf.child_frame_id == child
            assert tf.timestamp.seconds * 10**9 + tf.timestamp.nanos == m.log_time
    # The scene and point cloud come at 10 Hz of sim time: 5 s -> 51 of them.
    duration = summary["ticks"] * 0.02
    assert (
        len(topics[recording.TOPIC_SCENE]) == math.floor(duration * recording.SCENE_HZ + 1e-6) + 1
    )
    without_wind = 0
    for m in topics[recording.TOPIC_SCENE]:
        update = SceneUpdate.FromString(m.data)
        ents = {e.id: e for e in update.entities}
        assert {"tether", "sea_surface", "boat", "uav", "lowest_point"} <= set(ents)
        without_wind += "wind" not in ents  # only before the first env/wind arrived
        tether = shapes[m.log_time]
        line = ents["tether"].lines[0]
        assert [(p.x, p.y, p.z) for p in line.points] == [(p.x, p.y, p.z) for p in tether.shape]
    assert without_wind <= 1
    for m in topics[recording.TOPIC_TETHER_POINTS]:
        cloud = PointCloud.FromString(m.data)
        n = len(shapes[m.log_time].shape)
        assert cloud.frame_id == "world" and cloud.point_stride == 12
        assert [f.name for f in cloud.fields] == ["x", "y", "z"]
        assert len(cloud.data) == 12 * n


def test_rotation_splits_into_complete_files(tmp_path: Path) -> None:
    first = tmp_path / "long.mcap"
    rec = synthetic.write_synthetic(first, duration_s=25.0, rate_hz=20.0, rotate_s=10.0)
    files = recording.recording_files(first)
    assert [f.name for f in files] == ["long.mcap", "long.001.mcap", "long.002.mcap"]
    assert rec.files == files
    total = 0
    for i, f in enumerate(files):
        s = recording.scan(f)
        assert s.complete and not s.error
        assert s.meta(recording.RUN_METADATA)["segment"] == str(i)
        clock = s.by_topic["clock"]
        epoch = int(s.meta(recording.RUN_METADATA)["start_epoch_ns"])
        assert 10.0 * i <= (clock.first_ns - epoch) / 1e9 < 10.0 * (i + 1)
        total += sum(c.messages for c in s.channels.values() if not c.topic.startswith("fox"))
    assert total == rec.written
    assert recording.audit(first)["gaps"] == 0  # sequences continue across the files


def test_header_is_found_wherever_it_is() -> None:
    h = msgs.Header(seq=300, tick=7, sim_time_s=0.14, source="winch")
    msg = msgs.WinchState(header=h, length_m=55.0)
    assert recording.parse_header(msg.SerializeToString()) == h
    # A foreign encoder may put the header after other fields: the slow path finds it.
    other = msgs.WinchState(length_m=55.0).SerializeToString()
    assert recording.parse_header(other + msgs.WinchState(header=h).SerializeToString()) == h
    assert recording.parse_header(b"\xff\xff") is None
    assert recording.parse_header(msgs.WinchState(length_m=1.0).SerializeToString()) is None


def test_derived_log_times_only_go_forward(recorded) -> None:
    """Every derived channel is in log-time order in the file (viewers expect it), and
    ``rerun mcap check`` finds nothing wrong."""
    path, _ = recorded
    last: dict[int, int] = {}
    reader = recording.FastReader(path)
    derived = 0
    for cid, log_time, _p, _s, _d in reader.messages():
        if reader.channels[cid].topic.startswith(recording.FOXGLOVE_PREFIX):
            assert log_time >= last.get(cid, 0), reader.channels[cid].topic
            last[cid] = log_time
            derived += 1
    assert derived > 0
    done = subprocess.run(
        [rerun_process.rerun_binary(), "mcap", "check", str(path)],
        capture_output=True,
        text=True,
        timeout=120,
        env=dict(os.environ, RERUN_ANALYTICS="false"),
    )
    assert done.returncode == 0, done.stdout + done.stderr
    rows = [line.split() for line in done.stdout.splitlines() if "foxglove/" in line]
    assert rows and all(row[0] == "ok" for row in rows), done.stdout


def test_run_metadata_has_the_duration_run(recorded) -> None:
    path, summary = recorded
    meta = recording.scan(path).meta(recording.RUN_METADATA)
    # The launcher passes --duration-s to the recorder once it does; until then the
    # scenario's default stands.
    assert float(meta["duration_s"]) in (
        summary["sim_time_s"],
        scenario.load("calm").run.duration_s,
    )


def test_a_late_older_sample_is_no_repeat_and_a_true_repeat_is() -> None:
    """Seqs 3, 1, 4, 4, 0: 1 and 0 came late (a cache's answer after newer live samples)."""
    stats = recording.seqs.SeqStats()
    lost = [stats.see(s) for s in (3, 1, 4, 4, 0)]
    assert lost == [0, 1, 0, 0, 0]  # 2 is missing (said once, when 1 came); 0 fills the start
    assert (stats.first_seq, stats.last_seq, stats.messages) == (0, 4, 5)
    assert (stats.gaps, stats.repeats) == (1, 1)  # the second 4


def test_the_audit_names_a_gap_in_a_file_closed_cleanly(tmp_path: Path) -> None:
    """An intact file with one gap: the reason is the gap, not "not closed cleanly"."""
    path = tmp_path / "gap.mcap"
    with recording.Recorder(path, recording.run_metadata(scenario_name="gap")) as rec:
        for seq in (*range(10), *range(11, 20)):
            rec.write("uav/state", uav_state(seq).SerializeToString())
    assert recording.scan(path).complete
    check = recording.audit(path)
    assert not check["complete"] and check["gaps"] == 1
    assert check["reason"] == "uav/state from uav: seq 10 missing (1)"
