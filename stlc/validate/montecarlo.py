"""Monte Carlo validation: N seeded, disturbed runs scored with the spec's robustness.

The paper (Akella & Ames, §IV) validates its bounds with 1,000 randomly disturbed runs; this is
that experiment, reproducible and chunked:

* **Initial states**: trial i starts at sample i of :func:`stlc.validate.sampling.sample_set`
  on X₀ (or the caller's set, e.g. the certified set), which depends only on ``(seed, i)``.
* **Disturbances**: ``‖d(t)‖₂ ≤ δ`` from one family (``mixed`` cycles constant / piecewise /
  smooth / adversarial by trial index).  The random families draw from counter-based streams
  keyed by ``(seed, family, trial)`` (:data:`~stlc.numerics.disturbances.DRAWS_VERSION`, written
  into the JSON as ``draws_version``); the ``adversarial`` family is the falsifier's
  optimal-control adversary run from the trial's own random x₀ at the fixed radius δ
  (:class:`~stlc.validate.adversary.OptimalControlFamily`), so it finds violations wherever δ
  exceeds the true radius by a margin, not only where greedy feedback would.  Under the model's
  disturbance channel (``ẋ = f_cl + B_d d``, ``‖d‖_p ≤ δ``) every family draws ``d ∈ ℝᵐ`` in
  the p-ball and the simulator applies ``B_d``; the default channel changes no draw.
* **Simulation**: RK4 (or ``solve_ivp``) from t = 0 to the spec's horizon ``hrz(φ)``
  (:func:`stlc.spec.ir.horizon`), disturbance held per step, on a grid whose step puts a sample
  on every window end of the spec (:func:`._common.grid_dt`; ``dt`` is the step used,
  ``dt_requested`` the one asked for): a window is never empty, so never scored ±∞ silently.
  The states of a chunk are recorded (memory ``O(chunk · T · n)``, 6.4 MB for 1,024 Segway
  trials over 2 s at dt = 0.01) and the predicates evaluated on all of them at once.
* **Scoring**: ``ρ(φ, 0)`` by :func:`stlc.numerics.robustness.robustness_at_start`, and ``ρ`` of
  every top-level conjunct (the split of :func:`stlc.spec.fragments.classify`, the certificate's
  order), so that a conjunct's margin is not hidden behind another's.  A trial *satisfies* the
  spec if ``ρ > 0`` (at ``ρ = 0`` exactly, the Boolean semantics decide) **and it stayed in the
  model's domain** X: outside X the model is not trusted, so a trial that left it is counted in
  ``left_domain_count`` and never as satisfied; ``in_domain_violations`` counts the trials that
  stayed in X and violated the spec, the only ones that contradict a certificate.  A trial that
  blows up (NaN/inf) is violated and unscored (``robustness`` null), counted in ``blew_up``.
  ``min_robustness``, the histograms and the per-conjunct values are over the trials that stayed
  in the domain.

Because every trial depends only on ``(seed, i)`` and all kernels are row-wise, the result is
bit-for-bit the same for any ``chunk`` and any executor.  The representative trajectories (the
worst trial, the undisturbed run from the worst trial's x₀ labelled ``nominal``, and a few
typical trials) are re-simulated in one batch with full recording, which for the same reason
reproduces the chunked run exactly.

``violation_upper95`` is the one-sided Clopper–Pearson bound on the probability that a trial is
not satisfied: with k such trials in N, ``p_upper = Beta⁻¹(0.95; k + 1, N − k)`` (e.g. 0.002991
for k = 0, N = 1000).
"""

from __future__ import annotations

import hashlib
import math
import pickle
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any, Callable

import numpy as np

from ..errors import UsageError
from ..parallel import WorkerCache, is_serial, map_chunks
from ..task import task_from_recipe, task_recipe
from ._common import Scorer, check_windows, downsample_index, grad_norms, grid_dt, pick_dt, set_view, x0_dict

__all__ = ["validate", "FAMILIES"]

