# Double integrator (position p, velocity v, force u on a unit mass) under a stiff PD law:
#   dp/dt = v,  dv/dt = u,  u = -10 p - 5 v (no saturation)
# Closed-loop eigenvalues -2.5 ± 1.94j (ζ = 0.79).  Compare with pd_soft.yaml:
#   stlc compare examples/compare/task.stl --model examples/compare/pd_soft.yaml --model examples/compare/pd_stiff.yaml
name: pd_stiff
description: Double integrator, PD Kp = 10, Kd = 5
states:
  - {name: p, min: -1.0, max: 1.0, unit: m}
  - {name: v, min: -1.0, max: 1.0, unit: m/s}
inputs:
  - {name: u, unit: N}
dynamics:
  p: v
  v: u
controller:
  type: pd
  position: p
  velocity: v
  Kp: 10.0
  Kd: 5.0
