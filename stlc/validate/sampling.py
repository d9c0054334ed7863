"""Seeded rejection sampling of a set ``S = box ∩ {x : member(x)}``.

**Reproducibility.**  Sample ``i`` depends only on ``(seed, i)``: it is the first accepted
candidate ``c_j = lo + u_j ⊙ (hi − lo)``, ``j = 0, 1, …``, where ``u_j ∈ [0, 1)ⁿ`` are the
counter-based draws ``0..n−1`` of trial i, stream j under the key ``K(seed, SAMPLE_TAG)``
(:func:`stlc.numerics.disturbances.draw_uniforms`, contract
:data:`~stlc.numerics.disturbances.DRAWS_VERSION`).  Candidates are drawn for all pending
samples at once, and the number drawn per round does not change which one is first accepted,
so sampling indices ``0..N−1`` at once, or ``start..start+m−1`` in chunks, gives identical
points.

**Never outside.**  A candidate is clipped into ``[lo, hi]`` (so rounding of ``lo + u·w``
cannot leave the box) and is accepted only if it is in the box *and* ``member`` holds: the
returned points are in S by construction, with the same membership test the caller uses.

**Too small to sample.**  A pilot of ``pilot`` candidates (pilot point k: draws of trial k,
stream 0 under the key ``K(seed, PILOT_TAG)``) estimates the acceptance rate ``p̂ = vol(S)/vol(box)``.  If the expected number
of candidates ``N/p̂`` exceeds ``budget`` (or no pilot point is accepted, in which case
``p < 3/pilot`` at about 95 % confidence, the "rule of three"), a :class:`UsageError` reports
the estimated volume fraction.  Every sample also has its own cap of draws; hitting it is the
same error (it happens with probability ``(1 − p)^cap``, i.e. essentially never when the pilot
passed).
"""

from __future__ import annotations

import math
from typing import Any, Callable

import numpy as np
from numpy.typing import NDArray

from ..errors import UsageError

__all__ = ["sample_set", "sample_initial", "acceptance_rate", "SAMPLE_TAG", "PILOT_TAG"]

#: spawn-key tags of the sampler's streams (disjoint from the disturbance families' tags 1..4)
SAMPLE_TAG = 1001
PILOT_TAG = 1002

Member = Callable[[NDArray[np.float64]], NDArray[np.bool_]]


def _box(box: Any) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    if hasattr(box, "lo") and hasattr(box, "hi"):
        lo, hi = box.lo, box.hi
    else:
        try:
            lo, hi = box
        except (TypeError, ValueError):
            raise UsageError("a set to sample needs a box: a Box or a pair (lo, hi)") from None
    lo = np.atleast_1d(np.asarray(lo, dtype=np.float64)).copy()
    hi = np.atleast_1d(np.asarray(hi, dtype=np.float64)).copy()
    if lo.shape != hi.shape or lo.ndim != 1 or lo.size == 0:
        raise UsageError(f"box bounds must be two vectors of the same length, got {lo.shape} and {hi.shape}")
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        raise UsageError("cannot sample an unbounded box: every bound must be finite")
    if np.any(lo > hi):
        i = int(np.flatnonzero(lo > hi)[0])
        raise UsageError(f"empty box: lower bound {lo[i]:g} > upper bound {hi[i]:g} in coordinate {i}")
    return lo, hi


def _seed(seed: Any) -> int:
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)) or int(seed) < 0:
        raise UsageError(f"a seed must be a non-negative integer, got {seed!r}")
    return int(seed)


def _accept(C: NDArray[np.float64], lo, hi, member: Member | None) -> NDArray[np.bool_]:
    ok = np.all((C >= lo) & (C <= hi), axis=1)
    if member is not None and C.shape[0]:
        with np.errstate(all="ignore"):
            m = np.asarray(member(C))
        if m.shape != (C.shape[0],):
            raise UsageError(f"the membership function returned shape {m.shape}, expected ({C.shape[0]},)")
        ok &= m.astype(bool)
    return ok


def _candidates(key, rows: NDArray[np.int64], stream: int, lo, hi) -> NDArray[np.float64]:
    """Candidate ``stream`` of each sample in ``rows``: ``(len(rows), n)``, clipped into the box."""
    from ..numerics.disturbances import draw_uniforms

    U = draw_uniforms(key, rows, stream, lo.size)
    return np.minimum(np.maximum(lo + U * (hi - lo), lo), hi)


