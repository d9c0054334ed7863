# expect: controller.velocity: expected 2 velocity states (one per position state), got 1
# schema: valid (a semantic error the schema cannot express: as many velocities as positions)
name: pdcount
states:
  - {name: p, min: -1, max: 1}
  - {name: q, min: -1, max: 1}
  - {name: v, min: -1, max: 1}
inputs:
  - {name: u}
dynamics:
  p: v
  q: -q
  v: u
controller:
  type: pd
  position: [p, q]
  velocity: [v]
  Kp: [1, 1]
  Kd: [1]
