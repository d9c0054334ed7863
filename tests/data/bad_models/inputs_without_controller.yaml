# expect: controller: the model has inputs but no controller
name: nocontroller
states:
  - {name: x, min: -1, max: 1}
inputs:
  - {name: u}
dynamics:
  x: u
