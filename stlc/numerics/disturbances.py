"""Disturbance families for batched simulation: seeded, chunking-independent, and inside the ball.

The disturbance model is the paper's (Akella & Ames, §II): ``ẋ = f_cl(x) + d(t)`` with
``d(t) ∈ ℝⁿ`` entering every state and ``‖d(t)‖₂ ≤ δ`` for all t.  Under a disturbance channel
(:mod:`stlc.numerics.channel`, ``ẋ = f_cl(x) + B_d d``, ``‖d‖_p ≤ δ``) a family is bound with
``dim = m`` and draws ``d ∈ ℝᵐ``; the simulator applies ``B_d``
(:func:`stlc.numerics.simulate.simulate`'s ``channel``).  The random families draw in the
2-ball and :func:`in_norm_ball` maps them onto the ∞-ball when ``p = ∞``; the greedy adversary
takes the channel itself.

A *family* is a recipe (``δ``, options, a seed).  ``family.bind(trials, dim, t0, t_end)`` turns
it into a :class:`BoundDisturbance`, a callable ``d(t, X) -> (N, n)`` for the batch whose rows
are the global trial indices ``trials``.  Two rules make Monte Carlo reproducible:

* **Counter-based draws** (:data:`DRAWS_VERSION`).  Every random number is a pure function of
  ``(seed, family, trial, stream, index)``: word ``index mod 4`` of the Philox4x64-10 block
  (Salmon et al., *Parallel random numbers: as easy as 1, 2, 3*, SC 2011; numpy's
  :class:`numpy.random.Philox` is the same function)

      block = Philox4x64-10(counter = (index // 4, stream, trial, 0), key = K(seed, tag)),

  with ``K = SeedSequence(entropy, spawn_key=(*prefix, tag)).generate_state(2, uint64)``
  computed once per family (``tag`` a fixed integer per family, :data:`FAMILY_TAGS`).
  Uniforms are ``(word >> 11)·2⁻⁵³ ∈ [0, 1)``; normals 2m and 2m + 1 are the two Box–Muller
  outputs of the uniform pair ``(2m, 2m + 1)`` of the same stream.  So trial ``i`` depends only on ``(seed, i)`` (and on
  ``dim``, ``t0`` and the horizon where stated), drawn for a whole chunk in one vectorised
  call, never by building a generator per trial: simulating trials 0..N-1 in one batch or in
  chunks gives bit-identical disturbances.  The scheme is versioned: a change of any of these
  rules changes :data:`DRAWS_VERSION`, which Monte Carlo writes into its JSON.
* **The ball, exactly.**  Every value returned satisfies ``Σ_j d_j² ≤ δ²`` in exact real
  arithmetic on the returned floats (not only up to rounding), see :func:`project_to_ball`.

Families: :class:`ConstantDisturbance`, :class:`PiecewiseDisturbance`,
:class:`SmoothDisturbance`, :class:`AdversarialDisturbance` (greedy state feedback) and
:class:`MixedDisturbance`; :func:`make_family` builds one by name.  :class:`HeldTable` is a
bound disturbance given by a table of held values (the falsifier's counterexamples, the
optimal-control adversary of Monte Carlo).  A family that needs the trials' initial states
(``needs_x0 = True``) is bound with ``bind(..., x0=X0)``; :func:`stlc.numerics.simulate.simulate`
passes them.
"""

from __future__ import annotations

import math
from typing import Callable, Protocol, Sequence, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from ..errors import UsageError

__all__ = [
    "FAMILY_NAMES",
    "FAMILY_TAGS",
    "MAGNITUDES",
    "BoundDisturbance",
    "DisturbanceFamily",
    "ConstantDisturbance",
    "PiecewiseDisturbance",
    "SmoothDisturbance",
    "AdversarialDisturbance",
    "MixedDisturbance",
    "HeldTable",
    "make_family",
    "InNormBall",
    "in_norm_ball",
    "DRAWS_VERSION",
    "philox4x64",
    "draw_key",
    "draw_uniforms",
    "draw_normals",
    "project_to_ball",
    "ball_target",
]

FAMILY_NAMES = ("constant", "piecewise", "smooth", "adversarial", "mixed")
#: Fixed spawn-key tags: part of the reproducibility contract, never renumber.
FAMILY_TAGS = {"constant": 1, "piecewise": 2, "smooth": 3, "mixed": 4}
#: ``uniform``: ‖d‖ = δ·U, U ~ U[0, 1] (the issue's "magnitude uniform in [0, δ]");
#: ``sphere``: ‖d‖ = δ (up to the inward nudge of :func:`project_to_ball`);
#: ``ball``: uniform in the volume of the ball, ‖d‖ = δ·U^{1/n}.
MAGNITUDES = ("uniform", "sphere", "ball")

#: A piece boundary t0 + jτ owns samples within 1e-9·τ below it (floating fuzz of k·dt/τ).
_PIECE_FUZZ = 1e-9
_DELTA_MIN = 1e-150
_DELTA_MAX = 1e150
_EPS = np.finfo(np.float64).eps / 2.0  # unit roundoff u = 2^-53

