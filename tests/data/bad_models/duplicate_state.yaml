# expect: states[1].name: 'x' is already used
# schema: valid (a semantic error the schema cannot express: a name used twice)
name: dup
states:
  - {name: x, min: -1, max: 1}
  - {name: x, min: -2, max: 2}
dynamics:
  x: -x
