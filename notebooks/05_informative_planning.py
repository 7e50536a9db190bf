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
# # 05 — Informative planning: does minimising the covariance trace explore?
#
# **Hypothesis 5** (thesis 7.3; design matrix 8.1, row 5): *a planner that minimises the trace of
# the map's covariance, under a distance budget, leads the robot into the regions it knows
# least.*
#
# The thesis' planner (7.2-7.3, Fig 31) runs CMA-ES over local paths between a start and a point
# h ahead on a global path P_g. Each candidate's predicted footholds enter the GP as if they
# read the majority terrain, and the candidate is scored by the trace of the resulting covariance
# (eq. 12) times a penalty for exceeding the local budget B. The thesis uses B = 1.5 m, h = 0.8 m,
# p = 10 candidates per iteration and n = 100 iterations.
#
# **Set-up**, in three parts:
#
# 1. one replan on a map built from the first third of the majority-mattress lawnmower walk
#    (the recorded footfalls of notebook 04): the candidates CMA-ES tries and the path it picks
#    (Fig 32);
# 2. the closed loop with physics (Fig 33): `tercap explore` on the majority-mattress arena with
#    the default settings (printed below). The map, the planner and the gait run in one diagram,
#    and the planner works off the control loop, its paths handed over after a simulated
#    latency. Short mode: the recorded run in `notebooks/data/`;
# 3. the planners compared on random arenas with the fast measurement model (footfalls drawn
#    from the ground truth with the physics runs' noise, no physics): how many buried plates
#    the map has found against the distance walked. The comparison covers the thesis' objective
#    (`cmaes`), an adaptive variant that weights each cell by how undecided its stiff/soft call
#    is (`adaptive`), and the thesis' predetermined lawnmower (`lawnmower`).

# %%
import json

import matplotlib.pyplot as plt
import numpy as np

from tercap_drake.locomotion.gait import GaitConfig
from tercap_drake.mapping.map_io import read_map_npz
from tercap_drake.planning.planner import KinematicGait, LocalPlanner, PlannerConfig, WalkState
from tercap_drake.robot import scenario as scn
from tercap_drake.run_config import RunConfig
from tercap_drake.runs import notebooks as nb
from tercap_drake.runs.exploration import score_words
from tercap_drake.runs.plots import PLANNER_WORDS, planner_words, words

SHORT = nb.start()
pc = PlannerConfig()
print(f"CMA-ES: B = {pc.budget} m, h = {pc.horizon} m, p = {pc.population}, n = {pc.iterations}, "
      f"{pc.nodes} free nodes per local path")

# %% [markdown]
# ## 1. One replan (Fig 32)

