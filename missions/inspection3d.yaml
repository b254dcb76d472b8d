# 3-D inspection of a passive target (paper eq. 17, Table I): a CubeSat in a 700 km orbit (Basilisk), and the
# BlueROV2 Heavy underwater.
#   φ_sp = ⋀_{k∈{x,y,z}} F[t_k, t̄_k](η ∈ A_k ∨ η ∈ Ā_k) ∧ G[0,90](η ∉ Obj),  η(0), η(90) ∈ X0.
# The obstacle term G[0,90] ¬in(Obj) is generated from `obstacles`; `spaceval spec check` prints the full
# specification, which is eq. 17 with the initial and final conditions.
# Translation of the paper's Table I (each row: centre [x, y, z, θ, ψ], widths, interval [s]).
# The camera is the body +x axis and looks at the target, a 0.5 m cube at (4, 0, 0) (authors' code). Table I
# states each view's attitude as a box on pitch θ and yaw ψ of full width π/8; here it is a pointing cone on
# SO(3) (spaceval.spec.attitude): the camera axis within θ_c of the view direction. θ_c = π/16 is the cone
# inscribed in the paper's box at the view attitude (a box of half-widths π/16 in pitch and yaw contains the
# cone of half-angle π/16 around its centre direction, to second order in the angles), so the best robustness
# the attitude allows is π/16 =
# 0.196 rad, the paper's ρ = 0.19. Unlike a (pitch, yaw) box it is defined at every attitude, in particular at
# the top view, where yaw is undefined.
#  A_x   [3, 0, 0, 0, 0]        at x = 3, camera along +x  (dir [1, 0, 0]):  sees the target's −x face, [20, 25]
#  Ā_x   [5, 0, 0, 0, π]        at x = 5, camera along −x  (dir [−1, 0, 0]): sees the +x face,          [20, 25]
#  A_y   [4, −0.75, 0, 0, π/2]  at y = −0.75, camera along +y (dir [0, 1, 0]): sees the −y face,       [40, 45]
#  Ā_y   [4, 0.75, 0, 0, π/2]   at y = +0.75, camera along −y (dir [0, −1, 0]): sees the +y face; Table I
#                               prints yaw +π/2, which from y = +0.75 looks away from the target,     [40, 45]
#  Ā_z   [4, 0, 0.75, 0, −π/2, 0] (six numbers for five dimensions: read as roll 0, pitch −π/2, yaw 0)
#                               at z = +0.75, camera along −z (dir [0, 0, −1]): sees the +z face. Pitch −π/2
#                               is nose-down in the authors' z-down convention (+π/2 in our z-up ZYX, docs/conventions.md),
#                               exactly the Euler singularity, where a yaw box is undefined.              [65, 70]
#  (Table I's A_z row is commented out in the paper: only the one z view is used.)
# Widths: Table I lists four widths for five dimensions; positions take 0.5 m in x, y and z
# (the authors' code), the two angle widths become the cone.
# X0 (start and end, centre (2, 0, 0) from the authors' code): the same position box, camera along +x
# (Table I's pitch = yaw = 0 box, roll free as in the paper; the planner holds roll at 0 since nothing uses
# it). A parking attitude that fixes roll too would be `attitude: {q: [1, 0, 0, 0], angle: pi/16}` (the
# geodesic angle to the identity), at the price of a planned roll.
name: inspection3d
description: Observe the target's x, y and z faces, each from one of two sides within its time window, never
  entering the target's box, and return to X0.
dimensions: [x, y, z, roll, pitch, yaw]
horizon: 90          # t_f [s] (paper)
dt: 1.5              # knot spacing [s], as in the planar mission (61 knots)
regions:
  Ax:  {dims: [x, y, z], center: [3, 0, 0],     widths: [0.5, 0.5, 0.5], point: {axis: [1, 0, 0], dir: [1, 0, 0], angle: pi/16},  color: tab:red}
  Axb: {dims: [x, y, z], center: [5, 0, 0],     widths: [0.5, 0.5, 0.5], point: {axis: [1, 0, 0], dir: [-1, 0, 0], angle: pi/16}, color: tab:red}
  Ay:  {dims: [x, y, z], center: [4, -0.75, 0], widths: [0.5, 0.5, 0.5], point: {axis: [1, 0, 0], dir: [0, 1, 0], angle: pi/16},  color: tab:blue}
  Ayb: {dims: [x, y, z], center: [4, 0.75, 0],  widths: [0.5, 0.5, 0.5], point: {axis: [1, 0, 0], dir: [0, -1, 0], angle: pi/16}, color: tab:blue}
  Azb: {dims: [x, y, z], center: [4, 0, 0.75],  widths: [0.5, 0.5, 0.5], point: {axis: [1, 0, 0], dir: [0, 0, -1], angle: pi/16}, color: tab:purple}
  # the target: a 0.5 m cube at (4, 0, 0) (authors' code)
  Obj: {dims: [x, y, z], center: [4, 0, 0], widths: [0.5, 0.5, 0.5], color: dimgray}
  X0:  {dims: [x, y, z], center: [2, 0, 0], widths: [0.5, 0.5, 0.5], point: {axis: [1, 0, 0], dir: [1, 0, 0], angle: pi/16}, color: tab:green}
