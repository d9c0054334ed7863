# expect: controller: the model has inputs but no controller
# schema: valid (a semantic error the schema cannot express: inputs need a controller)
name: nocontroller
states:
  - {name: x, min: -1, max: 1}
inputs:
  - {name: u}
dynamics:
  x: u
