"""A Python model example for the tests: a damped pendulum closed by a PD law.

    dθ/dt = ω,   dω/dt = -(g/l) sin θ - c ω + u,   u = -k_p θ - k_d ω

``PENDULUM`` provides an analytic Jacobian; ``PENDULUM_NO_JAC`` does not (finite differences);
``make_pendulum`` is a factory; ``PENDULUM_DICT`` is the dict form.
"""

import numpy as np

G_OVER_L = 9.81
C = 0.5
KP = 20.0
KD = 4.0


def _f(X):
    th, om = X[:, 0], X[:, 1]
    u = -KP * th - KD * om
    return np.stack([om, -G_OVER_L * np.sin(th) - C * om + u], axis=1)


def _jac(X):
    th = X[:, 0]
    J = np.zeros((X.shape[0], 2, 2))
    J[:, 0, 1] = 1.0
    J[:, 1, 0] = -G_OVER_L * np.cos(th) - KP
    J[:, 1, 1] = -C - KD
    return J


class Pendulum:
    name = "py_pendulum"
    description = "Damped pendulum with a PD law (Python model, test fixture)"
    source = "tests/data/pymodel.py"
    states = ["theta", "omega"]
    bounds = [(-0.5, 0.5), (-2.0, 2.0)]

    def __init__(self, with_jacobian: bool = True) -> None:
        if with_jacobian:
            self.jacobian = _jac

    def f_cl(self, X):
        return _f(X)


PENDULUM = Pendulum()
PENDULUM_NO_JAC = Pendulum(with_jacobian=False)


def make_pendulum():
    return Pendulum()


PENDULUM_DICT = {
    "name": "py_pendulum_dict",
    "states": [{"name": "theta", "min": -0.5, "max": 0.5}, ("omega", -2.0, 2.0)],
    "f_cl": _f,
    "jacobian": _jac,
}
