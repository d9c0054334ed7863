# expect: states[0].min: missing required key 'min'
# schema: invalid
name: nomin
states:
  - {name: x, max: 1}
dynamics:
  x: -x
