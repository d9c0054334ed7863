"""Monte Carlo validation: N seeded, disturbed runs scored with the spec's robustness.

The paper (Akella & Ames, §IV) validates its bounds with 1,000 randomly disturbed runs; this is
that experiment, reproducible and chunked:

* **Initial states**: trial i starts at sample i of :func:`stlc.validate.sampling.sample_set`
  on X₀ (or the caller's set, e.g. the certified set), which depends only on ``(seed, i)``.
* **Disturbances**: ``‖d(t)‖₂ ≤ δ`` from one family of :mod:`stlc.numerics.disturbances`
  (``mixed`` cycles constant / piecewise / smooth / adversarial by trial index), seeded with
  ``seed`` and bound to the *global* trial indices, so trial i's draws depend only on
  ``(seed, i)``.
* **Simulation**: RK4 (or ``solve_ivp``) from t = 0 to the spec's horizon ``hrz(φ)``
  (:func:`stlc.spec.ir.horizon`), disturbance held per step; only the predicate signals are
  recorded, so memory is ``O(chunk · T · P)``.
* **Scoring**: ``ρ(φ, 0)`` by :func:`stlc.numerics.robustness.robustness`; a trial satisfies
  the spec if ``ρ > 0`` (at ``ρ = 0`` exactly, the Boolean semantics decide).  A trial that
  blows up (NaN/inf) is *violated* and unscored (``robustness`` null), and is counted in
  ``blew_up``; ``min_robustness`` is the minimum over scored trials.

Because every trial depends only on ``(seed, i)`` and all kernels are row-wise, the result is
bit-for-bit the same for any ``chunk``.  The representative trajectories are re-simulated alone
with full recording, which for the same reason reproduces the chunked run exactly.

``violation_upper95`` is the one-sided Clopper–Pearson bound: with k violations in N trials,
``p_upper = Beta⁻¹(0.95; k + 1, N − k)`` (e.g. 0.002991 for k = 0, N = 1000).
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
from ._common import Scorer, downsample_index, grad_norms, pick_dt, set_view, x0_dict

__all__ = ["validate", "FAMILIES"]

FAMILIES = ("mixed", "constant", "piecewise", "smooth", "adversarial")
_HIST_BINS = 30
_MAX_VIOLATIONS = 10


def _family(name: str, delta: float, seed: int, scorer: Scorer):
    from ..numerics.disturbances import make_family

    if name not in FAMILIES:
        from ..errors import did_you_mean
        raise UsageError(f"unknown disturbance family {name!r}",
                         hint=did_you_mean(str(name), FAMILIES, what="families"))
    preds = [(k.h, k.grad_h) for k in scorer.kernels]
    if name == "adversarial" and not preds:
        raise UsageError("the adversarial family needs at least one predicate in the formula")
    return make_family(name, delta, seed=seed, predicates=preds or None)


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


@dataclass(frozen=True)
class _Part:
    """One chunk's results: trials ``start … start + len(rho) − 1``, and the sampled maxima."""

    start: int
    rho: np.ndarray
    sat: np.ndarray
    left: np.ndarray
    blew: np.ndarray
    gmax: float
    fmax: float


STATS_STRIDE = 10   # samples between evaluations of the sampled maxima (see _simulate_chunk)


