# Reduced Segway model, LQR-balanced at the upright equilibrium.
# Equations and domain as in issue 3; state [x, v, theta, dtheta], input u.
# Sign convention: u = -K x with K = R^-1 B^T P (P from the CARE), which gives
#   K ≈ [-1, -13.825, -18.565, -6.676], eig(A - B K) ≈ {-4.89, -2.20 ± 0.42j, -0.157}.
name: segway
description: Reduced Segway model (Gurriet et al., ICCPS 2018), LQR-balanced
source: >-
  T. Gurriet, A. Singletary, J. Reher, L. Ciarletta, E. Feron, A. D. Ames, "Towards a framework
  for realizable safety critical control through active set invariance", ICCPS 2018; domain X
  from Akella & Ames, "Disturbance bounds for Signal Temporal Logic task satisfaction: a dynamics
  perspective" (§V).
states:
  - {name: x,      min: -1.0, max: 1.0, unit: m}
  - {name: v,      min: -1.0, max: 1.0, unit: m/s}
  - {name: theta,  min: -0.4, max: 0.4, unit: rad}
  - {name: dtheta, min: -1.5, max: 1.5, unit: rad/s}
inputs:
  - {name: u}   # no unit: the reduced model's coefficients do not state the input's unit
parameters: {}
dynamics:
  x: v
  v: "(cos(theta)*(-1.8*u + 11.5*v + 9.8*sin(theta)) - 10.9*u + 68.4*v - 1.2*dtheta^2*sin(theta)) / (cos(theta) - 24.7)"
  theta: dtheta
  dtheta: "((9.3*u - 58.8*v)*cos(theta) + 38.6*u - 243.5*v - sin(theta)*(208.3 + dtheta^2*cos(theta))) / (cos(theta)^2 - 24.7)"
controller:
  type: lqr
  Q: [1, 1, 1, 1]
  R: [1]
