# Lagrangian Segway model of Molnar, Kiss, Ames & Orosz, written as D(θ) [v̇, θ̈] + H = B u and
# solved explicitly here (det D = m0 J0 - (m L cosθ)² ≥ m0 J0 - (m L)² ≈ 211.9 > 0, so D is
# invertible on every θ):
#   D = [[m0, m L cosθ], [m L cosθ, J0]]
#   H = [-m L sinθ θ̇² + bt (v - R θ̇)/R,  -m g L sinθ - bt (v - R θ̇)]
#   B = [Km/R, -Km]
#   [v̇, θ̈] = D⁻¹ (B u - H),   with r1 = Km/R u - H1, r2 = -Km u - H2:
#   v̇ = (J0 r1 - m L cosθ r2) / det D,   θ̈ = (m0 r2 - m L cosθ r1) / det D
# State: [x, v, theta, dtheta] — the wheel position x (ẋ = v) is kept so that the state, the
# domain and the specs match the `segway` model; x enters no other equation.
# Domain: the same box as `segway` (x, v ∈ [-1, 1], θ ∈ [-0.4, 0.4], θ̇ ∈ [-1.5, 1.5]).
# Controller: LQR at the upright origin, Q = diag(1, 1, 10, 1) (pitch weighted most: falling is
# the failure that matters), R = 1 (u is the motor voltage, in V).
name: segway_molnar
description: Lagrangian Segway (Molnar, Kiss, Ames, Orosz 2021), LQR-balanced
source: >-
  T. G. Molnar, A. K. Kiss, A. D. Ames, G. Orosz, "Safety-critical control with input delay in
  dynamic environment", 2021 (arXiv:2112.08445; IEEE Transactions on Control Systems
  Technology, 2023): Segway model and parameters.
states:
  - {name: x,      min: -1.0, max: 1.0, unit: m}
  - {name: v,      min: -1.0, max: 1.0, unit: m/s}
  - {name: theta,  min: -0.4, max: 0.4, unit: rad}
  - {name: dtheta, min: -1.5, max: 1.5, unit: rad/s}
inputs:
  - {name: u, unit: V}
parameters:
  m0: 52.71      # kg, total mass
  L: 0.169       # m, distance of the centre of mass from the wheel axis
  J0: 5.108      # kg m^2
  Km: 2.524      # N m / V, 2 x 1.262 (two motors)
  R: 0.195       # m, wheel radius
  bt: 2.45       # N s, 2 x 1.225
  m: 44.798      # kg, frame mass
  g: 9.81        # m / s^2
dynamics:
  x: v
  v: "(J0*(Km/R*u + m*L*sin(theta)*dtheta^2 - bt*(v - R*dtheta)/R) - m*L*cos(theta)*(-Km*u + m*g*L*sin(theta) + bt*(v - R*dtheta))) / (m0*J0 - (m*L*cos(theta))^2)"
  theta: dtheta
  dtheta: "(m0*(-Km*u + m*g*L*sin(theta) + bt*(v - R*dtheta)) - m*L*cos(theta)*(Km/R*u + m*L*sin(theta)*dtheta^2 - bt*(v - R*dtheta)/R)) / (m0*J0 - (m*L*cos(theta))^2)"
controller:
  type: lqr
  Q: [1, 1, 10, 1]
  R: [1]
