"""The data of the report's phase-plane figure: the binding conjunct's proven tube, the safe set
in a plane, and a few Monte Carlo trajectories at the certified δ from the tube's initial box.

A report is a pure function of its certificate, so what the figure needs beyond the tube (which
the tube method's evidence records) is computed here, once, and written to the certificate's
``phase_plane``:

* the *binding conjunct*: the one whose certified value is δᵀ (Theorem 3's minimum), decided by
  a method that records a tube (``linearised``, ``paved``: the binding cell's tube, ``tvlin``);
* a few Monte Carlo runs (``FAMILIES``, seeded; at most ``samples`` samples of each kept) at δᵀ
  from the tube's initial box
  (X₀'s hull, or the paving's binding cell), so that every run drawn must lie in the tube: the
  tube holds for every x₀ in that box and every ‖d‖ ≤ δᵀ ≤ the tube's δ;
* the *binding predicate*: the conjunct's predicate with the lowest value on those runs, and the
  time and run where it is lowest;
* the *plane*: the two states along which that predicate varies most over the tube
  (Σ |∂h/∂x_j| · tube width_j over the runs' samples), ties broken by the tube's width relative
  to the domain;
* the predicate on a ``grid`` × ``grid`` grid of that plane (the tube's hull and the runs', with
  a margin, within the domain), the other states held at the worst run's state at the binding
  time (``held``): its zero level set is the safe set's boundary in that plane.
"""

from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

import numpy as np

from ..spec import ir


def _binding_conjunct(conjuncts: Sequence[Mapping], delta: float) -> tuple[int, Mapping, Mapping] | None:
    """(index, conjunct JSON, tube) of the conjunct whose certified value is δᵀ and whose chosen
    method recorded a tube; None when there is none."""
    best = None
    for i, c in enumerate(conjuncts):
        v = c.get("certified")
        if not isinstance(v, (int, float)) or c.get("unbounded"):
            continue
        chosen = next((m for m in c.get("methods") or () if m.get("status") == "chosen"), None)
        tube = (chosen or {}).get("evidence", {}) or {}
        tube = tube.get("tube") if isinstance(tube, Mapping) else None
        if not isinstance(tube, Mapping) or not tube.get("lo"):
            continue
        if best is None or v < best[1].get("certified"):
            best = (i, c, tube)
    if best is None or not math.isclose(float(best[1]["certified"]), float(delta), rel_tol=1e-9, abs_tol=0.0):
        return None
    return best


def _binding(conjuncts: Sequence[Mapping], delta: float | None) -> tuple[int, Mapping, Mapping] | None:
    """:func:`_binding_conjunct` for a finite δᵀ ≥ 0 (None otherwise)."""
    if delta is None or not (math.isfinite(delta) and delta >= 0):
        return None
    return _binding_conjunct(conjuncts, delta)


def phase_plane_inputs(conjuncts: Sequence[Mapping], delta: float | None) -> dict | None:
    """What :func:`phase_plane` depends on besides the task, its seed and dt: δᵀ, the binding
    conjunct and its tube (no timings), as data for a cache key; None when there is no figure."""
    found = _binding(conjuncts, delta)
    if found is None:
        return None
    i, conj, tube = found
    return {"delta": float(delta), "conjunct": i, "formula": conj.get("formula"), "tube": dict(tube),
            "families": [list(f) for f in FAMILIES]}


#: the runs drawn: (disturbance family, trials), each seeded with the check's seed; the optimal-control
#: adversary pushes its runs to the tube's edge, the others show typical behaviour (a "mixed" batch
#: would re-run the adversary for every representative, three times the cost)
FAMILIES = (("adversarial", 2), ("smooth", 3), ("piecewise", 3))