def _simulate_chunk(ctx: _Context, start: int, X0c: np.ndarray) -> _Part:
    """Simulate and score trials ``start, start+1, …`` from the initial states ``X0c``.

    Disturbances are bound to the global trial indices, so the part depends only on
    ``(seed, start, X0c)``, not on which process computes it.
    """
    scorer, f_cl = ctx.scorer, ctx.f_cl
    idx = np.arange(start, start + X0c.shape[0], dtype=np.int64)
    stats = {"g": 0.0, "f": 0.0}
    buf: dict[int, list] = {j: [] for j in range(len(scorer.kernels))}

    T = int(round(ctx.H / ctx.dt)) if ctx.dt > 0 else 0

    def observe(k, t, X):
        H_ = scorer.h_all(X)
        for j in buf:
            buf[j].append(H_[:, j])
        # the sampled maxima of ‖f_cl‖ and ‖∇h‖ only feed the reported inter-sample margin (an
        # estimate); every STATS_STRIDE-th sample and the last one are plenty for that
        if k % STATS_STRIDE and k < T:
            return
        ok = np.isfinite(X).all(axis=1)
        if ok.any():
            Xo = X[ok]
            with np.errstate(all="ignore"):
                F = np.asarray(f_cl(Xo), dtype=np.float64)
            fn = np.sqrt(np.sum(F * F, axis=1))
            fn = fn[np.isfinite(fn)]
            if fn.size:
                stats["f"] = max(stats["f"], float(fn.max()))
            stats["g"] = max(stats["g"], float(grad_norms(scorer.kernels, Xo).max()))

    res = ctx.sim(f_cl, X0c, ctx.H, ctx.dt, disturbance=ctx.fam, domain=ctx.domain,
                  record=observe, trials=idx)
    sig = {j: np.stack(buf[j], axis=1) for j in buf}
    r, ok = scorer.score(res.times, sig) if sig else (np.full(idx.size, np.inf), np.ones(idx.size, bool))
    return _Part(int(start), np.asarray(r, dtype=np.float64), np.asarray(ok, dtype=bool),
                 np.asarray(res.left_domain, dtype=bool), np.asarray(res.blew_up, dtype=bool),
                 stats["g"], stats["f"])


_CONTEXTS = WorkerCache()


