# expect: controller.type: unknown controller type
# schema: invalid
name: ctype
states:
  - {name: x, min: -1, max: 1}
inputs:
  - {name: u}
dynamics:
  x: u
controller:
  type: lqg
  Q: [1]
  R: [1]
