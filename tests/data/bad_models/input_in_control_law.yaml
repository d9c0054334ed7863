# expect: controller.u: unknown name 'u'
# schema: valid (a semantic error the schema cannot express: names inside an expression)
name: selfref
states:
  - {name: x, min: -1, max: 1}
inputs:
  - {name: u}
dynamics:
  x: u
controller:
  type: expression
  u: "-x - u"
