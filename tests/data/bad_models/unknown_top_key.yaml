# expect: dynamic: unknown key 'dynamic'
name: topkey
states:
  - {name: x, min: -1, max: 1}
dynamic:
  x: -x
