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


@pytest.mark.parametrize("name,k", [("polyline", 0), ("polyline", 1), ("delta0_region", 0)])
def test_a_method_is_never_ruled_out_below_its_own_value(di, name, k):
    ctx, conjs = di
    m, conj = METHODS[name], conjs[k]
    assert m.applies(conj, ctx) is None
    full = m.run(conj, ctx)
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
        ev = m.run(conj, ctx).evidence
        best = max(v for v in ev.bounds.values() if v is not None)
        assert best == pytest.approx(ev.value)
        for v in ev.bounds.values():
            if v is not None:
                assert m.dominated(conj, ctx, v * (1 - 1e-6)) is None


def test_the_region_ceiling_reuses_the_grids_of_the_full_run(di, monkeypatch):
    """Once the full run has computed a region's grid, the ceiling computes none."""
    from stlc.certify import delta0

    ctx, conjs = di
    METHODS["delta0_region"].run(conjs[0], ctx)
    calls = []
    real = delta0.grid_estimate
    monkeypatch.setattr(delta0, "grid_estimate", lambda *a, **k: calls.append(1) or real(*a, **k))
    assert METHODS["delta0_region"].dominated(conjs[0], ctx, 10.0)
    assert calls == []
