# A damped Duffing oscillator with a hardening spring (held-out falsification task, nonlinear),
# stabilised by a PD force.
#   dx/dt = v,   dv/dt = -k x - c v - beta x^3 + u,   u = -x - 0.5 v
name: duffing
description: Damped hardening Duffing oscillator with a PD force
states:
  - {name: x, min: -2.5, max: 2.5}
  - {name: v, min: -5.0, max: 5.0}
inputs:
  - {name: u}
parameters:
  k: 1.0
  c: 0.1
  beta: 1.0
dynamics:
  x: v
  v: -k*x - c*v - beta*x^3 + u
controller:
  type: linear
  K: [[1.0, 0.5]]
