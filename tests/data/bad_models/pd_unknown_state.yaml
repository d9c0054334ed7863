# expect: controller.position: 'theta' is not a state
# schema: valid (a semantic error the schema cannot express: position/velocity must be states)
name: pdunknown
states:
  - {name: th, min: -1, max: 1}
  - {name: om, min: -1, max: 1}
inputs:
  - {name: u}
dynamics:
  th: om
  om: u
controller:
  type: pd
  position: theta
  velocity: om
  Kp: 2
  Kd: 1