def phase_plane(task, conjuncts: Sequence[Mapping], delta: float | None, *, seed: int = 0,
                dt: float | None = None, grid: int = 41, samples: int = 120) -> dict | None:
    """The ``phase_plane`` block of the certificate (module docstring), or None when no
    conjunct's δ, equal to δᵀ = ``delta``, comes with a recorded tube."""
    from ..spec.fragments import classify
    from ..errors import UsageError
    from ._common import downsample_index
    from .montecarlo import validate

    found = _binding(conjuncts, delta)
    if found is None:
        return None
    i, conj, tube = found
    names = list(task.state_names)
    if len(names) < 2 or list(tube.get("states") or ()) != names:
        return None
    box = tube.get("initial") or {}
    if not all(isinstance(box.get(nm), (list, tuple)) and len(box[nm]) == 2 for nm in names):
        return None       # a tube that does not say where it starts: no run can be checked against it
    lo0 = np.array([float(box[nm][0]) for nm in names])
    hi0 = np.array([float(box[nm][1]) for nm in names])
    t_delta = float(tube["delta"]) if isinstance(tube.get("delta"), (int, float)) else float(delta)
    d = min(float(delta), t_delta)
    runs = []
    used_dt = None
    for family, n in FAMILIES:
        try:
            mc = validate(task, delta=d, trials=n, seed=seed, family=family, dt=dt, initial=((lo0, hi0), None),
                          keep=n)
        except UsageError:       # e.g. the adversary needs predicates with a horizon
            continue
        used_dt = mc.get("dt")
        for r in mc.get("trajectories") or ():
            if r.get("states"):
                # a subset of each run's samples (every sample drawn is one the tube must contain)
                keep = downsample_index(len(r["states"]), samples)
                runs.append({**r, "family": family, "times": [r["times"][k] for k in keep],
                             "states": [r["states"][k] for k in keep]})
    if not runs:
        return None
    # one "worst" run over all the families (the lowest robustness), the others by their family
    rob = [r.get("robustness") if isinstance(r.get("robustness"), (int, float)) else math.inf for r in runs]
    k_worst = int(np.argmin(rob))
    for k, r in enumerate(runs):
        r["label"] = "worst" if k == k_worst else "undisturbed" if r.get("label") == "nominal" else r["family"]
    formula = classify(task.spec.formula)[i].formula
    preds = ir.predicates(formula)
    kernels = [task.kernels.for_pred(p) for p in preds]
    # the binding predicate: the lowest value on the runs; the worst run and time with it
    best = None
    for r in runs:
        S = np.array([[np.nan if v is None else v for v in row] for row in r["states"]], dtype=float)
        with np.errstate(all="ignore"):
            for k in kernels:
                h = np.asarray(k.h(S), dtype=float).reshape(-1)
                if np.isfinite(h).any():
                    j = int(np.nanargmin(h))
                    if best is None or h[j] < best[0]:
                        best = (float(h[j]), k, S[j], float(r["times"][j]))
    if best is None:
        return None
    _, kern, held_x, held_t = best
    tlo, thi = np.array(tube["lo"], dtype=float), np.array(tube["hi"], dtype=float)
    width = np.max(thi, axis=0) - np.min(tlo, axis=0)
    scale = np.where(task.domain.hi > task.domain.lo, task.domain.hi - task.domain.lo, 1.0)
    samples = np.concatenate([np.array([[np.nan if v is None else v for v in row] for row in r["states"]],
                                       dtype=float) for r in runs])
    samples = samples[np.all(np.isfinite(samples), axis=1)]
    with np.errstate(all="ignore"):
        G = np.asarray(kern.grad_h(samples), dtype=float).reshape(samples.shape[0], -1)
    dep = np.nansum(np.where(np.isfinite(G), np.abs(G), 0.0), axis=0) * width
    rel = width / scale
    order = sorted(range(len(names)), key=lambda j: (-dep[j], -rel[j], j))
    ax = sorted(order[:2])
    ranges = []
    for j in ax:
        a = min(float(np.min(tlo[:, j])), float(np.min(samples[:, j])) if samples.size else math.inf)
        b = max(float(np.max(thi[:, j])), float(np.max(samples[:, j])) if samples.size else -math.inf)
        pad = 0.12 * (b - a) if b > a else 0.05 * scale[j]
        ranges.append((max(float(task.domain.lo[j]), a - pad), min(float(task.domain.hi[j]), b + pad)))
    xs = np.linspace(*ranges[0], grid)
    ys = np.linspace(*ranges[1], grid)
    XX, YY = np.meshgrid(xs, ys)
    P = np.repeat(held_x[None, :], XX.size, axis=0)
    P[:, ax[0]], P[:, ax[1]] = XX.ravel(), YY.ravel()
    with np.errstate(all="ignore"):
        H = np.asarray(kern.h(P), dtype=float).reshape(grid, grid)
    held = {nm: float(held_x[j]) for j, nm in enumerate(names) if j not in ax}
    return {
        "conjunct": i, "formula": conj.get("formula"), "method": conj.get("method"),
        "delta": d, "tube_delta": t_delta, "axes": [names[j] for j in ax],
        "predicate": kern.name, "held": held, "held_time": held_t,
        "grid": {"x": xs.tolist(), "y": ys.tolist(),
                 "h": [[float(v) if math.isfinite(v) else None for v in row] for row in H]},
        "initial": {nm: [float(a), float(b)] for nm, a, b in zip(names, lo0, hi0)},
        "trials": len(runs), "seed": seed, "family": ", ".join(f"{f} ({n})" for f, n in FAMILIES), "dt": used_dt,
        "trajectories": [{"label": r.get("label"), "family": r["family"], "x0": r.get("x0"), "times": r["times"],
                          "states": r["states"], "robustness": r.get("robustness")} for r in runs],
    }


__all__ = ["phase_plane"]
