# expect: states[1].name: 'x' is already used
name: dup
states:
  - {name: x, min: -1, max: 1}
  - {name: x, min: -2, max: 2}
dynamics:
  x: -x
