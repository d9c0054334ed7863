name: dup
states:
  - {name: x, min: -2, max: 2}
  - {name: y, min: -2, max: 2}
dynamics: {x: y, y: -x, x: -x}
