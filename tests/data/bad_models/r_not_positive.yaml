# expect: controller.R is not positive definite
# schema: valid (a semantic error the schema cannot express: R positive definite)
name: rneg
states:
  - {name: x, min: -1, max: 1}
inputs:
  - {name: u}
dynamics:
  x: u
controller:
  type: lqr
  Q: [1]
  R: [-1]
