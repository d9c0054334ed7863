# expect: controller.K[0]: expected 2 columns
# schema: valid (a semantic error the schema cannot express: K's size against the states and inputs)
name: kshape
states:
  - {name: x, min: -1, max: 1}
  - {name: v, min: -1, max: 1}
inputs:
  - {name: u}
dynamics:
  x: v
  v: u
controller:
  type: linear
  K: [[1, 2, 3]]
