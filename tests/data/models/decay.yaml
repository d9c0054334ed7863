# A first-order plant dx/dt = u with u = -2x: the closed loop dx/dt = -2x (eigenvalue -2).
name: decay
states:
  - {name: x, min: -2, max: 2, unit: m}
inputs:
  - {name: u, unit: m/s}
dynamics:
  x: u
controller: {type: linear, K: [2]}
