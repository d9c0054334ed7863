"""A box tube moved by its faces (face lifting): ``faces``, a tube of the paving of X₀.

The tubes of :mod:`stlc.certify.linearised` and :mod:`stlc.certify.tvlin` bound the deviation from
a centre point through a linearisation; where the Jacobian jumps inside the tube (a saturation
kink the tube straddles) their remainder is the whole jump times the tube's width, and a box that
straddles a kink cannot contract.  This tube has no linearisation: it moves each face of a box
[lo(t), hi(t)] at a speed the vector field is proved to beat on that face.  It is exact for a
loop whose components do not couple (each f_i depends on x_i alone, e.g. a saturated
proportional controller per axis), and loses through coupling elsewhere; the paving keeps
whichever tube proves more per cell.

**Setting.**  ``ẋ = f_cl(x) + B_d d``, ``‖d‖_p ≤ δ``, so ``|(B_d d)_i| ≤ δ c_i`` with
``c_i = ‖row_i |B_d|‖_q`` (1 for the paper's channel).  On a grid ``t_k = k h`` the box of step k
moves linearly from ``[lo_k, hi_k]`` to ``[lo_{k+1}, hi_{k+1}]``.

**A priori enclosure.**  For a box E ⊆ X with ``[lo_k, hi_k] + [0, h]·(F(E) ± δc) ⊆ E``, where
F(E) is an interval enclosure of f_cl on E, every solution from ``[lo_k, hi_k]`` stays in E during
the step (Picard–Lindelöf; the standard first step of validated integration).  E is found by
widening the box by its speeds, checked, a few times.

**Faces.**  Let ``s⁻_i ≤ s⁺_i`` bound ``f_i + d_i`` on E.  During the step the lower face
``x_i = lo_i(t)`` stays in the slab ``lo_{k,i} + h·[min(0, s⁻_i), max(0, s⁺_i)]`` and its other
coordinates in E, a box ``R⁻_i``; with ``m_i`` a lower bound of ``f_i − δ c_i`` on ``R⁻_i``
(interval arithmetic, lowered by a margin so that it is strict, and kept in [s⁻_i, s⁺_i]),
``lo_{k+1,i} = lo_{k,i} + h m_i``.  A solution on that face at time t has
``ẋ_i = f_i + d_i > m_i = lo_i'(t)``, so it cannot cross it (the comparison argument of Müller's
theorem: at the first time a solution would leave the moving box, it lies on a face whose
speed it strictly beats, so for a while before that time it was outside).  Likewise the upper
faces with an upper bound ``M_i`` of ``f_i + δ c_i`` on ``R⁺_i``.  Every solution from the box
therefore lies in ``[lo(t), hi(t)]`` at every t of the step, and in its hull with E's
intersection, the box the step reports; the boxes are rounded outward.

**Robustness** is that of the other tubes: each literal bounded below on each step's box by
interval arithmetic (:class:`stlc.certify.linearised.TubeRobustness`), window ends on the grid;
the tube must stay in the domain X.  Cost: one pass over the N steps with three interval
evaluations of f_cl per step; no convolution, O(N·n) memory.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..numerics import interval as iv
from ..spec import ir
from .linearised import LinearisedOptions, Tube, _Context, interval_ends
from .sound import SaturationSlopes

#: relative margin by which a face's proved speed is lowered (raised) to make it strict
STRICT = 1e-12
#: a priori enclosure attempts per step (each widens the box by its speeds, ×1.5 then more)
APRIORI_TRIES = 6


class FaceContext:
    """The face-lifting tube from a box of initial states (:mod:`stlc.certify.faces`): the
    interface of the other tube contexts (``tube(δ)``, ``set_initial``, ``literal_lower``,
    ``times``, ``h``), with the boxes in state coordinates (the centre x* is 0)."""

    failed = ""

    def __init__(self, task, formula: ir.Formula, opts: LinearisedOptions, *, initial: tuple, h: float | None = None):
        from ..numerics.simulate import aligned_step

        K = task.kernels
        if K.f_cl_expr is None:
            raise ValueError("the face tube needs the closed loop as an expression (a YAML model)")
        self.names = task.state_names
        self.n = n = len(self.names)
        self.domain = task.domain
        self.opts = opts
        self.extra = SaturationSlopes(K.saturation, dict(getattr(task.model, "parameters", ()) or ()))
        self.xs = np.zeros(n)
        b = float(ir.horizon(formula))
        lo0, hi0 = (np.asarray(v, float) for v in initial)
        c = 0.5 * (lo0 + hi0)
        with np.errstate(all="ignore"):
            J = np.asarray(K.jac_f_cl(c[None, :]), dtype=np.float64)[0]
        normJ = float(np.max(np.sum(np.abs(J), axis=1))) if np.all(np.isfinite(J)) else 0.0
        h0 = h or opts.h or min(0.01, 0.1 / max(normJ, 1e-12))
        ends = interval_ends(formula)
        step = aligned_step(ends + (b,), h0) if b > 0 else h0
        if step is None:
            raise ValueError("the interval ends " + ", ".join(f"{p:g}" for p in sorted(set(ends)))
                             + f" have no common step near {h0:g}")
        self.h = float(step)
        self.N = int(round(b / self.h))
        self.times = np.arange(self.N + 1) * self.h
        self.fprog = iv.compile_interval(*K.f_cl_expr)
        # the saturation slopes enter Jacobians, not f_cl itself: evaluated only if it names them
        self._slopes = any(v in self.fprog.names for v in self.extra)
        ch = task.channel
        self.d_rows = np.ones(n) if ch.default else ch.support_of_magnitudes(np.eye(n))
        self.lit_progs: dict = {}
        self.evaluations = 0
        self.set_initial(lo0, hi0)

    def set_initial(self, lo: NDArray, hi: NDArray) -> None:
        self.initial = (np.array(lo, float), np.array(hi, float))

    # ------------------------------------------------------------------ pieces
    def _boxes(self, off_lo: NDArray, off_hi: NDArray) -> tuple[NDArray, NDArray]:
        return off_lo, off_hi

    literal_lower = _Context.literal_lower

    @property
    def centre(self) -> NDArray:
        return self.xs

    def absolute(self, tube: Tube) -> tuple[NDArray, NDArray]:
        return tube.lo, tube.hi

    def _F(self, lo: NDArray, hi: NDArray) -> tuple[NDArray, NDArray, bool]:
        """An enclosure of f_cl on each box (rows), and whether it is defined on all of them."""
        M = lo.shape[0]
        env: dict[str, Any] = {nm: (lo[:, i], hi[:, i]) for i, nm in enumerate(self.names)}
        if self._slopes:
            env.update({k: (np.full(M, a), np.full(M, b)) for k, (a, b) in self.extra.items()})
            env.update(self.extra.ranges(env, M))
        res = self.fprog.evaluate(env)
        self.evaluations += 1
        Flo = np.stack([np.broadcast_to(r.lo, (M,)) for r in res], axis=-1)
        Fhi = np.stack([np.broadcast_to(r.hi, (M,)) for r in res], axis=-1)
        ok = bool(np.all(np.logical_and.reduce([np.broadcast_to(r.ok, (M,)) for r in res]))
                  and np.all(np.isfinite(Flo)) and np.all(np.isfinite(Fhi)))
        return Flo, Fhi, ok

    def _in_domain(self, lo: NDArray, hi: NDArray) -> bool:
        return bool(np.all(lo >= self.domain.lo) and np.all(hi <= self.domain.hi))

    def tube(self, delta: float) -> Tube:
        """The tube at δ from the initial box (module docstring), or why it cannot be proved."""
        n, h = self.n, self.h
        up, dn = iv.round_up, iv.round_down
        dv = up(self.d_rows * float(delta))
        lo, hi = self.initial
        lo, hi = lo.copy(), hi.copy()
        out_lo = np.empty((self.N + 1, n))
        out_hi = np.empty((self.N + 1, n))
        eye = np.eye(n, dtype=bool)
        speeds = None
        for k in range(self.N + 1):
            t = float(self.times[k])
            if not self._in_domain(lo, hi):
                return Tube(False, None, None, k, f"the tube leaves the domain X at t = {t:.3g}")
            if speeds is None:
                Flo, Fhi, ok = self._F(lo[None], hi[None])
                if not ok:
                    return Tube(False, None, None, k, f"f_cl is not defined on the tube at t = {t:.3g}")
                sl, sh = dn(Flo[0] - dv), up(Fhi[0] + dv)
            else:
                # the last step's speeds are a good first guess of this one's (it is checked)
                sl, sh = speeds
            # one interval evaluation per attempt: the candidate enclosure E and the 2n face
            # regions built from the guessed speeds (sl, sh); accepted when E passes the Picard
            # test and each face's proved speed lies within the guess (its slab then holds it)
            found = None
            for attempt in range(APRIORI_TRIES):
                grow = 1.5 * 2.0 ** attempt
                e_lo = dn(lo + dn(h * grow * np.minimum(sl, 0.0)) - 1e-300)
                e_hi = up(hi + up(h * grow * np.maximum(sh, 0.0)) + 1e-300)
                if not self._in_domain(e_lo, e_hi):
                    return Tube(False, None, None, k, f"the tube leaves the domain X at t = {t:.3g}")
                # the 2n face regions: E with coordinate i in the slab its face sweeps
                step_lo, step_hi = dn(h * np.minimum(sl, 0.0)), up(h * np.maximum(sh, 0.0))
                slab_lo = (np.maximum(dn(lo + step_lo), e_lo), np.minimum(up(lo + step_hi), e_hi))
                slab_hi = (np.maximum(dn(hi + step_lo), e_lo), np.minimum(up(hi + step_hi), e_hi))
                B_lo = np.concatenate([e_lo[None, :], np.where(eye, slab_lo[0][None, :], e_lo[None, :]),
                                       np.where(eye, slab_hi[0][None, :], e_lo[None, :])])
                B_hi = np.concatenate([e_hi[None, :], np.where(eye, slab_lo[1][None, :], e_hi[None, :]),
                                       np.where(eye, slab_hi[1][None, :], e_hi[None, :])])
                Flo, Fhi, ok = self._F(B_lo, B_hi)
                if not ok:
                    return Tube(False, None, None, k, f"f_cl is not defined on the tube at t = {t:.3g}")
                s2l, s2h = dn(Flo[0] - dv), up(Fhi[0] + dv)          # f ± δc on E
                # a lower (upper) bound on a face region; E's bound is one too (the region lies in E)
                m = np.maximum(dn(np.diagonal(Flo[1:n + 1]) - dv), s2l)
                M = np.minimum(up(np.diagonal(Fhi[n + 1:]) + dv), s2h)
                m = dn(m - STRICT * (1.0 + np.abs(m)))
                M = up(M + STRICT * (1.0 + np.abs(M)))
                picard = (np.all(dn(lo + dn(h * np.minimum(s2l, 0.0))) >= e_lo)
                          and np.all(up(hi + up(h * np.maximum(s2h, 0.0))) <= e_hi))
                within = np.all((m >= sl) & (m <= sh) & (M >= sl) & (M <= sh))
                if picard and within:
                    found = (e_lo, e_hi, m, M, s2l, s2h)
                    break
                sl = np.minimum.reduce([sl, s2l, m, M])
                sh = np.maximum.reduce([sh, s2h, m, M])
            if found is None:
                return Tube(False, None, None, k, f"no a priori enclosure of the step at t = {t:.3g}")
            e_lo, e_hi, m, M, s2l, s2h = found
            # the next step's guess: this step's speeds on E
            speeds = (s2l, s2h)
            n_lo = dn(lo + dn(h * m))
            n_hi = up(hi + up(h * M))
            if np.any(n_lo > n_hi):
                return Tube(False, None, None, k, f"the tube's faces crossed at t = {t:.3g}")
            out_lo[k] = np.maximum(np.minimum(lo, n_lo), e_lo)
            out_hi[k] = np.minimum(np.maximum(hi, n_hi), e_hi)
            lo, hi = n_lo, n_hi
        return Tube(True, out_lo, out_hi, self.N + 1)


__all__ = ["FaceContext"]
