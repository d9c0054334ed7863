"""The tube linearised along a reference trajectory (``stlc.certify.tvlin``), against slow,
obviously-correct references: the exact transition matrix of the piecewise-constant A(t) by
``scipy.linalg.expm``, the polyline's defect at sampled points, and simulated disturbed
trajectories that must stay in the proved tube."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import expm

from stlc.certify import CertifyOptions, certify_task
from stlc.certify.linearised import LinearisedOptions, TubeRobustness, largest_delta
from stlc.certify.paving import PavingOptions, pave_linearised, tube_kinds
from stlc.certify.tvlin import SUB, jacobian_is_constant, tv_context
from stlc.model import model_from_text
from stlc.parallel import blas_threads
from stlc.task import load_task
from tests.reference.falsify_ref import rk4
from tests.reference.tube_ref import runs_inside

ROOT = Path(__file__).resolve().parents[1]
VDP = (ROOT / "examples" / "vanderpol.yaml").read_text()
#: an off-equilibrium cell of the Van der Pol example (its reference moves)
CELL = (np.array([-0.4, -0.4]), np.array([-0.2, -0.2]))


@pytest.fixture(scope="module")
def vdp():
    task = load_task("initial x1 in [-0.4, -0.2]\ninitial x2 in [-0.4, -0.2]\n"
                     "spec = G[0,2] (1 - abs(x1) >= 0)\n", model_from_text(VDP, source="vanderpol.yaml"))
    with blas_threads(1):
        ctx = tv_context(task, task.spec.formula, LinearisedOptions())
    return task, ctx


def _U(ctx) -> np.ndarray:
    """U(k, m) back from the stored (N1·n, N1·n) matrix h'U."""
    N1, n = ctx.N + 1, ctx.n
    return (ctx.Uh / ctx.hp).reshape(N1, n, N1, n).transpose(0, 2, 1, 3)


_FULL: dict[int, list] = {}


def _phi(ctx, t: float, s: float) -> np.ndarray:
    """The exact transition matrix of ė = A(t)e, A(t) = A_k on [t_k, t_k + h): a product of
    matrix exponentials over the steps between s and t (slow and obvious)."""
    T = np.append(ctx.times, ctx.times[-1] + ctx.h)
    if id(ctx) not in _FULL:
        _FULL[id(ctx)] = [expm(A * (T[i + 1] - T[i])) for i, A in enumerate(ctx.A)]
    full = _FULL[id(ctx)]
    P = np.eye(ctx.n)
    k = int(np.searchsorted(T, s, side="right") - 1)
    cur = s
    while cur < t:
        end = min(t, T[k + 1])
        P = (full[k] if (cur == T[k] and end == T[k + 1]) else expm(ctx.A[k] * (end - cur))) @ P
        cur, k = end, k + 1
    return P