def _worker_context(recipe: bytes, params: tuple) -> _Context:
    key = hashlib.sha256(recipe + pickle.dumps(params)).digest()

    def build() -> _Context:
        family, delta, seed, integrator, H, dt, domain = params
        task = task_from_recipe(recipe)
        scorer = Scorer(SimpleNamespace(spec=task.spec, kernels=task.kernels))
        fam = _family(family, delta, seed, scorer)
        return _Context(scorer, task.kernels.f_cl, fam, domain, H, dt, _sim(integrator))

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
    trajectories returned (the worst, the nominal run, and ``keep − 2`` typical ones at evenly
    spaced robustness quantiles).  ``progress(done, total)`` is called after each chunk.
    ``executor``: None (this process) or an executor of :func:`stlc.parallel.get_executor`
    (process pool, Dask); the chunks of global trial indices ``[s, s + chunk)`` are simulated
    by the module-level :func:`_mc_chunk` and reduced in chunk order, so the result is
    bit-for-bit the one of the serial run, for any executor and number of workers.

    Keys: trials, satisfied, min_robustness, violation_upper95, left_domain, delta,
    disturbances, histogram, trajectories, state_names, dt, horizon, integrator, seed, family,
    blew_up, violations, violations_by_family, intersample_margin, intersample, initial_set, robustness_quantiles.
    """
    from ..numerics.simulate import intersample_margin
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
    dt = pick_dt(task, dt)
    H = scorer.horizon
    fam = _family(family, delta, seed, scorer)
    sv = set_view(task, initial)
    X0 = sample_set((sv.lo, sv.hi), trials, member=sv.member, seed=seed,
                    what="the initial set" if initial is None else "the given set")
    f_cl = task.kernels.f_cl
    domain = (task.domain.lo, task.domain.hi)
    names = list(task.state_names)

    rho = np.empty(trials)
    sat = np.empty(trials, dtype=bool)
    left = np.empty(trials, dtype=bool)
    blew = np.empty(trials, dtype=bool)
    acc = {"g": 0.0, "f": 0.0}

    def absorb(part: "_Part") -> None:  # called in chunk order; every reduction is exact
        sl = slice(part.start, part.start + part.rho.size)
        rho[sl] = part.rho
        sat[sl] = part.sat
        left[sl] = part.left
        blew[sl] = part.blew
        acc["g"] = max(acc["g"], part.gmax)
        acc["f"] = max(acc["f"], part.fmax)
        if progress is not None:
            progress(sl.stop, trials)

    starts = range(0, trials, chunk)
    if is_serial(executor):
        ctx = _Context(scorer, f_cl, fam, domain, H, dt, sim)
        for s in starts:
            absorb(_simulate_chunk(ctx, s, X0[s:min(trials, s + chunk)]))
    else:
        recipe = task_recipe(task)
        params = (family, delta, seed, integrator, H, dt, domain)
        payloads = ((recipe, params, s, X0[s:min(trials, s + chunk)]) for s in starts)
        map_chunks(_mc_chunk, payloads, executor, on_result=lambda i, part: absorb(part))
    gmax, fmax = acc["g"], acc["f"]

    fam_names = _family_names(fam, np.arange(trials))
    counts: dict[str, int] = {}
    for nm in fam_names:
        counts[nm] = counts.get(nm, 0) + 1
    k_viol = int(trials - sat.sum())
    by_family: dict[str, int] = {nm: 0 for nm in counts}
    for i in np.flatnonzero(~sat):
        by_family[fam_names[i]] += 1
    scored = np.isfinite(rho)
    finite = rho[scored & np.isfinite(rho)]
    hist = _histogram(finite)
    viol_idx = np.flatnonzero(~sat)[:_MAX_VIOLATIONS]
    violations = [{"trial": int(i), "x0": x0_dict(names, X0[i]),
                   "robustness": None if not np.isfinite(rho[i]) else float(rho[i]),
                   "family": fam_names[i], "blew_up": bool(blew[i]),
                   "left_domain": bool(left[i])} for i in viol_idx]
    speed = fmax + delta
    margin = intersample_margin(gmax, speed, dt)
    trajectories = _representatives(task, scorer, fam, X0, rho, blew, sv, H, dt, sim, keep, domain)
    qs = {}
    if finite.size:
        for q in (0.0, 0.01, 0.05, 0.5, 0.95, 1.0):
            qs[str(q)] = float(np.quantile(finite, q))
    return {
        "trials": trials,
        "satisfied": int(sat.sum()),
        "min_robustness": float(finite.min()) if finite.size else None,
        "violation_upper95": clopper_pearson_upper(k_viol, trials),
        "left_domain": float(left.mean()),
        "delta": delta,
        "disturbances": counts,
        "violated": k_viol,
        "violations_by_family": by_family,
        "blew_up": int(blew.sum()),
        "family": family,
        "seed": seed,
        "dt": dt,
        "horizon": H,
        "integrator": integrator,
        "state_names": names,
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


def _representatives(task, scorer, fam, X0, rho, blew, sv, H, dt, sim, keep, domain) -> list[dict]:
    """Re-simulate the worst, a nominal and a few typical trials alone, fully recorded."""
    if keep <= 0:
        return []
    order_key = np.where(np.isfinite(rho), rho, -np.inf)  # blown-up trials are the worst
    worst = int(np.argmin(order_key))
    picks: list[tuple[str, int | None]] = [("worst", worst)]
    if keep >= 2:
        picks.append(("nominal", None))
    n_typ = keep - len(picks)
    if n_typ > 0:
        finite = np.flatnonzero(np.isfinite(rho))
        if finite.size:
            srt = finite[np.argsort(rho[finite], kind="stable")]
            for q in np.linspace(0.0, 1.0, n_typ + 2)[1:-1]:
                i = int(srt[min(srt.size - 1, int(round(q * (srt.size - 1))))])
                if all(i != p for _, p in picks):
                    picks.append(("typical", i))
    out = []
    f_cl = task.kernels.f_cl
    for label, i in picks:
        if i is None:
            centre = 0.5 * (sv.lo + sv.hi)
            x0 = centre if sv.contains(centre[None])[0] else X0[0]
            res = sim(f_cl, x0[None], H, dt, disturbance=None, domain=domain, record="full")
        else:
            x0 = X0[i]
            res = sim(f_cl, x0[None], H, dt, disturbance=fam, domain=domain, record="full",
                      trials=np.array([i]))
        S = res.states[0]
        sig = {j: scorer.h_all(S)[:, j][None] for j in range(len(scorer.kernels))}
        r, ok = scorer.score(res.times, sig) if sig else (np.array([np.inf]), np.array([True]))
        keep_idx = downsample_index(res.times.size)
        Hs = scorer.h_all(S[keep_idx])
        out.append({
            "label": label,
            "trial": i,
            "x0": x0_dict(task.state_names, x0),
            "times": [float(t) for t in res.times[keep_idx]],
            "states": [[float(v) if np.isfinite(v) else None for v in row] for row in S[keep_idx]],
            "robustness": float(r[0]) if np.isfinite(r[0]) else None,
            "satisfied": bool(ok[0]),
            "predicates": {nm: [float(v) if np.isfinite(v) else None for v in Hs[:, j]]
                           for j, nm in enumerate(scorer.names)},
            "blew_up": bool(res.blew_up[0]),
        })
    return out