HFunc = Callable[[NDArray[np.float64]], NDArray[np.float64]]


# --------------------------------------------------------------------------------------------
# the ball
# --------------------------------------------------------------------------------------------

def ball_target(delta: float, dim: int) -> float:
    """The radius ``δ' = δ·(1 − 2(n+2)u)`` (u = 2⁻⁵³) that computed norms are pushed under.

    Why it suffices: for floats ``x ∈ ℝⁿ`` (no underflow), the computed sum of squares obeys
    ``ŝ ≥ (1 − γ_n)·Σx_j²`` with ``γ_n = nu/(1 − nu)`` (Higham, *Accuracy and Stability*, §3.1),
    and ``ĉ = fl(√ŝ) ≥ (1 − u)√ŝ``.  Hence ``‖x‖₂ ≤ ĉ / ((1 − u)√(1 − γ_n))``, and
    ``ĉ ≤ δ'`` implies ``‖x‖₂ ≤ δ`` in exact arithmetic, with room for the rounding of
    ``δ'`` itself.  The nudge is relative 2(n+2)·2⁻⁵³ ≈ 1e-15: invisible in any experiment.
    """
    return float(delta) * (1.0 - 2.0 * (dim + 2) * _EPS)


def _norms(D: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.sqrt(np.add.reduce(D * D, axis=-1))


def project_to_ball(D: NDArray[np.float64], delta: float) -> NDArray[np.float64]:
    """Return ``D`` (shape ``(..., n)``) with each row scaled into the closed ball of radius δ.

    ``d ← d · δ'/max(‖d‖, δ')`` with ``δ' =`` :func:`ball_target`, then every row whose
    *computed* norm still exceeds ``δ'`` is nudged toward 0 (``d ← d·(1 − 4u)``, at most 60
    times, then set to 0, which never happens in practice).  Rounding is monotone, so each
    nudge cannot increase the computed norm.  Rows inside the ball are returned unchanged, and
    non-finite rows become 0 (a disturbance that cannot be evaluated is no disturbance).

    Guarantee: ``Σ_j d_j² ≤ δ²`` exactly for every returned row (see :func:`ball_target`),
    provided ``δ = 0`` or ``1e-150 ≤ δ ≤ 1e150`` (so squares near the boundary do not
    underflow or overflow; the families check this range).
    """
    D = np.array(D, dtype=np.float64, copy=True)
    if D.ndim == 0:
        raise UsageError("a disturbance value must have at least one dimension")
    delta = float(delta)
    if delta == 0.0:
        D[...] = 0.0
        return D
    bad = ~np.isfinite(D).all(axis=-1)
    if bad.any():
        D[bad] = 0.0
    target = ball_target(delta, D.shape[-1])
    with np.errstate(over="ignore"):
        c = _norms(D)
    over = c > target
    if over.any():
        # Scale the offending rows down by computing target/norm in a guarded way: a norm that
        # overflowed to inf is rescaled first by its largest component.
        rows = D[over]
        big = ~np.isfinite(c[over])
        if big.any():
            m = np.max(np.abs(rows[big]), axis=-1, keepdims=True)
            rows[big] = rows[big] / m
        cr = _norms(rows)
        rows = rows * (target / cr)[..., None]
        for _ in range(60):
            still = _norms(rows) > target
            if not still.any():
                break
            rows[still] = rows[still] * (1.0 - 4.0 * _EPS)
        else:  # pragma: no cover - unreachable for finite inputs, kept as a hard guarantee
            rows[_norms(rows) > target] = 0.0
        D[over] = rows
    return D


# --------------------------------------------------------------------------------------------
# seeding
# --------------------------------------------------------------------------------------------

def _seed_parts(seed: object) -> tuple[object, tuple[int, ...]]:
    """``(entropy, spawn_key prefix)`` of a seed: an int ≥ 0, a SeedSequence or a Generator.

    A Generator is consumed once (one 128-bit draw) to give the entropy, so a family built from
    the same Generator state is the same family.
    """
    if isinstance(seed, (bool, np.bool_)):
        raise UsageError("a seed must be a non-negative integer, a SeedSequence or a Generator")
    if isinstance(seed, (int, np.integer)):
        if int(seed) < 0:
            raise UsageError(f"a seed must be non-negative, got {int(seed)}")
        return int(seed), ()
    if isinstance(seed, np.random.SeedSequence):
        return seed.entropy, tuple(int(k) for k in seed.spawn_key)
    if isinstance(seed, np.random.Generator):
        hi, lo = (int(v) for v in seed.integers(0, 2**63, size=2, dtype=np.int64))
        return (hi << 64) | lo, ()
    raise UsageError(
        f"a seed must be a non-negative integer, a SeedSequence or a Generator, got "
        f"{type(seed).__name__}",
        hint="every random draw in stlc is seeded; pass e.g. seed=0",
    )


# Philox4x64-10 constants (Salmon et al. 2011; the values of numpy's Philox and Random123)
_PHILOX_M = (np.uint64(0xD2E7470EE14C6C93), np.uint64(0xCA5A826395121157))
_PHILOX_W = (np.uint64(0x9E3779B97F4A7C15), np.uint64(0xBB67AE8584CAA73B))
_LO32 = np.uint64(0xFFFFFFFF)
_S32 = np.uint64(32)
_S11 = np.uint64(11)

#: The reproducibility contract of every random draw of Monte Carlo and the falsifier (module
#: docstring): bumped whenever a draw would change for the same seed.
DRAWS_VERSION = "philox4x64-10/2"


def _mulhilo(a: NDArray[np.uint64], b: np.uint64) -> tuple[NDArray[np.uint64], NDArray[np.uint64]]:
    """``(hi, lo)`` 64-bit halves of the 128-bit product ``a·b`` from 32-bit pieces."""
    a0, a1 = a & _LO32, a >> _S32
    b0, b1 = b & _LO32, b >> _S32
    p00, p01, p10, p11 = a0 * b0, a0 * b1, a1 * b0, a1 * b1
    mid = (p00 >> _S32) + (p01 & _LO32) + (p10 & _LO32)
    hi = p11 + (p01 >> _S32) + (p10 >> _S32) + (mid >> _S32)
    return hi, a * b


def philox4x64(counters: NDArray[np.uint64], key: NDArray[np.uint64]) -> NDArray[np.uint64]:
    """Philox4x64-10 of each row of ``counters`` ``(M, 4)`` under ``key`` ``(2,)``: ``(M, 4)``.

    Ten rounds of ``(c₀, c₁, c₂, c₃) ← (hi(M₁c₂) ⊕ c₁ ⊕ k₀, lo(M₁c₂), hi(M₀c₀) ⊕ c₃ ⊕ k₁,
    lo(M₀c₀))`` with the Weyl key schedule ``k ← k + W``; numpy's ``Philox(key=k,
    counter=c − 1).random_raw(4)`` returns the same four words (a test checks it).
    """
    C = np.asarray(counters, dtype=np.uint64)
    if C.ndim != 2 or C.shape[1] != 4:
        raise UsageError(f"Philox counters must have shape (M, 4), got {C.shape}")
    c0, c1, c2, c3 = (C[:, i].copy() for i in range(4))
    k0 = np.full(C.shape[0], np.uint64(key[0]), dtype=np.uint64)
    k1 = np.full(C.shape[0], np.uint64(key[1]), dtype=np.uint64)
    for _ in range(10):
        h0, l0 = _mulhilo(c0, _PHILOX_M[0])
        h1, l1 = _mulhilo(c2, _PHILOX_M[1])
        c0, c1, c2, c3 = h1 ^ c1 ^ k0, l1, h0 ^ c3 ^ k1, l0
        k0 = k0 + _PHILOX_W[0]
        k1 = k1 + _PHILOX_W[1]
    return np.stack([c0, c1, c2, c3], axis=1)


def draw_key(seed: object, tag: int) -> NDArray[np.uint64]:
    """The Philox key ``K(seed, tag)`` of a family (module docstring), shape ``(2,)``."""
    entropy, prefix = _seed_parts(seed)
    return _key(entropy, prefix, tag)


def _key(entropy: object, prefix: tuple[int, ...], tag: int) -> NDArray[np.uint64]:
    ss = np.random.SeedSequence(entropy, spawn_key=(*prefix, int(tag)))
    return ss.generate_state(2, np.uint64)


def draw_uniforms(key: NDArray[np.uint64], trials: NDArray[np.int64], stream: int,
                  count: int) -> NDArray[np.float64]:
    """``(N, count)`` uniforms in [0, 1): draws ``0..count−1`` of ``stream`` of each trial.

    Draw j of (trial, stream) is word ``j mod 4`` of the block at counter
    ``(j // 4, stream, trial, 0)``, so it does not depend on ``count`` or on the other trials.
    """
    trials = np.asarray(trials, dtype=np.int64).reshape(-1)
    N, count = trials.size, int(count)
    if N == 0 or count == 0:
        return np.empty((N, count))
    blocks = -(-count // 4)
    C = np.zeros((N, blocks, 4), dtype=np.uint64)
    C[:, :, 0] = np.arange(blocks, dtype=np.uint64)[None, :]
    C[:, :, 1] = np.uint64(stream)
    C[:, :, 2] = trials.astype(np.uint64)[:, None]
    words = philox4x64(C.reshape(-1, 4), key).reshape(N, blocks * 4)[:, :count]
    return (words >> _S11).astype(np.float64) * 2.0 ** -53


def draw_normals(key: NDArray[np.uint64], trials: NDArray[np.int64], stream: int,
                 count: int) -> NDArray[np.float64]:
    """``(N, count)`` standard normals by Box–Muller on the uniform pairs of ``stream``: with
    ``r = √(−2 ln(1 − u_{2m}))`` and ``θ = 2π u_{2m+1}``, normal 2m is ``r cos θ`` and normal
    2m + 1 is ``r sin θ`` (both outputs of a pair are used)."""
    count = int(count)
    pairs = -(-count // 2)
    U = draw_uniforms(key, trials, stream, 2 * pairs)
    r = np.sqrt(-2.0 * np.log1p(-U[:, 0::2]))
    th = 2.0 * np.pi * U[:, 1::2]
    Z = np.empty((U.shape[0], 2 * pairs))
    Z[:, 0::2] = r * np.cos(th)
    Z[:, 1::2] = r * np.sin(th)
    return Z[:, :count]


def _check_delta(delta: float) -> float:
    try:
        d = float(delta)
    except (TypeError, ValueError):
        raise UsageError(f"δ must be a number, got {delta!r}") from None
    if not math.isfinite(d) or d < 0.0:
        raise UsageError(f"δ must be finite and ≥ 0, got {delta!r}")
    if d != 0.0 and not (_DELTA_MIN <= d <= _DELTA_MAX):
        raise UsageError(f"δ = {d!r} is outside the supported range [1e-150, 1e150] (or 0)")
    return d


def _check_trials(trials: object) -> NDArray[np.int64]:
    t = np.asarray(trials)
    if t.ndim != 1 or (t.size and not np.issubdtype(t.dtype, np.integer)):
        raise UsageError("trials must be a 1-D array of non-negative integer trial indices")
    t = t.astype(np.int64)
    if t.size and t.min() < 0:
        raise UsageError("trial indices must be non-negative")
    return t


def _check_dim(dim: object) -> int:
    if isinstance(dim, bool) or not isinstance(dim, (int, np.integer)) or int(dim) < 1:
        raise UsageError(f"the state dimension must be a positive integer, got {dim!r}")
    return int(dim)


def _check_magnitude(magnitude: str) -> str:
    if magnitude not in MAGNITUDES:
        raise UsageError(f"unknown magnitude mode {magnitude!r}",
                         hint="one of " + ", ".join(MAGNITUDES))
    return magnitude


def _directions(G: NDArray[np.float64]) -> NDArray[np.float64]:
    """Unit vectors from standard normals ``G`` (..., n): uniform on the sphere.  A zero draw
    (probability 0: every Box–Muller radius would have to vanish) becomes the first axis."""
    n = _norms(G)
    zero = n == 0.0
    if zero.any():
        G = np.array(G, copy=True)
        G[zero] = 0.0
        G[zero, 0] = 1.0
        n = np.where(zero, 1.0, n)
    return G / n[..., None]


def _radii(u: NDArray[np.float64], delta: float, magnitude: str, dim: int) -> NDArray[np.float64]:
    if magnitude == "uniform":
        return delta * u
    if magnitude == "sphere":
        return np.full_like(u, delta)
    return delta * u ** (1.0 / dim)


# --------------------------------------------------------------------------------------------
# protocol
# --------------------------------------------------------------------------------------------

@runtime_checkable
class BoundDisturbance(Protocol):
    """``d(t, X) -> (N, n)`` for a fixed batch of trials.

    Attributes the integrators read:

    * ``state_feedback``: d depends on X (the scipy path then holds d per sample step);
    * ``piecewise_constant``: d is constant in t between consecutive :meth:`breakpoints`;
    * ``breakpoints()``: the times in ``(t0, t_end)`` at which d may jump.
    """

    state_feedback: bool
    piecewise_constant: bool

    def breakpoints(self) -> NDArray[np.float64]: ...

    def __call__(self, t: float, X: NDArray[np.float64]) -> NDArray[np.float64]: ...


class DisturbanceFamily:
    """Base class: ``name``, ``delta`` and :meth:`bind`."""

    name: str = ""
    delta: float = 0.0
    #: True for a family whose draws depend on each trial's initial state (bind gets ``x0``)
    needs_x0: bool = False

    def bind(self, trials: Sequence[int] | NDArray[np.int64], dim: int, t0: float = 0.0,
             t_end: float = 0.0, x0: NDArray[np.float64] | None = None) -> BoundDisturbance:
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"{type(self).__name__}(delta={self.delta!r})"


def _check_window(t0: float, t_end: float) -> tuple[float, float]:
    t0, t_end = float(t0), float(t_end)
    if not (math.isfinite(t0) and math.isfinite(t_end)) or t_end < t0:
        raise UsageError(f"bad time window [{t0}, {t_end}]: need finite t0 ≤ t_end")
    return t0, t_end


class _Held:
    """A bound disturbance given by a table of values, piece j on ``[t0 + jτ, t0 + (j+1)τ)``."""

    state_feedback = False
    piecewise_constant = True

    def __init__(self, values: NDArray[np.float64], t0: float, tau: float | None, t_end: float) -> None:
        # values: (N, P, n); P = 1 for a constant disturbance.
        values.flags.writeable = False
        self.values = values
        self.t0 = t0
        self.tau = tau
        self.t_end = t_end

    def piece(self, t: float) -> int:
        if self.tau is None:
            return 0
        j = math.floor((float(t) - self.t0) / self.tau + _PIECE_FUZZ)
        return min(max(j, 0), self.values.shape[1] - 1)

    def breakpoints(self) -> NDArray[np.float64]:
        if self.tau is None:
            return np.empty(0)
        P = self.values.shape[1]
        b = self.t0 + self.tau * np.arange(1, P)
        return b[b < self.t_end]

    def __call__(self, t: float, X: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        return self.values[:, self.piece(t), :]


class HeldTable:
    """A bound disturbance given by a table ``D`` ``(N, T, n)`` of values held per step:
    ``d(t) = D[:, k]`` on ``[t_k, t_{k+1})``, ``k = round((t − t0)/dt)`` (clamped to the table),
    exactly the zero-order hold of :func:`stlc.numerics.simulate.simulate`, so a table replays
    bit for bit.  The rows must already lie in the ball (see :func:`project_to_ball`)."""

    state_feedback = False
    piecewise_constant = True

    def __init__(self, D: NDArray[np.float64], t0: float, dt: float) -> None:
        D = np.asarray(D, dtype=np.float64)
        if D.ndim != 3:
            raise UsageError(f"a held table has shape (N, T, n), got {D.shape}")
        self.D = D
        self.t0 = float(t0)
        self.dt = float(dt)

    def index(self, t: float) -> int:
        k = int(round((float(t) - self.t0) / self.dt))
        return min(max(k, 0), self.D.shape[1] - 1)

    def breakpoints(self) -> NDArray[np.float64]:
        return self.t0 + self.dt * np.arange(1, self.D.shape[1])

    def __call__(self, t: float, X: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        if self.D.shape[1] == 0:
            return np.zeros((self.D.shape[0], self.D.shape[2]))
        return self.D[:, self.index(t)]


# --------------------------------------------------------------------------------------------
# families
# --------------------------------------------------------------------------------------------

class ConstantDisturbance(DisturbanceFamily):
    """``d(t) = r·e`` for all t: ``e`` uniform on the unit sphere, ``r`` by ``magnitude``.

    Draws per trial i: the direction from normals ``0..n−1`` of stream 0, the magnitude
    ``U ~ U[0,1)`` from draw 0 of stream 1.
    """

    name = "constant"

    def __init__(self, delta: float, *, seed: object, magnitude: str = "uniform") -> None:
        self.delta = _check_delta(delta)
        self.magnitude = _check_magnitude(magnitude)
        self._key = draw_key(seed, FAMILY_TAGS["constant"])

    def bind(self, trials, dim, t0=0.0, t_end=0.0, x0=None) -> _Held:
        trials = _check_trials(trials)
        dim = _check_dim(dim)
        t0, t_end = _check_window(t0, t_end)
        e = _directions(draw_normals(self._key, trials, 0, dim))
        u = draw_uniforms(self._key, trials, 1, 1)[:, 0]
        V = (e * _radii(u, self.delta, self.magnitude, dim)[:, None])[:, None, :]
        return _Held(project_to_ball(V, self.delta), t0, None, t_end)


class PiecewiseDisturbance(DisturbanceFamily):
    """Piecewise constant: ``d(t) = r_j e_j`` on ``[t0 + jτ, t0 + (j+1)τ)``, τ = 0.1 s default.

    Piece j of trial i uses normals ``j·n … j·n + n − 1`` of stream 0 (its direction) and draw
    j of stream 1 (its magnitude), so it does not depend on the horizon either.  A sample time within ``1e-9·τ``
    below a boundary belongs to the next piece (so ``t_k = k·dt`` with ``τ/dt`` an integer
    switches exactly at the sample ``k = jτ/dt``).
    """

    name = "piecewise"

    def __init__(self, delta: float, *, seed: object, tau: float = 0.1, magnitude: str = "uniform") -> None:
        self.delta = _check_delta(delta)
        tau = float(tau)
        if not math.isfinite(tau) or tau <= 0.0:
            raise UsageError(f"the piece length τ must be positive, got {tau!r}")
        self.tau = tau
        self.magnitude = _check_magnitude(magnitude)
        self._key = draw_key(seed, FAMILY_TAGS["piecewise"])

    def bind(self, trials, dim, t0=0.0, t_end=0.0, x0=None) -> _Held:
        trials = _check_trials(trials)
        dim = _check_dim(dim)
        t0, t_end = _check_window(t0, t_end)
        P = math.floor((t_end - t0) / self.tau + _PIECE_FUZZ) + 1
        N = trials.size
        e = _directions(draw_normals(self._key, trials, 0, P * dim).reshape(N, P, dim))
        u = draw_uniforms(self._key, trials, 1, P)
        V = e * _radii(u, self.delta, self.magnitude, dim)[:, :, None]
        return _Held(project_to_ball(V, self.delta), t0, self.tau, t_end)


class _Smooth:
    state_feedback = False
    piecewise_constant = False

    def __init__(self, freq, amp, phase, scale, t0, delta) -> None:
        # freq (N, M), amp (N, M, n), phase (N, M, n), scale (N,)
        self.w = 2.0 * np.pi * freq[:, :, None]
        self.amp = amp * scale[:, None, None]
        self.phase = phase
        self.t0 = t0
        self.delta = delta

    def raw(self, t: float) -> NDArray[np.float64]:
        s = np.sin(self.w * (float(t) - self.t0) + self.phase)
        return np.add.reduce(self.amp * s, axis=1)

    def breakpoints(self) -> NDArray[np.float64]:
        return np.empty(0)

    def __call__(self, t: float, X: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        return project_to_ball(self.raw(t), self.delta)


class SmoothDisturbance(DisturbanceFamily):
    """Band-limited: ``d(t) = c · Σ_{m=1}^{M} a_m ⊙ sin(2π f_m (t − t0) + φ_m)``.

    Per trial: ``f_m ~ U(0, f_max]`` (draws of stream 0), ``a_m`` standard normal in ℝⁿ
    (normals of stream 1), ``φ_m ~ U[0, 2π)ⁿ`` (stream 2), magnitude ``U`` (stream 3).  Every component is a sum of
    M sinusoids of frequency ≤ ``f_max`` Hz.

    Normalisation ``c = r / B`` with ``r`` the magnitude (as in :class:`ConstantDisturbance`):

    * ``normalise="bound"``: ``B = Σ_m ‖a_m‖₂``.  Since ``‖a_m ⊙ s‖₂ ≤ ‖a_m‖₂`` for
      ``|s_j| ≤ 1``, the triangle inequality gives ``‖d(t)‖₂ ≤ r`` for all t, analytically.
      Smooth, but the peak stays below r.
    * ``normalise="peak"`` (default): ``B =`` the maximum of ``‖Σ a_m ⊙ sin(…)‖₂`` over a grid
      of ``[t0, t_end]`` with 20 points per period of ``f_max``, so the peak is ≈ r.  Between
      grid points the signal may exceed r by a little; the pointwise projection onto the ball
      (applied to every value in both modes) clips it, so ``‖d(t)‖ ≤ δ`` still holds exactly.
      The draws then also depend on the horizon ``[t0, t_end]``, never on the chunking.
    """

    name = "smooth"

    def __init__(self, delta: float, *, seed: object, f_max: float = 2.0, n_terms: int = 6,
                 magnitude: str = "uniform", normalise: str = "peak") -> None:
        self.delta = _check_delta(delta)
        f_max = float(f_max)
        if not math.isfinite(f_max) or f_max <= 0.0:
            raise UsageError(f"the band limit f_max must be positive, got {f_max!r}")
        if isinstance(n_terms, bool) or not isinstance(n_terms, (int, np.integer)) or n_terms < 1:
            raise UsageError(f"n_terms must be a positive integer, got {n_terms!r}")
        if normalise not in ("peak", "bound"):
            raise UsageError(f"unknown normalisation {normalise!r}", hint="one of peak, bound")
        self.f_max = f_max
        self.n_terms = int(n_terms)
        self.magnitude = _check_magnitude(magnitude)
        self.normalise = normalise
        self._key = draw_key(seed, FAMILY_TAGS["smooth"])

    def bind(self, trials, dim, t0=0.0, t_end=0.0, x0=None) -> _Smooth:
        trials = _check_trials(trials)
        dim = _check_dim(dim)
        t0, t_end = _check_window(t0, t_end)
        M, N = self.n_terms, trials.size
        freq = self.f_max * (1.0 - draw_uniforms(self._key, trials, 0, M))  # in (0, f_max]
        amp = draw_normals(self._key, trials, 1, M * dim).reshape(N, M, dim)
        phase = 2.0 * np.pi * draw_uniforms(self._key, trials, 2, M * dim).reshape(N, M, dim)
        u = draw_uniforms(self._key, trials, 3, 1)[:, 0]
        radius = _radii(u, self.delta, self.magnitude, dim)
        unit = _Smooth(freq, amp, phase, np.ones(N), t0, self.delta)
        if self.normalise == "bound":
            B = np.add.reduce(_norms(amp), axis=1)
        else:
            n_grid = max(2, math.ceil((t_end - t0) * 20.0 * self.f_max) + 1)
            grid = np.linspace(t0, t_end, n_grid) if t_end > t0 else np.array([t0])
            B = np.zeros(N)
            for t in grid:
                B = np.maximum(B, _norms(unit.raw(t)))
        B = np.where(B > 0.0, B, 1.0)
        return _Smooth(freq, amp, phase, radius / B, t0, self.delta)


class _Adversarial:
    state_feedback = True
    piecewise_constant = False

    def __init__(self, fam: "AdversarialDisturbance", dim: int) -> None:
        self.fam = fam
        self.dim = dim

    def breakpoints(self) -> NDArray[np.float64]:
        return np.empty(0)

    def __call__(self, t: float, X: NDArray[np.float64]) -> NDArray[np.float64]:
        X = np.asarray(X, dtype=np.float64)
        ch = self.fam.channel
        with np.errstate(all="ignore"):
            if ch is not None and not ch.identity:
                # d = argmin_{‖d‖_p ≤ δ} ∇h_{j*}·B_d d in ℝᵐ (Channel.steepest)
                return ch.steepest(self._binding_gradients(X, ch.n), self.fam.delta)
            G = self._binding_gradients(X, self.dim)
            n = _norms(G)
            ok = np.isfinite(n) & (n > 0.0)
            D = np.zeros((X.shape[0], self.dim))
            D[ok] = -self.fam.delta * (G[ok] / n[ok, None])
        return project_to_ball(D, self.fam.delta)

    def _binding_gradients(self, X: NDArray[np.float64], n: int) -> NDArray[np.float64]:
        """∇h_{j*}(x) per row, j* = argmin_j h_j(x) (NaN values count as +∞)."""
        N = X.shape[0]
        preds = self.fam.predicates
        H = np.empty((N, len(preds)))
        for j, (h, _) in enumerate(preds):
            H[:, j] = np.asarray(h(X), dtype=np.float64).reshape(N)
        H = np.where(np.isnan(H), np.inf, H)
        which = np.argmin(H, axis=1)
        G = np.zeros((N, n))
        for j in np.unique(which):
            rows = which == j
            G[rows] = np.asarray(preds[int(j)][1](X[rows]), dtype=np.float64).reshape(-1, n)
        return G


class AdversarialDisturbance(DisturbanceFamily):
    """Greedy state feedback: ``d(x) = −δ ∇h_{j*}(x)/‖∇h_{j*}(x)‖₂``, ``j* = argmin_j h_j(x)``.

    It pushes the currently binding predicate down at the full rate δ (the first-order
    worst case for ``ḣ = ∇h·(f_cl + d)`` over ``‖d‖ ≤ δ``).  Ties go to the lowest index; a
    NaN value of h never wins.  Where ``∇h_{j*} = 0`` (or is not finite) there is no descent
    direction to first order, and ``d = 0`` is returned: the choice that adds nothing the
    predicate can feel, rather than an arbitrary direction.  No randomness: trials are ignored.

    ``predicates``: a sequence of ``(h, grad_h)``, ``h(X) -> (N,)``, ``grad_h(X) -> (N, n)``.
    With a ``channel`` (:mod:`stlc.numerics.channel`) it returns ``d ∈ ℝᵐ`` (bind it with
    ``dim = m``; the simulator applies B_d): ``−δ B_dᵀ∇h/‖B_dᵀ∇h‖₂`` for the 2-norm and
    ``−δ sign(B_dᵀ∇h)`` for the ∞-norm, the minimiser of ``∇h·B_d d`` over the ball.
    """

    name = "adversarial"

    def __init__(self, delta: float, predicates: Sequence[tuple[HFunc, HFunc]], channel=None) -> None:
        self.channel = channel
        self.delta = _check_delta(delta)
        preds = list(predicates)
        if not preds:
            raise UsageError("the adversarial disturbance needs at least one predicate (h, grad_h)")
        for p in preds:
            if not (isinstance(p, tuple) and len(p) == 2 and callable(p[0]) and callable(p[1])):
                raise UsageError("each predicate must be a pair (h, grad_h) of callables")
        self.predicates = preds

    def bind(self, trials, dim, t0=0.0, t_end=0.0, x0=None) -> _Adversarial:
        _check_trials(trials)
        _check_window(t0, t_end)
        return _Adversarial(self, _check_dim(dim))


class _Mixed:
    def __init__(self, groups: list[tuple[NDArray[np.intp], BoundDisturbance]], N: int, dim: int) -> None:
        self.groups = groups
        self.N = N
        self.dim = dim
        self.state_feedback = any(b.state_feedback for _, b in groups)
        self.piecewise_constant = all(b.piecewise_constant for _, b in groups)

    def breakpoints(self) -> NDArray[np.float64]:
        parts = [b.breakpoints() for _, b in self.groups]
        return np.unique(np.concatenate(parts)) if parts else np.empty(0)

    def __call__(self, t: float, X: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        D = np.zeros((self.N, self.dim))
        for rows, b in self.groups:
            D[rows] = b(t, None if X is None else X[rows])
        return D


class MixedDisturbance(DisturbanceFamily):
    """Trial i uses family ``i mod k`` (``assignment="cycle"``) or a seeded uniform choice
    (``assignment="random"``: ``⌊k·u⌋`` with u draw 0 of stream 0 of trial i under tag 4).
    A sub-family that needs initial states (``needs_x0``) gets those of its rows.  Each sub-family is bound to
    exactly the global trial indices it receives, so row i equals what that family alone gives
    for trial i.  ``delta`` is the largest sub-family δ.
    """

    name = "mixed"

    def __init__(self, families: Sequence[DisturbanceFamily], *, assignment: str = "cycle",
                 seed: object | None = None) -> None:
        fams = list(families)
        if not fams or not all(isinstance(f, DisturbanceFamily) for f in fams):
            raise UsageError("a mixed disturbance needs a non-empty list of disturbance families")
        if assignment not in ("cycle", "random"):
            raise UsageError(f"unknown assignment {assignment!r}", hint="one of cycle, random")
        if assignment == "random" and seed is None:
            raise UsageError("assignment='random' needs a seed")
        self.families = fams
        self.assignment = assignment
        self.delta = max(f.delta for f in fams)
        self._key = None if seed is None else draw_key(seed, FAMILY_TAGS["mixed"])
        self.needs_x0 = any(getattr(f, "needs_x0", False) for f in fams)

    def assign(self, trials) -> NDArray[np.int64]:
        """The family index of each trial."""
        trials = _check_trials(trials)
        k = len(self.families)
        if self.assignment == "cycle":
            return trials % k
        u = draw_uniforms(self._key, trials, 0, 1)[:, 0]  # type: ignore[arg-type]
        return np.minimum((u * k).astype(np.int64), k - 1)

    def bind(self, trials, dim, t0=0.0, t_end=0.0, x0=None) -> _Mixed:
        trials = _check_trials(trials)
        dim = _check_dim(dim)
        which = self.assign(trials)
        groups = []
        for j, fam in enumerate(self.families):
            rows = np.flatnonzero(which == j)
            if rows.size:
                if getattr(fam, "needs_x0", False):
                    if x0 is None:
                        raise UsageError(f"the {fam.name} disturbance needs the trials' initial states")
                    b = fam.bind(trials[rows], dim, t0, t_end, x0=np.asarray(x0)[rows])
                else:
                    b = fam.bind(trials[rows], dim, t0, t_end)
                groups.append((rows, b))
        return _Mixed(groups, trials.size, dim)


class _Radial:
    """A bound family's draws mapped from the 2-ball onto the channel's p-ball."""

    def __init__(self, bound, channel, delta: float) -> None:
        self.bound = bound
        self.channel = channel
        self.delta = delta
        self.state_feedback = getattr(bound, "state_feedback", False)
        self.piecewise_constant = getattr(bound, "piecewise_constant", False)

    def breakpoints(self) -> NDArray[np.float64]:
        return self.bound.breakpoints()

    def __call__(self, t: float, X: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        return self.channel.from_unit_2ball(np.asarray(self.bound(t, X), dtype=np.float64), self.delta)


class InNormBall(DisturbanceFamily):
    """A random family (constant, piecewise, smooth) drawn in the 2-ball of ℝᵐ, mapped onto the
    p-ball of a disturbance channel by :meth:`stlc.numerics.channel.Channel.from_unit_2ball`
    (the radial map ``d ↦ d ‖d‖₂/‖d‖_∞`` for the ∞-norm): the same counter-based draws, so
    trial i still depends on (seed, i) only.  Use :func:`in_norm_ball`, which returns the
    family itself for the 2-norm."""

    def __init__(self, family: DisturbanceFamily, channel) -> None:
        self.family = family
        self.channel = channel
        self.name = family.name
        self.delta = family.delta
        self.needs_x0 = getattr(family, "needs_x0", False)

    def bind(self, trials, dim, t0=0.0, t_end=0.0, x0=None):
        b = (self.family.bind(trials, dim, t0, t_end, x0=x0) if self.needs_x0
             else self.family.bind(trials, dim, t0, t_end))
        return _Radial(b, self.channel, self.delta)


def in_norm_ball(family: DisturbanceFamily, channel) -> DisturbanceFamily:
    """``family`` with its draws in the channel's p-ball (unchanged for the 2-norm or no channel)."""
    if channel is None or channel.norm == "2":
        return family
    return InNormBall(family, channel)


def make_family(name: str, delta: float, *, seed: object = None,
                predicates: Sequence[tuple[HFunc, HFunc]] | None = None, **options) -> DisturbanceFamily:
    """Build a family by name (one of :data:`FAMILY_NAMES`).

    ``mixed`` combines ``constant``, ``piecewise``, ``smooth`` and, when ``predicates`` are
    given, ``adversarial``, all at the same δ and from the same seed (the family tags keep their
    draws independent), with ``assignment`` (default ``cycle``) from ``options``.
    """
    if name not in FAMILY_NAMES:
        from ..errors import did_you_mean
        raise UsageError(f"unknown disturbance family {name!r}",
                         hint=did_you_mean(str(name), FAMILY_NAMES, what="families"))
    if name == "adversarial":
        if predicates is None:
            raise UsageError("the adversarial family needs predicates (h, grad_h)")
        return AdversarialDisturbance(delta, predicates)
    if seed is None:
        raise UsageError(f"the {name} disturbance family needs a seed")
    simple = {"constant": ConstantDisturbance, "piecewise": PiecewiseDisturbance,
              "smooth": SmoothDisturbance}
    if name in simple:
        cls = simple[name]
        import inspect
        allowed = set(inspect.signature(cls.__init__).parameters) - {"self", "delta", "seed"}
        unknown = sorted(set(options) - allowed)
        if unknown:
            raise UsageError(f"unknown options for the {name} family: " + ", ".join(unknown),
                             hint="known options: " + ", ".join(sorted(allowed)))
        return cls(delta, seed=seed, **options)
    assignment = options.pop("assignment", "cycle")
    if options:
        raise UsageError("unknown options for the mixed family: " + ", ".join(sorted(options)))
    fams: list[DisturbanceFamily] = [ConstantDisturbance(delta, seed=seed),
                                     PiecewiseDisturbance(delta, seed=seed),
                                     SmoothDisturbance(delta, seed=seed)]
    if predicates is not None:
        fams.append(AdversarialDisturbance(delta, predicates))
    return MixedDisturbance(fams, assignment=assignment, seed=seed)
