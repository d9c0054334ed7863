"""The face tube (``stlc.certify.faces``) against slow, obviously-correct references: the exact
reachable interval of a scalar linear loop, and disturbed trajectories (RK4 at a step 40 times
finer than the tube's) that must stay in the box of their step."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from stlc.certify.faces import FaceContext
from stlc.certify.linearised import LinearisedOptions, TubeRobustness, largest_delta
from stlc.certify.sets import initial_hull
from stlc.model import model_from_text
from stlc.task import load_task
from tests.reference.falsify_ref import rk4
from tests.reference.tube_ref import runs_inside

ROOT = Path(__file__).resolve().parents[1]

DECAY = ("name: decay1\nstates:\n  - {name: x, min: -2, max: 2}\nparameters: {a: 2.0}\n"
         "dynamics:\n  x: -a*x\n")


def _context(task, h=None):
    return FaceContext(task, task.spec.formula, LinearisedOptions(), initial=initial_hull(task), h=h)


def test_a_scalar_linear_loop_gets_its_exact_interval_up_to_the_step():
    """ẋ = -2x + d, |d| ≤ δ, from x₀ ∈ [0.1, 0.3]: every solution lies in
    [0.1 e^{-2t} - δ(1 - e^{-2t})/2, 0.3 e^{-2t} + δ(1 - e^{-2t})/2], and those ends are reached.
    Each step's box must contain that interval on the whole step (sound), and be within O(h)
    of it (tight: the tube has no linearisation to lose)."""
    task = load_task("initial x in [0.1, 0.3]\nspec = G[0,1] (2 - x >= 0)\n", model_from_text(DECAY))
    delta = 0.4
    for h in (0.01, 0.001):
        ctx = _context(task, h)
        tb = ctx.tube(delta)
        assert tb.ok, tb.reason
        t0 = ctx.times
        t1 = t0 + ctx.h
        e0, e1 = np.exp(-2 * t0), np.exp(-2 * t1)
        w0, w1 = delta * (1 - e0) / 2, delta * (1 - e1) / 2
        # on step k the exact interval's ends move monotonically: its hull over the step
        lo_exact = np.minimum(0.1 * e0 - w0, 0.1 * e1 - w1)
        hi_exact = np.maximum(0.3 * e0 + w0, 0.3 * e1 + w1)
        assert np.all(tb.lo[:, 0] <= lo_exact + 1e-15)
        assert np.all(tb.hi[:, 0] >= hi_exact - 1e-15)
        gap = max(float(np.max(lo_exact - tb.lo[:, 0])), float(np.max(tb.hi[:, 0] - hi_exact)))
        assert gap <= 3 * ctx.h * (2 * 0.3 + delta), (h, gap)


def test_disturbed_trajectories_stay_inside_the_face_tube():
    """The saturated single integrator from a box of initial states, under constant, switching
    and per-axis bang-bang disturbances of norm δ: every RK4 sample lies in its step's box."""
    task = load_task("model single_integrator\npredicate reach = 0.1 - norm(x1 - g1, x2 - g2) >= 0\n"
                     "initial x1 in [0, 0.1]\ninitial x2 in [-0.05, 0.05]\nspec = F[0,2] reach\n",
                     None)
    ctx = _context(task)
    delta = 0.12
    tb = ctx.tube(delta)
    assert tb.ok, tb.reason
    lo, hi = ctx.absolute(tb)
    rng = np.random.default_rng(5)
    cl, ch = ctx.initial
    X0 = np.vstack([[[a, b] for a in (cl[0], ch[0]) for b in (cl[1], ch[1])], rng.uniform(cl, ch, size=(36, 2))])
    N = X0.shape[0]
    dt = ctx.h / 40
    steps = int(round((ctx.times[-1] + ctx.h) / dt))
    piece = (np.arange(steps) * dt // 0.2).astype(int)
    ang = rng.uniform(0, 2 * np.pi, size=(N, 1))
    flip = rng.uniform(0, 2 * np.pi, size=(N, piece.max() + 1))
    theta = np.where(np.arange(N)[:, None] % 3 == 0, ang, flip[:, piece])
    # every third run pushes each axis against its motion: the corner of the ball, d = -δ(1, 1)/√2
    corner = np.broadcast_to(-np.array([1.0, 1.0]) / math.sqrt(2), (steps, 2))
    D = delta * np.stack([np.cos(theta), np.sin(theta)], axis=-1)
    D[2::3] = delta * corner
    S = rk4(task.kernels.f_cl, X0, D, dt)
    assert runs_inside(S, lo, hi, ctx.h, ctx.N, dt)
    # the check can fail: the runs reach the tube's lower faces (a box trimmed there misses them)
    assert not runs_inside(S, lo + 0.1 * (hi - lo), hi, ctx.h, ctx.N, dt)
    # not vacuous: at the horizon the tube is a small box around the goal
    assert np.max(hi[-1] - lo[-1]) < 0.2


def test_the_face_tube_certifies_the_single_integrator_far_above_the_linearisations():
    """The paper's §II-B loop from the origin: the box straddles the saturation kink near the goal,
    where a linearisation's remainder is the whole jump; the face tube does not linearise.  It
    proves about 0.14; a violating disturbance of norm 0.1897 is known (the falsifier's)."""
    task = load_task(str(ROOT / "examples" / "single_integrator.stl"), None)
    ctx = _context(task)
    s = largest_delta(ctx, TubeRobustness(task, task.spec.formula), LinearisedOptions(), rel_tol=1e-3)
    assert s.delta is not None and 0.13 < s.delta < 0.1897


def test_a_tube_that_leaves_the_domain_says_so():
    task = load_task("initial x in [0.1, 0.3]\nspec = G[0,1] (2 - x >= 0)\n", model_from_text(DECAY))
    tb = _context(task).tube(10.0)
    assert not tb.ok and "leaves the domain" in tb.reason


@pytest.mark.slow   # a paving of the example with its step refinement (~3 s idle)
def test_the_paving_proves_the_single_integrator_by_its_face_tube():
    from stlc.certify.paving import PavingOptions, pave_linearised, tube_kinds

    task = load_task(str(ROOT / "examples" / "single_integrator.stl"), None)
    assert "faces" in tube_kinds(task)
    res = pave_linearised(task, task.spec.formula, None, "", LinearisedOptions(refine=0),
                          PavingOptions(max_cells=1, refine_cells=0))
    assert res.delta is not None and res.delta > 0.13
    assert res.detail["cells_by_tube"]["faces"] == 1
    # the recorded tube is the face tube's own boxes, in state coordinates, from the origin
    tube = res.detail["tube"]
    assert tube["initial"] == {"x1": [0.0, 0.0], "x2": [0.0, 0.0]}
    assert tube["lo"][0] == pytest.approx([0.0, 0.0], abs=0.01)
