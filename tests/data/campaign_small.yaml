# A short planar mission for the campaign tests (7.5 s): visit A in [3, 6] s, start in X0, end in Xf at rest.
name: campaign_small
dimensions: [x, y, yaw]
horizon: 7.5
dt: 1.5
regions:
  X0: {center: [1.5, 0.0, 0.0], widths: [0.5, 0.5, pi/4], label: X0, color: tab:green}
  A:  {center: [1.6, 0.1, 0.0], widths: [0.5, 0.5, pi/4], label: A, color: tab:red}
  Xf: {center: [1.7, 0.0, 0.0], widths: [0.5, 0.5, pi/4], label: Xf, color: tab:olive}
formula: F[3,6] in(A)
initial: X0
final: Xf
workspace: {x: [0, 5], y: [-1, 1]}
platforms: {space: atmos, underwater: bluerov2_heavy}
planner: {input_set: envelope}
