# expect: dynamics.v: missing the equation
name: missing_eq
states:
  - {name: x, min: -1, max: 1}
  - {name: v, min: -1, max: 1}
dynamics:
  x: v
