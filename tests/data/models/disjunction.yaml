# Two decoupled stable states (held-out falsification task with a disjunction; linear).
#   dx1/dt = -x1,   dx2/dt = -x2
name: decoupled
description: Two decoupled first-order lags, no controller
states:
  - {name: x1, min: -4.0, max: 4.0}
  - {name: x2, min: -4.0, max: 4.0}
dynamics:
  x1: -x1
  x2: -x2
