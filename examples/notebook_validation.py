# %% [markdown]
# # Validating the planar mission from a notebook
#
# The stages of `spaceval validate`, one cell each, on values: specification → plan → map → fly → judge, then
# the same underwater run with one change — the water current turned to flow along y — and both runs plotted
# inline. Cells are delimited with `# %%` (VS Code, Jupytext, Spyder open this file as a notebook; `python
# examples/notebook_validation.py` runs it as a script). `tests/test_examples.py` executes it.

# %%
import dataclasses
from pathlib import Path

import matplotlib.pyplot as plt

from spaceval import (
    certify,
    draw_plan,
    fly,
    judge,
    load_mission,
    map_plan,
    plan,
    plot_run,
    robustness,
    underwater_scenario,
)
from spaceval.report.figures import draw_regions
from spaceval.spec import to_text

HERE = Path(__file__).resolve().parent if "__file__" in globals() else Path.cwd()
mission = load_mission(HERE.parent / "missions" / "planar.yaml")
print(to_text(mission.spec))

# %% [markdown]
# ## Plan (eq. 13–14)
# Lexicographic (the default): the largest spatial robustness ρ*, then the largest disturbance-robustness
# degree α* at ρ*, then the least fuel. `certify` re-checks the plan independently of the MILP.

# %%
res = plan(mission)
cert = certify(res, mission)
print(f"α* = {res.alpha:.3f}, ρ* = {res.rho:.3f}, certified: {cert.certified}")
rho_check = float(robustness(mission.planning_spec(), res.signal(), mission.regions)[0])
print(f"ρ of the knots, recomputed by the STL semantics: {rho_check:.6f}")
draw_plan(res, mission)

# %% [markdown]
# ## Map for the BlueROV2 (eq. 15)
# The smallest underwater knot spacing whose inputs fit U_uw ⊖ α*·K·D_uw along the plan.

# %%
mapping = map_plan(mission, res)
ms = mapping.summary()
print(f"t_f {ms['t_f_space']:g} s in space → {ms['t_f_underwater']:.1f} s underwater "
      f"(speed-up {ms['speedup']:.2f}×), certified: {ms['certified']}")

# %% [markdown]
# ## Fly and judge
# A scenario is a frozen value: platforms, plant configuration (current at 0.5·α*·D_uw along x, tether,
# mismatch, sensor noise), controller and estimator settings, rates, pre-roll, seed.

# %%
sc = underwater_scenario(mission, mapping, res.alpha, disturbance_scale=0.5, seed=0)
log = fly(sc)
verdict = judge(sc, log)
print(f"{verdict.verdict}: δ = {verdict.delta:.3f}, ρ executed = {verdict.robustness:.3f}, "
      f"peak |d̂|/(α*·D̄) = {max(verdict.disturbance.peak_ratio.values()):.2f}")

# %% [markdown]
# ## The same run with the current along y
# One change with `dataclasses.replace`: the same mean current speed, turned by 90°.

# %%
current = sc.plant.current
current_y = dataclasses.replace(current, velocity_w=(0.0, current.velocity_w[0], 0.0))
sc_y = dataclasses.replace(sc, plant=dataclasses.replace(sc.plant, current=current_y))
log_y = fly(sc_y)
verdict_y = judge(sc_y, log_y)
print(f"{verdict_y.verdict}: δ = {verdict_y.delta:.3f}, ρ executed = {verdict_y.robustness:.3f}, "
      f"peak |d̂|/(α*·D̄) = {max(verdict_y.disturbance.peak_ratio.values()):.2f}"
      + (f" ({verdict_y.reason})" if verdict_y.reason else ""))

# %% [markdown]
# ## Plotted inline
# Both tracks over the regions, and the disturbance the underwater-model EKF estimated (pandas frames of the
# logs); then the paper's five panels of the y-current run.

# %%
fig, (ax_xy, ax_d) = plt.subplots(1, 2, figsize=(13, 4))
draw_regions(ax_xy, mission, "x", "y")
for name, lg in (("current along x", log), ("current along y", log_y)):
    p = lg.to_pandas("plant")
    ax_xy.plot(p["x_true.x"], p["x_true.y"], label=name)
    d = lg.to_pandas("estimate/underwater")
    ax_d.plot(d.index, d["d_hat.Fx"], label=f"F̂x, {name}")
    ax_d.plot(d.index, d["d_hat.Fy"], "--", label=f"F̂y, {name}")
ax_xy.plot(res.pose()[:, 0], res.pose()[:, 1], "k:", label="plan")
ax_xy.set_aspect("equal")
ax_xy.legend(fontsize=8)
ax_d.axhline(res.alpha * sc.platform.D_bar[0], color="0.5", ls=":")
ax_d.axhline(-res.alpha * sc.platform.D_bar[0], color="0.5", ls=":")
ax_d.set_xlabel("t [s]")
ax_d.set_ylabel("estimated force disturbance [N, world]")
ax_d.legend(fontsize=7)
fig.tight_layout()

# %%
plot_run(sc_y, log_y, verdict_y)
