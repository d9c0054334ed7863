# expect: dynamics: missing required key
# schema: invalid
name: no_dynamics
states:
  - {name: x, min: -1, max: 1}
