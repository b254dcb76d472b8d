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
# ArduSub over MAVLink (spaceval fly --robot ardusub:..., sil --serve mavlink:...): RC_CHANNELS_OVERRIDE in MANUAL
# mode (custom mode 19), docs/platforms.md and docs/pool.md. Sources:
#   [AS]   ArduPilot source: ArduSub/mode_manual.cpp (MANUAL hands each channel's norm_input() to the mixer;
#          throttle as (norm_input + 1)/2, so 1500 µs is no vertical thrust), ArduSub/joystick.cpp (overrides
#          0-5 = pitch, roll, throttle, yaw, forward, lateral: RCMAP's defaults), libraries/RC_Channel/
#          RC_Channel.cpp (norm_input: (pwm - trim) / (max - trim), RCn_MIN/TRIM/MAX 1100/1500/1900 µs),
#          libraries/AP_Motors/AP_Motors6DOF.cpp (frame SUB_FRAME_VECTORED_6DOF: motors 1-4 horizontal with
#          factors ±1 on forward, lateral and yaw, motors 5-8 vertical with ±1 on throttle, roll and pitch; a
#          thruster's output 1500 + 400 µs × its mix; each group scaled down when a mix exceeds 1)
#   [T200] Blue Robotics, "T200 Public Performance Data 10-20V (September 2019)", sheet 16 V: bollard thrust
#          of one T200 on the Basic ESC R3 in 4 µs steps, kgf × 9.80665 = N (read every 40 µs; the sheet
#          drops rotation below 300 RPM to zero: no thrust through ±28 µs, thrust from ±32 µs)
ardusub:
  # RC channel (1-based) of each motion axis: ArduSub's RCMAP defaults [AS]
  channels: {forward: 5, lateral: 6, throttle: 3, roll: 2, pitch: 1, yaw: 4}
  # µs: RCn_MIN / RCn_TRIM / RCn_MAX defaults; a thruster's output is neutral ± 400 µs × its mix [AS]
  pwm: {min: 1100, neutral: 1500, max: 1900}
  # ArduSub's axis signs: forward +, lateral + = right, throttle + = up, roll + = right side down, pitch + =
  # nose up, yaw + = nose right (clockwise seen from above) [AS].
  # The mixer: per thruster above (in their order), the servo output driving it, its sense (+1 if a PWM above
  # neutral pushes along the thruster's direction, -1 if against it) and its mix: the factor of each axis'
  # stick in its output (frame SUB_FRAME_VECTORED_6DOF [AS]; T1..T8 are ArduSub's motors 1-8: 1 front right,
  # 2 front left, 3 rear right, 4 rear left, 5-8 the same for the vertical ones; the senses make every
  # factor push its axis its own way, which the tests check against the frame and the geometry).
  motors:
    - {output: 1, sense: -1, mix: {forward: -1, lateral: 1, yaw: 1}}
    - {output: 2, sense: -1, mix: {forward: -1, lateral: -1, yaw: -1}}
    - {output: 3, sense: -1, mix: {forward: 1, lateral: 1, yaw: -1}}
    - {output: 4, sense: -1, mix: {forward: 1, lateral: -1, yaw: 1}}
    - {output: 5, sense: -1, mix: {throttle: -1, roll: 1, pitch: -1}}
    - {output: 6, sense: 1, mix: {throttle: -1, roll: -1, pitch: -1}}
    - {output: 7, sense: 1, mix: {throttle: -1, roll: 1, pitch: 1}}
    - {output: 8, sense: -1, mix: {throttle: -1, roll: -1, pitch: 1}}
  # axes mixed together: ArduSub scales each group's mixes by their largest |mix| when it exceeds 1 [AS]
  mixer_groups: [[forward, lateral, yaw], [throttle, roll, pitch]]
  # What the mixer does with each channel: the body wrench [Fx, Fy, Fz, τx, τy, τz] (N, N·m, FLU) of full
  # positive stick on one axis alone, every thruster of its group at ±400 µs, two on their strong side
  # (51.44 N) and two on their weak side (39.91 N) [T200] through the thrusters' positions and directions
  # [vB]. The horizontal thrusters sit 8.5 cm below the CG: forward and lateral thrust also pitch and roll
  # the robot (the 10.98 N·m). A check the loader makes: it must be what the motors and the curve give.
  full_stick:
    forward:  [129.188, 0.0, 0.0, 0.0, -10.981, 0.0]
    lateral:  [0.0, -129.188, 0.0, -10.981, 0.0, 0.0]
    throttle: [0.0, 0.0, 182.70, 0.0, 0.0, 0.0]
    roll:     [0.0, 0.0, 0.0, 39.829, 0.0, 0.0]
    pitch:    [0.0, 0.0, 0.0, 0.0, -21.924, 0.0]
    yaw:      [0.0, 0.0, 0.0, 0.0, 0.0, -34.493]
  # T200 at 16 V [T200]: [µs from neutral, N] along the thruster's strong side (forward: the direction above,
  # its max) and its weak side (reverse, its min); linear between points, no thrust up to the deadband
  thruster_curve:
    deadband: 28
    forward: [[32, 0.40], [40, 0.76], [80, 3.91], [120, 8.01], [160, 12.54], [200, 17.88], [240, 23.84],
              [280, 30.47], [320, 37.45], [360, 45.59], [400, 51.44]]
    reverse: [[32, 0.36], [40, 0.67], [80, 3.16], [120, 6.36], [160, 10.01], [200, 14.10], [240, 19.04],
              [280, 24.06], [320, 29.36], [360, 35.85], [400, 39.91]]
