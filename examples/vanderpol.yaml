# Van der Pol (mu = 1) with a stabilising feedback: x1'' = mu (1 - x1²) x1' - x1 + u.
name: vanderpol
description: Van der Pol oscillator (mu = 1) with a stabilising state feedback
states:
  - {name: x1, min: -2.0, max: 2.0}
  - {name: x2, min: -3.0, max: 3.0}
inputs:
  - {name: u}
parameters: {mu: 1.0}
dynamics:
  x1: x2
  x2: "mu*(1 - x1^2)*x2 - x1 + u"
controller:
  type: linear
  K: [1.0, 3.0]
