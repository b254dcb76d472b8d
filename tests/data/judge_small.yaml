# A short planar mission for the recorded-run (judge) tests: visit A in [4, 8] s, start in X0, end in Xf.
name: judge_small
dimensions: [x, y, yaw]
horizon: 12
dt: 1.5
regions:
  X0: {center: [1.5, 0.0, 0.0], widths: [0.5, 0.5, pi/4], label: X0, color: tab:green}
  A:  {center: [2.0, 0.3, 0.0], widths: [0.5, 0.5, pi/4], label: A, color: tab:red}
  Xf: {center: [2.5, 0.0, 0.0], widths: [0.5, 0.5, pi/4], label: Xf, color: tab:olive}
formula: F[4,8] in(A)
initial: X0
final: Xf
workspace: {x: [0, 5], y: [-1, 1]}
platforms: {space: atmos, underwater: bluerov2_heavy}
planner: {input_set: envelope}
