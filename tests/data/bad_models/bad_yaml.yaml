# expect: invalid YAML
name: broken
states:
  - {name: x, min: -1, max: 1
dynamics:
  x: -x
