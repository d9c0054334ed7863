# Double integrator (position p, velocity v, force u on a unit mass) with a saturated LQR.
#   dp/dt = v,  dv/dt = u,  u = clip(-K x, -1, 1)
# With Q = I and R = 1 the CARE has the closed form K = [1, sqrt(3)] (a test checks it), and the
# closed-loop eigenvalues are (-sqrt(3) ± j)/2.  On the domain |K x| reaches 2.73 > 1, so the
# saturation is active on part of X: this model exercises LQR + clip.
name: double_integrator
description: Unit-mass double integrator, LQR (Q = I, R = 1) saturated to |u| <= 1
source: >-
  Textbook example; e.g. K. J. Åström, R. M. Murray, "Feedback Systems", 2nd ed., Princeton
  University Press 2021, Ch. 7 (state feedback) and the LQR closed form for Q = I, R = 1.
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
