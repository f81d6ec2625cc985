"""Checkpoints: a service's state as named floats (``state/<name>``), and back again.

Models say what their state is as a nested mapping of floats, bools, ints and float
sequences (``snapshot()``) and take it back (``restore()``); :func:`flatten` and
:func:`unflatten` turn that into the flat ``map<string, double>`` of a ``Checkpoint``
message and back. Integers must fit a double exactly (|n| < 2**53): random generator
states travel as 32-bit words (:func:`rng_state`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

_EXACT = 2**53
Tree = Mapping[str, "float | int | bool | Sequence[float] | Tree"]


def flatten(tree: Tree, prefix: str = "") -> dict[str, float]:
    """``{"a": {"b": 1}, "v": (1, 2)}`` -> ``{"a.b": 1.0, "v.0": 1.0, "v.1": 2.0}``."""
    out: dict[str, float] = {}
    for name, value in tree.items():
        if "." in name or name == "n" or name.isdigit():  # the encoding's own names
            raise ValueError(f"checkpoint names cannot hold '.', be 'n' or digits: {name!r}")
        path = prefix + name
        if isinstance(value, Mapping):
            out.update(flatten(value, path + "."))
        elif isinstance(value, Sequence | np.ndarray):
            out.update({f"{path}.{i}": _number(path, v) for i, v in enumerate(value)})
            out[f"{path}.n"] = float(len(value))
        else:
            out[path] = _number(path, value)
    return out


def _number(path: str, value: object) -> float:
    f = float(value)  # type: ignore[arg-type]
    if isinstance(value, int | np.integer) and abs(int(value)) >= _EXACT:
        raise ValueError(f"{path}: {value} does not fit a double exactly")
    return f


def unflatten(values: Mapping[str, float]) -> dict:
    """Inverse of :func:`flatten`; sequences come back as lists of floats."""
    tree: dict = {}
    for path, value in values.items():
        *parents, leaf = path.split(".")
        node = tree
        for p in parents:
            node = node.setdefault(p, {})
        node[leaf] = value
    return _lists(tree)


def _lists(node: dict) -> dict:
    for name, child in node.items():
        if isinstance(child, dict):
            if "n" in child and all(str(i) in child for i in range(int(child["n"]))):
                node[name] = [child[str(i)] for i in range(int(child["n"]))]
            else:
                _lists(child)
    return node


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


_WORD_BYTES = 6
"""Bytes per double in :func:`bytes_words`: 48-bit integers are exact in a double."""


def bytes_words(data: bytes) -> list[float]:
    """Opaque bytes (an engine's own serialised state) as doubles: the length, then the
    bytes six to a word, each word an integer below 2**48 (exact, never a NaN pattern)."""
    words = [float(len(data))]
    for i in range(0, len(data), _WORD_BYTES):
        words.append(float(int.from_bytes(data[i : i + _WORD_BYTES].ljust(_WORD_BYTES, b"\0"))))
    return words


def words_bytes(words: Sequence[float]) -> bytes:
    """Inverse of :func:`bytes_words`; ValueError if the words are not such an encoding."""
    if not words:
        raise ValueError("no words: not a bytes encoding")
    n = int(words[0])
    if words[0] != n or not 0 <= n <= _WORD_BYTES * (len(words) - 1) < n + _WORD_BYTES:
        raise ValueError(f"{len(words) - 1} words cannot hold {words[0]!r} bytes")
    out = bytearray()
    for w in words[1:]:
        if w != int(w) or not 0 <= w < 2 ** (8 * _WORD_BYTES):
            raise ValueError(f"{w!r} is not a {_WORD_BYTES}-byte word")
        out += int(w).to_bytes(_WORD_BYTES)
    return bytes(out[:n])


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
