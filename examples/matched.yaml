# The double integrator of models/double_integrator.yaml (position p, velocity v, a saturated
# LQR force u on a unit mass) with a *matched* disturbance: an unknown force d acts where the
# controller's force does, on dv/dt only, and |d| <= delta.  The position equation dp/dt = v
# carries no disturbance, so the certificate is not spent on a push that no real force makes.
#   dp/dt = v,  dv/dt = u + d,  u = clip(-K x, -1, 1),  K = [1, sqrt(3)]
name: matched_double_integrator
description: Unit-mass double integrator, saturated LQR (Q = I, R = 1), disturbance force on the velocity only
source: >-
  models/double_integrator.yaml (Åström & Murray, "Feedback Systems", 2nd ed., Ch. 7) with the
  disturbance channel B_d = [0; 1] (a force).
states:
  - {name: p, min: -1.0, max: 1.0, unit: m}
  - {name: v, min: -1.0, max: 1.0, unit: m/s}
inputs:
  - {name: u, min: -1.0, max: 1.0, unit: N}
dynamics:
  p: v
  v: u
controller:
  type: lqr
  Q: [1, 1]
  R: [1]
disturbance:
  matrix: [[0], [1]]   # d is a force: it enters dv/dt only
  norm: 2
