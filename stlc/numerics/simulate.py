"""Batched simulation of the disturbed closed loop ``ẋ = f_cl(x) + d(t, x)``.

Two integrators share one result type (:class:`SimResult`) and one time grid:

* :func:`simulate`: fixed-step classical RK4 over a batch ``X ∈ ℝ^{N×n}``;
* :func:`simulate_scipy`: an adaptive per-trial ``scipy.integrate.solve_ivp`` path
  (``--integrator scipy``), sampled on the same grid.

**Time grid.**  ``T = n_steps(t_final, dt)`` steps and ``T + 1`` samples at
``t_k = t0 + k·dt`` (computed as ``t0 + k*dt``, never by accumulation).  If ``t_final/dt`` is an
integer up to a relative ``1e-9`` it is that integer; otherwise ``T = ⌈t_final/dt⌉``, so the grid
keeps the uniform step and *covers* the horizon: the last sample ``t_T`` lies in
``[t0 + t_final, t0 + t_final + dt)``.  (Rounding to the nearest integer could end the trace
before the horizon, leaving the end of an STL window unsampled; a shortened last step would
break the uniform grid that windows ``{k : t_k ∈ [t+a, t+b]}`` rely on.)

**Disturbance, held per step.**  On ``[t_k, t_{k+1})`` the RK4 step uses the single value
``d_k = d(t_k, x_k)`` in all four stages: the step integrates ``ẋ = f_cl(x) + d_k`` (a
zero-order hold at the sample rate).  A state-feedback disturbance is thereby a sampled-data
controller of the adversary, evaluated once per step, and a piecewise-constant one whose
pieces are multiples of dt is reproduced exactly.  For a smooth d(t) the hold is an O(dt)
perturbation that stays inside the ball, since every held value is a sample of d.

**Domain exit** is detected on the samples: ``exit_index[i]`` is the first k with
``x_k ∉ [lo, hi]`` (0 if the initial state is outside), −1 if never.  An excursion that leaves
and re-enters between two samples is not seen; :func:`intersample_margin` bounds what h can do
between samples.

**Blow-up.**  A trial whose new state is not finite (or exceeds ``max_abs``) is flagged
(``blew_up``, ``blowup_index`` = the first sample k at which it is not finite) and frozen at its
last finite state, so the NaN/inf cannot spread through shared computations.  From that sample
on, every recorded output of that trial (states, signals, the ``X`` passed to ``observe``,
``final``) is NaN, so a blown-up trial can never be silently scored.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from ..errors import UsageError

__all__ = [
    "SimResult",
    "simulate",
    "simulate_scipy",
    "n_steps",
    "default_dt",
    "aligned_step",
    "intersample_margin",
]

FArray = NDArray[np.float64]
FCl = Callable[[FArray], FArray]
_GRID_TOL = 1e-9


@dataclass(frozen=True)
class SimResult:
    """The outcome of a batched simulation (shapes: N trials, n states, T steps).

    * ``times``: ``(T+1,)`` all sample times ``t_k = t0 + k·dt``;
    * ``states``: ``(N, K, n)`` the recorded states at ``record_index`` (``K = T+1`` for
      ``record="full"``), or None; a view of a time-major ``(K, N, n)`` buffer (one
      contiguous write per sample), so reductions over time are cheap;
    * ``record_index``: ``(K,)`` sample indices of ``states`` (None if nothing recorded);
    * ``signals``: ``{key: (N, T+1)}`` per-sample values of the requested functions, or None;
    * ``final``: ``(N, n)`` state at ``t_T`` (NaN rows for blown-up trials);
    * ``last_finite``: ``(N, n)`` the state each trial was frozen at (= ``final`` if it did not
      blow up);
    * ``exit_index`` / ``exit_time``: first sample outside the domain, −1 / NaN if never;
    * ``blowup_index`` / ``blowup_time``: first non-finite sample, −1 / NaN if never;
    * ``trials``: ``(N,)`` the global trial indices of the rows.
    """

    times: FArray
    dt: float
    n_steps: int
    integrator: str
    trials: NDArray[np.int64]
    final: FArray
    last_finite: FArray
    exit_index: NDArray[np.int64]
    blowup_index: NDArray[np.int64]
    states: FArray | None = None
    record_index: NDArray[np.int64] | None = None
    signals: dict[Any, FArray] | None = None
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def n_trials(self) -> int:
        return int(self.final.shape[0])

    @property
    def left_domain(self) -> NDArray[np.bool_]:
        return self.exit_index >= 0

    @property
    def blew_up(self) -> NDArray[np.bool_]:
        return self.blowup_index >= 0

    @property
    def exit_time(self) -> FArray:
        return _index_time(self.exit_index, self.times)

    @property
    def blowup_time(self) -> FArray:
        return _index_time(self.blowup_index, self.times)

    @property
    def record_times(self) -> FArray | None:
        return None if self.record_index is None else self.times[self.record_index]


def _index_time(idx: NDArray[np.int64], times: FArray) -> FArray:
    out = np.full(idx.shape, np.nan)
    ok = idx >= 0
    out[ok] = times[idx[ok]]
    return out


# --------------------------------------------------------------------------------------------
# grid, dt, margins
# --------------------------------------------------------------------------------------------

def n_steps(t_final: float, dt: float) -> int:
    """``T``: ``t_final/dt`` if it is an integer up to relative 1e-9, else ``⌈t_final/dt⌉``."""
    t_final, dt = _check_time(t_final, dt)
    r = t_final / dt
    T = round(r)
    if abs(r - T) <= _GRID_TOL * max(1.0, r):
        return int(T)
    return int(math.ceil(r))


def _check_time(t_final: float, dt: float) -> tuple[float, float]:
    try:
        t_final, dt = float(t_final), float(dt)
    except (TypeError, ValueError):
        raise UsageError("t_final and dt must be numbers") from None
    if not math.isfinite(dt) or dt <= 0.0:
        raise UsageError(f"the time step dt must be positive and finite, got {dt!r}")
    if not math.isfinite(t_final) or t_final < 0.0:
        raise UsageError(f"the horizon t_final must be finite and ≥ 0, got {t_final!r}")
    if t_final / dt > 1e8:
        raise UsageError(f"t_final/dt = {t_final / dt:.3g} steps is too many",
                         hint="increase dt or shorten the horizon")
    return t_final, dt


def default_dt(eigenvalues: Sequence[complex] | NDArray, *, fraction: float = 0.1,
               dt_max: float = 0.01, nice: bool = True) -> float:
    """The default RK4 step from the fastest closed-loop eigenvalue:

        dt = min(dt_max, fraction / |λ|_max),   |λ|_max = max_i |λ_i(Df_cl(x_eq))|,

    rounded down to ``{1, 2, 5}·10^k`` when ``nice`` (so that spec intervals such as 0.1 s
    fall on samples).

    Why ``fraction = 0.1``: for the test equation ``ẋ = λx`` one RK4 step multiplies by
    ``R(z) = Σ_{j≤4} z^j/j!`` with ``z = λ·dt``; its local error is ``|z|⁵/120`` and the
    relative global error over one time constant ``1/|λ|`` is ≈ ``|z|⁴/120`` ≈ 8e-7 at
    ``|z| = 0.1``, and ``|z| = 0.1`` is far inside the stability region (which reaches
    ``|z| ≈ 2.79`` on the negative real axis and ``2.83`` on the imaginary axis).
    Without eigenvalues (or all zero) the step is ``dt_max``.
    """
    lam = np.asarray(eigenvalues, dtype=np.complex128).ravel()
    if not np.all(np.isfinite(lam)):
        raise UsageError("closed-loop eigenvalues must be finite to choose dt")
    fraction, dt_max = float(fraction), float(dt_max)
    if not (fraction > 0.0 and math.isfinite(fraction)) or not (dt_max > 0.0 and math.isfinite(dt_max)):
        raise UsageError("fraction and dt_max must be positive")
    rate = float(np.max(np.abs(lam))) if lam.size else 0.0
    dt = dt_max if rate == 0.0 else min(dt_max, fraction / rate)
    if nice:
        e = math.floor(math.log10(dt))
        for m in (5.0, 2.0, 1.0):
            cand = m * 10.0 ** e
            if cand <= dt * (1 + 1e-12):
                return float(f"{cand:.12g}")
        return float(f"{10.0 ** e:.12g}")  # pragma: no cover - m = 1 always fits
    return dt


def aligned_step(points: Sequence[float], dt0: float, *, max_refine: int = 100) -> float | None:
    """The largest step ``dt ≤ dt0`` of which every time in ``points`` is an integer multiple
    (relative 1e-9), or None if there is none with ``dt ≥ dt0/max_refine``.

    The candidates are ``dt = p_max/m`` for ``m = ⌈p_max/dt0⌉, …`` (``p_max`` the largest
    point): a grid ``t_k = k·dt`` then has a sample on every point, so an STL window
    ``[t_k + a, t_k + b]`` whose ends are such points always holds its end samples and is never
    empty (a window narrower than dt between two samples would otherwise be scored +∞ or −∞).
    Points ≤ 0 are ignored; with no positive point the answer is ``dt0``.
    """
    dt0 = float(dt0)
    if not (math.isfinite(dt0) and dt0 > 0.0):
        raise UsageError(f"the time step dt must be positive and finite, got {dt0!r}")
    P = np.array([float(p) for p in points if float(p) > 0.0], dtype=np.float64)
    if P.size == 0:
        return dt0
    if not np.all(np.isfinite(P)):
        raise UsageError("window ends must be finite")
    pmax = float(P.max())
    m0 = max(1, math.ceil(pmax / dt0 - 1e-9))
    for start in range(m0, max_refine * m0 + 1, 4096):
        m = np.arange(start, min(start + 4096, max_refine * m0 + 1), dtype=np.float64)
        K = P[None, :] * m[:, None] / pmax          # p / dt for dt = pmax / m
        ok = np.all(np.abs(K - np.round(K)) <= 1e-9 * np.maximum(1.0, K), axis=1)
        if ok.any():
            return pmax / float(m[int(np.argmax(ok))])
    return None


def intersample_margin(grad_norm_max: float, speed_max: float, dt: float) -> float:
    """How far a predicate can dip between samples:  ``m = sup‖∇h‖ · sup‖ẋ‖ · dt/2``.

    Every t in ``[t_k, t_{k+1}]`` is within dt/2 of a sample ``t_s``, and along the trajectory
    ``|h(x(t)) − h(x(t_s))| ≤ sup‖∇h‖₂ · ‖x(t) − x(t_s)‖₂ ≤ sup‖∇h‖₂ · sup‖ẋ‖₂ · dt/2``
    (mean value theorem; sups over the region the trajectory visits, e.g. the domain, with
    ``sup‖ẋ‖ ≤ sup‖f_cl‖ + δ``).  So ``h(x_k) ≥ m`` at every sample implies ``h ≥ 0`` for all t
    in between (for the exact trajectory through the samples).
    """
    vals = [float(grad_norm_max), float(speed_max), float(dt)]
    if not all(math.isfinite(v) and v >= 0.0 for v in vals):
        raise UsageError("intersample_margin needs finite, non-negative sup‖∇h‖, sup‖ẋ‖ and dt")
    return vals[0] * vals[1] * vals[2] / 2.0


# --------------------------------------------------------------------------------------------
# shared bookkeeping
# --------------------------------------------------------------------------------------------

def _prepare(x0, t_final, dt, t0, trials, domain, max_abs):
    X = np.array(x0, dtype=np.float64, copy=True)
    if X.ndim == 1:
        X = X[None, :]
    if X.ndim != 2 or X.shape[1] < 1:
        raise UsageError(f"initial states must have shape (N, n), got {np.shape(x0)}")
    N, n = X.shape
    T = n_steps(t_final, dt)
    t0 = float(t0)
    if not math.isfinite(t0):
        raise UsageError("t0 must be finite")
    times = t0 + float(dt) * np.arange(T + 1, dtype=np.float64)
    if trials is None:
        tr = np.arange(N, dtype=np.int64)
    else:
        tr = np.asarray(trials)
        if tr.shape != (N,) or (N and not np.issubdtype(tr.dtype, np.integer)):
            raise UsageError(f"trials must be {N} integer trial indices, one per initial state")
        tr = tr.astype(np.int64)
    box = None
    if domain is not None:
        try:
            lo, hi = domain
        except (TypeError, ValueError):
            raise UsageError("domain must be a pair (lo, hi) of arrays of shape (n,)") from None
        lo = np.broadcast_to(np.asarray(lo, dtype=np.float64), (n,))
        hi = np.broadcast_to(np.asarray(hi, dtype=np.float64), (n,))
        if np.any(np.isnan(lo)) or np.any(np.isnan(hi)) or np.any(lo > hi):
            raise UsageError("domain bounds must satisfy lo ≤ hi")
        box = (lo.copy(), hi.copy())
    if max_abs is not None:
        max_abs = float(max_abs)
        if not max_abs > 0.0:
            raise UsageError("max_abs must be positive")
    return X, N, n, T, times, tr, box, max_abs


class _Recorder:
    """Collects what ``record`` asks for, sample by sample."""

    def __init__(self, record, N: int, n: int, T: int, times: FArray) -> None:
        self.times = times
        self.observe = None
        self.funcs: list[tuple[Any, Callable]] = []
        self.index: NDArray[np.int64] | None = None
        if isinstance(record, str):
            if record == "full":
                self.index = np.arange(T + 1, dtype=np.int64)
            elif record not in ("none", "final"):
                raise UsageError(f"unknown record mode {record!r}",
                                 hint="'full', 'none', a stride (int), a callable "
                                      "observe(k, t, X), or a list/dict of functions X -> (N,)")
        elif isinstance(record, (bool, np.bool_)):
            raise UsageError("record must be 'full', 'none', a stride, a callable or functions")
        elif isinstance(record, (int, np.integer)):
            if record < 1:
                raise UsageError(f"the record stride must be ≥ 1, got {record}")
            self.index = np.unique(np.r_[np.arange(0, T + 1, int(record)), T]).astype(np.int64)
        elif callable(record):
            self.observe = record
        elif isinstance(record, Mapping):
            self.funcs = list(record.items())
        elif isinstance(record, Sequence):
            self.funcs = list(enumerate(record))
        else:
            raise UsageError(f"unsupported record value of type {type(record).__name__}")
        for key, g in self.funcs:
            if not callable(g):
                raise UsageError(f"record function {key!r} is not callable")
        # Time-major buffer: each sample is one contiguous write; ``states`` is its (N, K, n)
        # transposed view, so no copy is made at the end.
        self._buf = None if self.index is None else np.empty((self.index.size, N, n))
        self.states = None if self._buf is None else self._buf.transpose(1, 0, 2)
        self.slot = None
        if self.index is not None:
            self.slot = np.full(T + 1, -1, dtype=np.int64)
            self.slot[self.index] = np.arange(self.index.size)
        self.signals = {key: np.empty((N, T + 1)) for key, _ in self.funcs}

    def push(self, k: int, X: FArray) -> None:
        if self.slot is not None and self.slot[k] >= 0:
            self._buf[self.slot[k]] = X
        if self.funcs:
            bad = np.isnan(X).any(axis=1)
            for key, g in self.funcs:
                with np.errstate(all="ignore"):
                    v = np.asarray(g(X), dtype=np.float64).reshape(X.shape[0])
                if bad.any():
                    v = np.where(bad, np.nan, v)
                self.signals[key][:, k] = v
        if self.observe is not None:
            X.flags.writeable = False
            self.observe(k, float(self.times[k]), X)

    def full_trajectory(self, Y: FArray) -> None:
        """Bulk path (scipy): ``Y`` is ``(N, T+1, n)`` with NaN after blow-up."""
        if self.index is not None and not self.funcs and self.observe is None:
            self.states[...] = Y[:, self.index, :]
            return
        for k in range(Y.shape[1]):
            self.push(k, np.ascontiguousarray(Y[:, k, :]))


def _bind(disturbance, trials, n, t0, t_end, X0=None, channel=None):
    """The bound disturbance; with a (non-identity) ``channel`` the family is bound in ℝᵐ and
    its values are mapped to the state space by ``B_d`` (:class:`_Through`)."""
    if disturbance is None:
        return None
    through = channel is not None and not channel.identity
    if through and channel.n != n:
        raise UsageError(f"the disturbance channel has {channel.n} rows, the model {n} states")
    m = channel.m if through else n
    if hasattr(disturbance, "bind"):
        if getattr(disturbance, "needs_x0", False):
            b = disturbance.bind(trials, m, t0, t_end, x0=X0)
        else:
            b = disturbance.bind(trials, m, t0, t_end)
    elif callable(disturbance):
        b = disturbance
    else:
        raise UsageError("disturbance must be a disturbance family (with .bind) or a callable d(t, X)")
    return _Through(b, channel, len(trials)) if through else b


class _Through:
    """A bound disturbance in ℝᵐ seen through the channel: ``B_d d(t, X)`` ``(N, n)``."""

    def __init__(self, bound, channel, N: int) -> None:
        self.bound = bound
        self.channel = channel
        self.N = N
        self.state_feedback = getattr(bound, "state_feedback", True)
        self.piecewise_constant = getattr(bound, "piecewise_constant", False)

    def breakpoints(self):
        bp = getattr(self.bound, "breakpoints", None)
        return bp() if bp is not None else np.empty(0)

    def __call__(self, t: float, X: FArray | None = None) -> FArray:
        N = self.N if X is None else X.shape[0]
        return self.channel.apply(_eval_d(self.bound, t, X, N, self.channel.m))


def _eval_d(d, t: float, X: FArray, N: int, n: int) -> FArray:
    """``d(t, X)`` as an ``(N, n)`` array; a ``(n,)`` result is the same value for every trial."""
    D = np.asarray(d(t, X), dtype=np.float64)
    if D.shape == (N, n):
        return D
    if D.shape == (n,):
        return np.broadcast_to(D, (N, n))
    raise UsageError(f"the disturbance returned shape {D.shape}, expected {(N, n)} or {(n,)}")


def _check_f(F: Any, N: int, n: int) -> FArray:
    F = np.asarray(F, dtype=np.float64)
    if F.shape != (N, n):
        raise UsageError(f"f_cl returned shape {F.shape}, expected {(N, n)} (f_cl must map (N, n) -> (N, n))")
    return F


# --------------------------------------------------------------------------------------------
# RK4
# --------------------------------------------------------------------------------------------

def simulate(f_cl: FCl, x0: FArray, t_final: float, dt: float, *, disturbance: Any = None,
             domain: tuple[FArray, FArray] | None = None, record: Any = "full",
             trials: Sequence[int] | NDArray[np.int64] | None = None, t0: float = 0.0,
             max_abs: float | None = None, channel: Any = None) -> SimResult:
    """Integrate ``ẋ = f_cl(x) + d_k`` with classical RK4 on the batch ``x0`` ``(N, n)``.

    One step, with ``d_k = d(t_k, x_k)`` held in all four stages (module docstring)::

        k1 = f(x_k) + d_k          k2 = f(x_k + dt/2·k1) + d_k
        k3 = f(x_k + dt/2·k2) + d_k    k4 = f(x_k + dt·k3) + d_k
        x_{k+1} = x_k + dt/6·(k1 + 2 k2 + 2 k3 + k4)

    ``disturbance``: None, a family from :mod:`stlc.numerics.disturbances` (bound to
    ``trials``, default ``0..N-1``, so a chunk passes its global indices and gets the same
    draws as the whole batch), or a callable ``d(t, X) -> (N, n)``.  With a ``channel``
    (:class:`stlc.numerics.channel.Channel`, not the identity) the family is bound in ℝᵐ (a
    callable returns ``(N, m)``) and ``d_k = B_d·d(t_k, x_k)``; the identity channel changes
    nothing.

    ``record``: ``"full"`` (states at every sample), ``"none"``, an int stride s (samples
    ``0, s, 2s, …`` and the last), a callable ``observe(k, t, X)`` called at every sample with
    a read-only ``(N, n)`` array, or a list / dict of functions ``g(X) -> (N,)`` giving
    ``signals[key]`` of shape ``(N, T+1)``.  Memory is then ``O(N·n)`` plus what is asked for.

    ``domain``: ``(lo, hi)`` boxes for exit detection.  ``max_abs``: also treat
    ``max|x_j| > max_abs`` as a blow-up.  There is no random draw here: all randomness is in
    the seeded disturbance family, which is what makes the result independent of chunking.
    """
    if not callable(f_cl):
        raise UsageError("f_cl must be a callable mapping (N, n) -> (N, n)")
    X, N, n, T, times, tr, box, max_abs = _prepare(x0, t_final, dt, t0, trials, domain, max_abs)
    dt = float(dt)
    d = _bind(disturbance, tr, n, float(times[0]), float(times[-1]), X, channel)
    rec = _Recorder(record, N, n, T, times)
    exit_index = np.full(N, -1, dtype=np.int64)
    blowup = np.full(N, -1, dtype=np.int64)

    def check(k: int, Xk: FArray, Xprev: FArray | None) -> FArray:
        """Flag and freeze blow-ups at sample k, update exits; return the state to carry on.

        Fast path: with a domain, one elementwise test ``lo ≤ X ≤ hi`` (false for NaN and ±inf)
        that holds everywhere proves every entry finite and no exit; without one, a finite sum
        over the batch does.  The per-trial tests run only otherwise.
        """
        if box is not None and max_abs is None:
            inside = np.greater_equal(Xk, box[0])
            inside &= np.less_equal(Xk, box[1])
            if inside.all():
                return Xk
        suspicious = not math.isfinite(float(np.add.reduce(Xk, axis=None)))
        if max_abs is not None and not suspicious:
            suspicious = float(np.max(np.abs(Xk))) > max_abs
        if suspicious:
            bad = ~np.isfinite(Xk).all(axis=1)
            if max_abs is not None:
                with np.errstate(invalid="ignore"):
                    bad |= np.max(np.abs(Xk), axis=1) > max_abs
            new = bad & (blowup < 0)
            if new.any():
                blowup[new] = k
                if Xprev is not None:
                    Xk = np.where(new[:, None], Xprev, Xk)
        if box is not None and not (np.all(np.min(Xk, axis=0) >= box[0])
                                    and np.all(np.max(Xk, axis=0) <= box[1])):
            alive = blowup < 0
            out = ((Xk < box[0]) | (Xk > box[1])).any(axis=1) & (exit_index < 0) & alive
            exit_index[out] = k
        return Xk

    X = check(0, X, None)
    dead = blowup >= 0
    if dead.any():  # a non-finite initial state: frozen at 0 so f_cl never sees it
        X = np.where(dead[:, None], 0.0, X)
    any_dead = bool(dead.any())

    def shown(Xk: FArray) -> FArray:
        return np.where((blowup >= 0)[:, None], np.nan, Xk) if any_dead else Xk

    rec.push(0, shown(X))
    h2, h6 = dt / 2.0, dt / 6.0
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        for k in range(T):
            if d is not None:
                D = _eval_d(d, float(times[k]), X, N, n)
                k1 = _check_f(f_cl(X), N, n) + D
                k2 = f_cl(X + h2 * k1) + D
                k3 = f_cl(X + h2 * k2) + D
                k4 = f_cl(X + dt * k3) + D
            else:
                k1 = _check_f(f_cl(X), N, n)
                k2 = f_cl(X + h2 * k1)
                k3 = f_cl(X + h2 * k2)
                k4 = f_cl(X + dt * k3)
            Xn = X + h6 * (k1 + 2.0 * (k2 + k3) + k4)
            if any_dead:
                Xn = np.where((blowup >= 0)[:, None], X, Xn)
            Xn = check(k + 1, Xn, X)
            any_dead = any_dead or bool((blowup >= 0).any())
            X = Xn
            rec.push(k + 1, shown(X))
    return _result(rec, times, dt, T, "rk4", tr, X, blowup, exit_index, {})


def _result(rec: _Recorder, times, dt, T, integrator, tr, X, blowup, exit_index, info) -> SimResult:
    final = np.where((blowup >= 0)[:, None], np.nan, X)
    return SimResult(
        times=times, dt=dt, n_steps=T, integrator=integrator, trials=tr, final=final,
        last_finite=np.array(X), exit_index=exit_index, blowup_index=blowup,
        states=rec.states, record_index=rec.index,
        signals=rec.signals if rec.funcs else None, info=info,
    )


# --------------------------------------------------------------------------------------------
# scipy
# --------------------------------------------------------------------------------------------

def simulate_scipy(f_cl: FCl, x0: FArray, t_final: float, dt: float, *, disturbance: Any = None,
                   domain: tuple[FArray, FArray] | None = None, record: Any = "full",
                   trials: Sequence[int] | NDArray[np.int64] | None = None, t0: float = 0.0,
                   max_abs: float | None = None, method: str = "DOP853", rtol: float = 1e-10,
                   atol: float = 1e-12, hold: str = "auto", channel: Any = None) -> SimResult:
    """Adaptive per-trial reference: ``scipy.integrate.solve_ivp`` on each trial, sampled on the
    same grid ``t_k`` (dense output), same outputs as :func:`simulate`.

    Disturbance semantics (``hold``):

    * ``"auto"``: a family that is a function of time only is used exactly as a function of t.
      If it is piecewise constant (constant, piecewise), the solve restarts at each breakpoint
      with the piece's value, which equals RK4's held value when the pieces are multiples of
      dt; a smooth family is evaluated at every t the solver asks for (RK4 instead holds
      ``d(t_k)`` over the step, an O(dt) difference).  A state-feedback family (adversarial)
      or a plain callable ``d(t, X)`` is held per step like RK4: ``d_k = d(t_k, x(t_k))`` on
      ``[t_k, t_{k+1})``, one solve per step, so the adversary is the same sampled-data
      feedback in both integrators (a continuous argmin switch would make the ODE
      discontinuous in x).
    * ``"sample"``: hold every disturbance per step as RK4 does (an exact reference for RK4).

    ``channel``: as in :func:`simulate` (the family is bound in ℝᵐ, its values mapped by B_d).
    A plain callable is called with a ``(1, n)`` batch and must therefore be row-wise and
    trial-independent; use a family for per-trial random draws.  Blow-up: a solver failure
    (``status = -1``) or a non-finite state flags the trial from the first sample past the
    last reached time.  Slow by design (Python per step and trial); for tests and
    ``--integrator scipy``.
    """
    from scipy.integrate import solve_ivp

    if not callable(f_cl):
        raise UsageError("f_cl must be a callable mapping (N, n) -> (N, n)")
    if hold not in ("auto", "sample"):
        raise UsageError(f"unknown hold mode {hold!r}", hint="one of auto, sample")
    X0, N, n, T, times, tr, box, max_abs = _prepare(x0, t_final, dt, t0, trials, domain, max_abs)
    dt = float(dt)
    Y = np.full((N, T + 1, n), np.nan)
    nfev = 0

    def f1(x: FArray) -> FArray:
        return np.asarray(f_cl(x[None, :]), dtype=np.float64).reshape(n)

    for r in range(N):
        x = X0[r]
        if hasattr(disturbance, "bind"):
            d = _bind(disturbance, tr[r:r + 1], n, float(times[0]), float(times[-1]), X0[r:r + 1], channel)
            held = hold == "sample" or bool(d.state_feedback)
        elif disturbance is None:
            d, held = None, False
        elif callable(disturbance):
            d, held = _bind(disturbance, tr[r:r + 1], n, 0.0, 0.0, None, channel), True
        else:
            raise UsageError("disturbance must be a disturbance family (with .bind) or a callable d(t, X)")
        if not np.all(np.isfinite(x)):
            continue
        Y[r, 0] = x

        def dval(t: float, xx: FArray) -> FArray:
            return np.asarray(d(t, xx[None, :]), dtype=np.float64).reshape(n)

        if held and T > 0:
            for k in range(T):
                dk = dval(float(times[k]), x)
                sol = solve_ivp(lambda t, y, dk=dk: f1(y) + dk, (times[k], times[k + 1]), x,
                                method=method, rtol=rtol, atol=atol)
                nfev += sol.nfev
                xn = sol.y[:, -1]
                if sol.status < 0 or not np.all(np.isfinite(xn)):
                    break
                x = xn
                Y[r, k + 1] = x
            continue
        # time-only (or no) disturbance: segments between breakpoints
        if d is None or not d.piecewise_constant:
            cuts = np.array([times[0], times[-1]])
        else:
            b = d.breakpoints()
            cuts = np.unique(np.r_[times[0], b[(b > times[0]) & (b < times[-1])], times[-1]])
        for a, b in zip(cuts[:-1], cuts[1:]):
            if d is None:
                rhs = lambda t, y: f1(y)  # noqa: E731
            elif d.piecewise_constant:
                dk = dval(0.5 * (a + b), x)
                rhs = lambda t, y, dk=dk: f1(y) + dk  # noqa: E731
            else:
                rhs = lambda t, y: f1(y) + dval(t, y)  # noqa: E731
            sol = solve_ivp(rhs, (a, b), x, method=method, rtol=rtol, atol=atol, dense_output=True)
            nfev += sol.nfev
            reached = sol.t[-1]
            ks = np.flatnonzero((times > a) & (times <= b))
            if ks.size:
                ok = ks[times[ks] <= reached] if sol.status < 0 else ks
                if ok.size:
                    Y[r, ok] = sol.sol(times[ok]).T
            if sol.status < 0 or not np.all(np.isfinite(sol.y[:, -1])):
                break
            x = sol.y[:, -1]

    # bookkeeping on the sampled trajectories, identical to the RK4 path
    bad = ~np.isfinite(Y).all(axis=2)
    if max_abs is not None:
        with np.errstate(invalid="ignore"):
            bad |= np.max(np.abs(Y), axis=2) > max_abs
    blowup = np.where(bad.any(axis=1), np.argmax(bad, axis=1), -1).astype(np.int64)
    after = np.arange(T + 1)[None, :] >= np.where(blowup >= 0, blowup, T + 1)[:, None]
    Y[after] = np.nan
    exit_index = np.full(N, -1, dtype=np.int64)
    if box is not None:
        with np.errstate(invalid="ignore"):
            out = ((Y < box[0]) | (Y > box[1])).any(axis=2)
        exit_index = np.where(out.any(axis=1), np.argmax(out, axis=1), -1).astype(np.int64)
    last = np.where(blowup >= 0, np.maximum(blowup - 1, 0), T)
    X_last = Y[np.arange(N), last]
    X_last = np.where(np.isfinite(X_last), X_last, 0.0)
    rec = _Recorder(record, N, n, T, times)
    rec.full_trajectory(Y)
    return _result(rec, times, dt, T, "scipy", tr, X_last, blowup, exit_index,
                   {"method": method, "rtol": rtol, "atol": atol, "nfev": int(nfev), "hold": hold})
