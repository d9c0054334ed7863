"""Disturbance families: the ball invariant (exactly, in rational arithmetic), seeding, shapes."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stlc.errors import UsageError
from stlc.numerics import disturbances as dist

from reference import draws_ref


def exact_inside(D: np.ndarray, delta: float) -> bool:
    """Σ_j d_j² ≤ δ² for every row, in exact rational arithmetic on the floats."""
    d2 = Fraction(delta) ** 2
    for row in np.asarray(D).reshape(-1, D.shape[-1]):
        if sum(Fraction(float(v)) ** 2 for v in row) > d2:
            return False
    return True


def assert_in_ball(D: np.ndarray, delta: float) -> None:
    assert np.all(np.isfinite(D))
    assert np.all(np.linalg.norm(D, axis=-1) <= delta)       # numpy's computed norm, no slack
    assert np.all(np.sqrt(np.sum(D * D, axis=-1)) <= delta)
    assert np.all([math.hypot(*r) <= delta for r in D.reshape(-1, D.shape[-1])])
    assert exact_inside(D, delta)                            # and the exact real norm


def preds_for(dim: int):
    c = np.linspace(-0.5, 0.5, dim)
    return [(lambda X: 1.0 - np.sum((X - c) ** 2, axis=1), lambda X: -2.0 * (X - c)),
            (lambda X: X[:, 0] + 2.0, lambda X: np.eye(dim)[np.zeros(len(X), dtype=int)])]


deltas = st.one_of(st.just(0.0), st.floats(1e-6, 1e6), st.sampled_from([1.0, 0.89, 0.1, 1e-150, 1e150]))


@settings(deadline=None, max_examples=40)
@given(family=st.sampled_from(dist.FAMILY_NAMES), delta=deltas, seed=st.integers(0, 2**64),
       dim=st.integers(1, 6), magnitude=st.sampled_from(dist.MAGNITUDES))
def test_every_sample_is_in_the_ball(family, delta, seed, dim, magnitude):
    opts = {"magnitude": magnitude} if family in ("constant", "piecewise", "smooth") else {}
    fam = dist.make_family(family, delta, seed=seed, predicates=preds_for(dim), **opts)
    b = fam.bind(np.arange(5), dim, 0.0, 1.0)
    X = np.random.default_rng(seed % 1000).normal(scale=2.0, size=(5, dim))
    for t in np.linspace(0.0, 1.0, 7):
        D = np.asarray(b(float(t), X))
        assert D.shape == (5, dim)
        assert_in_ball(D, delta)


@settings(deadline=None, max_examples=60)
@given(delta=deltas, dim=st.integers(1, 8),
       scale=st.floats(1e-3, 1e3), seed=st.integers(0, 10**6))
def test_project_to_ball_is_exact(delta, dim, scale, seed):
    rng = np.random.default_rng(seed)
    G = rng.standard_normal((20, dim))
    G /= np.linalg.norm(G, axis=1, keepdims=True)
    D = np.concatenate([G * delta, G * delta * (1 + 1e-16 * rng.random((20, 1))),
                        G * delta * scale, G * 1e300, np.full((1, dim), np.inf)])
    P = dist.project_to_ball(D, delta)
    assert_in_ball(P, delta)
    with np.errstate(over="ignore"):
        inside = np.linalg.norm(D, axis=1) < delta * 0.999
    np.testing.assert_array_equal(P[inside], D[inside])      # inside rows untouched


def test_sphere_mode_sits_on_the_sphere():
    for fam in (dist.ConstantDisturbance(0.89, seed=0, magnitude="sphere"),
                dist.PiecewiseDisturbance(0.89, seed=0, magnitude="sphere")):
        D = fam.bind(np.arange(200), 4, 0.0, 2.0)(0.55)
        n = np.linalg.norm(D, axis=1)
        assert np.all(n <= 0.89) and np.all(n >= 0.89 * (1 - 1e-14))


def test_uniform_magnitude_is_uniform():
    D = dist.ConstantDisturbance(2.0, seed=7).bind(np.arange(4000), 3)(0.0)
    r = np.linalg.norm(D, axis=1) / 2.0
    assert abs(r.mean() - 0.5) < 0.02 and r.min() < 0.01 and r.max() > 0.99
    e = D / np.linalg.norm(D, axis=1, keepdims=True)
    assert np.all(np.abs(e.mean(axis=0)) < 0.05)             # no preferred direction


@settings(deadline=None, max_examples=30)
@given(words=st.lists(st.integers(0, 2**64 - 1), min_size=6, max_size=6))
def test_philox_equals_numpys_philox(words):
    """Our vectorised Philox4x64-10 block at counter c is numpy's Philox started at c − 1."""
    key = np.array(words[4:], dtype=np.uint64)
    ctr = [words[0], words[1], words[2], words[3]]
    value = sum(w << (64 * i) for i, w in enumerate(ctr))
    prev = (value - 1) % (1 << 256)
    start = np.array([(prev >> (64 * i)) & ((1 << 64) - 1) for i in range(4)], dtype=np.uint64)
    ref = np.random.Philox(key=key, counter=start).random_raw(8)
    C = np.array([ctr, [(value + 1) >> (64 * i) & ((1 << 64) - 1) for i in range(4)]], dtype=np.uint64)
    np.testing.assert_array_equal(dist.philox4x64(C, key).ravel(), np.asarray(ref, dtype=np.uint64))


