# A lightly damped linear oscillator (held-out falsification task; linear, so its exact radius
# is known: tests/reference/linear_radius.py).
#   dx/dt = v,   dv/dt = -w^2 x - 2 zeta w v,   w = 2 rad/s, zeta = 0.05
# Resonant: a disturbance near 2 rad/s pumps energy in, and with the initial offset the worst
# time lies inside the window (t = 4.8 s of [0, 6]), between the grid points of a coarse search.
name: oscillator
description: Lightly damped linear oscillator (w = 2 rad/s, zeta = 0.05), no controller
states:
  - {name: x, min: -3.0, max: 3.0}
  - {name: v, min: -6.0, max: 6.0}
parameters:
  w: 2.0
  zeta: 0.05
dynamics:
  x: v
  v: -w^2*x - 2*zeta*w*v
