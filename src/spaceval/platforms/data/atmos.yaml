# ATMOS planar air-bearing free-flyer (KTH Space Robotics Lab), the space platform of the planar mission.
# Sources (cited by title; see docs/conventions.md):
#   [P]  the paper: Verhagen et al., "Validation of Space Robotics in Underwater Environments via Disturbance
#        Robustness Equivalency", Sec. VII-A (boxes U and D)
#   [A]  the paper's authors' public code for the same experiments (ATMOS mass, planner inertia, and the
#        envelope thruster layout of the paper's Sec. V-B)
name: atmos
kind: space
planar: true          # acts only in (Fx, Fy, τz); Fz, τx, τy are reacted by the air bearings / floor
description: >-
  ATMOS planar free-flyer with the authors' envelope thruster layout: 8 one-directional cold-gas
  thrusters at the corners of a 0.30 m square, two per corner pushing along the two edges.
sources:
  - "[P] Validation of space robotics underwater (paper), Sec. VII-A: U and D boxes"
  - "[A] the paper's authors' public code: ATMOS mass 16.8 kg (empty), planner inertia, envelope layout"
rigid_body:
  mass: 16.8                          # kg, empty (17.8 kg full) [A]
  inertia: [0.1454, 0.1366, 0.1594]   # kg·m², diagonal, the planner's inertia [A]
# Thrusters: FLU body frame, positions in m, directions = unit thrust (force) directions.
# Corners of a 0.30 m square, i.e. (±0.15, ±0.15, 0) m; at corner (sx, sy) one thruster pushes along
# −sx·x and one along −sy·y (along the two edges). Usable thrust 0.7167 N = 2/3 of 1.075 N [A];
# one-directional (min 0). Force zonotope: |Fx|, |Fy| <= 2·0.7167 = 1.4334 N -> inscribed radius 1.433 N.
thrusters:
  - {name: C1x, position: [0.15, 0.15, 0.0], direction: [-1.0, 0.0, 0.0], min: 0.0, max: 0.7167}     # [A]
  - {name: C1y, position: [0.15, 0.15, 0.0], direction: [0.0, -1.0, 0.0], min: 0.0, max: 0.7167}     # [A]
  - {name: C2x, position: [-0.15, 0.15, 0.0], direction: [1.0, 0.0, 0.0], min: 0.0, max: 0.7167}     # [A]
  - {name: C2y, position: [-0.15, 0.15, 0.0], direction: [0.0, -1.0, 0.0], min: 0.0, max: 0.7167}    # [A]
  - {name: C3x, position: [-0.15, -0.15, 0.0], direction: [1.0, 0.0, 0.0], min: 0.0, max: 0.7167}    # [A]
  - {name: C3y, position: [-0.15, -0.15, 0.0], direction: [0.0, 1.0, 0.0], min: 0.0, max: 0.7167}    # [A]
  - {name: C4x, position: [0.15, -0.15, 0.0], direction: [-1.0, 0.0, 0.0], min: 0.0, max: 0.7167}    # [A]
  - {name: C4y, position: [0.15, -0.15, 0.0], direction: [0.0, 1.0, 0.0], min: 0.0, max: 0.7167}     # [A]
limits:
  # Symmetric boxes given by their half-widths, order [Fx, Fy, Fz, τx, τy, τz] (N, N·m).
  U: [1.42, 1.42, 1.42, 0.24, 0.24, 0.24]   # Ū, space platforms [P §VII-A]
  D: [0.64, 0.64, 0.64, 0.01, 0.01, 0.01]   # D̄, space platforms [P §VII-A]
# PX4's normalised setpoints per FRD body axis: a thrust setpoint of 1 is two 1.4 N thrusters (2.8 N), as the
# paper's controller node scales it for ATMOS (the authors' public code); torque: what the thrusters reach about z
# alone (derived; not given there)
px4:
  thrust_scale: [2.8, 2.8, 1.0]      # N (no thrust along z: the scale is unused)
  torque_scale: [1.0, 1.0, 0.43]     # N·m (about z: what this file's thrusters reach alone; x, y unused)
