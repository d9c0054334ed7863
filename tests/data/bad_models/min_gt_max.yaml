# expect: states[0].max: min (2) must be smaller than max (1)
# schema: valid (a semantic error the schema cannot express: min < max)
name: minmax
states:
  - {name: x, min: 2, max: 1}
dynamics:
  x: -x
