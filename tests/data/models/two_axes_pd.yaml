# Two double integrators with a coupled PD law and a set point (tests/test_models.py has the same plant).
name: two_axes
states:
  - {name: p1, min: -1, max: 1, unit: m}
  - {name: p2, min: -1, max: 1, unit: m}
  - {name: v1, min: -1, max: 1, unit: m/s}
  - {name: v2, min: -1, max: 1, unit: m/s}
inputs:
  - {name: u1, min: -3, max: 3}
  - {name: u2}
dynamics:
  p1: v1
  p2: v2
  v1: u1 - 0.2*v1
  v2: u2 + 0.5*p1
controller:
  type: pd
  position: [p1, p2]
  velocity: [v1, v2]
  Kp: [[4.0, 0.5], [0.0, 9.0]]
  Kd: [[2.0, 0.0], [0.25, 6.0]]
  equilibrium: {p1: 0.5, p2: -0.25, u2: -0.25}
