"""Symbolic layer (the only sympy importer): IR ⇄ sympy, differentiation, CSE, numpy codegen.

Importing this package imports sympy; import it lazily from command modules.
"""

from __future__ import annotations

from .emit import InitialKernel, Kernels, PredicateKernel, SaturationSlope, compile_kernels, finite_difference_jacobian
from .expr import NotRepresentable, from_sympy, to_sympy

__all__ = [
    "compile_kernels",
    "Kernels",
    "PredicateKernel",
    "InitialKernel",
    "SaturationSlope",
    "finite_difference_jacobian",
    "to_sympy",
    "from_sympy",
    "NotRepresentable",
]
