# A softening Duffing oscillator (stiffness 1 - 0.5 x², lost beyond |x| = 1.41) under
# state feedback: x'' = -x + 0.5 x³ - 0.2 x' + u, u = -K (x, v).
name: duffing
description: Softening Duffing oscillator with state feedback (a cubic closed loop)
states:
  - {name: x, min: -1.2, max: 1.2, unit: m}
  - {name: v, min: -2.5, max: 2.5, unit: m/s}
inputs:
  - {name: u, unit: N}
parameters: {c: 0.5, b: 0.2}
dynamics:
  x: v
  v: "-x + c*x^3 - b*v + u"
controller:
  type: linear
  K: [2.0, 1.5]
