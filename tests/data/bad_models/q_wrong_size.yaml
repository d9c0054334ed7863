# expect: controller.Q: expected 2 diagonal entries
# schema: valid (a semantic error the schema cannot express: Q's size against the states)
name: qsize
states:
  - {name: x, min: -1, max: 1}
  - {name: v, min: -1, max: 1}
inputs:
  - {name: u}
dynamics:
  x: v
  v: u
controller:
  type: lqr
  Q: [1, 1, 1]
  R: [1]
