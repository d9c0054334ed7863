# expect: dynamics.v: unknown name 'thta'
# schema: valid (a semantic error the schema cannot express: names inside an expression)
name: typo
states:
  - {name: theta, min: -1, max: 1}
  - {name: v, min: -1, max: 1}
dynamics:
  theta: v
  v: "-sin(thta) - v"
