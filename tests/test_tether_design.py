"""The tether designer's answers wired into the twin (issue 26).

Truths: fatpack's rainflow (``fatigue.rainflow``, tested on ASTM E1049) fed the same
histories as the incremental counter; the snap counter of both ends against each end's record
alone (``snap.find_snaps``, tested on hand-placed snaps); Ohm's law and I^2 R by hand;
the identity supply = UAV + converter loss + line loss; the momentum power the thrust limit
inverts. The twin itself in real processes on loopback (``twin launch``), its MCAP file read
back.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from tests.support.bus import new_twin_id
from tests.support.cli import run_twin
from twin import recording
from twin.bus.endpoints import loopback_endpoint
from twin.contract import msgs, scenario
from twin.physics import fatigue, power, snap
from twin.physics.airframe import UavParams, induced_power_w
from twin.physics.line_loads import RainflowCounter
from twin.physics.power_line import PowerLine, PowerParams, thrust_limit_n
from twin.physics.snap import SnapCounter
from twin.viewers import rrd as replay
from twin.viewers import scene as rerun_scene
from twin.viewers.layout import blueprint

POWER_ENTITIES = (
    "/plots/power/supply",
    "/plots/power/line_loss",
    "/plots/voltage/uav",
    "/plots/voltage/supply",
    "/plots/conductor/temperature",
)
"""The Rerun plots of power/state (twin/viewers/scene.py)."""

CURVE = fatigue.TNCurve(100.0, 1.0e6, 4.0)


@pytest.mark.parametrize("quantum", [0.0, 20.0])
def test_the_rainflow_counter_is_the_batch_count_at_every_point(quantum: float) -> None:
    """Miner's sum of the incremental count equals the batch one on every prefix, through a
    checkpoint mid-way (plateaus and ties included when the history is quantised)."""
    rng = np.random.default_rng(7)
    for _ in range(40):
        x = rng.normal(size=int(rng.integers(1, 400))) * 50.0 + 200.0
        if quantum:
            x = np.round(x / quantum) * quantum
        c = RainflowCounter(CURVE)
        for i, v in enumerate(x.tolist()):
            c.add(v)
            if i == x.size // 2:
                again = RainflowCounter(CURVE)
                again.restore(c.snapshot())
                c = again
            want = fatigue.miner_damage(fatigue.rainflow(x[: i + 1]), CURVE)
            assert c.damage() == pytest.approx(want, rel=1e-11, abs=1e-300)


def test_the_rainflow_counter_gives_the_astm_example() -> None:
    c = RainflowCounter(fatigue.TNCurve(1.0, 1.0, 1.0))  # damage = sum n_i dT_i
    for v in (-2.0, 1.0, -3.0, 5.0, -1.0, 3.0, -4.0, 4.0, -2.0):
        c.add(v)
    # ASTM E1049-85 5.4.4: 3 x 0.5 + 4 x 1.5 + 6 x 0.5 + 8 x 1 + 9 x 0.5
    assert c.damage() == pytest.approx(1.5 + 6.0 + 3.0 + 8.0 + 4.5, rel=1e-14)


def test_the_snap_counter_is_find_snaps_at_both_ends() -> None:
    """One event per take-up where either end's peak exceeds k x that end's mean."""
    rng = np.random.default_rng(3)
    for trial in range(60):
        n = int(rng.integers(2, 400))
        t = np.cumsum(rng.uniform(0.01, 0.05, n))
        s = np.repeat(rng.random(n // 5 + 1) < 0.3, 5)[:n] if trial % 2 else rng.random(n) < 0.2
        a, b = np.abs(rng.normal(size=n)) * 100.0, np.abs(rng.normal(size=n)) * 80.0
        c = SnapCounter()
        for i in range(n):
            c.add(float(t[i]), float(a[i]), float(b[i]), bool(s[i]))
            if i == n // 3:
                again = SnapCounter()
                again.restore(c.snapshot())
                c = again
        ra, rb = snap.find_snaps(t, a, s), snap.find_snaps(t, b, s)
        want = sorted({e.t_taut_s for e in (*ra.events, *rb.events)})
        assert [e.t_taut_s for e in c.report()] == want
        worst = max((e.amplification for e in (*ra.events, *rb.events)), default=0.0)
        assert max((e.amplification for e in c.report()), default=0.0) == pytest.approx(worst)


def test_the_line_by_hand_and_its_energy_books() -> None:
    """AWG 22 copper pair, 60 m at 20 C: R = 60 x 2 x R'; I from P_in = (V_s - I R) I."""
    p = PowerParams(enabled=True, ambient_c=20.0, supply_v=400.0, v_min_v=250.0)
    line = PowerLine(p, capacity_m=80.0)
    r = 60.0 * line.loop_r20_ohm_per_m
    assert line.loop_r20_ohm_per_m == pytest.approx(2.0 / 58.0e6 / power.conductor(22).area_m2)
    tick = line.step(1000.0, 60.0, 0.02)
    p_in = 1000.0 / 0.95
    i = (400.0 - math.sqrt(400.0**2 - 4.0 * r * p_in)) / (2.0 * r)
    assert tick.current_a == pytest.approx(i, rel=1e-12)
    assert tick.v_uav_v == pytest.approx(400.0 - i * r, rel=1e-12)
    assert tick.loss_w == pytest.approx(i * i * r, rel=1e-12)
    assert not tick.brownout and tick.fraction == 1.0
    rng = np.random.default_rng(1)
    for _ in range(30000):
        line.step(float(rng.uniform(0.0, 6000.0)), float(rng.uniform(10.0, 80.0)), 0.02)
    parts = line.delivered_j + line.converter_loss_j + line.line_loss_j
    assert abs(line.supply_j - parts) <= 1e-9 * line.supply_j
    assert line.time_brownout_s > 0.0  # beyond eta 250 V x 150 V / 8.5 ohm = 4.2 kW: brownouts
    assert line.temp_max_c > 20.0 and line.rise_k > 0.0