FAMILIES = ("mixed", "constant", "piecewise", "smooth", "adversarial")
_HIST_BINS = 30
_MAX_VIOLATIONS = 10
#: sweeps of the optimal-control adversary per adversarial trial
ADVERSARY_SWEEPS = 6


def _sweeper(task_like, scorer: Scorer, dt: float, H: float):
    from ..numerics.simulate import n_steps
    from ..spec.fragments import nnf
    from .adversary import FormulaGraph, Sweeper

    T = n_steps(H, dt)
    graph = FormulaGraph(nnf(scorer.formula), scorer.preds, dt * np.arange(T + 1))
    domain = (task_like.domain.lo, task_like.domain.hi)
    sw = Sweeper(task_like.kernels.f_cl, task_like.kernels.jac_f_cl, scorer.kernels, graph, dt, T,
                 domain, len(task_like.domain.lo), channel=_channel(task_like))
    return sw, graph.targets()


def _channel(task_like):
    """The task's disturbance channel, or None for the paper's (identity, 2-norm)."""
    ch = getattr(task_like, "channel", None)
    return None if ch is None or ch.identity else ch


def _family(name: str, delta: float, seed: int, scorer: Scorer, task_like=None, dt: float = 0.01,
            H: float = 0.0):
    """The family by name, drawing d ∈ ℝᵐ in the channel's p-ball (the simulator applies B_d):
    the random families through :func:`~stlc.numerics.disturbances.in_norm_ball`, the
    optimal-control adversary through its sweeper's channel."""
    from ..numerics.disturbances import (ConstantDisturbance, MixedDisturbance, PiecewiseDisturbance,
                                         SmoothDisturbance, in_norm_ball)
    from .adversary import OptimalControlFamily

    if name not in FAMILIES:
        from ..errors import did_you_mean
        raise UsageError(f"unknown disturbance family {name!r}",
                         hint=did_you_mean(str(name), FAMILIES, what="families"))
    if name == "adversarial" and not scorer.kernels:
        raise UsageError("the adversarial family needs at least one predicate in the formula")
    simple = {"constant": ConstantDisturbance, "piecewise": PiecewiseDisturbance,
              "smooth": SmoothDisturbance}
    ch = _channel(task_like)
    if name in simple:
        return in_norm_ball(simple[name](delta, seed=seed), ch)
    adv = None
    if scorer.kernels and task_like is not None:
        sw, targets = _sweeper(task_like, scorer, dt, H)
        if targets:
            adv = OptimalControlFamily(delta, sw, targets, seed=seed, sweeps=ADVERSARY_SWEEPS)
    if name == "adversarial":
        if adv is None:
            raise UsageError("the adversarial family needs a task with a time horizon and predicates")
        return adv
    fams = [in_norm_ball(f, ch) for f in (ConstantDisturbance(delta, seed=seed),
                                          PiecewiseDisturbance(delta, seed=seed),
                                          SmoothDisturbance(delta, seed=seed))]
    if adv is not None:
        fams.append(adv)
    return MixedDisturbance(fams, assignment="cycle")


def _family_names(fam, trials: np.ndarray) -> list[str]:
    if hasattr(fam, "assign"):
        which = fam.assign(trials)
        return [fam.families[int(j)].name for j in which]
    return [fam.name] * len(trials)


def _sim(integrator: str):
    from ..numerics.simulate import simulate, simulate_scipy

    if integrator == "rk4":
        return simulate
    if integrator == "scipy":
        return simulate_scipy
    raise UsageError(f"unknown integrator {integrator!r}", hint="one of rk4, scipy")


@dataclass(frozen=True)
class _Context:
    """What simulating and scoring one chunk needs (built once per process)."""

    scorer: Scorer
    f_cl: Callable
    fam: Any
    domain: tuple
    H: float
    dt: float
    sim: Callable
    channel: Any = None   # the disturbance channel (None: the paper's); the family draws d ∈ ℝᵐ


