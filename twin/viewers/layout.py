"""The Rerun layout (blueprint) of ``twin replay`` and ``twin viewer``: the 3-D views, their
cameras, the plot tabs and the events log, over the entities of :mod:`twin.viewers.scene`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from twin.viewers.scene import TIMELINE, Columns

CLOSE_UP_M = 10.0
"""Size of the close-up 3-D view around the winch point (m)."""
CLEARANCE_RANGE_M = (-0.5, 2.0)
"""Fixed y range of the clearance plot (m): a constant 0.8 m must not auto-scale to noise."""
POWER_PLOTS = ("plots/voltage", "plots/conductor")
"""The power line's own plots (``power/state``, in a tab of their own when a run has it); its
supply and loss join the power plot."""


def _eyes(cols: Columns | None) -> tuple[Any, Any]:
    """Cameras of the whole scene (from the side, -y) and of the close-up on the winch point.

    Without columns (a live viewer before its first data): the world frame's origin is
    below the winch point's mean position, so the close-up looks there.
    """
    import rerun.blueprint as rrb

    a = np.array([0.0, 0.0, 0.8])
    whole = None
    if cols is not None and cols.usv and len(cols.usv["t"]):
        a = cols.usv["a"].mean(axis=0)
        if cols.uav and len(cols.uav["t"]):
            b = cols.uav["b"].mean(axis=0)
            mid, span = (a + b) / 2, max(float(np.linalg.norm(b - a)), 5.0)
            whole = rrb.EyeControls3D(
                position=mid + np.array([-0.2 * span, -1.5 * span, 0.1 * span]),
                look_target=mid,
                eye_up=[0.0, 0.0, 1.0],
            )
    d = CLOSE_UP_M
    close = rrb.EyeControls3D(
        position=a + np.array([-0.25 * d, -0.9 * d, 0.3 * d]),
        look_target=a + np.array([0.15 * d, 0.0, 0.0]),
        eye_up=[0.0, 0.0, 1.0],
    )
    return whole, close


def _plot(origin: str, name: str, **kw: Any) -> Any:
    import rerun.blueprint as rrb

    legend = rrb.PlotLegend(corner="LeftTop", visible=True)
    return rrb.TimeSeriesView(origin=origin, name=name, plot_legend=legend, **kw)


def blueprint(cols: Columns | None = None, live: bool = False) -> Any:
    """The layout of replay and live viewer: the 3-D scene and a close-up of the winch point
    on the left; on the right three tabs of two plots each (units in every title and name;
    a fourth, the power line's voltage and conductor temperature, when ``cols`` has
    ``power/state``), and a short events log below them. A replay opens paused at the
    start of ``sim_time`` (a blueprint cannot place the time cursor); ``live`` follows the
    newest data.

    With ``cols`` the whole-scene camera looks at the tether from the side (-y).
    """
    import rerun.blueprint as rrb

    whole, close = _eyes(cols)
    clearance = rrb.ScalarAxis(range=CLEARANCE_RANGE_M, zoom_lock=False)
    tabs = rrb.Tabs(
        rrb.Vertical(
            _plot("plots/tension", "tension at A, B and least vs planned (N)"),
            _plot("plots/length", "tether length vs reference (m)"),
            name="tether",
        ),
        rrb.Vertical(
            _plot("plots/clearance", "lowest point above the sea (m)", axis_y=clearance),
            _plot("plots/heave", "heave vs tolerance at fixed length (m)"),
            name="sea",
        ),
        rrb.Vertical(
            _plot("plots/wind", "wind speed (m/s)"),
            _plot("plots/power", "power (W)"),
            name="wind, power",
        ),
        *(
            [
                rrb.Vertical(
                    _plot(POWER_PLOTS[0], "power line: voltage (V)"),
                    _plot(POWER_PLOTS[1], "power line: conductor temperature (C)"),
                    name="power line",
                )
            ]
            if cols is not None and cols.power
            else []
        ),
        active_tab=0,
    )
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial3DView(origin="world", name="tether, boat and UAV", eye_controls=whole),
                rrb.Spatial3DView(
                    origin="world", name=f"winch point, {CLOSE_UP_M:.0f} m", eye_controls=close
                ),
                row_shares=[3, 2],
            ),
            rrb.Vertical(tabs, rrb.TextLogView(origin="events", name="events"), row_shares=[4, 1]),
            column_shares=[11, 9],
        ),
        rrb.TimePanel(
            timeline=TIMELINE, state="collapsed", play_state="following" if live else "paused"
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
    )