def test_the_thrust_limit_inverts_the_rotor_power() -> None:
    u = UavParams()
    for thrust in (5.0, 40.0, 73.6, 150.0):
        assert thrust_limit_n(induced_power_w(thrust, u), u) == pytest.approx(thrust, rel=1e-12)
    # An ideal rotor: thrust goes as the rotor power to the 2/3.
    rotor = induced_power_w(100.0, u) - u.avionics_power_w
    half = thrust_limit_n(0.5 * rotor + u.avionics_power_w, u)
    assert half == pytest.approx(100.0 * 0.5 ** (2.0 / 3.0), rel=1e-12)
    assert thrust_limit_n(0.0, u) == 1e-3


def test_the_scenario_tables() -> None:
    sc = scenario.load("tether-design")
    build = sc.tether_power.build()
    assert (
        sc.tether.lam_kg_m == build.mass_kg_per_m and sc.tether.diameter_m == build.outer_diameter_m
    )
    heavier = sc.with_overrides(["tether.power.gauge_awg=18"])
    assert heavier.tether.lam_kg_m > 1.5 * sc.tether.lam_kg_m
    assert scenario.loads(sc.resolved_text()).resolved_digest == sc.resolved_digest
    with pytest.raises(scenario.ScenarioError, match="lam_kg_m: given, and also derived"):
        scenario.loads("[tether]\nlam_kg_m = 0.05\n[tether.power]\nlambda_from_build = true\n")
    with pytest.raises(scenario.ScenarioError, match=r"needs tether\.breaking_strength_n"):
        scenario.loads("[tether.fatigue]\nenabled = true\n")
    with pytest.raises(scenario.ScenarioError, match="v_min_v"):
        scenario.loads("[tether.power]\nsupply_v = 200.0\n")
    # At their defaults the sub-tables are in no resolved file: earlier digests stand.
    plain = scenario.load("sea-state-4")
    assert "power = {" not in plain.resolved_text() and not plain.tether_power.enabled


def _launch(tmp_path, name: str, *sets: str, duration: float = 6.0) -> tuple[dict, dict]:
    """A recorded ``twin launch`` of ``name`` with ``--set`` items: its summary and its data
    messages per key, decoded."""
    out, summary = tmp_path / f"{name}.mcap", tmp_path / f"{name}.json"
    args = [a for s in sets for a in ("--set", s)]
    run_twin(
        "launch", "--scenario", name, "--duration", str(duration), "--twin-id", new_twin_id(),
        "--listen", loopback_endpoint(), "--no-progress", "--record", str(out),
        "--summary-json", str(summary), *args,
    )  # fmt: skip
    by_key: dict[str, list] = {}
    for topic, _t, data in recording.iter_payloads([out], time_order=False):
        cls = msgs.KEYS.get(topic)
        if cls is not None:
            by_key.setdefault(topic, []).append(cls.FromString(data))
    return json.loads(summary.read_text()), by_key


