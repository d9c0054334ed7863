"""Numerical kernels: numpy (and scipy) only, no sympy, no lark."""
