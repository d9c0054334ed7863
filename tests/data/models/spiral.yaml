# A stable linear spiral (held-out falsification task with a disjunction, linear).
#   dx1/dt = -x1 + 2 x2,   dx2/dt = -2 x1 - x2      (eigenvalues -1 ± 2j)
name: spiral
description: Stable linear spiral, eigenvalues -1 +- 2j, no controller
states:
  - {name: x1, min: -4.0, max: 4.0}
  - {name: x2, min: -4.0, max: 4.0}
dynamics:
  x1: -x1 + 2*x2
  x2: -2*x1 - x2
