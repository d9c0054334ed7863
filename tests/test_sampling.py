"""Seeded rejection sampling (stlc.validate.sampling): inside the set, reproducible, chunk-free."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from reference import draws_ref
from stlc.errors import UsageError
from stlc.numerics.disturbances import draw_key
from stlc.validate.sampling import SAMPLE_TAG, sample_set


def disk(r, c=(0.0, 0.0)):
    return lambda X: (X[:, 0] - c[0]) ** 2 + (X[:, 1] - c[1]) ** 2 <= r * r


def reference_sample(lo, hi, n, member, seed, start=0):
    """Obviously-correct reference: candidate j of sample i is numpy's Philox stream (i, j), one
    candidate at a time (tests/reference/draws_ref.py)."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    key = draw_key(seed, SAMPLE_TAG)
    out = []
    for i in range(start, start + n):
        j = 0
        while True:
            u = draws_ref.uniforms(key, i, j, lo.size)[None, :]
            c = np.minimum(np.maximum(lo + u * (hi - lo), lo), hi)
            if np.all((c >= lo) & (c <= hi)) and (member is None or member(c)[0]):
                out.append(c[0])
                break
            j += 1
    return np.array(out)


@settings(deadline=None, max_examples=25)
@given(seed=st.integers(0, 2**32), r=st.floats(0.05, 1.5), n=st.integers(1, 60))
def test_never_outside_and_matches_reference(seed, r, n):
    lo, hi = (-1.0, -1.0), (1.0, 1.0)
    X = sample_set((lo, hi), n, member=disk(r), seed=seed)
    assert X.shape == (n, 2)
    assert disk(r)(X).all()
    assert np.all(X >= -1.0) and np.all(X <= 1.0)
    np.testing.assert_array_equal(X, reference_sample(lo, hi, n, disk(r), seed))


def test_chunking_independent():
    box = (np.array([-1.0, -2.0, 0.0]), np.array([1.0, 2.0, 0.5]))
    member = lambda X: X[:, 0] + X[:, 1] >= 0  # noqa: E731
    whole = sample_set(box, 100, member=member, seed=7)
    parts = np.vstack([sample_set(box, m, member=member, seed=7, start=s)
                       for s, m in ((0, 1), (1, 6), (7, 93))])
    np.testing.assert_array_equal(whole, parts)
    assert not np.array_equal(whole, sample_set(box, 100, member=member, seed=8))


def test_plain_box_is_uniform_and_in_box():
    X = sample_set((np.zeros(2), np.array([1.0, 4.0])), 4000, seed=1)
    assert X.min() >= 0.0 and X[:, 0].max() <= 1.0 and X[:, 1].max() <= 4.0
    assert abs(X[:, 0].mean() - 0.5) < 0.02 and abs(X[:, 1].mean() - 2.0) < 0.08


def test_degenerate_box_coordinate():
    X = sample_set((np.array([0.5, -1.0]), np.array([0.5, 1.0])), 10, seed=0)
    assert np.all(X[:, 0] == 0.5)


def test_tiny_set_errors_with_volume_fraction():
    with pytest.raises(UsageError) as e:
        sample_set((np.array([-1.0, -1.0]), np.array([1.0, 1.0])), 1000, member=disk(0.001), seed=0,
                   what="the certified set")
    msg = str(e.value)
    assert "the certified set is too small to sample" in msg and "volume fraction" in msg
    # small but sampleable with a larger budget: p ≈ π·0.02² / 4 ≈ 3e-4 is estimated and reported
    with pytest.raises(UsageError, match=r"about 0\.00"):
        sample_set((np.array([-1.0, -1.0]), np.array([1.0, 1.0])), 1000, member=disk(0.05), seed=0,
                   budget=10_000, pilot=100_000)


def test_empty_set_and_bad_inputs():
    box = (np.array([0.0]), np.array([1.0]))
    with pytest.raises(UsageError, match="too small"):
        sample_set(box, 5, member=lambda X: np.zeros(X.shape[0], bool), seed=0)
    with pytest.raises(UsageError, match="unbounded"):
        sample_set((np.array([0.0]), np.array([np.inf])), 5, seed=0)
    with pytest.raises(UsageError, match="seed"):
        sample_set(box, 5, seed=-1)
    with pytest.raises(UsageError, match="empty box"):
        sample_set((np.array([1.0]), np.array([0.0])), 5, seed=0)
