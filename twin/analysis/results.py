"""What :func:`twin.analysis.analyse` returns: one frozen :class:`Analysis` for the report,
the figures and the claims (their own module, so that ``fits`` and ``pipeline`` import it
without importing each other)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from twin.analysis.sweep import GridResult, Optima


@dataclass(frozen=True)
class Analysis:
    """Everything the report and the figures need; ``summary`` is the JSON-able part."""

    dx: np.ndarray
    dy: np.ndarray
    continuous: Optima
    grid: GridResult
    heave: dict[str, tuple[np.ndarray, np.ndarray]]
    section_dx: np.ndarray
    section: Optima
    section_heave: dict[str, tuple[np.ndarray, np.ndarray]]
    fits: dict[str, tuple[float, ...]]
    summary: dict[str, Any]


Report = Callable[[str, float], None]
"""Progress callback: (what is running, fraction of the whole run done)."""
