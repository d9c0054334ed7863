"""Per-trial ``scipy.integrate.solve_ivp`` reference for the batched RK4 integrator.

Obviously correct and slow: every trial, every sample interval ``[t_k, t_{k+1}]`` is one
adaptive solve (DOP853, rtol 1e-10, atol 1e-12) of ``ẋ = f(x) + d_k`` with the disturbance value
``d_k`` held over the interval, exactly the semantics of :func:`stlc.numerics.simulate.simulate`.
No shared code with the library beyond ``solve_ivp``.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
from scipy.integrate import solve_ivp


def reference_trajectories(
    f_row: Callable[[np.ndarray], np.ndarray],
    x0: np.ndarray,
    times: np.ndarray,
    d: Callable[[int, int, float, np.ndarray], np.ndarray] | None = None,
    *,
    rtol: float = 1e-10,
    atol: float = 1e-12,
) -> np.ndarray:
    """Trajectories ``(N, T+1, n)`` sampled at ``times``.

    ``f_row(x)``: the closed loop on one state ``(n,) -> (n,)``.
    ``d(i, k, t_k, x_k)``: the held disturbance of trial ``i`` on step ``k`` (None: zero).
    """
    x0 = np.atleast_2d(np.asarray(x0, dtype=float))
    N, n = x0.shape
    out = np.empty((N, len(times), n))
    for i in range(N):
        x = x0[i].copy()
        out[i, 0] = x
        for k in range(len(times) - 1):
            dk = np.zeros(n) if d is None else np.asarray(d(i, k, float(times[k]), x), dtype=float)
            sol = solve_ivp(lambda t, y: np.asarray(f_row(y), dtype=float) + dk,
                            (times[k], times[k + 1]), x, method="DOP853", rtol=rtol, atol=atol)
            if sol.status < 0:
                raise RuntimeError(f"reference solve failed for trial {i} at step {k}: {sol.message}")
            x = sol.y[:, -1]
            out[i, k + 1] = x
    return out
