# Torque-actuated inverted pendulum about its upright equilibrium (theta = 0 is up):
#   m l^2 ddtheta = m g l sin(theta) - b dtheta + u
# Nonlinear (sin), open-loop unstable (eigenvalue sqrt(g/l) ≈ 3.13), LQR-balanced with
# Q = diag(10, 1), R = 1 at the origin; no saturation, so f_cl is smooth.
name: inverted_pendulum
description: Torque-driven inverted pendulum (nonlinear), LQR-balanced at the upright position
source: >-
  Standard model, e.g. K. J. Åström, R. M. Murray, "Feedback Systems", 2nd ed., Princeton
  University Press 2021, Example 2.2 / §3.1 (balance systems), with damping b.
states:
  - {name: theta, min: -0.5, max: 0.5, unit: rad}
  - {name: omega, min: -2.0, max: 2.0, unit: rad/s}
inputs:
  - {name: u, unit: N m}
parameters:
  m: 1.0      # kg
  l: 1.0      # m
  g: 9.81     # m/s^2
  b: 0.1      # N m s/rad
dynamics:
  theta: omega
  omega: "(m*g*l*sin(theta) - b*omega + u) / (m*l^2)"
controller:
  type: lqr
  Q: [10, 1]
  R: [1]
