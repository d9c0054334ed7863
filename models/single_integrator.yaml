# The motivating example of Akella & Ames (§II-B): two decoupled integrators driven to the goal
# g = (0.75, 0.75) by a saturated proportional law.
#   dx_i/dt = u_i,   u_i = clip(4 (g_i - x_i), -0.5, 0.5)
# The closed-loop equilibrium is x = g (inside the domain); its linearisation is -4 I.
name: single_integrator
description: Planar single integrator with a saturated proportional controller (Akella & Ames, §II-B)
source: >-
  P. Akella, A. D. Ames, "Disturbance bounds for Signal Temporal Logic task satisfaction:
  a dynamics perspective", §II-B (motivating example).
states:
  - {name: x1, min: -1.0, max: 1.0}
  - {name: x2, min: -1.0, max: 1.0}
inputs:
  - {name: u1, min: -0.5, max: 0.5}
  - {name: u2, min: -0.5, max: 0.5}
parameters:
  g1: 0.75
  g2: 0.75
dynamics:
  x1: u1
  x2: u2
controller:
  type: expression
  u1: "4*(g1 - x1)"
  u2: "4*(g2 - x2)"
  equilibrium: {x1: 0.75, x2: 0.75}
