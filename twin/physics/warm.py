"""Load the models' compiled ticks (``twin.physics._kernels``) before a run's clock starts.

numba loads a compiled function at its first call: ~0.3 s of CPU for its runtime and the
cache of the first, 5-15 ms for each further one. In a service that would land in the first
ticks of a lockstep run, seconds of wall time on a busy machine, and its readers would say
``input-slow``; a service calls :func:`warm_up` before it declares its liveliness token, so
the supervisor's wait for the tokens covers it. Each model's public step on a throwaway
instance with default parameters: the same compiled signatures as a run's (plain floats
and float64 arrays), no state of a run touched.
"""

from __future__ import annotations

import numpy as np

from twin.physics import airframe as uav
from twin.physics import drum as winch
from twin.physics import reference, sea, tether
from twin.physics.wind import WindModel, WindParams


def warm_up() -> None:
    """Call every compiled kernel once (their machine code loaded or compiled)."""
    waves = sea.BoatHeave(sea.WaveField(sea.SeaParams(), 0))
    waves.heave(0.0, 0.0, 0.0)
    waves.heave_rate(0.0, 0.0, 0.0)
    sea.BoatDrift(sea.DriftParams(), 0).step(0.02)
    WindModel(WindParams(), 0).step(0.02, 50.0)
    air = tether.WindProfile((9.0, 0.5, 0.0), 50.8)  # Beaufort 5 toward the UAV: drag's
    line = tether.PlantTether(tether.TetherParams())
    line.solve((0.0, 0.0, 0.8), (23.0, 0.0, 50.8), 57.67, 0.0, True, air)
    model = uav.Uav(uav.UavParams())
    model.step(0.02, (0.0, 0.0, 50.0), (0.0, 0.0, 0.0), air.velocity, (0.0, 0.0, -20.0), 0.0)
    drum = winch.Winch(winch.WinchParams())
    for mode in winch.WinchMode:
        drum.step(0.02, 50.0, 0.0, 10.0, mode)
    xp, rows = np.linspace(0.0, 1.0, 3), np.zeros((2, 3))  # the planner's table lookup
    reference._interp_rows(0.5, xp, rows, np.ones(2), np.empty(2))