formula: F[20,25] (in(Ax) | in(Axb)) & F[40,45] (in(Ay) | in(Ayb)) & F[65,70] in(Azb)
initial: X0
final: X0
obstacles: [Obj]
# Not given by the paper (it names the pool, the KTH Marinarium, but not its size). x and y: a box that holds
# every region with 1 m to spare. z (up, from the target's centre) is the pool's depth, an ASSUMPTION: water
# 3 m deep with the target at mid-depth, and the BlueROV2 Heavy (≈ 0.25 m tall, Blue Robotics) kept 0.25 m
# from the surface and the floor: z ∈ [−1.25, 1.25]. The view Ā_z (z = 0.75 ± 0.25) fits with 0.25 m to spare.
workspace: {x: [0, 6.5], y: [-2, 2], z: [-1.25, 1.25]}
platforms: {space: cubesat, underwater: bluerov2_heavy}
planner:
  # Lexicographic: max ρ, then max α at that ρ, then min fuel — the order that c1 ≫ α, c1 ≫ c2 of eq. 14 asks
  # for. The weighted form of eq. 14 reaches the same ρ (π/16) but HiGHS needs ~4 minutes to prove it optimal
  # here, against ~15 s staged (docs/planner.md).
  mode: lexicographic
  # The BlueROV2's body-frame limits (Ū_F = 21 N) against the paper's world-frame D̄_uw = 10 N leave nothing at
  # some of this plan's attitudes once α > 1.21 (exact tightening under rotation; docs/mapping.md), so the
  # uncapped α* ≈ 1.76 cannot be matched underwater. Cap α at what the BlueROV can reject at every attitude
  # while holding its restoring wrench (its net weight and the CB-above-CG torque),
  # so that both robots face the same α (the paper reports 1.61 with an axis-aligned tightening).
  alpha_cap: underwater
  c1: 1.0e4
  c2: 0.1
  input_weights: [1, 1, 1, 10, 10, 10]
  # the fuel term alone does not bound the rotation (a constant-rate turn costs torque only to start and stop):
  # add Σ_k Δt ‖θ̇_k‖₁ [rad] to it, which bounds ∫‖ω‖dt (docs/planner.md). 3, not 1: with weight 1 the fuel
  # branch-and-bound's incumbent (after HiGHS's feasibility tolerance became 1e-9) turned 10.4 rad against a
  # 6.8 rad geodesic and failed the rotation check; with 3 it turns 5.08 rad and is certified
  rotation_weight: 3.0
  # the fuel stage (after ρ* and α* are proven): with α at its cap the α stage is a mere feasibility problem,
  # and its choices of which face of the target to pass (and when) are arbitrary. Keeping them (fuel_node_limit
  # 0) gave a plan that dived to z = −1.66 m and climbed to +1.77 m between the views, 8.2 rad of rotation and
  # the fastest heave of the plan, all needless. The branch-and-bound over the choices, stopped at a node
  # limit (the same plan on every machine, unlike a time limit), finds a plan that stays within z ∈ [−0.45, 0.70],
  # turns 5.1 rad and needs a fifth of the fuel (docs/planner.md); it costs minutes of planning
  fuel_node_limit: 2000
  fuel_time_limit: 900   # only a safety net: the node limit ends the stage
  # ρ* and α* must be proven (12 s on an idle machine; a time limit that cuts the α stage short gives a smaller,
  # machine-dependent α): a generous safety net for loaded machines
  time_limit: 900
  rate_limit: pi/8
  input_set: envelope
  envelope_shape: cube
# The underwater NMPC's weights (the paper tunes Q, R, P separately for mpc_sp and mpc_uw, §VII-A): the input
# weights R 20× (forces) and 40× (torques) below the defaults, Q and P as they are. Underwater the EKF's
# space-equivalent disturbance estimate lags the current's drag, which changes with the robot's velocity and
# attitude (up to ±4 N within seconds at S = 0.5); the position error is then ≈ (estimate error)/K_p, and with
# the defaults (K_p ≈ √(Q_p/R_F) = 14 N/m on the 16.8 kg CubeSat model) it reached 0.22–0.25 m > ρ. With these
# weights K_p ≈ 63 N/m: δ 0.245 → 0.101 at S = 0.5 on this mission's plan (docs/validation.md). The space run
# keeps the defaults (its disturbance is 0.64 N).
controllers:
  underwater:
    R: [0.05, 0.05, 0.05, 0.5, 0.5, 0.5]
