# expect: dynamics.y: 'y' is not a state
name: extra
states:
  - {name: x, min: -1, max: 1}
dynamics:
  x: -x
  y: -y
