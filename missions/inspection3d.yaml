# 3-D inspection of a passive target (paper eq. 17, Table I): a CubeSat in a 700 km orbit (Basilisk), and the
# BlueROV2 Heavy underwater.
#   φ_sp = ⋀_{k∈{x,y,z}} F[t_k, t̄_k](η ∈ A_k ∨ η ∈ Ā_k) ∧ G[0,90](η ∉ Obj),  η(0), η(90) ∈ X0.
# The obstacle term G[0,90] ¬in(Obj) is generated from `obstacles`; `spaceval spec check` prints the full
# specification, which is eq. 17 with the initial and final conditions.
# Choices recorded here (the paper's Table I is ambiguous):
#  - regions constrain (x, y, z, pitch, yaw) with full widths [0.5, 0.5, 0.5, π/8, π/8] (parameters.md §3;
#    Table I lists four widths for five dimensions);
#  - the camera is the body +x axis and every view region points it at the target at (4, 0, 0):
#    Ā_y at y = +0.75 looks along -y, so its yaw is -π/2 (Table I prints +π/2, which looks away);
#    Ā_z at z = +0.75 looks down: in our z-up FLU frame (DESIGN.md) nose-down is pitch = +π/2 (Table I prints
#    -π/2 in the authors' z-down convention). Only the one z view of Table I is used.
#  - yaw is compared on the circle (wrap_angles), so Ā_x's yaw π also accepts -π.
name: inspection3d
description: Observe the target's x, y and z axes, each from one of two sides within its time window, never
  entering the target's box, and return to X0.
dimensions: [x, y, z, roll, pitch, yaw]
horizon: 90          # t_f [s] (paper)
dt: 1.5              # knot spacing [s], as in the planar mission (61 knots)
regions:
  Ax:  {dims: [x, y, z, pitch, yaw], center: [3, 0, 0, 0, 0],        widths: [0.5, 0.5, 0.5, pi/8, pi/8], color: tab:red}
  Axb: {dims: [x, y, z, pitch, yaw], center: [5, 0, 0, 0, pi],       widths: [0.5, 0.5, 0.5, pi/8, pi/8], color: tab:red}
  Ay:  {dims: [x, y, z, pitch, yaw], center: [4, -0.75, 0, 0, pi/2], widths: [0.5, 0.5, 0.5, pi/8, pi/8], color: tab:blue}
  Ayb: {dims: [x, y, z, pitch, yaw], center: [4, 0.75, 0, 0, -pi/2], widths: [0.5, 0.5, 0.5, pi/8, pi/8], color: tab:blue}
  Azb: {dims: [x, y, z, pitch, yaw], center: [4, 0, 0.75, pi/2, 0],  widths: [0.5, 0.5, 0.5, pi/8, pi/8], color: tab:purple}
  # the target: a 0.5 m cube at (4, 0, 0) (authors' code)
  Obj: {dims: [x, y, z], center: [4, 0, 0], widths: [0.5, 0.5, 0.5], color: dimgray}
  # start and end region: centre (2, 0, 0) (authors' code), same widths as the view regions
  X0:  {dims: [x, y, z, pitch, yaw], center: [2, 0, 0, 0, 0],        widths: [0.5, 0.5, 0.5, pi/8, pi/8], color: tab:green}
formula: F[20,25] (in(Ax) | in(Axb)) & F[40,45] (in(Ay) | in(Ayb)) & F[65,70] in(Azb)
initial: X0
final: X0
obstacles: [Obj]
# not given by the paper: a box that holds every region with 1 m to spare
workspace: {x: [0, 6.5], y: [-2, 2], z: [-2, 2]}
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
  rate_limit: pi/8
  input_set: envelope
  envelope_shape: cube
