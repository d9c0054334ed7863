"""Certified disturbance bounds: δ⁰ (Theorem 1), δ¹ (Theorem 2), δᵀ (Theorem 3).

:func:`certify_task` (:mod:`stlc.certify.compose`) labels the conjuncts
(``stlc.spec.fragments``), runs every bounds method that applies to each
(:mod:`stlc.certify.methods`, one module per method behind :mod:`stlc.certify.protocol`), keeps
per conjunct the largest value whose assumptions hold, and composes them by Theorem 3:

    δᵀ = min_i δ(ψ_i),      C_ψ = X₀ ∩ ⋂_{ψ_i = G[0,b] ω} C_ω   (∩ the invariance regions used).

Shared mathematics lives below the methods: :mod:`.delta0` (CBF barriers, grids, regions),
:mod:`.delta1` (nominal cells, rates, polyline tubes), :mod:`.linearised` (the linearised reach
tube), :mod:`.sound` (interval branch and bound), :mod:`.regions`, :mod:`.grid`, :mod:`.metric`.
"""

from __future__ import annotations

from .compose import CertifyResult, certified_set, certify_conjunct, certify_task
from .context import CertifyOptions, Context
from .delta0 import Delta0Options
from .delta1 import Delta1Options

__all__ = ["CertifyOptions", "CertifyResult", "Context", "certify_task", "certify_conjunct", "certified_set", "Delta0Options",
           "Delta1Options"]

