"""A recording file deleted or renamed mid-run (issue 25): the recorder says so at once, as a
``recording-lost`` event, writes on in a new segment, and the readers say where the messages
are.

Real router, real recorder process; the test's session publishes ``uav/state`` and moves the
file under the running recorder.
"""

from __future__ import annotations

import os
import queue
import time
from pathlib import Path

import pytest

from tests.support.cli import run_twin
from tests.support.recorder import HealthWatch, start_recorder, stop_recorder, uav_state
from twin import recording
from twin.contract import msgs
from twin.contract.validate import decode

pytestmark = [pytest.mark.timeout(300), pytest.mark.usefixtures("busy_machine")]

N = 100
"""uav/state messages before the file is moved, and as many after."""
NOTICE_S = 10.0
"""Wall time for the recording-lost event to come (it is looked for every --flush-s, 0.2 s)."""


def _run(router, client, twin_id: str, tmp_path: Path, move) -> tuple[Path, msgs.Event, float]:
    """Record N uav/state, ``move(first)``, N more; the first file, the recording-lost
    event and how long after the move it came (wall s)."""
    _, endpoint = router
    bus = client()
    bus.declare_token("alive/uav")
    events: queue.SimpleQueue[msgs.Event] = queue.SimpleQueue()
    bus.subscribe("events", lambda _s, p: events.put(decode(msgs.Event, p)))
    health = HealthWatch(bus)
    first = tmp_path / "run.mcap"
    proc = start_recorder(bus, endpoint, twin_id, first)
    pub = bus.publisher("uav/state")
    for seq in range(N):
        pub.put(uav_state(seq))
    health.wait(lambda h: h.received >= N)
    time.sleep(0.5)  # flushed (every 0.2 s): in the file, which goes now
    move(first)
    moved_at = time.monotonic()
    event = events.get(timeout=NOTICE_S)
    noticed_s = time.monotonic() - moved_at
    for seq in range(N, 2 * N):
        pub.put(uav_state(seq))
    health.wait(lambda h: h.received >= 2 * N)
    rc, log = stop_recorder(proc)
    assert rc == 0 and "Traceback" not in log, log
    assert event.text in log  # on the console too
    return first, event, noticed_s


def _payloads(path: Path, topic: str) -> list[bytes]:
    reader = recording.FastReader(path)
    return [
        d for c, _lt, _pt, _s, d in reader.messages([topic]) if reader.channels[c].topic == topic
    ]


def _uav_seqs(path: Path) -> set[int]:
    return {recording.parse_header(d).seq for d in _payloads(path, "uav/state")}


def test_a_renamed_file_is_finished_there_and_the_recording_goes_on(
    router, client, twin_id, tmp_path: Path
) -> None:
    moved = tmp_path / "elsewhere" / "moved.mcap"
    moved.parent.mkdir()
    first, event, noticed_s = _run(router, client, twin_id, tmp_path, lambda f: f.rename(moved))
    nxt = recording.segment_path(first, 1)
    assert event.kind == "recording-lost" and event.severity == msgs.SEVERITY_ERROR
    assert f"renamed mid-run to {moved}" in event.text and f"recording on in {nxt}" in event.text
    assert noticed_s < NOTICE_S
    # The renamed file is whole where it is: everything up to the rename, closed cleanly.
    old = recording.scan(moved)
    assert old.complete and _uav_seqs(moved) == set(range(N))
    assert "renamed mid-run" in old.meta(recording.RECORDER_METADATA)["reason"]
    assert run_twin("info", str(moved)).returncode == 0
    # The rest is in the next segment, which names the renamed file: the recording reads
    # whole from its first name, and says where the first part is, not "not closed cleanly".
    assert recording.scan(nxt).complete and _uav_seqs(nxt) == set(range(N, 2 * N))
    check = recording.audit(first)
    assert check["files"] == [str(moved), str(nxt)]
    assert check["missing_seq"] == {} and check["gaps"] == 0
    assert not check["complete"]
    assert check["reason"].startswith(f"run.mcap was renamed mid-run to {moved}, with its ")
    assert check["reason"].endswith(": read from there")  # the one loss: the rename
    text = run_twin("info", str(first), check_rc=1).stdout
    assert "renamed mid-run" in text and "recorder killed" not in text
    # The event is in the recording too.
    assert [decode(msgs.Event, d).kind for d in _payloads(nxt, "events")] == ["recording-lost"]


def test_a_deleted_file_is_said_with_what_went_with_it(
    router, client, twin_id, tmp_path: Path
) -> None:
    first, event, _noticed = _run(router, client, twin_id, tmp_path, os.unlink)
    nxt = recording.segment_path(first, 1)
    assert event.kind == "recording-lost"
    assert "run.mcap was deleted mid-run" in event.text and f"recording on in {nxt}" in event.text
    assert recording.scan(nxt).complete and _uav_seqs(nxt) == set(range(N, 2 * N))
    check = recording.audit(first)
    assert check["files"] == [str(nxt)] and not check["complete"]
    assert check["missing_seq"]["uav/state"] == {"uav": [(0, N - 1)]}
    # The cause comes first; then what went with it.
    assert check["reason"].startswith("run.mcap was deleted mid-run")
    assert f"uav/state from uav: seq 0-{N - 1} missing ({N})" in check["losses"]
