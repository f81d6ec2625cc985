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
