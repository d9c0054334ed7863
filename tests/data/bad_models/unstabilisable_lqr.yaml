# expect: not stabilisable
# schema: valid (a semantic error the schema cannot express: stabilisability of (A, B))
name: unstabilisable
# x2 is unstable and no input reaches it
states:
  - {name: x1, min: -1, max: 1}
  - {name: x2, min: -1, max: 1}
inputs:
  - {name: u}
dynamics:
  x1: "-x1 + u"
  x2: "x2"
controller:
  type: lqr
  Q: [1, 1]
  R: [1]
