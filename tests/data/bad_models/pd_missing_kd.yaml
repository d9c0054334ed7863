# expect: controller.Kd: missing required key 'Kd'
# schema: invalid
name: pdmissing
states:
  - {name: p, min: -1, max: 1}
  - {name: v, min: -1, max: 1}
inputs:
  - {name: u}
dynamics:
  p: v
  v: u
controller:
  type: pd
  position: p
  velocity: v
  Kp: 2
