"""expect: f_cl: returned shape"""
import numpy as np


class Model:
    states = ["x", "v"]
    bounds = [(-1.0, 1.0), (-1.0, 1.0)]

    def f_cl(self, X):
        return X[:, 0]  # wrong: (N,) instead of (N, 2)


MODEL = Model()
