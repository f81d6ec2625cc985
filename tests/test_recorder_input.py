"""The recorder survives any single message and a full disk, and checks its target first.

Real router, real recorder process, an attacker session putting the message (issue 10,
defects 1 and 6); the file is read back.
"""

from __future__ import annotations

import itertools
import math
import signal
import subprocess
import threading
import uuid
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

from tests.support.burners import busy_machine
from tests.support.bus import free_router, new_twin_id
from tests.support.paths import ROOT
from tests.support.recorder import (
    HealthWatch,
    recorder_cmd,
    start_recorder,
    stop_recorder,
    uav_state,
)
from twin import recording
from twin.bus.config import BusConfig
from twin.bus.session import Bus
from twin.contract import msgs

pytestmark = [pytest.mark.timeout(300), pytest.mark.usefixtures("busy_machine")]

N = 100
"""Good uav/state messages before and after the bad one."""


def _event(t_s: float, source: str) -> bytes:
    return msgs.Event(
        header=msgs.Header(seq=0, sim_time_s=t_s, source=source),
        severity=msgs.SEVERITY_WARNING,
        kind="forged",
        text="a forged event",
    ).SerializeToString()


def _uav_attitude(x: float, source: str) -> bytes:
    m = uav_state(N, source=source)
    m.attitude_rpy.x = x
    return m.SerializeToString()


#: Each bad message from a source of its own: in the shared run, none is a repeat of another.
BAD = {
    "clock-ff": ("clock", b"\xff"),
    "event-1e11": ("events", _event(1e11, "attacker-1e11")),
    "event-negative": ("events", _event(-5.0, "attacker-negative")),
    "event-nan": ("events", _event(math.nan, "attacker-nan")),
    "attitude-inf": ("uav/state", _uav_attitude(math.inf, "attacker-inf")),
    "attitude-nan": ("uav/state", _uav_attitude(math.nan, "attacker-nan")),
}
ORDER = sorted(BAD)


@dataclass
class BadMessages:
    """What ``bad_messages`` saw: per bad message the recorder's rejections it caused and
    its last_error after it; the recorder's exit code and log, and its file."""

    rejected: dict[str, int]
    last_error: dict[str, str]
    rc: int
    log: str
    path: Path


@pytest.fixture(scope="module")
def bad_messages(tmp_path_factory: pytest.TempPathFactory) -> BadMessages:
    """One recorder (one process start instead of six), every core busy: N good uav/state,
    then each bad message of BAD in ORDER followed by N more good ones; after each, the
    recorder's health says how many rejections it caused."""
    out = tmp_path_factory.mktemp("bad") / "run.mcap"
    twin_id = new_twin_id()
    with busy_machine(), free_router(twin_id) as (_, endpoint):
        with (
            Bus(BusConfig(twin_id=twin_id, mode="client", connect=[endpoint])) as bus,
            Bus(BusConfig(twin_id=twin_id, mode="client", connect=[endpoint])) as other,
        ):
            # A service gone bad, not a stranger (pinning drops a stranger's messages before
            # the recorder sees them: tests/test_hostile.py): the uav itself, or a session
            # holding the supervisor's token for the clock and events.
            bus.declare_token("alive/uav")
            other.declare_token("alive/supervisor")
            health = HealthWatch(bus)
            proc = start_recorder(bus, endpoint, twin_id, out)
            pub = bus.publisher("uav/state")
            for seq in range(N):
                pub.put(uav_state(seq))
            rejected, errors, before = {}, {}, 0
            for k, name in enumerate(ORDER, start=1):
                key, bad = BAD[name]
                (bus if key == "uav/state" else other).put(key, bad)
                for seq in range(k * N, (k + 1) * N):
                    pub.put(uav_state(seq))
                h = health.wait(lambda h, k=k: h.received >= (k + 1) * N + k)
                rejected[name], errors[name], before = h.rejected - before, h.last_error, h.rejected
            rc, log = stop_recorder(proc)
    return BadMessages(rejected, errors, rc, log, out)