def test_counter_draws_match_the_per_stream_reference():
    """Draw j of (trial, stream) is numpy's Generator(Philox) uniform number j of that stream."""
    key = dist.draw_key(2024, 3)
    trials = np.array([0, 1, 17, 2**40 + 3])
    U = dist.draw_uniforms(key, trials, 5, 11)
    Z = dist.draw_normals(key, trials, 2, 7)
    for r, i in enumerate(trials):
        np.testing.assert_array_equal(U[r], draws_ref.uniforms(key, int(i), 5, 11))
        np.testing.assert_allclose(Z[r], draws_ref.normals(key, int(i), 2, 7), rtol=4e-16, atol=4e-16)
    # a draw does not depend on how many are taken, nor on the other trials of the batch
    np.testing.assert_array_equal(dist.draw_uniforms(key, trials[2:3], 5, 3)[0], U[2, :3])
    assert isinstance(dist.DRAWS_VERSION, str) and "philox" in dist.DRAWS_VERSION
    z = np.concatenate([dist.draw_normals(key, np.arange(2000), 0, 4).ravel()])
    assert abs(z.mean()) < 0.03 and abs(z.std() - 1.0) < 0.03


def test_constant_family_is_the_documented_draws():
    """Trial i: direction = normals 0..n−1 of stream 0 normalised, magnitude δ·(draw 0 of stream 1)."""
    fam = dist.ConstantDisturbance(0.7, seed=11)
    D = fam.bind(np.array([4, 9]), 3, 0.0, 1.0)(0.3)
    key = dist.draw_key(11, dist.FAMILY_TAGS["constant"])
    for r, i in enumerate((4, 9)):
        g = draws_ref.normals(key, i, 0, 3)
        u = draws_ref.uniforms(key, i, 1, 1)[0]
        np.testing.assert_allclose(D[r], 0.7 * u * g / np.linalg.norm(g), rtol=1e-14)


@pytest.mark.parametrize("family", ["constant", "piecewise", "smooth", "mixed"])
def test_seeding_depends_only_on_seed_and_trial(family):
    fam = dist.make_family(family, 1.0, seed=123)
    whole = fam.bind(np.arange(10), 3, 0.0, 1.0)
    part = fam.bind(np.array([7, 3]), 3, 0.0, 1.0)
    for t in (0.0, 0.25, 0.99):
        np.testing.assert_array_equal(part(t, np.zeros((2, 3))), whole(t, np.zeros((10, 3)))[[7, 3]])
    other = dist.make_family(family, 1.0, seed=124).bind(np.arange(10), 3, 0.0, 1.0)
    assert not np.array_equal(other(0.3, np.zeros((10, 3))), whole(0.3, np.zeros((10, 3))))
    g1 = dist.make_family(family, 1.0, seed=np.random.default_rng(5)).bind(np.arange(3), 3, 0, 1)
    g2 = dist.make_family(family, 1.0, seed=np.random.default_rng(5)).bind(np.arange(3), 3, 0, 1)
    np.testing.assert_array_equal(g1(0.5, np.zeros((3, 3))), g2(0.5, np.zeros((3, 3))))


def test_piecewise_pieces_and_horizon_independence():
    fam = dist.PiecewiseDisturbance(1.0, seed=9)               # τ = 0.1 by default
    assert fam.tau == 0.1
    b = fam.bind(np.arange(4), 2, 0.0, 1.0)
    times = np.arange(1001) * 1e-3
    V = np.stack([b(t) for t in times], axis=1)                # (N, T, n)
    jumps = np.flatnonzero(np.any(V[:, 1:] != V[:, :-1], axis=(0, 2))) + 1
    np.testing.assert_array_equal(jumps, np.arange(100, 1001, 100))   # switches exactly at k = 100 j
    np.testing.assert_allclose(b.breakpoints(), 0.1 * np.arange(1, 10))
    longer = fam.bind(np.arange(4), 2, 0.0, 3.0)
    np.testing.assert_array_equal(np.stack([longer(t) for t in times], axis=1), V)
    shifted = fam.bind(np.arange(4), 2, 5.0, 6.0)              # pieces start at t0
    np.testing.assert_array_equal(shifted(5.0 + 0.05), b(0.05))


