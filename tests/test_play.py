"""`twin play`: a recording back onto Zenoh, with its timing, and with a service replaced."""

from __future__ import annotations

import queue
import time
from pathlib import Path

import numpy as np
import pytest

from tests.support.bus import new_twin_id
from tests.support.cli import launch_recorded, run_twin
from twin import recording
from twin.commands import play
from twin.contract import topology

pytestmark = [pytest.mark.timeout(400), pytest.mark.usefixtures("busy_machine")]
START_TIMEOUT = "240"
"""--start-timeout for the fresh services on a busy machine (s)."""


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("play") / "orig.mcap"
    launch_recorded(new_twin_id("test-play"), out)
    return out


def _payloads(path: Path, topics: set[str]) -> dict[str, list[bytes]]:
    got: dict[str, list[bytes]] = {t: [] for t in topics}
    for topic, _t, data in recording.iter_payloads([path], time_order=False, topics=topics):
        got[topic].append(data)
    return got


def test_fresh_planner_reproduces_the_recorded_one(recorded: Path, tmp_path: Path) -> None:
    again = tmp_path / "replayed.mcap"
    twin_id = new_twin_id("test-play-replace")
    run_twin(
        "play",
        str(recorded),
        "--replace",
        "planner",
        "--speed",
        "0",
        "--twin-id",
        twin_id,
        "--record",
        str(again),
        "--start-timeout",
        START_TIMEOUT,
    )
    planner = set(topology.PROVIDES["planner"])
    inputs = {"usv/state", "uav/state", "tether/state", "winch/state", "env/wind"}
    before = _payloads(recorded, planner | inputs)
    after = _payloads(again, planner | inputs)
    for key in sorted(planner):
        assert len(before[key]) == 251
        # A fresh process on the recorded inputs: bit-identical payloads, headers included.
        assert after[key] == before[key], key
    for key in sorted(inputs):
        assert after[key] == before[key], key  # the rest went out as recorded
    s = recording.scan(again)
    assert s.complete and "ack/planner" in s.by_topic
    assert s.meta(recording.RUN_METADATA)["twin_id"] == twin_id


def test_play_keeps_the_timing_and_filters_keys(recorded: Path, router, twin_id: str) -> None:
    _bus, endpoint = router
    got: queue.SimpleQueue[tuple[float, str, float]] = queue.SimpleQueue()

    def on_sample(suffix: str, payload: bytes) -> None:
        h = recording.parse_header(payload)
        got.put((time.monotonic(), suffix, h.sim_time_s))

    _bus.subscribe("**", on_sample)
    rate = 4.0
    started = time.monotonic()
    run_twin(
        "play",
        str(recorded),
        "--speed",
        str(rate),
        "--only",
        "usv/state,health/*",
        "--connect",
        endpoint,
        "--twin-id",
        twin_id,
    )
    time.sleep(0.2)
    seen = []
    while not got.empty():
        seen.append(got.get())
    keys = {k for _, k, _ in seen}
    assert "usv/state" in keys
    assert all(k == "usv/state" or k.startswith("health/") for k in keys), keys
    usv = [(w, t) for w, k, t in seen if k == "usv/state"]
    assert len(usv) == 251
    wall = np.array([w for w, _ in usv])
    sim = np.array([t for _, t in usv])
    # Paced at `rate`: no sample arrives before its time counted from the start of `twin
    # play` (on a busy machine some are late, none early).
    assert np.all(np.diff(sim) >= 0)
    assert np.all(wall - started >= (sim - sim[0]) / rate)


def test_play_rejects_unknown_service(recorded: Path) -> None:
    with pytest.raises(ValueError, match="unknown service"):
        play.Player(recorded, play.PlayOptions(replace=["nope"]))
