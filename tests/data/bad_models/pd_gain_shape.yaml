# expect: controller.Kd: expected 1 gain (one per position state), got 2
# schema: valid (a semantic error the schema cannot express: gain sizes against the inputs and positions)
name: pdshape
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
  Kd: [1, 3]