@dataclass(frozen=True)
class _Part:
    """One chunk's results: trials ``start … start + len(rho) − 1``, and the sampled maxima."""

    start: int
    rho: np.ndarray       # (B,) ρ(φ, 0), NaN for a blown-up trial
    sat: np.ndarray       # (B,) the spec's verdict on the trajectory (domain not considered)
    rho_c: np.ndarray     # (B, C) ρ of each top-level conjunct
    sat_c: np.ndarray     # (B, C)
    left: np.ndarray
    blew: np.ndarray
    gmax: float
    fmax: float


STATS_STRIDE = 10   # samples between evaluations of the sampled maxima (see _simulate_chunk)


def _simulate_chunk(ctx: _Context, start: int, X0c: np.ndarray) -> _Part:
    """Simulate and score trials ``start, start+1, …`` from the initial states ``X0c``.

    Disturbances are bound to the global trial indices (and, for the adversary, to the trials'
    own x₀), so the part depends only on ``(seed, start, X0c)``, not on which process computes it.
    """
    scorer, f_cl = ctx.scorer, ctx.f_cl
    idx = np.arange(start, start + X0c.shape[0], dtype=np.int64)
    P = len(scorer.kernels)
    res = ctx.sim(f_cl, X0c, ctx.H, ctx.dt, disturbance=ctx.fam, domain=ctx.domain,
                  record="full", trials=idx, channel=ctx.channel)
    # the predicate signals in one kernel call per predicate on every sample of the chunk
    # (states time-major, (T+1, B, n): no per-sample Python work during the integration)
    S = res.states.transpose(1, 0, 2)
    T1, B, n = S.shape
    flat = S.reshape(T1 * B, n)
    H_ = scorer.h_all(flat).reshape(T1, B, P) if P else np.empty((T1, B, 0))
    # the sampled maxima of ‖f_cl‖ and ‖∇h‖ only feed the reported inter-sample margin (an
    # estimate): every STATS_STRIDE-th sample and the last one are plenty for that
    sub = S[np.unique(np.r_[np.arange(0, T1, STATS_STRIDE), T1 - 1])].reshape(-1, n)
    sub = sub[np.isfinite(sub).all(axis=1)]
    gmax = fmax = 0.0
    if sub.shape[0]:
        with np.errstate(all="ignore"):
            F = np.asarray(f_cl(sub), dtype=np.float64)
        fn = np.sqrt(np.sum(F * F, axis=1))
        fn = fn[np.isfinite(fn)]
        fmax = float(fn.max()) if fn.size else 0.0
        gmax = float(grad_norms(scorer.kernels, sub).max()) if P else 0.0
    if P:
        signals = {j: np.ascontiguousarray(H_[:, :, j].T) for j in range(P)}
        rho_c, sat_c = scorer.score_conjuncts(res.times, signals)
    else:
        C = max(1, len(scorer.conjuncts))
        rho_c, sat_c = np.full((B, C), np.inf), np.ones((B, C), dtype=bool)
    with np.errstate(invalid="ignore"):
        rho = np.min(rho_c, axis=1)
    sat = np.all(sat_c, axis=1)
    return _Part(int(start), np.asarray(rho, dtype=np.float64), np.asarray(sat, dtype=bool),
                 np.asarray(rho_c, dtype=np.float64), np.asarray(sat_c, dtype=bool),
                 np.asarray(res.left_domain, dtype=bool), np.asarray(res.blew_up, dtype=bool),
                 gmax, fmax)


_CONTEXTS = WorkerCache()


def _worker_context(recipe: bytes, params: tuple) -> _Context:
    key = hashlib.sha256(recipe + pickle.dumps(params)).digest()

    def build() -> _Context:
        family, delta, seed, integrator, H, dt, domain = params
        task = task_from_recipe(recipe)
        scorer = Scorer(SimpleNamespace(spec=task.spec, kernels=task.kernels))
        fam = _family(family, delta, seed, scorer, task, dt, H)
        return _Context(scorer, task.kernels.f_cl, fam, domain, H, dt, _sim(integrator), _channel(task))

    return _CONTEXTS.get(key, build)


def _mc_chunk(chunk_index: int, payload: tuple) -> _Part:
    """The worker function of :func:`validate`: ``payload = (recipe, params, start, X0c)``."""
    recipe, params, start, X0c = payload
    return _simulate_chunk(_worker_context(recipe, params), start, X0c)


