# Double integrator (position p, velocity v, force u on a unit mass) under a soft PD law:
#   dp/dt = v,  dv/dt = u,  u = -4 p - 2 v (no saturation)
# Closed-loop eigenvalues -1 ± 1.73j (ζ = 0.5).  Compare with pd_stiff.yaml:
#   stlc compare examples/compare/task.stl --model examples/compare/pd_soft.yaml --model examples/compare/pd_stiff.yaml
name: pd_soft
description: Double integrator, PD Kp = 4, Kd = 2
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
  Kp: 4.0
  Kd: 2.0
