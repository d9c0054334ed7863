"""Vectorised quantitative semantics of STL over ``(batch, time)`` arrays.

Semantics (Donzé–Maler, on samples)
===================================

A trace is sampled at strictly increasing times ``t_0 < t_1 < ... < t_{T-1}`` (uniform or not).
For a sample ``k`` and an interval ``[a, b]`` the *window* is the set of samples

    W_k[a,b] = { j : t_k + a ≤ t_j ≤ t_k + b }                      (closed, cut at the trace end)

so a window that runs past ``t_{T-1}`` uses only the samples present, and a window between two
samples of a sparse trace may hold no sample at all.  A past operator uses the mirrored window

    P_k[a,b] = { j : t_k − b ≤ t_j ≤ t_k − a }                      (closed, cut at the trace start)

Robustness at sample ``k``:

    ρ(true, k)          = +∞                       ρ(false, k)        = −∞
    ρ(h ≥ 0, k)         = h(t_k)                   (also for the strict h > 0)
    ρ(l == r, k)        = −|l − r|(t_k)            ρ(l != r, k)       = |l − r|(t_k)   (strict)
    ρ(¬φ, k)            = −ρ(φ, k)
    ρ(φ1 ∧ ... ∧ φn, k) = min_i ρ(φi, k)           ρ(φ1 ∨ ... ∨ φn, k) = max_i ρ(φi, k)
    ρ(φ ↔ ψ, k)         = max( min(ρφ, ρψ), −max(ρφ, ρψ) )       = ρ((φ ∧ ψ) ∨ (¬φ ∧ ¬ψ))
    ρ(φ xor ψ, k)       = −ρ(φ ↔ ψ, k)             = min( max(ρφ, ρψ), −min(ρφ, ρψ) )
    ρ(G[a,b] φ, k)      = min_{j ∈ W_k[a,b]} ρ(φ, j)
    ρ(F[a,b] φ, k)      = max_{j ∈ W_k[a,b]} ρ(φ, j)
    ρ(φ U[a,b] ψ, k)    = max_{j ∈ W_k[a,b]} min( ρ(ψ, j), min_{i ∈ [k, j]} ρ(φ, i) )
    ρ(H[a,b] φ, k)      = min_{j ∈ P_k[a,b]} ρ(φ, j)
    ρ(O[a,b] φ, k)      = max_{j ∈ P_k[a,b]} ρ(φ, j)
    ρ(φ S[a,b] ψ, k)    = max_{j ∈ P_k[a,b]} min( ρ(ψ, j), min_{i ∈ [j, k]} ρ(φ, i) )
    ρ(X φ, k)           = ρ(φ, k + 1),   +∞ at the last sample          (weak next)
    ρ(prev φ, k)        = ρ(φ, k − 1),   +∞ at the first sample         (weak previous)
    ρ(rise(φ), k)       = ρ(φ ∧ prev ¬φ, k)  = min( ρ(φ, k), −ρ(φ, k − 1) ),   ρ(φ, 0) at k = 0
    ρ(fall(φ), k)       = ρ(¬φ ∧ prev φ, k)  = min( −ρ(φ, k), ρ(φ, k − 1) ),   −ρ(φ, 0) at k = 0

An operator written without an interval has ``[a, b] = [0, ∞]``: ``G φ``, ``F φ`` and ``φ U ψ``
run to the end of the trace, ``O φ``, ``H φ`` and ``φ S ψ`` from its start.

The until and the since are the *closed* ones: φ must hold on ``[t, t']`` (``[t', t]``)
including ``t'`` itself; RTAMT uses ``[t, t')`` (``(t', t]``), so our closed ``φ U ψ`` equals
RTAMT's ``φ U (φ ∧ ψ)``, and the same for ``S``.  ``a → b`` reaches this module as ``¬a ∨ b``.

**Iff and xor.**  ``ρ(φ ↔ ψ)`` is the robustness of its definition (φ ∧ ψ) ∨ (¬φ ∧ ¬ψ): its
sign is the Boolean truth (positive iff both hold or both fail, with |ρ| = min(|ρφ|, |ρψ|)).
RTAMT scores iff as −|ρφ − ρψ| and xor as |ρφ − ρψ|; that value is never positive for iff (a
satisfied ``p <-> q`` with ρp = 1, ρq = 2 gets −1), so it does not say whether iff holds.

**Next and previous** are defined on samples: one sample ahead or back, whatever the time step.
They are *weak* at the trace ends (+∞ where no next or previous sample exists), as in RTAMT, so
``rise(φ)`` at the first sample is ρ(φ, 0): a signal that holds at t₀ rose at t₀.

**Empty windows.** ``min`` over no sample is ``+∞`` and ``max`` over no sample is ``−∞``: so
``G`` and ``H`` over an empty window are ``+∞`` and ``F``, ``U``, ``O`` and ``S`` are ``−∞`` (a past
window is empty near the trace start, e.g. ``O[1,2] φ`` before t₀ + 1).  These are the identities of
min and max, which keeps ``G φ ≡ ¬F¬φ`` exact, matches the Boolean reading (a universal over
nothing holds, an existential over nothing fails), and makes the value at the end of a trace the
limit of shrinking windows.  Callers who need "undecided" instead compare the horizon
(:func:`stlc.spec.ir.horizon`) with the trace length; :mod:`stlc.monitor` warns.

**Time tolerance.** ``t_k + a`` is computed in floating point, so on a grid ``t_k = k·dt`` a
sample meant to sit exactly on a window boundary may miss it by an ulp.  Window boundaries are
therefore widened by ``ε = 1e-6 · min_k (t_{k+1} − t_k)`` (:func:`time_tolerance`), far below any
sampling step, so a window is ``{ j : t_k + a − ε ≤ t_j ≤ t_k + b + ε }``.  The reference
interpreter in ``tests/reference`` uses the same rule.

Algorithms and cost
===================

Windows are index ranges ``[lo_k, hi_k]`` from :func:`numpy.searchsorted`; both ends are
non-decreasing in ``k`` (:func:`window_bounds`).  ``B`` is the batch, ``T`` the samples, ``W``
the largest window (in samples).  Everything is vectorised over the batch and time; no Python
loop runs over samples.

*G and F* (:func:`sliding_min`, :func:`sliding_max`): van Herk / Gil-Werman per *length class*.
A window of ``n`` samples has class ``c = ⌊log₂ n⌋``; with ``L = 2^c`` (so ``L ≤ n < 2L``)

    max x[s..e] = max( M_L[s], M_L[e − L + 1] ),    M_L[i] = max x[i .. i+L−1]

(the two length-``L`` pieces overlap and cover ``[s, e]``; max is idempotent), and ``M_L`` is one
van Herk pass: split the padded array into blocks of ``L``, take a prefix max ``P`` and a suffix
max ``S`` inside every block (``ufunc.accumulate`` on a reshaped array), then
``M_L[i] = max(S[i], P[i+L−1])``.  Each class present costs O(B·T), so G/F cost O(B·T·C) where
``C`` is the number of distinct classes among the windows.  Windows that reach the last sample
may be extended into the identity padding at no cost to the result, and take the class of the
interior windows; so on a uniform grid ``C = 1`` and G/F are O(B·T) whatever ``W``.  When every
window reaches the last sample (an unbounded ``G φ``, or a trace shorter than the window) one
suffix accumulation answers them all.  On a
non-uniform trace ``C ≤ 1 + log₂(n_max / n_min)`` (the spread of window lengths), at most
``1 + log₂ W``.

*Until* (:func:`until_signal`).  For a non-empty window ``[s, e] = [lo_k, hi_k]`` (``s ≥ k``)
the min over ``[k, j]`` splits at ``s``: ``min φ[k..j] = min(min φ[k..s], min φ[s..j])``, and
``max_j min(A, c_j) = min(A, max_j c_j)``, so

    ρ(φ U ψ, k) = min( A_k, U(s, e) ),    A_k = min φ[k .. s],
    U(s, e)     = max_{j ∈ [s, e]} min( ψ_j, min φ[s..j] ).

``A`` is a sliding min over the monotone windows ``[k, lo_k]``.  ``U`` satisfies
``U(s, e) = min(φ_s, max(ψ_s, U(s+1, e)))`` with ``U(e+1, e) = −∞``; that is, with the clip maps
``f_j(x) = min(α_j, max(β_j, x))``, ``α_j = φ_j``, ``β_j = min(φ_j, ψ_j)``,

    U(s, e) = (f_s ∘ f_{s+1} ∘ ... ∘ f_e)(−∞).

Clip maps are closed under composition,

    (α₁, β₁) ∘ (α₂, β₂) = ( min(α₁, max(β₁, α₂)), max(β₁, β₂) ),   value at −∞: min(α, β),

and every clip map is idempotent (``f ∘ f = f``), so the composition over ``[s, e]`` equals the
composition of the two overlapping pieces ``[s, s+L−1]`` and ``[e−L+1, e]`` (the overlap is
applied twice, which changes nothing): a sparse table over this monoid.  Level ``c`` is built
from level ``c−1`` by one vectorised composition, and the queries of class ``c`` are answered
before level ``c+1`` overwrites it, so memory stays O(B·T) and the cost is O(B·T·log W).
This is the one operator that is not O(T): the composition has no inverse and no
``ufunc.accumulate``, and a linear-time form would need a sequential scan.

*Past operators* are the future ones on the time-reversed arrays: with ``r = T − 1 − k`` a past
window ``[lo_k, hi_k]`` becomes the future-like window ``[T − 1 − hi_k, T − 1 − lo_k]``, and

    ρ(φ S ψ, k) = max_{j ∈ [lo_k, hi_k]} min(ψ_j, min φ[j..k])

becomes the until of the reversed signals (:func:`since_signal`), so ``O``/``H`` cost what
``F``/``G`` cost and ``S`` what ``U`` costs; windows cut at the trace start become windows cut at
the end, which the one-class rule above covers.  ``X``, ``prev``, ``rise``, ``fall``, ``↔`` and
``xor`` are O(B·T) shifts and min/max.

All operations are min, max and negation, so every value is exactly one of the predicate
values (or ±∞): results are exact, and equal the reference interpreter bit for bit.

*Interval robustness* (:func:`robustness_bounds`, one node at a time :func:`bounds_step`): a
lower and an upper signal per subformula from a lower and an upper signal per predicate, with
the same windows and kernels: every operator is monotone in each operand except ¬ (which swaps
the bounds) and ↔ / xor (written as min/max of the operands and their negations), so
``lo ≤ ρ ≤ hi`` holds whenever each predicate lies between its bounds.  With ``open_end`` the
trace may continue after its last sample with unknown values (the online monitor's RoSI
bounds); without it, windows are cut at the end as above.

The formula is walked with an explicit stack (5000-deep formulas are fine); shared subformulas
(the same object) are evaluated once.  The function is pure: no state survives a call.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Mapping, Union

import numpy as np
from numpy.typing import NDArray

from ..errors import UsageError
from ..spec import ir

__all__ = [
    "Robustness",
    "robustness",
    "robustness_at_start",
    "window_bounds",
    "time_tolerance",
    "sliding_min",
    "sliding_max",
    "until_signal",
    "since_signal",
    "past_sliding_min",
    "past_sliding_max",
    "iff_signal",
    "robustness_bounds",
    "bounds_step",
    "TIME_RTOL",
]

#: relative time tolerance, as a fraction of the smallest sampling step
TIME_RTOL = 1e-6

SignalSource = Union[Callable[[ir.Pred], NDArray], Mapping[ir.Pred, NDArray]]


@dataclass(frozen=True, eq=False)
class Robustness:
    """The robustness of one formula over a batch of traces sharing a time vector.

    ``times`` (T,), ``signal`` (B, T) with ``signal[b, k] = ρ(φ, trace b, t_k)``, ``value`` (B,)
    the robustness at t = 0.  With ``binding=True`` in :func:`robustness`,
    ``binding_index[b]`` is the sample whose predicate value *is* ``value[b]`` (``−1`` when the
    value is ±∞ from a constant or an empty window) and ``binding_predicate[b]`` that
    predicate; otherwise both are None.  Arrays are read-only.
    """

    times: NDArray[np.float64]
    signal: NDArray[np.float64]
    value: NDArray[np.float64]
    binding_index: NDArray[np.int64] | None = None
    binding_predicate: tuple[ir.Pred | None, ...] | None = None

    @property
    def binding_time(self) -> NDArray[np.float64] | None:
        """``t[binding_index]`` per trace (NaN where there is no binding sample)."""
        if self.binding_index is None:
            return None
        idx = self.binding_index
        out = np.full(idx.shape, np.nan)
        ok = idx >= 0
        out[ok] = self.times[idx[ok]]
        return out


# --------------------------------------------------------------------------- windows


def time_tolerance(times: NDArray) -> float:
    """ε = TIME_RTOL · min_k (t_{k+1} − t_k): the slack on window boundaries (0 for T < 2)."""
    t = np.asarray(times, dtype=np.float64)
    if t.size < 2:
        return 0.0
    return TIME_RTOL * float(np.min(np.diff(t)))


def window_bounds(times: NDArray, a: float, b: float, tol: float | None = None, *,
                  past: bool = False, at: NDArray | None = None) -> tuple[NDArray, NDArray]:
    """Index windows ``[lo_k, hi_k]`` = {j : t_k + a − ε ≤ t_j ≤ t_k + b + ε}, inclusive.

    With ``past=True`` the mirrored window {j : t_k − b − ε ≤ t_j ≤ t_k − a + ε} of the past
    operators.  ``b = ∞`` is allowed (to the end, or from the start, of the trace).  ``at``
    gives other query times than ``times`` themselves (sorted); the windows are then indices
    into ``times`` for each query time.

    Both are non-decreasing in k; ``lo_k > hi_k`` means the window is empty.  ``times`` must be
    strictly increasing and ``0 ≤ a ≤ b``.
    """
    t = np.asarray(times, dtype=np.float64)
    q = t if at is None else np.asarray(at, dtype=np.float64)
    if tol is None:
        tol = time_tolerance(t)
    if past:
        lo = np.searchsorted(t, q - b - tol, side="left").astype(np.int64)
        hi = np.searchsorted(t, q - a + tol, side="right").astype(np.int64) - 1
    else:
        lo = np.searchsorted(t, q + a - tol, side="left").astype(np.int64)
        hi = np.searchsorted(t, q + b + tol, side="right").astype(np.int64) - 1
    return lo, hi


def _length_class(n: NDArray) -> NDArray:
    """⌊log₂ n⌋ for positive integers n (exact, via frexp)."""
    return np.frexp(n.astype(np.float64))[1].astype(np.int64) - 1


def _van_herk(x: NDArray, L: int, op: np.ufunc, ident: float) -> NDArray:
    """M[:, i] = op over x[:, i : i+L] for i < T (x padded on the right with ``ident``)."""
    B, T = x.shape
    if L == 1:
        return x
    nblocks = -(-(T + L - 1) // L)
    N = nblocks * L
    xp = np.full((B, N), ident)
    xp[:, :T] = x
    blocks = xp.reshape(B, nblocks, L)
    prefix = op.accumulate(blocks, axis=2).reshape(B, N)
    suffix = op.accumulate(blocks[:, :, ::-1], axis=2)[:, :, ::-1].reshape(B, N)
    return op(suffix[:, :T], prefix[:, L - 1: L - 1 + T])


def _sliding(x: NDArray, lo: NDArray, hi: NDArray, op: np.ufunc, ident: float) -> NDArray:
    x = np.asarray(x, dtype=np.float64)
    squeeze = x.ndim == 1
    if squeeze:
        x = x[None, :]
    B, T = x.shape
    lo = np.asarray(lo, dtype=np.int64)
    hi = np.asarray(hi, dtype=np.int64)
    out = np.full((B, lo.shape[0]), ident)
    ne = np.flatnonzero(lo <= hi)
    if ne.size:
        s = lo[ne]
        e = hi[ne]
        if s.min() < 0 or e.max() >= T:
            raise UsageError("window index out of range")
        cls = _length_class(e - s + 1)
        at_end = e == T - 1
        inner = np.flatnonzero(~at_end)
        if not inner.size:
            # every window reaches the last sample: one suffix accumulation answers them all
            suffix = op.accumulate(x[:, ::-1], axis=1)[:, ::-1]
            out[:, ne] = suffix[:, s]
            return out[0] if squeeze else out
        if at_end.any():
            # a window that reaches the last sample can grow into the identity padding:
            # give it the class of the last interior window, so uniform traces need one class
            ref = cls[inner[-1]]
            cls = np.where(at_end, np.maximum(cls, ref), cls)
        for c in np.unique(cls):
            L = 1 << int(c)
            sel = np.flatnonzero(cls == c)
            ss, ee = s[sel], e[sel]
            ee = np.maximum(ee, ss + L - 1)  # only at-end windows change, into padding
            m = _van_herk(x, L, op, ident)
            out[:, ne[sel]] = op(m[:, ss], m[:, ee - L + 1])
    return out[0] if squeeze else out


def sliding_min(x: NDArray, lo: NDArray, hi: NDArray) -> NDArray:
    """out[:, k] = min x[:, lo_k .. hi_k] (+∞ for an empty window), for monotone windows.

    ``x`` is (B, T) or (T,); cost O(B·T·C), C the number of window-length classes.
    """
    return _sliding(x, lo, hi, np.minimum, np.inf)


def sliding_max(x: NDArray, lo: NDArray, hi: NDArray) -> NDArray:
    """out[:, k] = max x[:, lo_k .. hi_k] (−∞ for an empty window), for monotone windows."""
    return _sliding(x, lo, hi, np.maximum, -np.inf)


def until_signal(phi: NDArray, psi: NDArray, lo: NDArray, hi: NDArray) -> NDArray:
    """ρ_k = max_{j ∈ [lo_k, hi_k]} min(ψ_j, min_{i ∈ [k, j]} φ_i), −∞ for an empty window.

    ``phi``, ``psi`` are (B, T); ``lo_k ≥ k``.  Sparse table over clip maps, O(B·T·log W);
    see the module docstring.
    """
    phi = np.asarray(phi, dtype=np.float64)
    psi = np.asarray(psi, dtype=np.float64)
    B, T = phi.shape
    out = np.full((B, T), -np.inf)
    ne = np.flatnonzero(lo <= hi)
    if ne.size == 0:
        return out
    s = lo[ne]
    e = hi[ne]
    # A_k = min φ[k .. lo_k]
    A = sliding_min(phi, ne, s)
    cls = _length_class(e - s + 1)
    cmax = int(cls.max())
    pad = 1 << cmax
    N = T + pad
    alpha = np.full((B, N), np.inf)
    beta = np.full((B, N), -np.inf)
    alpha[:, :T] = phi
    beta[:, :T] = np.minimum(phi, psi)
    U = np.empty((B, ne.size))
    for c in range(cmax + 1):
        if c > 0:
            h = 1 << (c - 1)
            a1, b1 = alpha[:, : N - h], beta[:, : N - h]
            a2, b2 = alpha[:, h:], beta[:, h:]
            new_alpha = np.minimum(a1, np.maximum(b1, a2))
            new_beta = np.maximum(b1, b2)
            alpha[:, : N - h] = new_alpha
            beta[:, : N - h] = new_beta
            # entries at N-h.. are pure identity padding (N - h ≥ T) and stay identity
        sel = np.flatnonzero(cls == c)
        if sel.size == 0:
            continue
        L = 1 << c
        i1 = s[sel]
        i2 = e[sel] - L + 1
        a1, b1 = alpha[:, i1], beta[:, i1]
        a2, b2 = alpha[:, i2], beta[:, i2]
        comp_alpha = np.minimum(a1, np.maximum(b1, a2))
        comp_beta = np.maximum(b1, b2)
        U[:, sel] = np.minimum(comp_alpha, comp_beta)
    out[:, ne] = np.minimum(A, U)
    return out


def _reverse_windows(lo: NDArray, hi: NDArray, T: int) -> tuple[NDArray, NDArray]:
    """Past windows at k → future-like windows at r = T − 1 − k on the reversed arrays."""
    return (T - 1 - hi)[::-1], (T - 1 - lo)[::-1]


def past_sliding_min(x: NDArray, lo: NDArray, hi: NDArray) -> NDArray:
    """out[:, k] = min x[:, lo_k .. hi_k] (+∞ for an empty window) for *past* windows
    (``hi_k ≤ k``, both non-decreasing): :func:`sliding_min` on the reversed arrays, so windows
    cut at the trace start cost one length class."""
    x = np.asarray(x, dtype=np.float64)
    T = x.shape[-1]
    rlo, rhi = _reverse_windows(np.asarray(lo), np.asarray(hi), T)
    return sliding_min(x[..., ::-1], rlo, rhi)[..., ::-1]


def past_sliding_max(x: NDArray, lo: NDArray, hi: NDArray) -> NDArray:
    """out[:, k] = max x[:, lo_k .. hi_k] (−∞ for an empty window) for past windows."""
    x = np.asarray(x, dtype=np.float64)
    T = x.shape[-1]
    rlo, rhi = _reverse_windows(np.asarray(lo), np.asarray(hi), T)
    return sliding_max(x[..., ::-1], rlo, rhi)[..., ::-1]


def since_signal(phi: NDArray, psi: NDArray, lo: NDArray, hi: NDArray) -> NDArray:
    """ρ_k = max_{j ∈ [lo_k, hi_k]} min(ψ_j, min_{i ∈ [j, k]} φ_i), −∞ for an empty window.

    ``phi``, ``psi`` are (B, T); past windows with ``hi_k ≤ k``.  The until of the reversed
    signals (module docstring), O(B·T·log W).
    """
    phi = np.asarray(phi, dtype=np.float64)
    psi = np.asarray(psi, dtype=np.float64)
    T = phi.shape[1]
    rlo, rhi = _reverse_windows(np.asarray(lo), np.asarray(hi), T)
    return until_signal(phi[:, ::-1], psi[:, ::-1], rlo, rhi)[:, ::-1]


def iff_signal(x: NDArray, y: NDArray) -> NDArray:
    """ρ(φ ↔ ψ) = max(min(x, y), −max(x, y)) elementwise (xor is its negation)."""
    return np.maximum(np.minimum(x, y), np.negative(np.maximum(x, y)))


def _shift(x: NDArray, by: int, fill: float) -> NDArray:
    """out[:, k] = x[:, k + by] where that sample exists, ``fill`` elsewhere (by = ±1)."""
    out = np.full(x.shape, fill)
    if x.shape[1] > 1:
        if by > 0:
            out[:, :-1] = x[:, 1:]
        else:
            out[:, 1:] = x[:, :-1]
    return out


def _edge(x: NDArray, rise: bool) -> NDArray:
    """rise: min(x_k, −x_{k−1}); fall: min(−x_k, x_{k−1}); prev weak (+∞ at k = 0)."""
    if rise:
        return np.minimum(x, _shift(np.negative(x), -1, np.inf))
    return np.minimum(np.negative(x), _shift(x, -1, np.inf))


# --------------------------------------------------------------------------- the formula walk


def _getter(signals: SignalSource) -> Callable[[ir.Pred], NDArray]:
    if callable(signals) and not isinstance(signals, Mapping):
        return signals
    if isinstance(signals, Mapping):
        by_id = {id(k): v for k, v in signals.items()}

        def get(pred: ir.Pred) -> NDArray:
            if id(pred) in by_id:
                return by_id[id(pred)]
            try:
                return signals[pred]
            except KeyError:
                label = f"'{pred.name}'" if pred.name else "an inline comparison"
                raise UsageError(f"no signal given for the predicate {label}") from None

        return get
    raise UsageError("signals must be a callable pred -> array or a mapping from Pred to array")


def _check_times(times: NDArray) -> NDArray:
    t = np.asarray(times, dtype=np.float64)
    if t.ndim != 1 or t.size == 0:
        raise UsageError(f"times must be a non-empty 1-D array, got shape {t.shape}")
    if not np.all(np.isfinite(t)):
        raise UsageError("times must be finite")
    if t.size > 1 and not np.all(np.diff(t) > 0):
        k = int(np.flatnonzero(np.diff(t) <= 0)[0]) + 1
        raise UsageError(f"times must be strictly increasing (sample {k}: {t[k]!r} after {t[k - 1]!r})")
    return t


def _pred_label(pred: ir.Pred) -> str:
    return f"'{pred.name}'" if pred.name else "an inline comparison"


def _distinct_postorder(formula: ir.Formula, descend: Callable[[ir.Formula], bool] | None = None
                        ) -> tuple[list[ir.Formula], dict[int, int]]:
    """Distinct nodes (by identity) in children-first order, and how often each is used as a
    child, with an explicit stack.  ``descend(node)`` False stops the walk below ``node``."""
    order: list[ir.Formula] = []
    uses: dict[int, int] = {}
    seen: set[int] = set()
    stack: list[tuple[ir.Formula, bool]] = [(formula, False)]
    while stack:
        node, expanded = stack.pop()
        if expanded:
            order.append(node)
            continue
        if id(node) in seen:
            continue
        if not isinstance(node, ir.FORMULA_TYPES):
            raise UsageError(f"not a formula: {type(node).__name__}")
        seen.add(id(node))
        stack.append((node, True))
        if descend is not None and not descend(node):
            continue
        for ch in reversed(ir.formula_children(node)):
            uses[id(ch)] = uses.get(id(ch), 0) + 1
            if id(ch) not in seen:
                stack.append((ch, False))
    return order, uses


def robustness(formula: ir.Formula, times: NDArray, signals: SignalSource, *,
               batch: int | None = None, binding: bool = False) -> Robustness:
    """ρ(formula) at every sample of a batch of traces (semantics in the module docstring).

    ``times`` is (T,), strictly increasing.  ``signals`` gives each predicate's robustness
    signal ``h(t_k)`` as an array of shape (B, T) or (T,) (broadcast over the batch): either a
    callable ``signal_of(pred)`` or a mapping from :class:`~stlc.spec.ir.Pred` to arrays.  A NaN
    in a predicate signal is a :class:`~stlc.errors.UsageError` naming the predicate and the
    sample (a NaN has no place in a min/max order; replace it, e.g. by −∞, before calling).

    The batch size ``B`` is ``batch`` if given, else the largest leading dimension among the
    predicate signals used (for a mapping: among all its arrays, so that a formula that folds to
    a constant still gets one row per trace), else 1.

    With ``binding=True`` the result also says which predicate sample the value at t = 0 came
    from (``binding_index``, ``binding_predicate``), traced back through every min/max; this
    keeps every subformula's signal alive during the call, so it is meant for monitoring, not
    for large batches.
    """
    t = _check_times(times)
    T = t.size
    get = _getter(signals)
    tol = time_tolerance(t)

    # distinct nodes (by identity) in children-first order, with their use counts
    order, uses = _distinct_postorder(formula)

    # predicate signals first: they fix the batch size
    pred_sig: dict[int, NDArray] = {}
    B = 1
    if batch is not None:
        if int(batch) < 1:
            raise UsageError(f"batch must be >= 1, got {batch}")
        B = int(batch)
    elif isinstance(signals, Mapping):
        for arr in signals.values():
            shape = np.shape(arr)
            if len(shape) == 2 and shape[0] > 1:
                B = shape[0]
                break
    for node in order:
        if isinstance(node, ir.Pred):
            arr = np.asarray(get(node), dtype=np.float64)
            if arr.ndim == 1:
                arr = arr[None, :]
            if arr.ndim != 2 or arr.shape[1] != T:
                raise UsageError(f"the signal of the predicate {_pred_label(node)} has shape "
                                 f"{np.shape(arr)}; expected ({T},) or (batch, {T})")
            nan = np.isnan(arr)
            if nan.any():
                bb, kk = (int(v[0]) for v in np.nonzero(nan))
                raise UsageError(f"the signal of the predicate {_pred_label(node)} is NaN at "
                                 f"sample {kk} (t = {t[kk]:g}) of trace {bb}",
                                 hint="NaN has no order; replace it (e.g. by -inf) first")
            if arr.shape[0] != 1:
                if B not in (1, arr.shape[0]) or (batch is not None and arr.shape[0] != B):
                    raise UsageError(f"predicate signals disagree on the batch size: {B} and "
                                     f"{arr.shape[0]}")
                B = arr.shape[0]
            pred_sig[id(node)] = arr

    windows: dict[tuple[float, float, bool], tuple[NDArray, NDArray]] = {}

    def win(a: float, b: float, past: bool = False) -> tuple[NDArray, NDArray]:
        key = (float(a), float(b), past)
        if key not in windows:
            if not (0 <= a <= b):
                raise UsageError(f"bad interval [{a}, {b}]: need 0 <= a <= b")
            windows[key] = window_bounds(t, a, b, tol, past=past)
        return windows[key]

    vals: dict[int, NDArray] = {}
    for node in order:
        if isinstance(node, ir.TrueF):
            v = np.full((B, T), np.inf)
        elif isinstance(node, ir.FalseF):
            v = np.full((B, T), -np.inf)
        elif isinstance(node, ir.Pred):
            v = np.broadcast_to(pred_sig[id(node)], (B, T))
        elif isinstance(node, ir.Not):
            v = np.negative(vals[id(node.arg)])
        elif isinstance(node, (ir.And, ir.Or)):
            op = np.minimum if isinstance(node, ir.And) else np.maximum
            if not node.args:  # not produced by the smart constructors, but well defined
                v = np.full((B, T), np.inf if isinstance(node, ir.And) else -np.inf)
            else:
                v = np.array(np.broadcast_to(vals[id(node.args[0])], (B, T)), dtype=np.float64)
                for ch in node.args[1:]:
                    op(v, vals[id(ch)], out=v)
        elif isinstance(node, ir.Always):
            v = sliding_min(vals[id(node.arg)], *win(node.a, node.b))
        elif isinstance(node, ir.Eventually):
            v = sliding_max(vals[id(node.arg)], *win(node.a, node.b))
        elif isinstance(node, ir.Until):
            lo, hi = win(node.a, node.b)
            v = until_signal(np.broadcast_to(vals[id(node.left)], (B, T)),
                             np.broadcast_to(vals[id(node.right)], (B, T)), lo, hi)
        elif isinstance(node, ir.Historically):
            v = past_sliding_min(vals[id(node.arg)], *win(node.a, node.b, True))
        elif isinstance(node, ir.Once):
            v = past_sliding_max(vals[id(node.arg)], *win(node.a, node.b, True))
        elif isinstance(node, ir.Since):
            lo, hi = win(node.a, node.b, True)
            v = since_signal(np.broadcast_to(vals[id(node.left)], (B, T)),
                             np.broadcast_to(vals[id(node.right)], (B, T)), lo, hi)
        elif isinstance(node, (ir.Next, ir.Prev)):
            v = _shift(np.broadcast_to(vals[id(node.arg)], (B, T)), 1 if isinstance(node, ir.Next) else -1,
                       np.inf)
        elif isinstance(node, (ir.Rise, ir.Fall)):
            v = _edge(np.broadcast_to(vals[id(node.arg)], (B, T)), isinstance(node, ir.Rise))
        elif isinstance(node, (ir.Iff, ir.Xor)):
            v = iff_signal(vals[id(node.left)], vals[id(node.right)])
            if isinstance(node, ir.Xor):
                v = np.negative(v)
        else:  # pragma: no cover - _distinct_postorder admits only FORMULA_TYPES
            raise UsageError(f"not a formula: {type(node).__name__}")
        vals[id(node)] = np.broadcast_to(v, (B, T))
        if not binding:
            for ch in ir.formula_children(node):
                uses[id(ch)] -= 1
                if uses[id(ch)] == 0:
                    vals.pop(id(ch), None)

    sig = np.array(vals[id(formula)], dtype=np.float64)
    sig.setflags(write=False)
    value = sig[:, 0].copy()
    value.setflags(write=False)
    t_out = t.copy()
    t_out.setflags(write=False)
    if not binding:
        return Robustness(t_out, sig, value)
    idx = np.full(B, -1, dtype=np.int64)
    preds: list[ir.Pred | None] = []
    for bb in range(B):
        p, k = _trace_back(formula, 0, bb, vals, win)
        preds.append(p)
        idx[bb] = k
    idx.setflags(write=False)
    return Robustness(t_out, sig, value, idx, tuple(preds))


_POINTWISE = (ir.Not, ir.And, ir.Or, ir.Iff, ir.Xor)


def robustness_at_start(formula: ir.Formula, times: NDArray, signals: SignalSource, *,
                        batch: int | None = None) -> NDArray[np.float64]:
    """ρ(formula, t₀) per trace, equal to ``robustness(...).value`` but cheaper.

    Only the *root region* — the root and what it reaches through ¬, ∧, ∨, ↔ and xor — is
    evaluated at the first sample alone.  A temporal operator in that region needs its operands' whole
    signals (computed by :func:`robustness`) but only its own value at t₀::

        ρ(G[a,b] φ, t₀) = min_{j ∈ W₀} ρ(φ, j),    ρ(F[a,b] φ, t₀) = max_{j ∈ W₀} ρ(φ, j),
        ρ(φ U[a,b] ψ, t₀) = max_{j ∈ W₀} min(ρ(ψ, j), min_{i ≤ j} ρ(φ, i)),

    one reduction over the window ``W₀ = [lo₀, hi₀]`` instead of a sliding one over every
    sample.  Monte Carlo scores thousands of traces at t₀ only; this is its path.  The test
    suite checks it against :func:`robustness` on random formulas and traces.
    """
    t = _check_times(times)
    tol = time_tolerance(t)
    order, _ = _distinct_postorder(formula, lambda node: isinstance(node, _POINTWISE))

    def full(f: ir.Formula) -> NDArray:
        return robustness(f, t, signals, batch=batch).signal

    def window(a: float, b: float) -> tuple[int, int]:
        if not (0 <= a <= b):
            raise UsageError(f"bad interval [{a}, {b}]: need 0 <= a <= b")
        lo, hi = window_bounds(t, a, b, tol)
        return int(lo[0]), int(hi[0])

    vals: dict[int, NDArray] = {}
    for node in order:
        if isinstance(node, (ir.TrueF, ir.FalseF, ir.Pred)):
            v = full(node)[:, 0]
        elif isinstance(node, ir.Not):
            v = np.negative(vals[id(node.arg)])
        elif isinstance(node, (ir.And, ir.Or)):
            if not node.args:
                v = full(node)[:, 0]
            else:
                op = np.minimum if isinstance(node, ir.And) else np.maximum
                parts = np.broadcast_arrays(*[vals[id(ch)] for ch in node.args])
                v = op.reduce(np.stack(parts), axis=0)
        elif isinstance(node, (ir.Iff, ir.Xor)):
            v = iff_signal(vals[id(node.left)], vals[id(node.right)])
            if isinstance(node, ir.Xor):
                v = np.negative(v)
        elif not isinstance(node, (ir.Always, ir.Eventually, ir.Until)):
            v = full(node)[:, 0]   # past and sample operators: their whole signal is cheap enough
        elif isinstance(node, (ir.Always, ir.Eventually)):
            k0, k1 = window(node.a, node.b)
            x = full(node.arg)[:, k0:k1 + 1]
            if isinstance(node, ir.Always):
                v = x.min(axis=1) if x.shape[1] else np.full(x.shape[0], np.inf)
            else:
                v = x.max(axis=1) if x.shape[1] else np.full(x.shape[0], -np.inf)
        else:  # Until
            k0, k1 = window(node.a, node.b)
            left, right = np.broadcast_arrays(full(node.left), full(node.right))
            if k1 < k0:
                v = np.full(left.shape[0], -np.inf)
            else:
                pref = np.minimum.accumulate(left[:, :k1 + 1], axis=1)
                v = np.minimum(right[:, k0:k1 + 1], pref[:, k0:k1 + 1]).max(axis=1)
        vals[id(node)] = np.asarray(v, dtype=np.float64)
    out = np.array(vals[id(formula)], dtype=np.float64)
    if batch is not None and out.shape[0] == 1 and int(batch) > 1:
        out = np.repeat(out, int(batch))
    return out


# --------------------------------------------------------------------------- interval robustness


def _incomplete(t: NDArray, b: float, tol: float) -> NDArray:
    """Future windows ``[t_k + a, t_k + b]`` that a later sample (after ``t[-1]``) could enter."""
    return t + b + tol > t[-1]


def bounds_step(node: ir.Formula, kids: list[tuple[NDArray, NDArray]], t: NDArray, tol: float, *,
                open_end: bool, win: Callable[..., tuple[NDArray, NDArray]] | None = None
                ) -> tuple[NDArray, NDArray]:
    """One node of :func:`robustness_bounds`: its lower and upper signals (B, T) from its
    children's, on the times ``t``.  Every operator is the interval extension of its min/max
    formula (monotone parts applied to the lower and to the upper signals, ¬ swapping them)::

        [¬φ]      = [−hi φ, −lo φ]
        [φ ∧ ψ]   = [min(lo φ, lo ψ), min(hi φ, hi ψ)]          (∨, G, F, O, H, U, S likewise)
        [φ ↔ ψ]   = [max(min(lo φ, lo ψ), min(−hi φ, −hi ψ)), max(min(hi φ, hi ψ), min(−lo φ, −lo ψ))]

    With ``open_end`` the trace goes on after ``t[-1]`` with unknown values: a future window
    that a later sample could enter gets lo = −∞ for G (hi = +∞ for F), the upper until
    ``max(U_k, min hi φ[k..])`` (a later ψ may hold), and ``X φ`` at the last sample [−∞, +∞].
    Without it the windows are cut at the trace end as in :func:`robustness`.
    """
    if win is None:
        def win(a, b, past=False):
            return window_bounds(t, a, b, tol, past=past)
    if isinstance(node, ir.TrueF):
        shape = (1, t.size)
        v = np.full(shape, np.inf)
        return v, v
    if isinstance(node, ir.FalseF):
        v = np.full((1, t.size), -np.inf)
        return v, v
    if isinstance(node, ir.Not):
        lo, hi = kids[0]
        return np.negative(hi), np.negative(lo)
    if isinstance(node, (ir.And, ir.Or)):
        op = np.minimum if isinstance(node, ir.And) else np.maximum
        lo, hi = kids[0]
        for clo, chi in kids[1:]:
            lo, hi = op(lo, clo), op(hi, chi)
        return lo, hi
    if isinstance(node, (ir.Iff, ir.Xor)):
        (xl, xh), (yl, yh) = kids
        lo = np.maximum(np.minimum(xl, yl), np.minimum(-xh, -yh))
        hi = np.maximum(np.minimum(xh, yh), np.minimum(-xl, -yl))
        return (lo, hi) if isinstance(node, ir.Iff) else (np.negative(hi), np.negative(lo))
    if isinstance(node, (ir.Always, ir.Eventually)):
        (xl, xh), = kids
        lo_k, hi_k = win(node.a, node.b)
        f = sliding_min if isinstance(node, ir.Always) else sliding_max
        lo, hi = f(xl, lo_k, hi_k), f(xh, lo_k, hi_k)
        if open_end:
            inc = _incomplete(t, node.b, tol)
            if isinstance(node, ir.Always):
                lo = np.where(inc, -np.inf, lo)
            else:
                hi = np.where(inc, np.inf, hi)
        return lo, hi
    if isinstance(node, ir.Until):
        (pl, ph), (ql, qh) = kids
        B = max(pl.shape[0], ph.shape[0], ql.shape[0], qh.shape[0])
        lo_k, hi_k = win(node.a, node.b)
        bt = (B, t.size)
        lo = until_signal(np.broadcast_to(pl, bt), np.broadcast_to(ql, bt), lo_k, hi_k)
        hi = until_signal(np.broadcast_to(ph, bt), np.broadcast_to(qh, bt), lo_k, hi_k)
        if open_end:
            inc = _incomplete(t, node.b, tol)
            suffix = np.minimum.accumulate(np.broadcast_to(ph, bt)[:, ::-1], axis=1)[:, ::-1]
            hi = np.where(inc, np.maximum(hi, suffix), hi)
        return lo, hi
    if isinstance(node, (ir.Once, ir.Historically)):
        (xl, xh), = kids
        lo_k, hi_k = win(node.a, node.b, True)
        f = past_sliding_min if isinstance(node, ir.Historically) else past_sliding_max
        return f(xl, lo_k, hi_k), f(xh, lo_k, hi_k)
    if isinstance(node, ir.Since):
        (pl, ph), (ql, qh) = kids
        B = max(pl.shape[0], ph.shape[0], ql.shape[0], qh.shape[0])
        bt = (B, t.size)
        lo_k, hi_k = win(node.a, node.b, True)
        return (since_signal(np.broadcast_to(pl, bt), np.broadcast_to(ql, bt), lo_k, hi_k),
                since_signal(np.broadcast_to(ph, bt), np.broadcast_to(qh, bt), lo_k, hi_k))
    if isinstance(node, ir.Next):
        (xl, xh), = kids
        lo, hi = _shift(np.atleast_2d(xl), 1, np.inf), _shift(np.atleast_2d(xh), 1, np.inf)
        if open_end:
            lo[:, -1] = -np.inf
        return lo, hi
    if isinstance(node, ir.Prev):
        (xl, xh), = kids
        return _shift(np.atleast_2d(xl), -1, np.inf), _shift(np.atleast_2d(xh), -1, np.inf)
    if isinstance(node, (ir.Rise, ir.Fall)):
        (xl, xh), = kids
        xl, xh = np.atleast_2d(xl), np.atleast_2d(xh)
        if isinstance(node, ir.Rise):      # min(x_k, −x_{k−1})
            return (np.minimum(xl, _shift(-xh, -1, np.inf)), np.minimum(xh, _shift(-xl, -1, np.inf)))
        return (np.minimum(-xh, _shift(xl, -1, np.inf)), np.minimum(-xl, _shift(xh, -1, np.inf)))
    raise UsageError(f"not a formula: {type(node).__name__}")


def robustness_bounds(formula: ir.Formula, times: NDArray, lower: SignalSource, upper: SignalSource, *,
                      open_end: bool = False) -> tuple[NDArray, NDArray]:
    """Interval robustness: signals ``(lo, hi)`` of shape (B, T) with lo ≤ ρ(formula) ≤ hi
    whenever every predicate's value lies between its ``lower`` and ``upper`` signal.

    The same windows and min/max as :func:`robustness` (:func:`bounds_step` per node), so with
    ``lower = upper`` both equal :func:`robustness`'s signal.  With ``open_end=True`` the trace
    may go on after ``times[-1]`` with unknown values (RoSI, the online monitor's bounds); else
    windows are cut at the trace end.  Meant also for a certificate's pessimistic robustness: the
    bounds of a state tube's predicate values give bounds of the formula.

    The open end keeps the time tolerance ε of ``times``: a continuation with smaller steps
    shrinks ε, which changes the membership of a sample lying within 10⁻⁶ steps of a window
    boundary; such a sample is counted as on the boundary now.
    """
    t = _check_times(times)
    tol = time_tolerance(t)
    glo, ghi = _getter(lower), _getter(upper)
    order, _ = _distinct_postorder(formula)
    windows: dict[tuple[float, float, bool], tuple[NDArray, NDArray]] = {}

    def win(a: float, b: float, past: bool = False) -> tuple[NDArray, NDArray]:
        key = (float(a), float(b), past)
        if key not in windows:
            if not (0 <= a <= b):
                raise UsageError(f"bad interval [{a}, {b}]: need 0 <= a <= b")
            windows[key] = window_bounds(t, a, b, tol, past=past)
        return windows[key]

    vals: dict[int, tuple[NDArray, NDArray]] = {}
    B = 1
    for node in order:
        if isinstance(node, ir.Pred):
            lo = np.atleast_2d(np.asarray(glo(node), dtype=np.float64))
            hi = np.atleast_2d(np.asarray(ghi(node), dtype=np.float64))
            if lo.shape[1] != t.size or hi.shape[1] != t.size:
                raise UsageError(f"the bounds of the predicate {_pred_label(node)} have shapes "
                                 f"{lo.shape}, {hi.shape}; expected (batch, {t.size})")
            if np.isnan(lo).any() or np.isnan(hi).any():
                raise UsageError(f"the bounds of the predicate {_pred_label(node)} contain NaN")
            if np.any(lo > hi):
                raise UsageError(f"the lower bound of the predicate {_pred_label(node)} exceeds its upper bound")
            B = max(B, lo.shape[0], hi.shape[0])
            vals[id(node)] = (lo, hi)
            continue
        kids = [vals[id(c)] for c in ir.formula_children(node)]
        vals[id(node)] = bounds_step(node, kids, t, tol, open_end=open_end, win=win)
    lo, hi = vals[id(formula)]
    return (np.array(np.broadcast_to(lo, (B, t.size))), np.array(np.broadcast_to(hi, (B, t.size))))


def _trace_back(formula: ir.Formula, k: int, bb: int, vals: dict[int, NDArray],
                win: Callable[..., tuple[NDArray, NDArray]]) -> tuple[ir.Pred | None, int]:
    """Follow the min/max that produced ρ(formula, k) down to a predicate sample (iterative).

    Ties go to the first argument / the earliest sample, so the answer is deterministic.
    """
    node = formula
    while True:
        if isinstance(node, ir.Pred):
            return node, k
        if isinstance(node, ir.Not):
            node = node.arg
        elif isinstance(node, (ir.And, ir.Or)):
            if not node.args:
                return None, -1
            cand = np.array([vals[id(ch)][bb, k] for ch in node.args])
            i = int(np.argmin(cand) if isinstance(node, ir.And) else np.argmax(cand))
            node = node.args[i]
        elif isinstance(node, (ir.Always, ir.Eventually)):
            lo, hi = win(node.a, node.b)
            if lo[k] > hi[k]:
                return None, -1  # an empty window: the value is the identity ±∞
            seg = vals[id(node.arg)][bb, lo[k]: hi[k] + 1]
            j = int(np.argmin(seg) if isinstance(node, ir.Always) else np.argmax(seg))
            node, k = node.arg, int(lo[k]) + j
        elif isinstance(node, ir.Until):
            lo, hi = win(node.a, node.b)
            if lo[k] > hi[k]:
                return None, -1
            phi = vals[id(node.left)][bb, k: hi[k] + 1]
            psi = vals[id(node.right)][bb, lo[k]: hi[k] + 1]
            run = np.minimum.accumulate(phi)[lo[k] - k:]
            j = int(np.argmax(np.minimum(psi, run)))
            jj = int(lo[k]) + j
            if psi[j] <= run[j]:
                node, k = node.right, jj
            else:
                node, k = node.left, k + int(np.argmin(phi[: jj - k + 1]))
        elif isinstance(node, (ir.Once, ir.Historically)):
            lo, hi = win(node.a, node.b, True)
            if lo[k] > hi[k]:
                return None, -1
            seg = vals[id(node.arg)][bb, lo[k]: hi[k] + 1]
            j = int(np.argmin(seg) if isinstance(node, ir.Historically) else np.argmax(seg))
            node, k = node.arg, int(lo[k]) + j
        elif isinstance(node, ir.Since):
            lo, hi = win(node.a, node.b, True)
            if lo[k] > hi[k]:
                return None, -1
            s0, e0 = int(lo[k]), int(hi[k])
            phi = vals[id(node.left)][bb, s0: k + 1]
            run = np.minimum.accumulate(phi[::-1])[::-1][: e0 - s0 + 1]   # min φ[j..k], j ∈ [s0, e0]
            psi = vals[id(node.right)][bb, s0: e0 + 1]
            j = int(np.argmax(np.minimum(psi, run)))
            if psi[j] <= run[j]:
                node, k = node.right, s0 + j
            else:
                node, k = node.left, s0 + j + int(np.argmin(phi[j:]))
        elif isinstance(node, (ir.Next, ir.Prev)):
            k = k + 1 if isinstance(node, ir.Next) else k - 1
            if not 0 <= k < vals[id(node.arg)].shape[1]:
                return None, -1   # the weak +∞ beyond the trace
            node = node.arg
        elif isinstance(node, (ir.Rise, ir.Fall)):
            x = vals[id(node.arg)][bb]
            now = x[k] if isinstance(node, ir.Rise) else -x[k]
            before = np.inf if k == 0 else (-x[k - 1] if isinstance(node, ir.Rise) else x[k - 1])
            node, k = node.arg, (k if now <= before else k - 1)
        elif isinstance(node, (ir.Iff, ir.Xor)):
            x, y = vals[id(node.left)][bb, k], vals[id(node.right)][bb, k]
            both = min(x, y) >= -max(x, y)   # the value is min(x, y), else −max(x, y)
            node = (node.left if x <= y else node.right) if both else (node.left if x >= y else node.right)
        else:  # TrueF / FalseF: no sample binds
            return None, -1
