# expect: dynamic: unknown key 'dynamic'
# schema: invalid
name: topkey
states:
  - {name: x, min: -1, max: 1}
dynamic:
  x: -x