def acceptance_rate(box: Any, member: Member | None = None, *, seed: int = 0,
                    pilot: int = 4096) -> tuple[float, int]:
    """``(p̂, accepted)``: the fraction of ``pilot`` uniform box points that lie in the set."""
    from ..numerics.disturbances import draw_key

    lo, hi = _box(box)
    key = draw_key(_seed(seed), PILOT_TAG)
    C = _candidates(key, np.arange(int(pilot), dtype=np.int64), 0, lo, hi)
    acc = int(np.count_nonzero(_accept(C, lo, hi, member)))
    return acc / float(pilot), acc


def sample_set(box: Any, n: int, *, member: Member | None = None, seed: int = 0, start: int = 0,
               budget: int = 2_000_000, pilot: int = 4096, what: str = "the set") -> NDArray[np.float64]:
    """``n`` points of ``S = box ∩ {member(x)}``: rows are samples ``start, …, start+n−1``.

    ``member(X) -> (N,) bool`` (None: the box itself).  ``budget`` caps the expected number of
    candidates ``n/p̂``; ``what`` names the set in error messages.  Returns ``(n, dim)``.
    """
    lo, hi = _box(box)
    seed = _seed(seed)
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
        raise UsageError(f"the number of samples must be a non-negative integer, got {n!r}")
    if isinstance(start, bool) or not isinstance(start, (int, np.integer)) or start < 0:
        raise UsageError(f"the first sample index must be a non-negative integer, got {start!r}")
    n, dim = int(n), lo.size
    out = np.empty((n, dim))
    if n == 0:
        return out
    if member is None:
        p = 1.0
    else:
        p, acc = acceptance_rate((lo, hi), member, seed=seed, pilot=pilot)
        if acc == 0 or n / p > budget:
            frac = (f"below {3.0 / pilot:.2g} (no point of {pilot} accepted)" if acc == 0
                    else f"about {p:.3g} ({acc} of {pilot} pilot points accepted)")
            raise UsageError(
                f"{what} is too small to sample: its volume fraction of the box is {frac}, so "
                f"{n} samples would need about {('>' if acc == 0 else '')}"
                f"{(n / max(p, 3.0 / pilot)):.3g} candidates (budget {budget:.3g})",
                hint="enlarge the set (box bounds or constraints), sample fewer points, or "
                     "describe it by a tighter box")
    # per-sample draw cap: P[a sample needs more than `cap` draws] = (1 − p)^cap ≤ 1e-12
    cap = int(min(budget, max(64, math.ceil(28.0 / p)))) if p < 1.0 else 1
    from ..numerics.disturbances import draw_key

    key = draw_key(seed, SAMPLE_TAG)
    index = np.arange(start, start + n, dtype=np.int64)
    pending = np.arange(n)
    drawn = 0  # candidates 0..drawn−1 of every pending sample were rejected
    m = 1 if p >= 0.9 else int(min(cap, max(2, math.ceil(2.0 / p))))
    while pending.size:
        # candidates drawn .. drawn+m−1 of every pending sample: (pending, m, dim)
        C = np.stack([_candidates(key, index[pending], drawn + j, lo, hi) for j in range(m)], axis=1)
        ok = _accept(C.reshape(-1, dim), lo, hi, member).reshape(pending.size, m)
        hit = ok.any(axis=1)
        first = np.argmax(ok, axis=1)
        rows = pending[hit]
        out[rows] = C[np.flatnonzero(hit), first[hit]]
        drawn += m
        pending = pending[~hit]
        if pending.size and drawn >= cap:
            i = int(pending[0]) + start
            raise UsageError(f"{what} is too small to sample: sample {i} found no point in {cap} draws "
                             f"(estimated volume fraction {p:.3g})",
                             hint="enlarge the set or describe it by a tighter box")
        m = int(min(cap, 2 * m))
    return out


def sample_initial(initial: Any, n: int, *, seed: int = 0, start: int = 0, budget: int = 2_000_000,
                   what: str = "the initial set") -> NDArray[np.float64]:
    """Sample an :class:`stlc.task.InitialSet` (``.box`` and ``.contains``), or anything with a
    box (``.box`` or ``.lo/.hi``) and an optional ``.contains``; constraints-free boxes skip the
    pilot."""
    box = getattr(initial, "box", initial)
    member = getattr(initial, "contains", None)
    if member is not None and not getattr(initial, "constraints", True):
        member = None  # a plain box: the box test is all there is
    return sample_set(box, n, member=member, seed=seed, start=start, budget=budget, what=what)
