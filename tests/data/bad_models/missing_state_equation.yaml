# expect: dynamics.v: missing the equation
# schema: valid (a semantic error the schema cannot express: one equation per state)
name: missing_eq
states:
  - {name: x, min: -1, max: 1}
  - {name: v, min: -1, max: 1}
dynamics:
  x: v
