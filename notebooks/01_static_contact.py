# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#       format_version: '1.3'
#       jupytext_version: 1.19.8
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 01 — Static contact: do the legs on the ground carry the whole robot?
#
# **Hypothesis 1** (thesis 5.3.3; row 1 of the research design matrix, 8.1): *the ground
# reaction forces (GRFs) of the legs that touch the ground add up to the robot's weight.*
#
# If the joint torques give trustworthy foot forces, the stance legs of a robot standing still
# must share its weight between them, whatever the stance. The thesis tested this on the real
# Daisy in three postures and found sums of 143 N, 231 N and 203 N against a weight of 206 N
# (Tables 1-3), which led it to compare GRFs only within a leg, never across legs.
#
# **Set-up.** The simulated Daisy (21 kg, the thesis' weighing) stands on the ground with all six
# feet down, then lifts tripod 0 (legs 0, 3, 4), then tripod 1 (legs 1, 2, 5). A posture sequence
# drives the joints in place of the gait. After each move it settles, and then each leg's vertical
# GRF in the body frame B is averaged over a short window, from two sources:
#
# * the **end-effector state observer** (thesis 5.2, eq. 2): F = -(J^T)^-1 tau from the joint
#   torques alone, after removing the torques that hold up and accelerate the leg's own links.
#   This is all the real robot can measure;
# * Drake's **contact results**: the physics engine's own foot forces, i.e. the truth.
#
# The experiment runs on the rigid floor (`flat_floor`, as in the thesis' lab) and on the soft
# reference mattress (`mattress`). Both are short, so the short mode runs them too.

# %%
import dataclasses

import matplotlib.pyplot as plt
import numpy as np

from tercap_drake.robot import daisy
from tercap_drake.robot import scenario as scn
from tercap_drake.run_config import RunConfig
from tercap_drake.runs import notebooks as nb
from tercap_drake.runs.plots import words
from tercap_drake.runs.static_contact import THESIS_TABLES, StaticContactConfig, format_table, run_static_contact

SHORT = nb.start()
cfg = StaticContactConfig()
print("posture sequence:", {k: v for k, v in dataclasses.asdict(cfg).items()})
print(f"robot mass {daisy.ROBOT_MASS} kg, weight {daisy.ROBOT_MASS * daisy.GRAVITY:.2f} N")

# %%
results = {}
for name in ("flat_floor", "mattress"):
    res = run_static_contact(scn.load_scenario(name), RunConfig().validate(), cfg)
    results[name] = res.metrics
    print(format_table(res.metrics))
    print(f"({res.metrics['sim_time_s']:.1f} s simulated in {res.metrics['wall_time_s']:.1f} s wall)\n")

# %% [markdown]
# ## Each leg's GRF: observer, physics and the real robot (Tables 1-3)
#
# One panel per posture on the floor. Grey bars are the thesis' measurements on the real Daisy.

# %%
POSTURES = {"all_legs": "All legs down", "tripod0_raised": "Tripod 0 raised", "tripod1_raised": "Tripod 1 raised"}
fig, axes = plt.subplots(1, 3, figsize=(15, 4.4), sharey=True, layout="constrained")
m = results["flat_floor"]
legs = np.arange(daisy.NUM_LEGS)
for ax, case in zip(axes, m["cases"]):
    ax.bar(legs - 0.27, case["grf_observer_z"], 0.27, label="observer (joint torques, eq. 2)")
    ax.bar(legs, case["grf_contact_z"], 0.27, label="Drake contact results (truth)")
    ax.bar(legs + 0.27, THESIS_TABLES[case["name"]], 0.27, label="thesis, real Daisy", color="0.6")
    ax.axhline(0, color="k", lw=0.5)
    ax.set_title(f"{POSTURES.get(case['name'], words(case['name']))}: stance legs {', '.join(map(str, case['stance_legs']))}")
    ax.set_xlabel("leg")
    ax.set_xticks(legs)
    ax.grid(axis="y", alpha=0.3)
axes[0].set_ylabel("vertical GRF in B [N]")
axes[0].legend(fontsize=8, loc="upper left")
fig.suptitle("Static contact on the flat floor (thesis Tables 1-3)")
nb.show(fig, "01_static_contact")

# %% [markdown]
# ## The sums against the weight

# %%
weight = m["weight_n"]
thesis_sum = {}
for case in m["cases"]:
    thesis_sum[case["name"]] = sum(THESIS_TABLES[case["name"]][leg] for leg in case["stance_legs"])
print(f"robot weight: {weight:.2f} N")
print(f"{'case':16s} {'scenario':11s} {'observer sum':>13s} {'vs weight':>9s} {'max |obs - contact|':>20s} "
      f"{'thesis sum':>11s} {'thesis vs 206 N':>15s}")
for name, r in results.items():
    for c in r["cases"]:
        ts = thesis_sum[c["name"]]
        print(f"{c['name']:16s} {name:11s} {c['sum_observer_z']:11.2f} N {c['sum_error_pct']:+8.2f}% "
              f"{c['max_leg_error_n']:18.2f} N {ts:9.2f} N {100 * (ts - 206.01) / 206.01:+14.1f}%")
all_cases = [c for r in results.values() for c in r["cases"]]
worst_sum = max(abs(c["sum_error_pct"]) for c in all_cases)
worst_leg = max(c["max_leg_error_n"] for c in all_cases)
raised = [c["grf_observer_z"][leg] for c in all_cases for leg in range(daisy.NUM_LEGS) if leg not in c["stance_legs"]]
thesis_raised = [THESIS_TABLES[c["name"]][leg] for c in m["cases"] for leg in range(daisy.NUM_LEGS)
                 if leg not in c["stance_legs"]]
thesis_dev = [100 * (s - 206.01) / 206.01 for s in thesis_sum.values()]
print(f"\nlargest deviation of a stance sum from the weight: {worst_sum:.2f} %")
print(f"largest difference of one leg's observer GRF from the physics: {worst_leg:.2f} N")
print(f"raised legs read {min(raised):+.2f} .. {max(raised):+.2f} N (thesis: {min(thesis_raised):+.2f} .. "
      f"{max(thesis_raised):+.2f} N)")

# %% [markdown]
# ## Conclusion

# %%
nb.markdown(f"""
In simulation **Hypothesis 1 holds** in all three postures, on the floor and on the mattress: the
stance legs' GRFs add up to the weight within {worst_sum:.2f} %, and every leg's observer force is
within {worst_leg:.2f} N of the physics engine's. The real robot's sums were off by
{min(thesis_dev):+.0f} % to {max(thesis_dev):+.0f} %, and its raised legs read
{min(thesis_raised):.1f} to {max(thesis_raised):.1f} N where the simulated observer reads
{min(raised):+.2f} to {max(raised):+.2f} N.

The difference is what the simulation leaves out, not a contradiction. The thesis explains its
sums by the series-elastic actuators, whose torque readings depend on how much load the joint
carries. Its raised legs read about minus one leg's weight because eq. 2 as written does not
remove the torque that holds the leg's own links up; this observer removes it (and the leg's
inertia). The thesis' conclusion, to compare forces within a leg and not across legs, is the
pipeline's design anyway: one stiffness scale per leg (notebook 03) and one GP per leg
(notebook 04). The simulated robot would allow cross-leg comparison, the real one would not.
""")

# %%
print(f"notebook run time: {nb.elapsed():.0f} s")
