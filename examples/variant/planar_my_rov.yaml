# Planar inspection mission (paper eq. 16, Table I): ATMOS free-flyer in space, BlueROV2 Heavy underwater.
#   φ_sp = F[20,25] A ∧ F[0,37] B ∧ (G[50,55] C1 ∨ G[50,55] C2),  η(0) ∈ X0,  η(75) ∈ Xf.
# Sources: the paper (regions, intervals, horizon) and, for what the paper leaves out (X0, Xf, workspace,
# knot spacing, rate limit), the paper's authors' public code for the same experiments (docs/conventions.md).
name: planar_my_rov
description: Visit the red region A in [20,25] s and the blue region B before 37 s, then inspect one of the
  white regions C1 or C2 for the whole of [50,55] s; start in X0 and end in Xf at rest.
dimensions: [x, y, yaw]
horizon: 75          # t_f [s] (paper)
dt: 1.5              # knot spacing [s] (authors' code); 51 knots 0..75 s. The code used 50 knots ending at
                     # 73.5 s; we follow the paper's t_f = 75 s.
regions:
  # full widths [x, y, yaw] = [0.5 m, 0.5 m, π/4] (Table I)
  A:  {center: [2.25, -0.5, -pi/2], widths: [0.5, 0.5, pi/4], label: A, color: tab:red}
  # Table I gives B's yaw as -π/2; the project page and code use +π/2. We follow the paper.
  B:  {center: [2.0, 0.5, -pi/2],   widths: [0.5, 0.5, pi/4], label: B, color: tab:blue}
  C1: {center: [3.0, 0.5, pi/2],    widths: [0.5, 0.5, pi/4], label: C1, color: lightgray}
  # Table I gives C2's yaw as +π/2; the code uses -π/2. We follow the paper.
  C2: {center: [3.25, -0.5, pi/2],  widths: [0.5, 0.5, pi/4], label: C2, color: lightgray}
  # X0 and Xf are not in the paper; centres from the authors' code, 0.5 m wide (their half-width caps ρ at 0.25)
  X0: {center: [1.5, 0.0, 0.0],     widths: [0.5, 0.5, pi/4], label: X0, color: tab:green}
  Xf: {center: [4.0, 0.0, 0.0],     widths: [0.5, 0.5, pi/4], label: Xf, color: tab:olive}
formula: F[20,25] in(A) & F[0,37] in(B) & (G[50,55] in(C1) | G[50,55] in(C2))
initial: X0
final: Xf
workspace: {x: [0, 5], y: [-1, 1]}   # the ATMOS floor (authors' code)
platforms: {space: atmos, underwater: my_rov.yaml}
planner:
  c1: 1.0e4                          # weight of ρ; authors' planner: min -α - 1e4·ρ + 0.1·Σ w|u|
  c2: 0.1
  # J alone prefers one monotone turn 0 → −2π (a constant-rate turn costs torque only to start and stop) over
  # the shorter right-left-right turns through A/B and C: ∫|ψ̇|dt 6.0 rad vs 5.43 rad; this term (Σ Δt|ψ̇|,
  # docs/planner.md "Rotation") makes the plan take the short way. It acts in the fuel stage only: ρ, α* unchanged
  rotation_weight: 1.0
  input_weights: [1, 1, 1, 10, 10, 10]
  rate_limit: pi/8                   # |yaw rate| ≤ π/8 rad/s (authors' code)
  input_set: envelope                # U_spL = inscribed polytope of the thruster envelope (paper §V-B)
  envelope_shape: cube
