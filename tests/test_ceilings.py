"""The cheap ceilings that let the schedule skip a method (``dominated(conj, ctx, beat)``) are
sound: a method is never ruled out at a value it would certify.  Checked against the method's
own full run on the double integrator's conjuncts, just below and far above its value."""

from __future__ import annotations

from pathlib import Path

import pytest

from stlc.certify.context import CertifyOptions, Context
from stlc.certify.methods import REGISTRY
from stlc.spec.fragments import classify
from stlc.task import load_task

ROOT = Path(__file__).resolve().parents[1]
METHODS = {m.name: m for m in REGISTRY}


@pytest.fixture(scope="module")
def di():
    task = load_task(str(ROOT / "examples" / "double_integrator.stl"), None, cache=False)
    ctx = Context.make(task, CertifyOptions())
    return ctx, classify(task.spec.formula)


_RUNS: dict = {}


def _full(name, conj, ctx):
    """The method's full run (once per module: the tests below share it)."""
    key = (name, conj.text)
    if key not in _RUNS:
        _RUNS[key] = METHODS[name].run(conj, ctx)
    return _RUNS[key]


@pytest.mark.parametrize("name,k", [("polyline", 0), ("polyline", 1), ("delta0_region", 0)])
def test_a_method_is_never_ruled_out_below_its_own_value(di, name, k):
    ctx, conjs = di
    m, conj = METHODS[name], conjs[k]
    assert m.applies(conj, ctx) is None
    full = _full(name, conj, ctx)
    assert full.holds and full.value > 0.01, (name, k, full.reason)
    # just below what it certifies: it can beat that, so it must not be ruled out
    assert m.dominated(conj, ctx, full.value * (1 - 1e-6)) is None
    assert m.dominated(conj, ctx, 0.5 * full.value) is None
    # far above: the ceiling is not vacuous, and it says why
    why = m.dominated(conj, ctx, 20 * full.value)
    assert why, (name, k)
    assert ("polyline tube" in why) if name == "polyline" else why.startswith("no region of Theorem 1")


def test_the_polyline_ceiling_is_above_every_variant(di):
    """The ceiling rules a value out only where every variant (each time-resolved and paper
    form the method reports) is below it."""
    ctx, conjs = di
    m = METHODS["polyline"]
    for conj in conjs:
        ev = _full("polyline", conj, ctx).evidence
        best = max(v for v in ev.bounds.values() if v is not None)
        assert best == pytest.approx(ev.value)
        for v in ev.bounds.values():
            if v is not None:
                assert m.dominated(conj, ctx, v * (1 - 1e-6)) is None


def test_the_region_ceiling_reuses_the_grids_of_the_full_run(di, monkeypatch):
    """Once the full run has computed a region's grid, the ceiling computes none."""
    from stlc.certify import delta0

    ctx, conjs = di
    _full("delta0_region", conjs[0], ctx)
    calls = []
    real = delta0.grid_estimate
    monkeypatch.setattr(delta0, "grid_estimate", lambda *a, **k: calls.append(1) or real(*a, **k))
    assert METHODS["delta0_region"].dominated(conjs[0], ctx, 10.0)
    assert calls == []


def test_a_method_blind_to_the_channel_is_compared_before_its_division_by_the_gain():
    """A method that ignores B_d reports δ_w / g: it beats δ in hand only if its own proof beats
    δ·g.  With g = 0.5 the ceiling is asked about half the value; a channel-aware method about
    the value itself; with B_d = 0 (every proof unbounded) nothing is ruled out."""
    from stlc.certify.context import beat_before_channel
    from stlc.numerics.channel import Channel

    half = Channel(((0.5,), (0.0,)), "2")
    assert half.gain() >= 0.5
    blind, aware = METHODS["polyline"], METHODS["delta0_region"]
    assert not blind.channel_aware and aware.channel_aware
    b = beat_before_channel(blind, 0.3, half)
    assert b <= 0.3 * half.gain() and b == pytest.approx(0.15, rel=1e-9)
    assert beat_before_channel(aware, 0.3, half) == 0.3
    assert beat_before_channel(blind, 0.3, Channel(((0.0,), (0.0,)), "2")) is None
    assert beat_before_channel(blind, 0.3, None) == 0.3


def test_under_a_channel_the_region_grid_bounds_only_the_sign():
    """`matched.stl` (d on dv/dt only): the δ⁰ proof divides by ‖B_dᵀ∇h‖, which the grid of q
    (divided by ‖∇h‖) does not bound, so a region with a non-negative grid value is never ruled
    out, however large the value in hand."""
    from stlc.certify.delta0 import region_ceilings

    task = load_task(str(ROOT / "examples" / "matched.stl"), None, cache=False)
    assert not task.channel.default
    ctx = Context.make(task, CertifyOptions())
    conj = next(c for c in classify(task.spec.formula) if METHODS["delta0_region"].applies(c, ctx) is None)
    out = region_ceilings(ctx, conj)
    assert any(v is not None and v >= 0 for _, v, _ in out), out
    assert METHODS["delta0_region"].dominated(conj, ctx, 1e6) is None
