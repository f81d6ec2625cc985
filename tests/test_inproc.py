"""The in-process runner against the distributed twin: same data payloads, byte for byte.

One recorded distributed lockstep launch per packaged scenario (1,000 ticks: 20 s at 50 Hz)
is read back from its MCAP file and compared key by key with an in-process run of the same
scenario and seed.
"""

from __future__ import annotations

import io
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path

import pytest
from rich.console import Console

from tests.support.bus import new_twin_id
from twin.bus.endpoints import loopback_endpoint
from twin.contract import scenario
from twin.coordinator import inproc
from twin.coordinator.launch import LaunchOptions, launch
from twin.recording import FOXGLOVE_PREFIX, FastReader, parse_header

TICKS = 1000
_NOT_DATA = ("clock", "events")
_NOT_DATA_PREFIXES = ("ack/", "health/", FOXGLOVE_PREFIX)


def _is_data(topic: str) -> bool:
    return topic not in _NOT_DATA and not topic.startswith(_NOT_DATA_PREFIXES)


def _by_key(items) -> dict[str, list[bytes]]:
    """Data payloads per key, in (source, seq) order."""
    out: dict[str, list[bytes]] = defaultdict(list)
    for topic, payload in items:
        if _is_data(topic):
            out[topic].append(payload)
    for payloads in out.values():
        payloads.sort(key=lambda p: (parse_header(p).source, parse_header(p).seq))
    return dict(out)


def _scenario(name: str) -> scenario.Scenario:
    """1,000 lockstep ticks; wide grants only make the launch faster (same payloads)."""
    rate = scenario.load(name).run.rate_hz
    return scenario.load(name).with_run(
        duration_s=TICKS / rate, clock="lockstep", grant=64, window=128
    )


@pytest.fixture(scope="module")
def distributed(tmp_path_factory) -> Callable[[str], tuple[dict, dict[str, list[bytes]]]]:
    """``distributed(name)``: (summary, data payloads per key) of a recorded launch of that
    packaged scenario, launched on first use: each case pays only for its own scenario
    (under xdist, the cases may run in different workers)."""
    done: dict[str, tuple[dict, dict[str, list[bytes]]]] = {}

    def get(name: str) -> tuple[dict, dict[str, list[bytes]]]:
        if name not in done:
            done[name] = _launched(name, tmp_path_factory.mktemp("inproc") / f"{name}.mcap")
        return done[name]

    return get


def _launched(name: str, path: Path) -> tuple[dict, dict[str, list[bytes]]]:
    """A recorded launch of scenario ``name`` into ``path``, its own twin id and free port."""
    opts = LaunchOptions(
        twin_id=new_twin_id(f"inproc-{name}"),
        listen=[loopback_endpoint()],
        record=str(path),
        progress=False,
        start_timeout_s=300.0,
    )
    result = launch(_scenario(name), opts, Console(file=io.StringIO()))
    assert result.exit_code == 0, result.summary["outcome"]
    reader = FastReader(path)
    items = [(reader.channels[cid].topic, data) for cid, _, _, _, data in reader.messages()]
    return result.summary, _by_key(items)


@pytest.mark.parametrize("encode", [True, False], ids=["encoded", "handed-over"])
@pytest.mark.parametrize("name", scenario.packaged())
def test_inproc_payloads_equal_distributed_byte_for_byte(name: str, encode, distributed) -> None:
    """Every data key, every payload: equal to the recorded distributed run's, whether the
    services' messages go between them as bytes or as the objects put."""
    summary, recorded = distributed(name)
    tapped: list[tuple[str, bytes]] = []
    result = inproc.run(_scenario(name), tap=lambda s, p: tapped.append((s, p)), encode=encode)
    mine = _by_key(tapped)
    assert set(mine) == set(recorded)
    assert {"tether/state", "uav/state", "winch/command", "state/winch"} <= set(mine)
    for key in sorted(mine):
        assert len(mine[key]) == len(recorded[key]), key
        first_bad = next(
            (i for i, (a, b) in enumerate(zip(mine[key], recorded[key], strict=True)) if a != b),
            None,
        )
        assert first_bad is None, f"{key}: payload {first_bad} differs"
    assert len(mine["tether/state"]) == TICKS + 1
    # The summary figures come from the same health stats.
    for figure in ("tension_b_max_n", "time_fouled_s", "uav_energy_wh", "heave_max_m"):
        assert result.summary[figure] == summary[figure], figure
    assert result.summary["ticks"] == summary["ticks"] == TICKS