def _replayed(tmp_path, name: str, by_key: dict) -> tuple[dict[str, list[float]], list[str]]:
    """``twin replay``'s .rrd of a _launch's recording, read back: each plot's values in
    tick order; and the names of the replay blueprint's tabs."""
    import rerun.blueprint as rrb
    from rerun.chunk import RrdReader

    rrd = tmp_path / f"{name}.rrd"
    replay.convert(tmp_path / f"{name}.mcap", save=rrd)
    values: dict[str, list[tuple[int, float]]] = {}
    for chunk in RrdReader(rrd).stream():
        if chunk.is_static or not chunk.entity_path.startswith("/plots/"):
            continue
        batch = chunk.to_record_batch()  # (not to_pydict: sim_time's ns are no timedelta)
        ticks, scalars = batch.column("tick").to_pylist(), batch.column("Scalars:scalars")
        for tick, v in zip(ticks, scalars.to_pylist(), strict=True):
            values.setdefault(chunk.entity_path, []).append((tick, float(v[0])))
    tabs: list[str] = []

    def walk(node: object) -> None:
        if isinstance(node, rrb.Tabs):
            tabs.extend(str(c.name) for c in node.contents)
        if isinstance(node, rrb.Container):
            for child in node.contents:
                walk(child)

    walk(blueprint(rerun_scene.columns_of(by_key)).root_container)
    return {k: [v for _, v in sorted(pairs)] for k, pairs in values.items()}, tabs


def test_a_launch_with_a_brownout(tmp_path) -> None:
    """AWG 26 at 300 V cannot carry the UAV's ~1 kW (eta 250 V x 50 V / 15 ohm = 0.76 kW):
    the UAV browns out, its thrust limited; power/state says so every tick, its energies add
    up, and the summary's figures are the recorded ones."""
    summary, by_key = _launch(
        tmp_path, "tether-design", "tether.power.gauge_awg=26", "tether.power.supply_v=300"
    )
    states = sorted(by_key["power/state"], key=lambda m: m.header.tick)
    assert len(states) == summary["ticks"] + 1  # the initial step's too
    dt = 1.0 / 50.0
    brown = sum(dt for m in states if m.brownout)
    assert brown > 1.0 and summary["brownout_s"] == pytest.approx(brown, abs=1e-9)
    assert summary["events"].get("power-brownout", 0) >= 1
    last = states[-1]
    parts = last.uav_energy_j + last.converter_loss_j + last.line_loss_j
    assert abs(last.supply_energy_j - parts) <= 1e-9 * last.supply_energy_j
    assert summary["supply_wh"] == pytest.approx(last.supply_energy_j / 3600.0, rel=1e-12)
    # In a brownout the converter sits at its least input voltage, and takes what it can.
    for m in states:
        assert m.v_uav_v >= 250.0 - 1e-6
        if m.brownout:
            assert m.fraction < 1.0 and m.wanted_w > m.p_delivered_w
    assert summary["min_v_uav_v"] == pytest.approx(min(m.v_uav_v for m in states[1:]))
    # The UAV never draws more than the line delivers.
    assert all(m.demand_w <= m.p_delivered_w * (1.0 + 1e-9) + 1e-9 for m in states)
    # The summary's design figures are there: safety factors from the peak tensions.
    assert summary["safety_factor_b"] == pytest.approx(1500.0 / summary["tension_b_max_n"])
    assert summary["fatigue_damage_per_hour_b"] > 0.0 and summary["fatigue_life_h_b"] > 0.0
    assert summary["lam_kg_m"] == pytest.approx(
        PowerParams(gauge_awg=26).build().mass_kg_per_m, rel=1e-12
    )
    # twin replay plots power/state, every tick, the recorded values.
    plots, tabs = _replayed(tmp_path, "tether-design", by_key)
    recorded = {
        "/plots/power/supply": [m.p_supply_w for m in states],
        "/plots/power/line_loss": [m.line_loss_w for m in states],
        "/plots/voltage/uav": [m.v_uav_v for m in states],
        "/plots/voltage/supply": [m.supply_v for m in states],
        "/plots/conductor/temperature": [m.conductor_temp_c for m in states],
    }
    assert set(recorded) == set(POWER_ENTITIES)
    for entity, want in recorded.items():
        assert plots.get(entity) == want, entity
    assert min(plots["/plots/voltage/uav"]) == pytest.approx(250.0)  # the brownout shows
    assert tabs[-1] == "power line" and len(tabs) == 4


def test_a_launch_without_the_power_model_has_none_of_it(tmp_path) -> None:
    summary, by_key = _launch(tmp_path, "calm", duration=3.0)
    assert "power/state" not in by_key and "uav/state" in by_key
    plots, tabs = _replayed(tmp_path, "calm", by_key)
    assert "/plots/power/uav" in plots and not set(POWER_ENTITIES) & set(plots)
    assert "power line" not in tabs and len(tabs) == 3
    for key in ("min_v_uav_v", "brownout_s", "supply_wh", "safety_factor_a", "fatigue_life_h_a"):
        assert summary[key] is None, key
    assert summary["snap_count"] == 0
