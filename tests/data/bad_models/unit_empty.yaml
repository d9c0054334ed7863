# expect: inputs[0].unit: the unit is empty
# schema: invalid
name: unitempty
states:
  - {name: x, min: -1, max: 1, unit: m}
inputs:
  - {name: u, unit: ""}
dynamics:
  x: u
controller:
  type: linear
  K: [1]
