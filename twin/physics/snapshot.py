"""A model's state as a plain tree of floats (its attributes, its random generator), so a
service can checkpoint it (twin/contract/checkpoint.py flattens the tree into a message)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np


def rng_state(rng: np.random.Generator) -> list[float]:
    """A PCG64 generator's whole state as 32-bit words (exact in doubles)."""
    st = rng.bit_generator.state
    if st["bit_generator"] != "PCG64":
        raise ValueError(f"only PCG64 states are checkpointed, not {st['bit_generator']}")
    words = []
    for big in (st["state"]["state"], st["state"]["inc"]):
        words += [float((big >> (32 * i)) & 0xFFFFFFFF) for i in range(4)]
    return [*words, float(st["has_uint32"]), float(st["uinteger"])]


def set_rng_state(rng: np.random.Generator, words: Sequence[float]) -> None:
    """Put back a state from :func:`rng_state`."""
    w = [int(x) for x in words]
    if len(w) != 10:
        raise ValueError(f"a PCG64 state is 10 words, got {len(w)}")
    state, inc = (sum(x << (32 * i) for i, x in enumerate(w[j : j + 4])) for j in (0, 4))
    rng.bit_generator.state = {
        "bit_generator": "PCG64",
        "state": {"state": state, "inc": inc},
        "has_uint32": w[8],
        "uinteger": w[9],
    }


def attrs_snapshot(obj: object, names: Sequence[str]) -> dict:
    """Named attributes of a model: floats, or arrays/sequences as lists of floats."""
    out = {}
    for name in names:
        value = getattr(obj, name)
        if isinstance(value, np.ndarray | list | tuple):
            out[name] = np.asarray(value, dtype=float).ravel().tolist()
        elif value is None:
            raise ValueError(f"{type(obj).__name__}.{name} is None: nothing to checkpoint")
        else:
            out[name] = float(value)
    return out


def restore_attrs(obj: object, names: Sequence[str], snap: Mapping) -> None:
    """Put back :func:`attrs_snapshot`: each attribute keeps its kind (array, tuple, float)."""
    for name in names:
        old, new = getattr(obj, name), snap[name]
        if isinstance(old, np.ndarray):
            value = np.asarray(new, dtype=float).reshape(old.shape)
        elif isinstance(old, list | tuple):
            if len(new) != len(old):
                raise ValueError(f"{type(obj).__name__}.{name}: {len(new)} values, not {len(old)}")
            value = type(old)(float(v) for v in new)
        else:
            value = float(new)
        setattr(obj, name, value)