@pytest.mark.parametrize("name", ORDER)
def test_one_message_never_stops_the_recorder(name: str, bad_messages: BadMessages):
    run = bad_messages
    assert run.rejected[name] >= 1 and not run.last_error[name]
    assert run.rc == 0, run.log
    assert "Traceback" not in run.log
    s = recording.scan(run.path)
    assert s.complete and not s.damage
    good = (len(ORDER) + 1) * N
    uav = s.by_topic["uav/state"]
    assert uav.sources["uav"].messages == good and uav.sources["uav"].gaps == 0
    # The bad message is in the file, as it came, at a sane log time: not past the good
    # messages that followed it.
    key, bad = BAD[name]
    found = [
        (lt, data)
        for cid, lt, _p, _s, data in recording.FastReader(run.path).messages()
        if s.channels[cid].topic == key and data == bad
    ]
    assert len(found) == 1, name
    epoch = int(s.meta(recording.RUN_METADATA)["start_epoch_ns"])
    followed_by = (ORDER.index(name) + 2) * N
    assert epoch <= found[0][0] <= epoch + round(followed_by * 0.02 * 1e9)
    # The scene is made of the good messages only.
    assert s.by_topic["foxglove/transforms/uav"].messages == good


def test_sigterm_under_a_flood_finishes_the_file(tmp_path: Path) -> None:
    """A publisher faster than the recorder keeps its queue from ever emptying (the queue
    full, the link held back): SIGTERM still finishes the file, after DRAIN_MAX_S of draining
    at most, while the flood goes on."""
    out = tmp_path / "flood.mcap"
    twin_id = new_twin_id()
    flooding = threading.Event()
    with (
        free_router(twin_id) as (_, endpoint),
        Bus(BusConfig(twin_id=twin_id, mode="client", connect=[endpoint])) as bus,
    ):
        bus.declare_token("alive/uav")
        health = HealthWatch(bus)
        proc = start_recorder(bus, endpoint, twin_id, out)
        pub = bus.publisher("uav/state")

        def flood() -> None:
            for seq in itertools.count():
                if not flooding.is_set():
                    return
                pub.put(uav_state(seq))

        flooding.set()
        thread = threading.Thread(target=flood, daemon=True)
        thread.start()
        try:
            health.wait(lambda h: h.received >= 5000)
            rc, log = stop_recorder(proc)
            flooded_to_the_end = thread.is_alive()
        finally:
            flooding.clear()
            thread.join(timeout=60)
    assert rc == 0 and "Traceback" not in log, log
    assert flooded_to_the_end
    s = recording.scan(out)
    assert s.complete and not s.damage
    assert s.meta(recording.RECORDER_METADATA)["reason"] == f"signal {int(signal.SIGTERM)}"
    uav = s.by_topic["uav/state"]
    assert uav.messages >= 5000 and uav.sources["uav"].gaps == 0


@pytest.fixture
def tiny_disk(tmp_path: Path) -> Iterator[Path]:
    """A 256 kB tmpfs: a disk that fills up for real (needs root; skipped without)."""
    mount = tmp_path / "tiny"
    mount.mkdir()
    done = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(mount)], capture_output=True
    )
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs: {done.stderr.decode().strip()}")
    try:
        yield mount
    finally:
        subprocess.run(["umount", "-l", str(mount)], check=False)


