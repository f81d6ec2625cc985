"""twin.physics._kernels: the compiled ticks' float functions give CPython's bits."""

from __future__ import annotations

import math

import numba.core.caching
import numpy as np
import pytest

from twin.physics._kernels import hypot, jit, remainder


@pytest.mark.parametrize("scale", [1e-320, 1e-310, 1e-300, 1e-5, 1.0, 50.0, 1e5, 1e300])
def test_hypot_is_cpythons_bit_for_bit(scale: float) -> None:
    # Subnormal, tiny, ordinary and huge vectors: every branch of CPython's vector_norm.
    vectors = (np.random.default_rng(0).normal(size=(5000, 3)) * scale).tolist()
    assert [hypot(x, y, z) for x, y, z in vectors] == [math.hypot(*v) for v in vectors]
    assert [hypot(x, y) for x, y, _ in vectors] == [math.hypot(x, y) for x, y, _ in vectors]


def test_hypot_of_the_special_values() -> None:
    assert hypot(math.inf, math.nan) == math.inf  # an infinity before a NaN, as CPython
    assert math.isnan(hypot(math.nan, 1.0, 2.0))
    assert math.copysign(1.0, hypot(-0.0, 0.0, -0.0)) == 1.0
    assert hypot(-3.0, 4.0) == 5.0


@pytest.mark.parametrize("y", [2 * math.pi, 1.0, -3.0, 1e-300])
def test_remainder_is_cpythons_bit_for_bit(y: float) -> None:
    xs = np.random.default_rng(1).uniform(-40.0, 40.0, 5000).tolist()
    xs += [0.0, -0.0, 0.5 * y, 1.5 * y, 2.5 * y, -2.5 * y, 3 * y, 1e300]  # halfway, signed zero
    got = [remainder(x, y) for x in xs]
    want = [math.remainder(x, y) for x in xs]
    assert [v.hex() for v in got] == [v.hex() for v in want]


def test_jit_compiles_in_memory_where_no_cache_is_writable(monkeypatch) -> None:
    monkeypatch.setattr(numba.core.caching.CacheImpl, "_locator_classes", [])

    def double(x):
        return 2.0 * x

    with pytest.raises(RuntimeError, match="no locator"):  # what numba's cache=True does
        numba.njit(cache=True)(double)
    assert jit(double)(1.5) == 3.0
