# expect: dynamics.v:
name: syntax
states:
  - {name: x, min: -1, max: 1}
  - {name: v, min: -1, max: 1}
dynamics:
  x: v
  v: "-x +* v"
