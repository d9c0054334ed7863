# The shipped model inverted_pendulum (models/inverted_pendulum.yaml) with its LQR weight on the
# angle named as a parameter, q, so that `stlc sweep` can vary it; at q = 10 it is the built-in
# (tests/test_compare_examples.py checks that).  Sweep:
#   stlc sweep examples/sweep/pendulum.stl --param q=0.1:10000:9:log --cells 8 --resolution 21 \
#       --workers 2 --plot docs/sweep-lqr-q.png
# Torque-actuated inverted pendulum about its upright equilibrium (theta = 0 is up):
#   m l^2 ddtheta = m g l sin(theta) - b dtheta + u
# Nonlinear (sin), open-loop unstable (eigenvalue sqrt(g/l) ≈ 3.13), LQR-balanced with
# Q = diag(10, 1), R = 1 at the origin; no saturation, so f_cl is smooth.
name: pendulum_q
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
  q: 10       # LQR weight on theta (the built-in's Q = diag(10, 1))
dynamics:
  theta: omega
  omega: "(m*g*l*sin(theta) - b*omega + u) / (m*l^2)"
controller:
  type: lqr
  Q: [q, 1]
  R: [1]