def test_smooth_is_band_limited_and_reaches_the_peak():
    f_max, delta = 2.0, 0.7
    fam = dist.SmoothDisturbance(delta, seed=4, f_max=f_max, magnitude="sphere", normalise="bound")
    b = fam.bind(np.arange(6), 3, 0.0, 2.0)
    h = 1e-3
    t = np.arange(2001) * h
    V = np.stack([b(s) for s in t], axis=1)
    steps = np.linalg.norm(np.diff(V, axis=1), axis=2)
    assert np.all(steps <= 2 * np.pi * f_max * delta * h * (1 + 1e-9))   # ‖ḋ‖ ≤ 2π f_max δ
    peak = dist.SmoothDisturbance(delta, seed=4, f_max=f_max, magnitude="sphere").bind(np.arange(6), 3, 0.0, 2.0)
    P = np.stack([peak(s) for s in t], axis=1)
    assert_in_ball(P.reshape(-1, 3), delta)
    assert np.all(np.linalg.norm(P, axis=2).max(axis=1) >= 0.98 * delta)
    # Hann-windowed spectrum: (almost) no energy above the band (leakage only)
    x = P[:, :, 0] - P[:, :, 0].mean(axis=1, keepdims=True)
    spec = np.abs(np.fft.rfft(x * np.hanning(len(t)), axis=1))
    freqs = np.fft.rfftfreq(len(t), h)
    assert spec[:, freqs > 4 * f_max].max() < 1e-3 * spec.max()


def test_adversarial_direction_and_zero_gradient():
    preds = [(lambda X: X[:, 0], lambda X: np.tile([1.0, 0.0], (len(X), 1))),
             (lambda X: X[:, 1], lambda X: np.stack([X[:, 0] * 0, 2 * X[:, 1]], 1))]
    b = dist.AdversarialDisturbance(0.5, preds).bind(np.arange(3), 2)
    X = np.array([[0.1, 0.3], [0.4, 0.2], [0.5, 0.0]])
    D = b(0.0, X)
    np.testing.assert_allclose(D[0], [-0.5, 0.0])              # h₁ smallest: −δ ∇h₁/‖∇h₁‖
    np.testing.assert_allclose(D[1], [0.0, -0.5])              # h₂ smallest
    np.testing.assert_array_equal(D[2], [0.0, 0.0])            # ∇h₂ = 0 there: d = 0
    assert b.state_feedback
    with pytest.raises(UsageError):
        dist.AdversarialDisturbance(0.5, [])


def test_mixed_assignment():
    fams = [dist.ConstantDisturbance(1.0, seed=1), dist.PiecewiseDisturbance(0.5, seed=1)]
    mix = dist.MixedDisturbance(fams)
    assert mix.assign(np.arange(6)).tolist() == [0, 1, 0, 1, 0, 1]
    assert mix.delta == 1.0
    b = mix.bind(np.arange(6), 2, 0.0, 1.0)
    np.testing.assert_array_equal(b(0.3)[0::2], fams[0].bind(np.arange(0, 6, 2), 2, 0.0, 1.0)(0.3))
    np.testing.assert_array_equal(b(0.3)[1::2], fams[1].bind(np.arange(1, 6, 2), 2, 0.0, 1.0)(0.3))
    rnd = dist.MixedDisturbance(fams, assignment="random", seed=3)
    a = rnd.assign(np.arange(400))
    assert np.array_equal(a, rnd.assign(np.arange(400))) and 150 < a.sum() < 250
    np.testing.assert_array_equal(rnd.assign(np.array([17, 5])), a[[17, 5]])


@pytest.mark.parametrize("bad", [
    lambda: dist.ConstantDisturbance(-1.0, seed=0),
    lambda: dist.ConstantDisturbance(math.nan, seed=0),
    lambda: dist.ConstantDisturbance(1e-200, seed=0),
    lambda: dist.ConstantDisturbance(1.0, seed=-3),
    lambda: dist.ConstantDisturbance(1.0, seed="abc"),
    lambda: dist.ConstantDisturbance(1.0, seed=0, magnitude="gaussian"),
    lambda: dist.PiecewiseDisturbance(1.0, seed=0, tau=0.0),
    lambda: dist.SmoothDisturbance(1.0, seed=0, f_max=-1.0),
    lambda: dist.make_family("constnat", 1.0, seed=0),
    lambda: dist.make_family("constant", 1.0),
    lambda: dist.make_family("constant", 1.0, seed=0, colour="red"),
    lambda: dist.ConstantDisturbance(1.0, seed=0).bind(np.array([-1]), 2),
    lambda: dist.ConstantDisturbance(1.0, seed=0).bind(np.arange(2), 0),
])
def test_bad_options_are_usage_errors(bad):
    with pytest.raises(UsageError):
        bad()
