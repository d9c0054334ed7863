# A lightly damped linear oscillator (held-out falsification task, linear: exact radius known).
#   dx/dt = v,   dv/dt = -w^2 x - 2 zeta w v,   w = 2 rad/s, zeta = 0.1
# Resonant: a disturbance at about 2 rad/s pumps energy in, so the worst d(t) is far from
# constant and the worst time is not the end of the window.
name: oscillator
description: Lightly damped linear oscillator (w = 2 rad/s, zeta = 0.1), no controller
states:
  - {name: x, min: -3.0, max: 3.0}
  - {name: v, min: -6.0, max: 6.0}
parameters:
  w: 2.0
  zeta: 0.1
dynamics:
  x: v
  v: -w^2*x - 2*zeta*w*v
