"""The tether force as the simulated UAV feels it: band-limited for the explicit coupling.

The twin's services step in lockstep on each other's outputs of the previous tick, so the
UAV's position reaches the dynamic tether plant a tick late and the line's pull comes back a
tick after that: about two ticks (40 ms at 50 Hz) around the loop. The UAV (7.5 kg) on the
line's axial stiffness (EA / L ~ 3.5 kN/m) and the line's first elastic modes (3–8 Hz, ~2 %
damped) cannot be exchanged stably with that delay: measured in the twin, the run locks
into a 6–7 Hz oscillation carrying 94 % of T_B's variance (docs/analysis.md). Passing the
force through a second-order Butterworth low-pass before the UAV integrates it removes the
loop's gain there; the line's own dynamics, and the tensions it reports, are untouched.
Pure, one sample per tick, SI, world frame.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

Vec = tuple[float, float, float]


def check_cutoff(cutoff_hz: float, dt_s: float, name: str = "cutoff_hz") -> None:
    """ValueError naming ``name`` unless 0 < cutoff_hz < 0.9 x the Nyquist frequency of a
    tick of ``dt_s`` (s) (0.45 x the tick rate)."""
    if not (math.isfinite(dt_s) and dt_s > 0.0):
        raise ValueError(f"dt_s={dt_s!r} must be finite and > 0")
    nyquist = 0.5 / dt_s
    if not (math.isfinite(cutoff_hz) and 0.0 < cutoff_hz < 0.9 * nyquist):
        raise ValueError(
            f"{name}={cutoff_hz!r} must be in (0, {0.9 * nyquist:g}) Hz: below 0.9 x the tick "
            f"rate's Nyquist frequency {nyquist:g} Hz"
        )


class ForceLowPass:
    """Second-order Butterworth low-pass of a 3-vector force (N) sampled every ``dt_s``.

    Discretised by the bilinear transform (unit gain at DC, so a steady pull passes exactly).
    It starts settled on the first force it is given: no start-up transient.
    """

    def __init__(self, cutoff_hz: float, dt_s: float) -> None:
        check_cutoff(cutoff_hz, dt_s)
        import scipy.signal  # here: loading a scenario (which checks the cutoff) needs none

        b, a = scipy.signal.butter(2, cutoff_hz, fs=1.0 / dt_s)
        self._b, self._a = b.tolist(), a.tolist()
        self._settled = scipy.signal.lfilter_zi(b, a)  # the state per unit of a steady input
        self._state: np.ndarray | None = None  # (2, 3): the transposed direct form's delays

    def __call__(self, force_n) -> Vec:
        """The filtered force for this tick's ``force_n`` (3 finite values, N)."""
        x = np.asarray(force_n, dtype=float)
        if x.shape != (3,) or not np.isfinite(x).all():
            raise ValueError(f"force_n must be 3 finite values, got {force_n!r}")
        if self._state is None:
            self._state = np.outer(self._settled, x)
        (b0, b1, b2), (_, a1, a2) = self._b, self._a
        z = self._state
        y = b0 * x + z[0]
        z[0] = b1 * x - a1 * y + z[1]
        z[1] = b2 * x - a2 * y
        return (float(y[0]), float(y[1]), float(y[2]))

    def snapshot(self) -> dict:
        """The filter's state (empty before the first force), for a checkpoint."""
        return {"state": [] if self._state is None else self._state.ravel().tolist()}

    def restore(self, snap: Mapping) -> None:
        """Carry on exactly from a :meth:`snapshot` of a filter with the same cutoff and tick."""
        try:
            z = np.asarray(snap["state"], dtype=float)
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"not a ForceLowPass snapshot: {exc}") from exc
        if z.size == 0:
            self._state = None
            return
        if z.shape != (6,) or not np.isfinite(z).all():
            raise ValueError(f"not a ForceLowPass state: {snap['state']!r}")
        self._state = z.reshape(2, 3).copy()
