# dx/dt = -x: the scalar decay of the empty-window regression.
name: decay
description: Scalar decay, no controller
states:
  - {name: x, min: -5.0, max: 5.0}
dynamics:
  x: -x
