# CubeSat simulated in Basilisk, the space platform of the 3-D inspection mission.
# The paper: "parameterised to match the space robot's inertia and actuator configuration"; we therefore
# take ATMOS's mass and planner inertia, and the authors' 3-D envelope thruster layout.
# Sources (cited by title; see docs/conventions.md):
#   [P]  the paper: Verhagen et al., "Validation of Space Robotics in Underwater Environments via Disturbance
#        Robustness Equivalency", Sec. VII-A (boxes U and D)
#   [A]  the paper's authors' public code for the same experiments (700 km orbit; 24-thruster envelope
#        layout; ATMOS mass and inertia)
name: cubesat
kind: space
planar: false
description: >-
  CubeSat in a 700 km circular orbit, mass and inertia parameterised to match ATMOS; 24 one-directional
  thrusters, three per corner of a 0.30 m cube, each pushing outward along ±x, ±y or ±z.
sources:
  - "[P] Validation of space robotics underwater (paper), Sec. VII-A: U and D boxes; CubeSat parameterised to match the space robot"
  - "[A] the paper's authors' public code: 24-thruster envelope layout (0.5375 N each), 700 km orbit, ATMOS mass and inertia"
rigid_body:
  mass: 16.8                          # kg, = ATMOS (empty), "parameterised to match the space robot" [P, A]
  inertia: [0.1454, 0.1366, 0.1594]   # kg·m², = ATMOS planner inertia [P, A]
orbit:
  altitude: 700000.0                  # m, circular equatorial orbit [A]
# Thrusters: FLU, positions in m (corners (±0.15, ±0.15, ±0.15) of a 0.30 m cube), unit thrust (force)
# directions pointing outward from the corner along x, y and z; 0.5375 N each, one-directional [A].
# Force zonotope: |Fx|, |Fy|, |Fz| <= 4·0.5375 = 2.15 N -> inscribed radius 2.15 N [A].
thrusters:
  - {name: PPPx, position: [0.15, 0.15, 0.15], direction: [1.0, 0.0, 0.0], min: 0.0, max: 0.5375}
  - {name: PPPy, position: [0.15, 0.15, 0.15], direction: [0.0, 1.0, 0.0], min: 0.0, max: 0.5375}
  - {name: PPPz, position: [0.15, 0.15, 0.15], direction: [0.0, 0.0, 1.0], min: 0.0, max: 0.5375}
  - {name: PPMx, position: [0.15, 0.15, -0.15], direction: [1.0, 0.0, 0.0], min: 0.0, max: 0.5375}
  - {name: PPMy, position: [0.15, 0.15, -0.15], direction: [0.0, 1.0, 0.0], min: 0.0, max: 0.5375}
  - {name: PPMz, position: [0.15, 0.15, -0.15], direction: [0.0, 0.0, -1.0], min: 0.0, max: 0.5375}
  - {name: PMPx, position: [0.15, -0.15, 0.15], direction: [1.0, 0.0, 0.0], min: 0.0, max: 0.5375}
  - {name: PMPy, position: [0.15, -0.15, 0.15], direction: [0.0, -1.0, 0.0], min: 0.0, max: 0.5375}
  - {name: PMPz, position: [0.15, -0.15, 0.15], direction: [0.0, 0.0, 1.0], min: 0.0, max: 0.5375}
  - {name: PMMx, position: [0.15, -0.15, -0.15], direction: [1.0, 0.0, 0.0], min: 0.0, max: 0.5375}
  - {name: PMMy, position: [0.15, -0.15, -0.15], direction: [0.0, -1.0, 0.0], min: 0.0, max: 0.5375}
  - {name: PMMz, position: [0.15, -0.15, -0.15], direction: [0.0, 0.0, -1.0], min: 0.0, max: 0.5375}
  - {name: MPPx, position: [-0.15, 0.15, 0.15], direction: [-1.0, 0.0, 0.0], min: 0.0, max: 0.5375}
  - {name: MPPy, position: [-0.15, 0.15, 0.15], direction: [0.0, 1.0, 0.0], min: 0.0, max: 0.5375}
  - {name: MPPz, position: [-0.15, 0.15, 0.15], direction: [0.0, 0.0, 1.0], min: 0.0, max: 0.5375}
  - {name: MPMx, position: [-0.15, 0.15, -0.15], direction: [-1.0, 0.0, 0.0], min: 0.0, max: 0.5375}
  - {name: MPMy, position: [-0.15, 0.15, -0.15], direction: [0.0, 1.0, 0.0], min: 0.0, max: 0.5375}
  - {name: MPMz, position: [-0.15, 0.15, -0.15], direction: [0.0, 0.0, -1.0], min: 0.0, max: 0.5375}
  - {name: MMPx, position: [-0.15, -0.15, 0.15], direction: [-1.0, 0.0, 0.0], min: 0.0, max: 0.5375}
  - {name: MMPy, position: [-0.15, -0.15, 0.15], direction: [0.0, -1.0, 0.0], min: 0.0, max: 0.5375}
  - {name: MMPz, position: [-0.15, -0.15, 0.15], direction: [0.0, 0.0, 1.0], min: 0.0, max: 0.5375}
  - {name: MMMx, position: [-0.15, -0.15, -0.15], direction: [-1.0, 0.0, 0.0], min: 0.0, max: 0.5375}
  - {name: MMMy, position: [-0.15, -0.15, -0.15], direction: [0.0, -1.0, 0.0], min: 0.0, max: 0.5375}
  - {name: MMMz, position: [-0.15, -0.15, -0.15], direction: [0.0, 0.0, -1.0], min: 0.0, max: 0.5375}
limits:
  # Symmetric boxes given by their half-widths, order [Fx, Fy, Fz, τx, τy, τz] (N, N·m).
  U: [1.42, 1.42, 1.42, 0.24, 0.24, 0.24]   # Ū, space platforms [P §VII-A]
  D: [0.64, 0.64, 0.64, 0.01, 0.01, 0.01]   # D̄, space platforms [P §VII-A]
