name: decay
states:
  - {name: x, min: -2, max: 2}
  - {name: y, min: -2, max: 2}
dynamics:
  x: -x
  y: -2*y
