"""A disk cache of computed arrays: what is deterministic and costly at start-up is computed once
per machine, not once per process.

The planner's reference table takes ~2.5 s of CPU to build (thousands of nested root solves);
a twin starts a planner at every launch and every restart. The cache key covers the inputs and
the source of the code that computes them, so a change to either computes anew. Entries are
plain ``.npz`` files under ``$TETHERTWIN_CACHE_DIR``, else ``$XDG_CACHE_HOME/tethertwin``, else
``~/.cache/tethertwin``; an unwritable or damaged cache only costs the computation.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
import zipfile
from collections.abc import Callable, Iterable
from pathlib import Path
from types import ModuleType

import numpy as np

Arrays = dict[str, np.ndarray]


def cache_dir() -> Path:
    """Where the cache lives (not created here)."""
    explicit = os.environ.get("TETHERTWIN_CACHE_DIR")
    if explicit:
        return Path(explicit)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(Path.home(), ".cache")
    return Path(base) / "tethertwin"


def cache_key(inputs: object, code: Iterable[ModuleType]) -> str:
    """Hex digest of ``repr(inputs)`` and the source files of the modules in ``code``."""
    h = hashlib.sha256(repr(inputs).encode())
    for module in code:
        h.update(Path(module.__file__ or "").read_bytes())
    return h.hexdigest()[:32]


def _load(path: Path) -> Arrays | None:
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    # Missing, damaged or truncated: compute anew.
    except (OSError, ValueError, EOFError, zipfile.BadZipFile):
        return None


def _store(path: Path, arrays: Arrays) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
        with os.fdopen(fd, "wb") as f:
            np.savez(f, **arrays)
        os.replace(tmp, path)  # atomic: a concurrent reader sees the old file or the new one
    except OSError:
        pass  # a read-only home or a full disk: the cache is an optimisation only


def cached_arrays(name: str, key: str, compute: Callable[[], Arrays]) -> Arrays:
    """``compute()``, or what it returned before for the same ``key`` (bit for bit)."""
    path = cache_dir() / f"{name}-{key}.npz"
    hit = _load(path)
    if hit is not None:
        return hit
    arrays = {k: np.asarray(v, dtype=float) for k, v in compute().items()}
    _store(path, arrays)
    return arrays
