"""Notation shared by every output (stdlib only): numbers for people, names in math notation,
state labels with units.  One mechanism for the terminal, the HTML and the figures."""

from __future__ import annotations

import math
import re
from typing import Any

DASH = "—"

_SUP = str.maketrans("0123456789-+", "⁰¹²³⁴⁵⁶⁷⁸⁹⁻⁺")
_SUB = str.maketrans("0123456789", "₀₁₂₃₄₅₆₇₈₉")


def is_number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def num(x: Any, sig: int = 4, *, plain: bool = False, missing: str = DASH) -> str:
    """A number for people: ``sig`` significant digits, ``2.14 × 10⁻³`` style outside
    [10⁻³, 10⁵) (``2.14e-03`` with ``plain=True``), ``missing`` for None or non-numbers."""
    if isinstance(x, bool) or x is None:
        return missing if x is None else ("yes" if x else "no")
    if isinstance(x, int):
        return str(x)
    if not isinstance(x, float):
        return missing
    if math.isnan(x):
        return "nan"
    if math.isinf(x):
        return "∞" if x > 0 else "−∞"
    if x == 0:
        return "0"
    ax = abs(x)
    if 1e-3 <= ax < 1e5:
        s = f"{x:.{sig}g}"
        return s if plain else s.replace("-", "−")
    mant, exp = f"{x:.{sig - 1}e}".split("e")
    mant = mant.rstrip("0").rstrip(".") if "." in mant else mant
    e = int(exp)
    if plain:
        return f"{mant}e{e:+03d}"
    return f"{mant.replace('-', '−')} × 10{str(e).translate(_SUP)}"



_GREEK = {
    "alpha": "α", "beta": "β", "gamma": "γ", "delta": "δ", "epsilon": "ε", "zeta": "ζ", "eta": "η",
    "theta": "θ", "iota": "ι", "kappa": "κ", "lambda": "λ", "mu": "μ", "nu": "ν", "xi": "ξ",
    "rho": "ρ", "sigma": "σ", "tau": "τ", "phi": "φ", "chi": "χ", "psi": "ψ", "omega": "ω",
    "Gamma": "Γ", "Delta": "Δ", "Theta": "Θ", "Lambda": "Λ", "Sigma": "Σ", "Phi": "Φ", "Psi": "Ψ",
    "Omega": "Ω",
}
_NAME_PARTS = re.compile(r"^(d?)([A-Za-z]+?)_?(\d*)$")


def math_name(name: str) -> tuple[str, str]:
    """A variable name in math notation: ``mu1`` → (μ, 1), ``dtheta`` → (dθ, ''),
    ``theta`` → (θ, ''); other names unchanged.  Returns (base, subscript)."""
    m = _NAME_PARTS.match(name)
    if m and m.group(2) in _GREEK:
        # a combining dot over a Greek letter renders badly in common fonts: dtheta → dθ
        return ("d" if m.group(1) else "") + _GREEK[m.group(2)], m.group(3)
    return name, ""



def display_name(name: str) -> str:
    """A name on one line: ``theta`` → ``θ``, ``dtheta`` → ``dθ``, ``mu2`` → ``μ₂``; other
    names (``x``, ``x1``, ``p``) unchanged."""
    base, sub = math_name(str(name))
    return base + sub.translate(_SUB)


def state_label(name: str, unit: Any = None) -> str:
    """``θ (rad)`` when the model gives a unit, plain ``θ`` when it does not."""
    base = display_name(name)
    return f"{base} ({unit.strip()})" if isinstance(unit, str) and unit.strip() else base


__all__ = ["DASH", "is_number", "num", "math_name", "display_name", "state_label"]