def _noise_state(seq: int, size: int = 2000) -> msgs.TetherState:
    """A tether/state that zstd cannot shrink much (random shape points)."""
    rnd = uuid.uuid4().int
    shape = [
        msgs.Vector3(x=(rnd >> i) % 997 / 7.0, y=i * 0.37, z=seq * 0.1) for i in range(size // 27)
    ]
    return msgs.TetherState(
        header=msgs.Header(seq=seq, tick=seq, sim_time_s=seq * 0.02, source="winch"),
        shape=shape,
        length_m=float(seq),
    )


def test_disk_full_is_reported_and_survived(router, client, twin_id, tiny_disk):
    _router, endpoint = router
    bus = client()
    health = HealthWatch(bus)
    out = tiny_disk / "full.mcap"
    proc = start_recorder(bus, endpoint, twin_id, out, "--flush-s", "0.05")
    pub = bus.publisher("tether/state")
    seq = 0
    # Until the recorder says the disk is full (bounded: 256 kB is ~150 such messages).
    while seq < 5000:
        pub.put(_noise_state(seq))
        seq += 1
        if seq % 50 == 0:
            h = health.wait(lambda h, n=seq: h.received >= n)
            if h.last_error:
                break
    h = health.wait(lambda h: bool(h.last_error))
    assert "No space left on device" in h.last_error
    failed_at = h.stats["recording_failed_at_s"]
    # It goes on counting after the failure.
    for more in range(seq, seq + 20):
        pub.put(_noise_state(more))
    h = health.wait(lambda h: h.received >= seq + 20)
    assert h.published < h.received
    assert proc.poll() is None
    rc, log = stop_recorder(proc)
    assert rc == 1, log
    assert "No space left on device" in log and "Traceback" not in log
    s = recording.scan(out)
    assert not s.finished  # no room for a footer: it reads as unfinished
    assert not s.lost, s.damage  # cut back to a whole record
    tether = s.by_topic["tether/state"]
    assert tether.messages > 0 and tether.gaps == 0
    epoch = int(s.meta(recording.RUN_METADATA)["start_epoch_ns"])
    assert (tether.last_ns - epoch) / 1e9 >= failed_at - 1e-9
    # The reason goes into the file too when the cut back to a whole record left room for it
    # (it depends on where the disk filled); the log above always has it.
    reason = s.meta(recording.RECORDER_METADATA).get("reason")
    assert reason is None or "No space left on device" in reason
    assert not recording.audit(out)["complete"]


@pytest.fixture
def read_only_dir(tmp_path: Path) -> Iterator[Path]:
    """A read-only file system (root ignores permission bits, not a read-only mount)."""
    mount = tmp_path / "ro"
    mount.mkdir()
    done = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "ro,size=64k", "tmpfs", str(mount)], capture_output=True
    )
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs: {done.stderr.decode().strip()}")
    try:
        yield mount
    finally:
        subprocess.run(["umount", "-l", str(mount)], check=False)


def test_check_target_refuses_what_cannot_be_a_recording(tmp_path: Path, read_only_dir: Path):
    existing = tmp_path / "old.mcap"
    existing.write_bytes(b"x")
    (tmp_path / "dir.mcap").mkdir()
    bad = {
        read_only_dir / "run.mcap": "Read-only file system",
        read_only_dir: "Read-only file system",
        read_only_dir / "sub" / "dir": "Read-only file system",
        Path("/dev/null"): "neither a directory nor a .mcap file",
        Path("/etc/passwd"): "neither a directory nor a .mcap file",
        tmp_path / "dir.mcap": "is a directory",
        existing: "the file exists",
    }
    for path, why in bad.items():
        with pytest.raises(recording.RecordingTargetError, match=why) as exc:
            recording.check_target(path)
        assert "\n" not in str(exc.value)
    recording.check_target(existing, overwrite=True)
    recording.check_target(tmp_path / "new" / "run.mcap")
    recording.check_target(tmp_path / "recordings")


def test_recorder_refuses_an_existing_file_and_overwrites_when_asked(
    router, client, twin_id, tmp_path
):
    _router, endpoint = router
    out = tmp_path / "run.mcap"
    out.write_bytes(b"keep me")
    stale = recording.segment_path(out, 1)
    stale.write_bytes(b"an old run's second segment")
    done = subprocess.run(
        recorder_cmd(endpoint, twin_id, out), cwd=ROOT, capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 2
    assert "the file exists" in done.stderr and "Traceback" not in done.stderr
    assert out.read_bytes() == b"keep me"
    bus = client()
    bus.declare_token("alive/uav")  # the provider of uav/state, as pinning wants
    proc = start_recorder(bus, endpoint, twin_id, out, "--overwrite", "--duration-s", "7")
    bus.put("uav/state", uav_state(0))
    HealthWatch(bus).wait(lambda h: h.received >= 1)
    rc, log = stop_recorder(proc)
    assert rc == 0, log
    assert recording.recording_files(out) == [out]  # the stale segment went with the old file
    s = recording.scan(out)
    assert s.complete and s.by_topic["uav/state"].messages == 1
    assert s.meta(recording.RUN_METADATA)["duration_s"] == "7.0"
