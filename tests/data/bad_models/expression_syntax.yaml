# expect: dynamics.v:
# schema: valid (a semantic error the schema cannot express: the expression grammar)
name: syntax
states:
  - {name: x, min: -1, max: 1}
  - {name: v, min: -1, max: 1}
dynamics:
  x: v
  v: "-x +* v"
