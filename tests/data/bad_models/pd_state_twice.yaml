# expect: controller.velocity[0]: state 'p' is already listed under 'position'
# schema: valid (a semantic error the schema cannot express: a state in both lists)
name: pdtwice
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
  position: [p]
  velocity: [p]
  Kp: [1]
  Kd: [1]