def test_local_bus_delivers_serialised_bytes_to_subscribers_in_order() -> None:
    """A put reaches every subscriber of its key (and only those) as the serialised bytes."""
    from twin.contract import msgs

    seen: list[tuple[str, bytes]] = []
    tapped: list[str] = []
    bus = inproc.LocalBus(lambda s, _p: tapped.append(s))
    bus.subscribe("winch/command", lambda s, p: seen.append((s, p)))
    cmd = msgs.WinchCommand(length_ref_m=3.0)
    bus.publisher("winch/command").put(cmd)
    bus.publisher("uav/state").put(msgs.UavState())
    assert seen == [("winch/command", cmd.SerializeToString())]
    assert tapped == ["winch/command", "uav/state"]
    with pytest.raises(TypeError):  # the key's type is enforced as on the bus
        bus.publisher("winch/command").put(msgs.UavState())


def test_local_bus_hands_over_the_message_itself_and_taps_its_bytes() -> None:
    """Without encoding a put reaches the subscribers as the object put (checked once for
    all readers), the tap as the bytes the encoding bus would have delivered; the key's type
    is still enforced."""
    from twin.contract import msgs

    seen: list[tuple[str, object]] = []
    tapped: list[tuple[str, bytes]] = []
    bus = inproc.LocalBus(lambda s, p: tapped.append((s, p)), encode=False)
    bus.subscribe("winch/command", lambda s, p: seen.append((s, p)))
    cmd = msgs.WinchCommand(length_ref_m=3.0)
    bus.publisher("winch/command").put(cmd)
    assert [s for s, _ in seen] == ["winch/command"] and seen[0][1].msg is cmd
    assert tapped == [("winch/command", cmd.SerializeToString(deterministic=True))]
    with pytest.raises(TypeError):
        bus.publisher("winch/command").put(msgs.UavState())


@pytest.mark.parametrize("seed", [1, 3])
def test_no_seed_gives_a_winch_command_the_winch_must_reject(seed: int) -> None:
    """The planner's rate feed-forward stays within the drum's speed (slow-winch, 0.3 m/s):
    seed 3's first inputs moved the reference 1.5 m in one tick, a 74 m/s feed-forward the
    winch rejected, which stalled the in-process run at tick 2."""
    from twin.contract import msgs

    sc = scenario.load("slow-winch").with_run(seed=seed, duration_s=10.0)
    rates: list[float] = []

    def tap(suffix: str, payload: bytes) -> None:
        if suffix == "winch/command":
            rates.append(msgs.WinchCommand.FromString(payload).rate_ff_mps)

    result = inproc.run(sc, tap)
    assert result.summary["ticks"] == 500 and len(rates) == 501
    assert max(abs(r) for r in rates) <= sc.winch.max_speed_mps
    assert result.summary["services"]["winch"]["rejected"] == 0


def test_a_stuck_run_names_the_step_that_failed_upstream(monkeypatch) -> None:
    """A mission that cannot go on says why: when the winch's step fails (here made to, as
    the drag solver did in a headwind before it could shoot from B), the uav starves, and
    the error names the winch's failure, not only the missing input."""
    from twin.services.winch import Winch

    def fail(self, tick, t_s, dt_s, inputs):
        raise ArithmeticError("tether drag did not converge (injected)")

    monkeypatch.setattr(Winch, "step", fail)
    sc = scenario.load("sea-state-4").with_run(duration_s=1.0)
    with pytest.raises(
        inproc.StepStuck,
        match=r"uav: inputs of tick 1 missing \(winch step 1: ArithmeticError: tether drag",
    ):
        inproc.run(sc)
