# expect: controller.equilibrium: the given equilibrium is not a fixed point
# schema: valid (a semantic error the schema cannot express: f(x_eq, u_eq) = 0)
name: noteq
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
  equilibrium: {x: 0.5}
