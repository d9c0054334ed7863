# A Van der Pol oscillator (negative damping near the origin) stabilised by a PD force
# (held-out falsification task, nonlinear).
#   dx/dt = v,   dv/dt = mu (1 - x^2) v - x + u,   u = -x - 2.5 v
name: vanderpol
description: Van der Pol oscillator (mu = 2) with a PD force
states:
  - {name: x, min: -3.0, max: 3.0}
  - {name: v, min: -6.0, max: 6.0}
inputs:
  - {name: u}
parameters:
  mu: 2.0
dynamics:
  x: v
  v: mu*(1 - x^2)*v - x + u
controller:
  type: linear
  K: [[1.0, 2.5]]