def validate(task, *, delta: float, trials: int = 1000, seed: int = 0, family: str = "mixed",
             dt: float | None = None, integrator: str = "rk4", initial: Any = None,
             chunk: int = 1024, keep: int = 5,
             progress: Callable[[int, int], None] | None = None, executor: Any = None) -> dict:
    """Monte Carlo over ``trials`` runs at disturbance radius ``delta``: the ``validation`` block.

    ``initial``: None (X₀ = ``task.initial``), an InitialSet-like object, a Box, or a pair
    ``(box, member)``.  ``chunk``: trials simulated at once (memory, not results).  ``keep``:
    trajectories returned (the worst, the nominal run from the worst trial's x₀, and
    ``keep − 2`` typical ones at evenly spaced robustness quantiles).  ``progress(done, total)``
    is called after each chunk.  ``executor``: None (this process) or an executor of
    :func:`stlc.parallel.get_executor` (process pool, Dask); the chunks of global trial indices
    ``[s, s + chunk)`` are simulated by the module-level :func:`_mc_chunk` and reduced in chunk
    order, so the result is bit-for-bit the one of the serial run, for any executor and number
    of workers.

    Keys: trials, satisfied, min_robustness, violation_upper95, left_domain, left_domain_count,
    in_domain_violations, delta, disturbances, conjuncts, histogram, trajectories, state_names,
    dt, dt_requested, horizon, integrator, seed, family, draws_version, blew_up, violated,
    violations, violations_by_family, intersample_margin, intersample, initial_set,
    robustness_quantiles.
    """
    from ..numerics.disturbances import DRAWS_VERSION
    from ..numerics.simulate import intersample_margin, n_steps
    from ..results import clopper_pearson_upper
    from .sampling import sample_set

    try:
        delta = float(delta)
    except (TypeError, ValueError):
        raise UsageError(f"δ must be a number, got {delta!r}") from None
    if not (math.isfinite(delta) and delta >= 0):
        raise UsageError(f"δ must be finite and ≥ 0, got {delta!r}")
    for name, v, lo in (("trials", trials, 1), ("chunk", chunk, 1), ("keep", keep, 0)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
            raise UsageError(f"{name} must be an integer ≥ {lo}, got {v!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise UsageError(f"the seed must be a non-negative integer, got {seed!r}")
    trials, chunk, keep, seed = int(trials), int(chunk), int(keep), int(seed)
    sim = _sim(integrator)
    scorer = Scorer(task)
    dt_req = pick_dt(task, dt)
    dt = grid_dt(scorer.formula, dt_req)
    H = scorer.horizon
    check_windows(scorer.formula, dt * np.arange(n_steps(H, dt) + 1))
    fam = _family(family, delta, seed, scorer, task, dt, H)
    sv = set_view(task, initial)
    X0 = sample_set((sv.lo, sv.hi), trials, member=sv.member, seed=seed,
                    what="the initial set" if initial is None else "the given set")
    f_cl = task.kernels.f_cl
    domain = (task.domain.lo, task.domain.hi)
    names = list(task.state_names)
    C = max(1, len(scorer.conjuncts))

    rho = np.empty(trials)
    sat = np.empty(trials, dtype=bool)
    rho_c = np.empty((trials, C))
    sat_c = np.empty((trials, C), dtype=bool)
    left = np.empty(trials, dtype=bool)
    blew = np.empty(trials, dtype=bool)
    acc = {"g": 0.0, "f": 0.0}

    def absorb(part: "_Part") -> None:  # called in chunk order; every reduction is exact
        sl = slice(part.start, part.start + part.rho.size)
        rho[sl] = part.rho
        sat[sl] = part.sat
        rho_c[sl] = part.rho_c
        sat_c[sl] = part.sat_c
        left[sl] = part.left
        blew[sl] = part.blew
        acc["g"] = max(acc["g"], part.gmax)
        acc["f"] = max(acc["f"], part.fmax)
        if progress is not None:
            progress(sl.stop, trials)

    starts = range(0, trials, chunk)
    if is_serial(executor):
        ctx = _Context(scorer, f_cl, fam, domain, H, dt, sim, _channel(task))
        for s in starts:
            absorb(_simulate_chunk(ctx, s, X0[s:min(trials, s + chunk)]))
    else:
        recipe = task_recipe(task)
        params = (family, delta, seed, integrator, H, dt, domain)
        payloads = ((recipe, params, s, X0[s:min(trials, s + chunk)]) for s in starts)
        map_chunks(_mc_chunk, payloads, executor, on_result=lambda i, part: absorb(part))
    gmax, fmax = acc["g"], acc["f"]

    inside = ~left
    ok = sat & inside                      # satisfied: met the spec and stayed in the domain
    fam_names = _family_names(fam, np.arange(trials))
    counts: dict[str, int] = {}
    for nm in fam_names:
        counts[nm] = counts.get(nm, 0) + 1
    k_fail = int(trials - ok.sum())
    by_family: dict[str, int] = {nm: 0 for nm in counts}
    for i in np.flatnonzero(~ok):
        by_family[fam_names[i]] += 1
    scored = np.isfinite(rho) & inside
    finite = rho[scored]
    hist = _histogram(finite)
    viol_idx = np.flatnonzero(~ok)[:_MAX_VIOLATIONS]
    violations = [{"trial": int(i), "x0": x0_dict(names, X0[i]),
                   "robustness": None if not np.isfinite(rho[i]) else float(rho[i]),
                   "family": fam_names[i], "blew_up": bool(blew[i]),
                   "left_domain": bool(left[i])} for i in viol_idx]
    conjuncts = []
    for c, (text, _f) in enumerate(scorer.conjuncts or [("", None)]):
        rc = rho_c[:, c]
        fin = rc[inside & np.isfinite(rc)]
        conjuncts.append({"formula": text,
                          "min_robustness": float(fin.min()) if fin.size else None,
                          "satisfied": int(np.sum(sat_c[:, c] & inside)),
                          "histogram": _histogram(fin)})
    speed = fmax + delta
    margin = intersample_margin(gmax, speed, dt)
    trajectories = _representatives(task, scorer, fam, X0, rho, left, H, dt, sim, keep, domain)
    qs = {}
    if finite.size:
        for q in (0.0, 0.01, 0.05, 0.5, 0.95, 1.0):
            qs[str(q)] = float(np.quantile(finite, q))
    return {
        "trials": trials,
        "satisfied": int(ok.sum()),
        "min_robustness": float(finite.min()) if finite.size else None,
        "violation_upper95": clopper_pearson_upper(k_fail, trials),
        "left_domain": float(left.mean()),
        "left_domain_count": int(left.sum()),
        "in_domain_violations": int(np.sum(~sat & inside)),
        "delta": delta,
        "disturbances": counts,
        "violated": k_fail,
        "violations_by_family": by_family,
        "blew_up": int(blew.sum()),
        "family": family,
        "seed": seed,
        "draws_version": DRAWS_VERSION,
        "dt": dt,
        "dt_requested": dt_req,
        "horizon": H,
        "integrator": integrator,
        "state_names": names,
        "conjuncts": conjuncts,
        "histogram": hist,
        "robustness_quantiles": qs,
        "violations": violations,
        "intersample_margin": margin,
        "intersample": {"grad_h_max": gmax, "speed_max": speed, "dt": dt,
                        "note": "m = max‖∇h‖·max‖ẋ‖·dt/2 with the maxima sampled on the runs "
                                f"(every {STATS_STRIDE}th sample; "
                                "an estimate) and ‖ẋ‖ ≤ ‖f_cl(x)‖ + δ"},
        "initial_set": sv.description,
        "trajectories": trajectories,
    }


def _histogram(values: np.ndarray) -> dict[str, list]:
    if values.size == 0:
        return {"edges": [], "counts": []}
    lo, hi = float(values.min()), float(values.max())
    if lo == hi:
        lo, hi = lo - 0.5 * max(abs(lo), 1e-12), hi + 0.5 * max(abs(hi), 1e-12)
    counts, edges = np.histogram(values, bins=_HIST_BINS, range=(lo, hi))
    return {"edges": [float(e) for e in edges], "counts": [int(c) for c in counts]}


class _Batch:
    """The representatives' disturbance: row r is trial ``trials[r]`` of the family, or no
    disturbance where ``trials[r] < 0`` (the nominal run)."""

    state_feedback = True
    piecewise_constant = False

    def __init__(self, fam, trials: np.ndarray, X0: np.ndarray, n: int, H: float) -> None:
        self.rows = np.flatnonzero(trials >= 0)
        self.N, self.n = trials.size, n
        self.bound = None
        if self.rows.size:
            tr = trials[self.rows]
            if getattr(fam, "needs_x0", False):
                self.bound = fam.bind(tr, n, 0.0, H, x0=X0[self.rows])
            else:
                self.bound = fam.bind(tr, n, 0.0, H)

    def breakpoints(self) -> np.ndarray:
        return np.empty(0)

    def __call__(self, t: float, X: np.ndarray) -> np.ndarray:
        D = np.zeros((self.N, self.n))
        if self.bound is not None:
            D[self.rows] = self.bound(t, X[self.rows])
        return D


def _representatives(task, scorer, fam, X0, rho, left, H, dt, sim, keep, domain) -> list[dict]:
    """Re-simulate the worst trial, the undisturbed run from its x₀ (``nominal``) and a few
    typical trials, in one batch, fully recorded."""
    if keep <= 0:
        return []
    order_key = np.where(np.isfinite(rho), rho, -np.inf)  # blown-up trials are the worst
    pool = np.flatnonzero(~left) if (~left).any() else np.arange(rho.size)
    worst = int(pool[np.argmin(order_key[pool])])
    picks: list[tuple[str, int]] = [("worst", worst)]
    if keep >= 2:
        picks.append(("nominal", -1 - worst))
    n_typ = keep - len(picks)
    if n_typ > 0:
        finite = pool[np.isfinite(rho[pool])]
        if finite.size:
            srt = finite[np.argsort(rho[finite], kind="stable")]
            for q in np.linspace(0.0, 1.0, n_typ + 2)[1:-1]:
                i = int(srt[min(srt.size - 1, int(round(q * (srt.size - 1))))])
                if all(i != p for _, p in picks):
                    picks.append(("typical", i))
    trials = np.array([p if p >= 0 else -1 for _, p in picks], dtype=np.int64)
    X = np.array([X0[p if p >= 0 else -1 - p] for _, p in picks])
    ch = _channel(task)
    d = _Batch(fam, trials, X, X.shape[1] if ch is None else ch.m, H)
    res = sim(task.kernels.f_cl, X, H, dt, disturbance=d, domain=domain, record="full",
              trials=np.maximum(trials, 0), channel=ch)
    out = []
    for r, (label, p) in enumerate(picks):
        S = res.states[r]
        Hs_all = scorer.h_all(S)
        sig = {j: Hs_all[:, j][None] for j in range(len(scorer.kernels))}
        rr, ok = scorer.score(res.times, sig) if sig else (np.array([np.inf]), np.array([True]))
        keep_idx = downsample_index(res.times.size)
        Hs = Hs_all[keep_idx]
        out.append({
            "label": label,
            "trial": None if p < 0 else int(p),
            "x0": x0_dict(task.state_names, X[r]),
            "times": [float(t) for t in res.times[keep_idx]],
            "states": [[float(v) if np.isfinite(v) else None for v in row] for row in S[keep_idx]],
            "robustness": float(rr[0]) if np.isfinite(rr[0]) else None,
            "satisfied": bool(ok[0]) and not bool(res.left_domain[r]),
            "left_domain": bool(res.left_domain[r]),
            "predicates": {nm: [float(v) if np.isfinite(v) else None for v in Hs[:, j]]
                           for j, nm in enumerate(scorer.names)},
            "blew_up": bool(res.blew_up[r]),
        })
    return out
