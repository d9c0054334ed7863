# expect: states[1].max: expected a number
# schema: invalid
name: nonnumeric
states:
  - {name: x, min: -1, max: 1}
  - {name: v, min: -1, max: one}
dynamics:
  x: v
  v: -x
