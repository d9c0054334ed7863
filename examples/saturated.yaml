# An unstable scalar plant x' = x + u with a saturated proportional law u = sat(-3x, ±1):
# stable only while |x| < 1 (beyond it the input cannot overcome the growth).
name: saturated
description: Unstable scalar plant with a saturated proportional controller
states:
  - {name: x, min: -0.9, max: 0.9}
inputs:
  - {name: u, min: -1.0, max: 1.0}
dynamics:
  x: "x + u"
controller:
  type: linear
  K: [3.0]
