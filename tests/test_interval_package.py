"""The public face of ``stlc.numerics.interval``: what its ``__init__`` exports, and the rounding
helpers' guarantees stated on :mod:`stlc.numerics.interval.rounding`.

The interval results themselves are tested in tests/test_interval.py (against mpmath).
"""

from __future__ import annotations

import importlib
import math

import numpy as np
import pytest

from stlc.numerics import interval as iv
from stlc.numerics.interval import rounding

SUBMODULES = ("rounding", "arith", "program", "branch_bound", "matrix")


def test_all_names_exist_and_cover_the_submodules():
    """Every name of ``__all__`` is importable, and every submodule's ``__all__`` is re-exported."""
    missing = [n for n in iv.__all__ if not hasattr(iv, n)]
    assert not missing
    for sub in SUBMODULES:
        mod = importlib.import_module(f"stlc.numerics.interval.{sub}")
        not_exported = [n for n in mod.__all__ if n not in iv.__all__]
        assert not not_exported, f"{sub}: {not_exported}"
        for n in mod.__all__:
            assert getattr(iv, n) is getattr(mod, n)


def test_old_private_names_are_the_public_functions():
    """stlc/certify still calls iv._up, iv._dn, iv._sum_up; they must be the documented helpers."""
    assert iv._up is iv.round_up
    assert iv._dn is iv.round_down
    assert iv._up_k is iv.round_up_ulps
    assert iv._dn_k is iv.round_down_ulps
    assert iv._sum_up is iv.sum_up


_SPECIALS = np.array([0.0, -0.0, 5e-324, -5e-324, 2.2250738585072014e-308, 1.0, -1.0,
                      1.0 - 2.0 ** -53, 2.0 ** 1023, -2.0 ** 1023, 1.7976931348623157e308,
                      -1.7976931348623157e308, np.inf, -np.inf, math.pi, 1e-310])


def test_round_up_and_down_are_at_least_one_ulp_and_at_most_two():
    """round_up(x) ≥ nextafter(x, +∞) and ≤ two floats above x (the docstring's claim)."""
    rng = np.random.default_rng(3)
    x = np.concatenate([_SPECIALS, rng.normal(size=2000) * 10.0 ** rng.integers(-300, 300, 2000)])
    up, dn = iv.round_up(x), iv.round_down(x)
    with np.errstate(over="ignore"):  # nextafter(±max) overflows to ±inf, as intended
        nx_up, nx_dn = np.nextafter(x, np.inf), np.nextafter(x, -np.inf)
    assert np.all(up >= nx_up) and np.all(dn <= nx_dn)
    assert np.all(up <= np.nextafter(nx_up, np.inf)) and np.all(dn >= np.nextafter(nx_dn, -np.inf))
    assert np.isnan(iv.round_up(np.array([np.nan]))).all()


def test_round_ulps_moves_exactly_k_floats():
    x = np.array([0.0, 1.0, -3.5, 1e-320, 1e300])
    y = x.copy()
    for _ in range(rounding.LIBM_ULPS):
        y = np.nextafter(y, np.inf)
    assert np.array_equal(iv.round_up_ulps(x), y)
    assert np.array_equal(iv.round_down_ulps(-x), -y)
    assert np.array_equal(iv.round_up_ulps(x, 1), np.nextafter(x, np.inf))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_sum_up_bounds_the_exact_sum(seed):
    """The exact sum of the floats (computed in rationals) never exceeds sum_up."""
    from fractions import Fraction

    rng = np.random.default_rng(seed)
    x = rng.normal(size=(20, 37)) * 10.0 ** rng.integers(-5, 5, size=(20, 37))
    s = iv.sum_up(x, -1)
    for row, bound in zip(x, s):
        exact = sum(Fraction(float(v)) for v in row)
        assert Fraction(float(bound)) >= exact
    # along another axis, and a float sum that rounds down is caught: 1 + 2^-53 rounds to 1
    col = np.array([[1.0], [2.0 ** -53], [2.0 ** -53]])
    assert float(iv.sum_up(col, 0)[0]) > 1.0
    assert float(np.sum(col)) == 1.0
