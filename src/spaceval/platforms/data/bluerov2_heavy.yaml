# BlueROV2 Heavy (Blue Robotics), the underwater validation platform.
# Sources:
#   [P]  the paper: Verhagen et al., "Validation of Space Robotics in Underwater Environments via Disturbance
#        Robustness Equivalency", Sec. VII-A (boxes U and D; U reduced to avoid cavitation)
#   [vB] von Benzon, M. et al. (2022), "An open-source benchmark simulator: control of a BlueROV2
#        underwater robot", J. Mar. Sci. Eng. 10(12):1898, Table A1
# Fossen's coefficients are given in NED/FRD in [vB]; diagonal mass/damping coefficients are the same in
# FLU; positions and directions below are converted to FLU: (x, y, z)_FLU = (x, −y, −z)_FRD.
name: bluerov2_heavy
kind: underwater
planar: false
description: >-
  BlueROV2 Heavy with 8 T200 thrusters (vectored 6-DOF frame): horizontal T1-T4 at 45°, vertical T5-T8.
sources:
  - "[P] Validation of space robotics underwater (paper), Sec. VII-A: U and D boxes"
  - "[vB] von Benzon et al. (2022), J. Mar. Sci. Eng. 10(12):1898, Table A1: mass, inertia, hydrodynamics, thrusters"
rigid_body:
  mass: 13.5                       # kg [vB]
  inertia: [0.26, 0.23, 0.37]      # kg·m², diagonal about the CG [vB]
hydro:
  # Added mass [X_u̇, Y_v̇, Z_ẇ, K_ṗ, M_q̇, N_ṙ] as positive numbers (kg, kg·m²) [vB]
  added_mass: [6.36, 7.12, 18.68, 0.189, 0.135, 0.222]
  # Linear damping [X_u, Y_v, Z_w, K_p, M_q, N_r] (N·s/m, N·m·s/rad), positive [vB]
  linear_damping: [13.7, 0.0, 33.0, 0.0, 0.8, 0.0]
  # Quadratic damping [X_u|u|, Y_v|v|, Z_w|w|, K_p|p|, M_q|q|, N_r|r|] (N·s²/m², N·m·s²/rad²) [vB]
  quadratic_damping: [141.0, 217.0, 190.0, 1.19, 0.47, 1.5]
  displaced_volume: 0.0134         # m³ [vB]; B = ρ g ∇ = 131.6 N < W = m g = 132.6 N (slightly heavy)
  water_density: 1000.0            # kg/m³, fresh water [vB]
  gravity: 9.82                    # m/s² [vB]
  r_g: [0.0, 0.0, 0.0]             # m, FLU: CG at the body origin [vB]
  r_b: [0.0, 0.0, 0.01]            # m, FLU: CB 0.01 m above the CG [vB]
# Thrusters (T200): +51.5 N forward / −40.2 N reverse [vB]; two-directional (min < 0).
# Horizontal T1-T4 at (±0.156, ±0.111, 0.085 below CG) in FRD, directions (1,−1,0)/√2 rotated about z by
# {0, π/2, 3π/2, π} [vB] (some copies print 3π/4: a typo); vertical T5-T8 at (±0.12, ±0.218, 0) along the
# body z axis, signs alternating with the propeller handedness [vB]. Below all in FLU (z up).
thrusters:
  - {name: T1, position: [0.156, -0.111, -0.085], direction: [0.7071067811865476, 0.7071067811865476, 0.0], min: -40.2, max: 51.5}
  - {name: T2, position: [0.156, 0.111, -0.085], direction: [0.7071067811865476, -0.7071067811865476, 0.0], min: -40.2, max: 51.5}
  - {name: T3, position: [-0.156, -0.111, -0.085], direction: [-0.7071067811865476, 0.7071067811865476, 0.0], min: -40.2, max: 51.5}
  - {name: T4, position: [-0.156, 0.111, -0.085], direction: [-0.7071067811865476, -0.7071067811865476, 0.0], min: -40.2, max: 51.5}
  - {name: T5, position: [0.12, -0.218, 0.0], direction: [0.0, 0.0, 1.0], min: -40.2, max: 51.5}
  - {name: T6, position: [0.12, 0.218, 0.0], direction: [0.0, 0.0, -1.0], min: -40.2, max: 51.5}
  - {name: T7, position: [-0.12, -0.218, 0.0], direction: [0.0, 0.0, -1.0], min: -40.2, max: 51.5}
  - {name: T8, position: [-0.12, 0.218, 0.0], direction: [0.0, 0.0, 1.0], min: -40.2, max: 51.5}
limits:
  # Symmetric boxes given by their half-widths, order [Fx, Fy, Fz, τx, τy, τz] (N, N·m).
  U: [21.0, 21.0, 30.0, 20.0, 11.0, 17.0]   # Ū, reduced to avoid cavitation [P §VII-A]
  D: [10.0, 10.0, 10.0, 5.0, 5.0, 5.0]      # D̄ [P §VII-A]
# PX4's normalised thrust / torque setpoints [−1, 1] per FRD body axis: the wrench of a setpoint of 1, as the
# paper's controller node scales them for this robot (the authors' public code for the same experiments)
px4:
  thrust_scale: [72.0, 72.0, 26.0]   # N
  torque_scale: [20.0, 14.0, 22.0]   # N·m
