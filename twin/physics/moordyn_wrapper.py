"""MoorDyn-C 2.7's Python wrapper (the ``moordyn`` package) as the dynamic tether calls it:
its C stdout silenced (:func:`quiet`), the references to None its setters drop given back
(:func:`call`), and where its serialised state holds each node (:func:`state_words`).

MoorDyn 2.7.2's setters (``SetLineUnstretchedLength``, ``...Vel``, ``Deserialize``,
``SetDt``; ``ExternalWaveKinSet`` was measured not to) return None without taking a
reference, and on Python 3.11 the interpreter aborts ("none_dealloc") once None's count runs
out (~9,000 calls in a test process, two per tick in the plant). Each call goes through
:func:`call`, which gives None back the references a setter was measured to drop (once per
process, :func:`none_losses`; zero where None is immortal or the wrapper is fixed).
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
from collections.abc import Iterator

import numpy as np


@contextlib.contextmanager
def quiet() -> Iterator[None]:
    """File descriptor 1 to /dev/null for the duration (C++ output bypasses sys.stdout)."""
    sys.stdout.flush()
    saved = os.dup(1)
    with open(os.devnull, "wb") as null:
        os.dup2(null.fileno(), 1)
        try:
            yield
        finally:
            os.dup2(saved, 1)
            os.close(saved)


_LOSSES: dict[str, int] = {}
_incref = ctypes.pythonapi.Py_IncRef
_incref.argtypes = [ctypes.py_object]
_incref.restype = None


def none_losses(name: str, probe) -> int:
    """References to None one call of setter ``name`` drops, measured once per process by
    calling ``probe()`` (a state-neutral call of it) 64 times."""
    if name not in _LOSSES:
        calls = 64
        before = sys.getrefcount(None)
        for _ in range(calls):
            probe()
        lost = before - sys.getrefcount(None)
        for _ in range(max(lost, 0)):
            _incref(None)  # give back what the probe took
        _LOSSES[name] = max(0, round(lost / calls))
    return _LOSSES[name]


def call(name: str, fn, *args):
    """``fn(*args)``, then the references to None it dropped (see :func:`none_losses`)."""
    result = fn(*args)
    for _ in range(_LOSSES[name]):
        _incref(None)
    return result


def state_words(words: np.ndarray, nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Where MoorDyn's serialised state (``words``, uint64) holds each node (``nodes``, their
    positions now, each unique): the first word of its position's first copy (a free node's
    row [r, v] in the integrator's state), and (node, word) for every copy of its position."""
    bits = np.ascontiguousarray(nodes, dtype="<f8").view("<u8")
    rows, copies = [], []
    for k, (x, y, z) in enumerate(bits):
        at = np.nonzero((words[:-2] == x) & (words[1:-1] == y) & (words[2:] == z))[0]
        if not len(at):
            raise RuntimeError("a node's position is not in MoorDyn's serialised state")
        rows.append(at[0])
        copies.extend((k, i) for i in at)
    return np.array(rows), np.array(copies)
