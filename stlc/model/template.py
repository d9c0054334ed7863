"""The commented template model that ``stlc models new NAME`` writes.

The template is a working model (a cart on a spring held at the origin by a saturated PD force)
that exercises every part of the format a user is likely to edit: states with domain and unit,
a saturated input, parameters, dynamics, a ``pd`` controller, the other controller types in
comments, and a small spec in the comments that ``stlc check`` certifies (δᵀ ≈ 0.37; the
comment promises 0.35, and tests/test_models_new.py holds it to that).
"""

from __future__ import annotations

import re
from string import Template

from ..errors import UsageError

#: what NAME may be: it names the model and the file (no path separators, no spaces)
NAME_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_-]*$")

_TEMPLATE = Template("""\
# $name: a closed-loop model for stlc, written by `stlc models new`.
# docs/models.md describes every key.  Expressions use the spec language's arithmetic
# (+ - * / ^, sin cos tan tanh exp log sqrt abs min max norm atan2, pi) over the states, the
# inputs and the parameters; quote an expression that contains ':' or '#'.
#
# As written, this is a cart of mass m on a spring k with damping c, pushed by a force u that a
# PD controller computes and the actuator saturates to |u| <= 5 N.  Replace the states, the
# dynamics and the controller with your plant; keep the domain (min/max) to the box on which
# you trust the equations: stlc certifies only inside it.
#
# Try it first.  Save these lines, without the leading '#', as $stem.stl next to this file:
#
#   model ./$filename
#   predicate near = 0.2 - abs(p) >= 0
#   initial p in [-0.05, 0.05]
#   initial v in [-0.05, 0.05]
#   spec = G[0,2] near
#
# and run `stlc check $stem.stl`: it certifies that every disturbance with ||d(t)||_2 <= 0.35
# keeps |p| <= 0.2 m for 2 s from that initial box.

name: $name
description: Cart on a spring with a saturated PD force controller (stlc template)
source: >-
  stlc models new (template); replace with the paper, book or data sheet the equations and
  parameter values come from.

# The domain X: one interval per state (required), with an optional unit (free text).
states:
  - {name: p, min: -1.0, max: 1.0, unit: m}
  - {name: v, min: -2.0, max: 2.0, unit: m/s}

# Inputs: min and max (each optional) saturate the controller, u = clip(k(x), min, max).
inputs:
  - {name: u, min: -5.0, max: 5.0, unit: N}

# Named constants, usable in every expression (and in a spec's predicates).
parameters:
  m: 1.0      # kg
  k: 2.0      # N/m
  c: 0.5      # N s/m

# dx/dt for every state.
dynamics:
  p: v
  v: "(u - k*p - c*v) / m"

# The feedback law.  pd: u = u_eq - Kp (p - p_eq) - Kd (v - v_eq), one row of gains per input,
# one column per position state (a flat list when there is one input).
controller:
  type: pd
  position: [p]
  velocity: [v]
  Kp: [8.0]
  Kd: [4.0]
  # equilibrium: {p: 0.0, v: 0.0, u: 0.0}   # the set point; default the origin with u = 0
  #
  # The other controller types (replace the keys above):
  #   type: lqr          Q: [1, 1]   R: [1]           LQR of the linearisation at the equilibrium
  #   type: linear       K: [8.0, 4.0]                u = u_eq - K (x - x_eq)
  #   type: expression   u: "-8*p - 4*v"              any law in the states and parameters

# Where the disturbance enters (optional; without it d enters every state with ‖d‖₂ ≤ δ):
# disturbance:
#   matrix: [[0], [1]]   # B_d, one row per state: here a force, on dv/dt only
#   norm: 2              # or inf: each disturbance input bounded by δ on its own
""")


def template_text(name: str, filename: str | None = None) -> str:
    """The template for a model called ``name``, to be saved as ``filename`` (default
    ``NAME.yaml``; the example spec in the comments refers to it as ``./filename``)."""
    if not NAME_RE.match(name):
        raise UsageError(f"'{name}' is not a valid model name",
                         hint="use letters, digits, '_' and '-', starting with a letter or '_'; "
                              "choose the file with -o PATH")
    filename = filename or f"{name}.yaml"
    stem = filename.rsplit(".", 1)[0] if filename.endswith((".yaml", ".yml")) else filename
    return _TEMPLATE.substitute(name=name, filename=filename, stem=stem)