def test_the_transition_bound_holds_at_sampled_pairs_of_times(vdp):
    _, ctx = vdp
    U = _U(ctx)
    rng = np.random.default_rng(0)
    for _ in range(300):
        k = int(rng.integers(0, ctx.N + 1))
        m = int(rng.integers(0, k + 1))
        t = ctx.times[k] + rng.uniform(0, ctx.h)
        s = ctx.times[m] + rng.uniform(0, ctx.h) if m < k else ctx.times[k] + rng.uniform(0, t - ctx.times[k])
        phi = np.abs(_phi(ctx, t, s))
        assert np.all(phi <= U[k, m] * (1 + 1e-12)), (k, m)
    # and it is not loose: near the largest sampled |Φ(t, s)| over t in step k, s in step m
    for k, m in ((ctx.N // 2, ctx.N // 2 - 1), (ctx.N, 3)):
        M = np.max([np.abs(_phi(ctx, ctx.times[k] + a * ctx.h, ctx.times[m] + b * ctx.h))
                    for a in np.linspace(0, 1, 5) for b in np.linspace(0, 1, 5)], axis=0)
        assert np.all(U[k, m] <= 1.1 * M + 0.1 * M.max())


def test_the_defect_bound_holds_at_points_inside_every_segment(vdp):
    task, ctx = vdp
    f = task.kernels.f_cl
    T = np.append(ctx.times, ctx.times[-1] + ctx.h)
    frac = np.arange(SUB) / SUB
    tn = np.append((T[:-1, None] + np.diff(T)[:, None] * frac[None, :]).reshape(-1), T[-1])
    Y = ctx.Y
    assert Y.shape == (tn.size, ctx.n) and np.array_equal(Y[0], ctx.c)
    rng = np.random.default_rng(1)
    for j in rng.integers(0, tn.size - 1, 200):
        slope = (Y[j + 1] - Y[j]) / (tn[j + 1] - tn[j])
        for th in (0.0, 0.37, 1.0):
            y = Y[j] + th * (Y[j + 1] - Y[j])
            eta = np.abs(slope - f(y[None])[0])
            assert np.all(eta <= ctx.eta[j // SUB] * (1 + 1e-9) + 1e-15)
        # and the polyline stays in its step's hull
        assert np.all(Y[j] >= ctx.Ylo[j // SUB]) and np.all(Y[j] <= ctx.Yhi[j // SUB])


def test_the_linear_part_encloses_the_exact_map_of_the_cells_corners(vdp):
    _, ctx = vdp
    lo, hi = ctx.initial
    corners = np.array([[a, b] for a in (lo[0], hi[0]) for b in (lo[1], hi[1])])
    rng = np.random.default_rng(2)
    for k in rng.integers(0, ctx.N + 1, 40):
        for t in (ctx.times[k], ctx.times[k] + 0.5 * ctx.h, ctx.times[k] + ctx.h):
            e = (_phi(ctx, t, 0.0) @ (corners - ctx.c).T).T
            assert np.all(e >= ctx.lin_lo[k] - 1e-12) and np.all(e <= ctx.lin_hi[k] + 1e-12)


def test_disturbed_trajectories_stay_inside_the_proved_tube(vdp):
    """From the cell's corners and random points, under constant, switching and bang-bang
    disturbances of norm δ, RK4 at a step 40 times finer than the tube's: every sample lies in
    the box of its step (the tube bounds the exact solution; RK4's error here is ~1e-12)."""
    task, ctx = vdp
    delta = 0.3
    tb = ctx.tube(delta)
    assert tb.ok
    lo, hi = ctx.absolute(tb)
    rng = np.random.default_rng(3)
    cl, ch = ctx.initial
    X0 = np.vstack([[[a, b] for a in (cl[0], ch[0]) for b in (cl[1], ch[1])],
                    rng.uniform(cl, ch, size=(28, 2))])
    N = X0.shape[0]
    dt = ctx.h / 40
    steps = int(round((ctx.times[-1] + ctx.h) / dt))
    ang = rng.uniform(0, 2 * np.pi, size=(N, 1))
    piece = (np.arange(steps) * dt // 0.25).astype(int)
    flip = rng.uniform(0, 2 * np.pi, size=(N, piece.max() + 1))
    theta = np.where(np.arange(N)[:, None] % 2 == 0, ang, flip[:, piece])
    D = delta * np.stack([np.cos(theta), np.sin(theta)], axis=-1)
    S = rk4(task.kernels.f_cl, X0, D, dt)
    assert runs_inside(S, lo, hi, ctx.h, ctx.N, dt)
    # the tube is not trivially wide: its largest half-width is well below the domain's
    assert np.max(hi - lo) < 0.5 * np.min(task.domain.hi - task.domain.lo)


def test_the_reference_tube_beats_the_equilibrium_tube_on_an_off_equilibrium_cell(vdp):
    """From a cell away from x* the equilibrium linearisation pays a remainder that grows with
    the distance to x*; the reference's does not."""
    from stlc.certify.linearised import _Context, interval_ends

    task, ctx = vdp
    rob = TubeRobustness(task, task.spec.formula)
    with blas_threads(1):
        tv = largest_delta(ctx, rob, LinearisedOptions())
        lin_ctx = _Context(task, 0.0, 2.0, LinearisedOptions(), points=interval_ends(task.spec.formula))
        lin_ctx.set_initial(*CELL)
        lin = largest_delta(lin_ctx, rob, LinearisedOptions())
    assert tv.delta is not None and lin.delta is not None
    assert tv.delta > 1.1 * lin.delta


def test_the_paving_takes_the_better_tube_per_cell_and_says_which():
    """The Van der Pol example's binding conjunct F[3,5] near: with the reference tube allowed,
    a paving of 4 searches certifies more than the equilibrium tube alone, and the cells say
    which tube proved them."""
    task = load_task(str(ROOT / "examples" / "vanderpol.stl"))
    f = task.spec.formula.args[1]
    opts = PavingOptions(max_cells=4, refine_cells=0)
    with blas_threads(1):
        lin_only = pave_linearised(task, f, None, "", None, opts, tubes=("linearised",))
        both = pave_linearised(task, f, None, "", None, opts)
    assert tube_kinds(task) == ("linearised", "tvlin", "faces")
    assert both.delta > lin_only.delta
    kinds = {c.tube for c in both.cells}
    assert "tvlin" in kinds and kinds <= {"linearised", "tvlin", "faces"}
    assert both.detail["cells_by_tube"]["tvlin"] == sum(c.tube == "tvlin" for c in both.cells)
    assert min(c.delta for c in both.cells) == both.delta


def test_an_affine_loop_is_paved_by_the_equilibrium_tube_only():
    plane = ("name: plane\nstates:\n  - {name: x1, min: -2, max: 2}\n  - {name: x2, min: -2, max: 2}\n"
             "dynamics:\n  x1: x2\n  x2: -x1 - x2\n")
    task = load_task("initial x1 in [0.1, 0.2]\ninitial x2 in [0, 0]\nspec = G[0,1] (1 - x1 >= 0)\n",
                     model_from_text(plane, source="plane.yaml"))
    assert jacobian_is_constant(task) and tube_kinds(task) == ("linearised",)
    vdp = load_task("initial x1 in [0.1, 0.2]\nspec = G[0,1] (1 - x1 >= 0)\n",
                    model_from_text(VDP, source="vanderpol.yaml"))
    assert not jacobian_is_constant(vdp)


def test_a_point_initial_state_far_from_equilibrium_is_certified_through_the_reference():
    """The single integrator's reach task from the origin: the equilibrium tube leaves the
    domain (its remainder is the saturation's whole jump); without the face tube (which proves
    more here: tests/test_faces.py) the paving's root cell, a point, is proved by the reference
    tube, and the check stays sound under Monte Carlo."""
    from stlc.validate import validate

    task = load_task(str(ROOT / "examples" / "single_integrator.stl"))
    (c,) = certify_task(task, CertifyOptions(methods=("linearised",))).conjuncts
    lin = [m for m in c.methods if m["method"] == "linearised"][0]
    assert lin["value"] is None
    res = pave_linearised(task, task.spec.formula, None, "", None, PavingOptions(max_cells=1, refine_cells=0),
                          tubes=("linearised", "tvlin"))
    assert res.delta is not None and res.delta > 0.03
    assert res.cells[0].tube == "tvlin"
    mc = validate(task, delta=res.delta, trials=200, seed=5, family="adversarial")
    assert mc["satisfied"] == mc["trials"]


@pytest.mark.slow
def test_serial_and_process_pool_pavings_are_equal():
    """The halves of each split are searched on worker processes that rebuild the task from its
    recipe: the cells, their δ, their tubes and the counters equal the serial run's (==)."""
    from stlc.parallel import get_executor

    task = load_task(str(ROOT / "examples" / "vanderpol.stl"))
    f = task.spec.formula.args[1]
    opts = PavingOptions(max_cells=6)
    with blas_threads(1):
        serial = pave_linearised(task, f, None, "", None, opts)
        ex = get_executor(2)
        try:
            pooled = pave_linearised(task, f, None, "", None, opts, executor=ex)
        finally:
            ex.shutdown()

    def cells(r):
        return [(c.lo.tolist(), c.hi.tolist(), c.delta, c.tube, c.depth, c.note) for c in r.cells]

    assert serial.delta == pooled.delta and cells(serial) == cells(pooled)
    drop = ("time_s",)
    assert {k: v for k, v in serial.detail.items() if k not in drop} == \
        {k: v for k, v in pooled.detail.items() if k not in drop}
    assert serial.detail["cells_by_tube"]["tvlin"] > 0


def test_the_reference_tube_honours_a_disturbance_channel():
    """Van der Pol with d on x₂ only (B_d = [[0], [1]]): the reference tube of the off-equilibrium
    cell proves at least the full-state δ, and trajectories disturbed through the channel at
    that δ stay inside it."""
    task = load_task("initial x1 in [-0.4, -0.2]\ninitial x2 in [-0.4, -0.2]\n"
                     "spec = G[0,2] (1 - abs(x1) >= 0)\n",
                     model_from_text(VDP + "disturbance: {matrix: [[0], [1]]}\n", source="vanderpol.yaml"))
    assert not task.channel.default
    rob = TubeRobustness(task, task.spec.formula)
    with blas_threads(1):
        ctx = tv_context(task, task.spec.formula, LinearisedOptions())
        full = tv_context(load_task("initial x1 in [-0.4, -0.2]\ninitial x2 in [-0.4, -0.2]\n"
                                    "spec = G[0,2] (1 - abs(x1) >= 0)\n",
                                    model_from_text(VDP, source="vanderpol.yaml")),
                          task.spec.formula, LinearisedOptions())
        s_ch = largest_delta(ctx, rob, LinearisedOptions())
        s_full = largest_delta(full, rob, LinearisedOptions())
    assert s_ch.delta >= s_full.delta
    delta = s_ch.delta
    tb = ctx.tube(delta)
    lo, hi = ctx.absolute(tb)
    rng = np.random.default_rng(7)
    cl, ch = ctx.initial
    X0 = rng.uniform(cl, ch, size=(16, 2))
    dt = ctx.h / 20
    steps = int(round((ctx.times[-1] + ctx.h) / dt))
    sign = np.where(rng.random((16, steps // 25 + 1)) < 0.5, -1.0, 1.0)[:, np.arange(steps) // 25]
    D = np.zeros((16, steps, 2))
    D[:, :, 1] = delta * sign
    S = rk4(task.kernels.f_cl, X0, D, dt)
    k = np.minimum((np.arange(steps + 1) * dt / ctx.h).astype(int), ctx.N)
    kp = np.maximum(k - 1, 0)
    inside = ((S >= lo[k][None] - 1e-9) & (S <= hi[k][None] + 1e-9)).all(-1)
    inside |= ((S >= lo[kp][None] - 1e-9) & (S <= hi[kp][None] + 1e-9)).all(-1)
    assert inside.all()
