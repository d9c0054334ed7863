# expect: states[0].name: 'sin' is reserved
# schema: invalid
name: reserved
states:
  - {name: sin, min: -1, max: 1}
dynamics:
  sin: -sin
