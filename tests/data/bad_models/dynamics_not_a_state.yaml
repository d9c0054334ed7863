# expect: dynamics.y: 'y' is not a state
# schema: valid (a semantic error the schema cannot express: dynamics keys must be the states)
name: extra
states:
  - {name: x, min: -1, max: 1}
dynamics:
  x: -x
  y: -y
