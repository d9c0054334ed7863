# expect: controller.equilibrium.z: 'z' is neither a state nor an input
# schema: valid (a semantic error the schema cannot express: equilibrium keys must be states or inputs)
name: equnknown
states:
  - {name: x, min: -1, max: 1}
inputs:
  - {name: u}
dynamics:
  x: "-x + u"
controller:
  type: lqr
  Q: [1]
  R: [1]
  equilibrium: {z: 0}