# %%
sc = scn.load_scenario("majority_mattress")
rows = nb.read_footfall_rows(nb.data_file("majority_mattress_footfalls.csv"))
obs = nb.observations(rows)
part = obs[: len(obs) // 3]          # the first third of the lawnmower walk
smap = nb.build_map(sc, part).snapshot()
local = LocalPlanner(pc, KinematicGait(GaitConfig()), sc.arena.size, RunConfig().validate().mapping)
last = part[-1]
start = WalkState((last.x, last.y + 0.3, 0.0))
end = np.array([start.pose[0] + pc.horizon, start.pose[1] + 0.3, 0.0])
history = []
plan = local.plan(smap, start, end, seed=1, history=history)
first = history[0][2]
print(f"map of {smap.n_obs} footfalls; replan: {plan.evaluations} evaluations in {plan.iterations} iterations")
print(f"objective (trace x penalties): first iteration median {np.median(first):.1f}, best {first.min():.1f}; "
      f"chosen path {plan.objective:.1f} (trace {plan.trace:.1f})")

# %%
fig, axes = plt.subplots(1, 2, figsize=(13, 5.5), layout="constrained")
ext = nb.map_extent(smap)
gen20 = min(history, key=lambda h: abs(h[0] - 20))
for ax, (title, paths_) in zip(axes, ((f"candidates at iteration {gen20[0]}", gen20[1]),
                                     (f"chosen after iteration {history[-1][0]}", [plan.nodes]))):
    im = ax.imshow(np.asarray(smap.std), origin="lower", extent=ext, cmap="viridis", vmin=0, vmax=1)
    ax.scatter([o.x for o in part], [o.y for o in part], s=9, c="w", edgecolors="k", linewidths=0.4,
               label="footfalls in the map")  # (a dark rim: visible on the legend's white too)
    for nodes in paths_:
        ax.plot(nodes[:, 0], nodes[:, 1], "-o", color="magenta", ms=3, lw=1.2, alpha=0.8)
    ax.plot(*start.pose[:2], "ws", ms=8, mec="k", label="local start")
    ax.plot(*end[:2], "w^", ms=8, mec="k", label="local end (h along P_g)")
    ax.set_xlim(start.pose[0] - 1.5, start.pose[0] + 2.3)
    ax.set_ylim(start.pose[1] - 1.6, start.pose[1] + 1.6)
    ax.set_title(title)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
fig.colorbar(im, ax=axes, fraction=0.03, label="map std (score units)")
fig.legend(*axes[0].get_legend_handles_labels(), fontsize=9, loc="outside lower center", ncols=3)  # (off the maps)
fig.suptitle("CMA-ES local paths over the map's uncertainty (thesis Fig 32)")
nb.show(fig, "05_cmaes_candidates")

# %% [markdown]
# ## 2. Closed-loop exploration with physics (Fig 33)

# %%
from tercap_drake.runs.exploration import with_budget  # noqa: E402

explore_config = with_budget(RunConfig().validate(), sc)   # the default budget: a share of the lawnmower
ep = explore_config.planner
print(f"exploration: planner {ep.kind}, distance budget {ep.planner.distance_budget:.1f} m, seed {ep.planner.seed}, "
      f"worker {ep.worker}, latency {ep.latency_s} s of simulated time")
if not SHORT:   # full mode: run it, and make it the recorded run that short mode shows
    from tercap_drake.runs.exploration import run_explore
    out = nb.runs_dir() / "explore"
    res = run_explore(sc, explore_config, out_dir=out)
    print(f"explored in {res.metrics['sim_time_s']:.0f} s simulated, {res.metrics['wall_time_s']:.0f} s wall; "
          f"outputs in {out}; recorded as {', '.join(p.name for p in nb.record_exploration(out))}")
rec = nb.EXPLORE_RECORD
ex = json.loads(nb.data_file(rec["metrics.json"]).read_text())
ex_map = read_map_npz(nb.data_file(rec["map.npz"]))
ex_rows = nb.read_footfall_rows(nb.data_file(rec["footfalls.csv"]))
ex_path = nb.read_path(nb.data_file(nb.EXPLORE_PATH))
if SHORT:
    print(f"recorded exploration: {', '.join(rec.values())}, {nb.EXPLORE_PATH}")
keys = ("planner", "seed", "distance_walked_m", "paths_planned", "footfalls", "accepted", "recall",
        "false_positive_blobs", "iou_stiff", "rmse", "efsm_complete_fraction", "classification_accuracy")
for k in keys:
    print(f"  {k:24s} {ex[k]:.3f}" if isinstance(ex[k], float) else f"  {k:24s} {ex[k]}")

fig, axes = plt.subplots(1, 3, figsize=(16, 5), layout="constrained")
images = nb.draw_map_row(axes, ex_map, scn.ground_truth(sc).rho, ex_rows, path_xy=ex_path[:, 1:])
axes[0].plot([], [], color="#c0004e", lw=1.0, label="walked path")
axes[0].scatter([], [], c="0.5", s=8, edgecolors="k", linewidths=0.3, label="accepted footfall (colour: its rho)")
fig.legend(*axes[0].get_legend_handles_labels(), fontsize=9, loc="outside lower center", ncols=2)
for o in ex["objects"]:
    axes[1].annotate("found" if o["found"] else "missed", o["center"], color="w" if o["found"] else "r",
                     ha="center", va="center", fontsize=9, weight="bold")
fig.colorbar(images[1], ax=axes[:2], shrink=0.8, label="rho (0 stiff, 1 soft)")
fig.colorbar(images[2], ax=axes[2], shrink=0.8, label="std [score units]")
fig.suptitle(f"Exploration of the {words(sc.name)} arena by {planner_words(ex['planner'])} "
             f"({ex['distance_walked_m']:.1f} m walked): {score_words(ex)}, false-positive blobs {ex['false_positive_blobs']}")
nb.show(fig, "05_explore_map")

# %% [markdown]
# ## 3. Planners compared on random arenas (measurement model)
#
# Random majority-mattress arenas (`robot.random_arena`: 1-3 planks and 2-4 plates hidden under
# the mattress). Every planner walks the same distance on an arena, a share of the full
# lawnmower's length, and the map is scored over the whole arena as it goes.

# %%
from tercap_drake.planning.measurement_model import MeasurementModelConfig, full_lawnmower_length, run_measurement_model  # noqa: E402,E501
from tercap_drake.robot.random_arena import random_scenario  # noqa: E402

print("noise model:", MeasurementModelConfig())
N_ARENAS = 2 if SHORT else 20
FRACTION = 0.15 if SHORT else 0.5   # budget: this share of the full lawnmower's length
CHECKPOINTS = 5
PLANNERS = ("cmaes", "adaptive", "lawnmower")
runs = {p: [] for p in PLANNERS}
for a in range(N_ARENAS):
    arena = random_scenario(a)
    budget = FRACTION * full_lawnmower_length(arena)
    for p in PLANNERS:
        r = run_measurement_model(arena, p, seed=1 + a, budget_m=budget, checkpoints=CHECKPOINTS)
        runs[p].append(r["rows"])
final = {p: {"recall": np.array([rs[-1]["recall"] for rs in runs[p]]),
             "rmse": np.array([rs[-1]["rmse"] for rs in runs[p]])} for p in PLANNERS}
print(f"{N_ARENAS} arenas, budget {FRACTION:.0%} of the lawnmower; at the end of the budget:")
for p in PLANNERS:
    f = final[p]
    print(f"  {p:10s} recall median {np.median(f['recall']):.2f}, mean {f['recall'].mean():.2f}; "
          f"map RMSE median {np.median(f['rmse']):.3f}")
wins = {p: int(np.sum(final[p]["recall"] > final["lawnmower"]["recall"])) for p in ("cmaes", "adaptive")}
losses = {p: int(np.sum(final[p]["recall"] < final["lawnmower"]["recall"])) for p in ("cmaes", "adaptive")}
print("against the lawnmower, arenas with higher / lower final recall:",
      {p: f"{wins[p]} / {losses[p]}" for p in wins})

fig, ax = plt.subplots(figsize=(7.5, 4.6))
x = (np.arange(CHECKPOINTS) + 1) / CHECKPOINTS
for p in PLANNERS:
    R = np.array([[row["recall"] for row in rs] for rs in runs[p]])
    ax.plot(x, np.median(R, axis=0), "-o", label=PLANNER_WORDS.get(p, words(p)))
    ax.fill_between(x, np.percentile(R, 25, axis=0), np.percentile(R, 75, axis=0), alpha=0.15)
ax.set_xlabel(f"distance walked / budget (budget = {FRACTION:.0%} of the full lawnmower)")
ax.set_ylabel("recall of the buried plates (median, IQR)")
ax.set_ylim(-0.02, 1.02)
ax.grid(alpha=0.3)
ax.set_title(f"Planners on {N_ARENAS} random arenas (measurement model)")
ax.legend()
nb.show(fig, "05_informative_planning")

# %% [markdown]
# ## Conclusion

# %%
med = {p: float(np.median(final[p]["recall"])) for p in PLANNERS}
mean = {p: float(final[p]["recall"].mean()) for p in PLANNERS}
found = sum(o["found"] for o in ex["objects"])
ahead = [p for p in ("cmaes", "adaptive") if mean[p] > mean["lawnmower"] and med[p] >= med["lawnmower"]]
verdict = ("**Hypothesis 5 holds.**" if ahead and ex["recall"] == 1.0 else
           "**Hypothesis 5 is only partly borne out here** (see the numbers below).")
sweep = (f"the covariance-trace planners find more of the buried plates than the lawnmower" if len(ahead) == 2 else
         f"{' and '.join(f'`{p}`' for p in ahead) or 'neither planner'} finds more of the buried plates than the "
         f"lawnmower")
nb.markdown(f"""
{verdict} In one replan the optimiser spreads its candidates over what the budget can reach,
then settles on a path through the part of the map with the fewest measurements: the objective
falls from a median of {np.median(first):.0f} in the first iteration to {plan.objective:.0f} for
the chosen path (left and right panels, as in the thesis' Fig 32).

In the closed loop with physics the robot walked {ex['distance_walked_m']:.1f} m from its start
corner into the unmeasured arena and found {found} of the {len(ex['objects'])} hidden plates
(recall {ex['recall']:.2f}), with {ex['false_positive_blobs']} false-positive blobs and an IoU of
{ex['iou_stiff']:.2f} over the walked area; the EFSM closed {ex['efsm_complete_fraction']:.0%} of
the stances by WAS -> TKO. This is the outcome of the thesis' Fig 33, reached here through the
whole perception chain rather than from the ground truth.

For the same distance ({FRACTION:.0%} of a full lawnmower, {N_ARENAS} random arenas), {sweep}:
median recall {med['cmaes']:.2f} (`cmaes`) and {med['adaptive']:.2f} (`adaptive`) against
{med['lawnmower']:.2f} for the lawnmower (means {mean['cmaes']:.2f} / {mean['adaptive']:.2f} /
{mean['lawnmower']:.2f}). The thesis' objective never looks at the measured values, only at the
variances, so for a given seed it plans the same path on every arena: it explores, which is
what Hypothesis 5 claims, without homing in on what it found. The adaptive variant also weighs
where the map is still undecided between stiff and soft. On this many arenas the difference
between the two lies within the spread between arenas; `tercap sweep` runs the larger study
(docs/commands/sweep.md).
""")

# %%
print(f"notebook run time: {nb.elapsed():.0f} s")
