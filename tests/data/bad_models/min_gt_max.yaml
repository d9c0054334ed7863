# expect: states[0].max: min (2) must be smaller than max (1)
name: minmax
states:
  - {name: x, min: 2, max: 1}
dynamics:
  x: -x
