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
# # 04 — The GP stiffness map
#
# **Hypothesis 4** (thesis 6.2-6.3; design matrix 8.1, row 4): *a Gaussian process (GP) fitted to
# the footfalls' stiffness scores gives a usable terrain stiffness map, together with how
# uncertain it is.*
#
# **Set-up.** The thesis' two mapping experiments (6.3): a lawnmower walk over the mixed terrain
# of mattress and planks (experiment 1, Figs 27-28), and one over the majority-mattress arena,
# where steel plates lie hidden under the mattress (experiment 2, Figs 29-30). Both walks have
# lanes 0.5 m apart. The map is the pipeline's exact, incremental GP (eqs. 10-11): a Matern kernel
# plus white noise, one GP per leg with the legs combined, a 0.05 m grid (the foot's diameter),
# and a prior of rho = 1 (the majority terrain) where nothing was measured. It takes the accepted
# footfalls in time order, as the online mapper does.
#
# The map is scored against the scenario's ground truth, over the walked area (cells within
# 0.3 m of a footfall, inside the arena). A cell is called stiff when its mean is below 0.5.
# *IoU* is the overlap of the stiff cells with the truth's stiff cells (intersection over union);
# a hidden plate is *found* when a stiff blob touches it; a *false-positive blob* is a stiff blob
# over no stiff truth.
#
# Full mode walks both lawnmowers with physics (a few minutes each); the short mode maps the
# footfalls recorded from the same walks (`notebooks/data/*_footfalls.csv`).

# %%
import matplotlib.pyplot as plt
import numpy as np

from tercap_drake.mapping.gp_map import GpMapConfig
from tercap_drake.mapping.map_scoring import lawnmower_observations
from tercap_drake.robot import scenario as scn
from tercap_drake.runs import notebooks as nb
from tercap_drake.runs.plots import words

SHORT = nb.start()
gp = GpMapConfig()
grid = scn.map_grid(scn.load_scenario("majority_mattress"))
print(f"GP: Matern nu = {gp.nu}, length scale {gp.length_scale} m, white noise {gp.noise}, prior mean {gp.prior_mean}, "
      f"{'one GP per leg, combined by ' + gp.combine if gp.per_leg else 'one GP'}")
print(f"grid: {len(grid.x)} x {len(grid.y)} cells of {grid.x[1] - grid.x[0]:.2f} m (the arena and a margin of floor)")

# %%
walks = {}
for name in ("mixed_terrain", "majority_mattress"):
    sc = scn.load_scenario(name)
    rows = nb.lawnmower_walk(name)
    obs = nb.observations(rows)
    gmap = nb.build_map(sc, obs)
    s = nb.score(sc, gmap, obs)
    walks[name] = {"sc": sc, "rows": rows, "obs": obs, "gmap": gmap, "smap": gmap.snapshot(), "score": s}
    print(f"{name}: {len(rows)} footfalls, {len(obs)} in the map; IoU of the stiff cells {s['iou_stiff']:.3f}, "
          f"RMSE {s['rmse']:.3f}; "
          + (f"hidden plates found {sum(o['found'] for o in s['objects'])} of {len(s['objects'])}; "
             if s['objects'] else "no hidden plates in this arena; ")
          + f"false-positive blobs {s['false_positive_blobs']}")

# %% [markdown]
# ## Ground truth | predicted mean | predicted std (Figs 28 and 30)
#
# Dots are the accepted footfalls, coloured by their score like the map. Yellow is soft
# (rho = 1), dark blue stiff (rho = 0). The dashed rectangles in the truth panels are the buried
# plates.

# %%
from matplotlib.patches import Rectangle  # noqa: E402

fig, axes = plt.subplots(2, 3, figsize=(16, 10.4), layout="constrained")
for row, (name, w) in zip(axes, walks.items()):
    images = nb.draw_map_row(row, w["smap"], scn.ground_truth(w["sc"]).rho, w["rows"], label=words(name))
    for b in w["sc"].buried:
        row[0].add_patch(Rectangle((b.center[0] - b.size[0] / 2, b.center[1] - b.size[1] / 2), b.size[0], b.size[1],
                                   fill=False, edgecolor="red", ls="--", lw=1.2))
    s = w["score"]
    row[1].set_title(f"{words(name)}: predicted mean (IoU {s['iou_stiff']:.2f})", fontsize=10)
fig.colorbar(images[1], ax=axes[:, :2], shrink=0.6, label="rho (0 stiff, 1 soft)")
fig.colorbar(images[2], ax=axes[:, 2], shrink=0.6, label="std [score units]")
fig.suptitle("GP stiffness maps after the 0.5 m lawnmower walks (thesis 6.3)")
nb.show(fig, "04_gp_map")

# %% [markdown]
# ## The map is scikit-learn's GP
#
# The incremental map must give exactly what a GP fitted afresh would. For each leg's GP on the
# majority-mattress footfalls we fit scikit-learn's `GaussianProcessRegressor` with the same
# kernel and no hyperparameter optimisation, and compare the two on every grid cell.

# %%
from sklearn.gaussian_process import GaussianProcessRegressor  # noqa: E402

from tercap_drake.mapping.gp_map import sklearn_kernel  # noqa: E402

w = walks["majority_mattress"]
points = scn.map_grid(w["sc"]).points()  # cell centres, in the order of the map's (ny, nx) layers
worst = 0.0
for leg in range(6):
    mine = [o for o in w["obs"] if o.leg == leg]
    X = np.array([[o.x, o.y] for o in mine])
    y = np.array([o.rho for o in mine])
    gpr = GaussianProcessRegressor(sklearn_kernel(gp), optimizer=None).fit(X, y - gp.prior_mean)
    mu, sd = gpr.predict(points, return_std=True)
    field = w["gmap"].fields[leg]  # the leg's own GP, before the legs are combined and clipped
    d_mean = np.max(np.abs(field.mean_grid().ravel() - (mu + gp.prior_mean)))
    d_std = np.max(np.abs(field.std_grid(include_noise=True).ravel() - sd))
    worst = max(worst, d_mean, d_std)
    print(f"leg {leg}: {len(mine)} footfalls; largest difference to scikit-learn: mean {d_mean:.1e}, std {d_std:.1e}")

# %% [markdown]
# ## What limits the IoU: perception, then coverage
#
# Two comparisons, each changing one thing at a time.
#
# 1. *Perception.* The same footfalls, labelled instead from the ground truth under the foot
#    centre (perfect perception: rho = 0 on stiff truth, 1 elsewhere). The gain is what the
#    misread footfalls cost.
# 2. *Coverage.* Synthetic lawnmower footfalls (`map_scoring.lawnmower_observations`: a tripod's
#    three feet every 0.15 m of body travel, the gait's longest step, labelled from the truth
#    plus N(0, 0.1) noise; no physics). Lanes range from 0.5 m apart, as walked, down to 0.15 m.
#    This is done for the per-leg map (the thesis' choice and the default) and for one GP over
#    all legs (`mapping.per_leg: false`).

# %%
LANES = (0.5, 0.35, 0.25, 0.2, 0.15)
coverage = {}
for name, w in walks.items():
    sc = w["sc"]
    perfect = nb.observations(w["rows"], rho=lambda r: 0.0 if r["truth_rigid"] is True else 1.0)
    c = coverage[name] = {"measured": nb.iou_of(sc, w["obs"]), "perfect": nb.iou_of(sc, perfect),
                          "measured_one_gp": nb.iou_of(sc, w["obs"], per_leg=False)}
    for per_leg in (True, False):
        c[per_leg] = [nb.iou_of(sc, lawnmower_observations(sc, lane=lane, step=0.15), per_leg) for lane in LANES]
    acc = [r for r in w["rows"] if r["accepted"]]
    misread = [r for r in acc if (r["rho"] < 0.5) != (r["truth_rigid"] is True)]
    c["misread"], c["misread_border"] = len(misread), sum(r["truth_border"] is True for r in misread)
    print(f"{name}: {len(misread)} of {len(acc)} accepted footfalls misread, {c['misread_border']} of them on a "
          f"material border")
    print(f"  the walk's footfalls, IoU (recall): measured scores {c['measured'][0]:.3f} "
          f"({c['measured'][1]:.2f}), one GP {c['measured_one_gp'][0]:.3f}, perfect labels {c['perfect'][0]:.3f} "
          f"({c['perfect'][1]:.2f})")
    for i, lane in enumerate(LANES):
        print(f"  synthetic, lanes {lane:.2f} m: per-leg map {c[True][i][0]:.3f} ({c[True][i][1]:.2f}), "
              f"one GP {c[False][i][0]:.3f} ({c[False][i][1]:.2f})")

fig, axes = plt.subplots(1, 2, figsize=(11, 3.8), sharey=True)
for ax, (name, c) in zip(axes, coverage.items()):
    ax.plot(LANES, [v[0] for v in c[True]], "o-", label="synthetic, per-leg map")
    ax.plot(LANES, [v[0] for v in c[False]], "s--", label="synthetic, one GP")
    ax.plot([0.5], [c["measured"][0]], "k*", ms=12, label="physics walk, measured scores")
    ax.plot([0.5], [c["perfect"][0]], "kx", ms=10, label="physics walk, perfect labels")
    ax.axhline(0.8, color="r", lw=0.8, ls=":", label="target IoU 0.8")
    ax.invert_xaxis()
    ax.set_xlabel("lane spacing [m]")
    ax.set_title(f"{words(name).capitalize()} arena")
    ax.grid(alpha=0.3)
axes[0].set_ylabel("IoU of the stiff cells (walked area)")
axes[1].legend(fontsize=8, loc="lower right")
nb.show(fig, "04_iou_vs_coverage")

# %% [markdown]
# ## Conclusion

# %%
mx, mm = coverage["mixed_terrain"], coverage["majority_mattress"]
sm = walks["majority_mattress"]["score"]
gain = [c["perfect"][0] - c["measured"][0] for c in coverage.values()]
gain_txt = (f"{gain[0]:+.2f} on both walks" if round(min(gain), 2) == round(max(gain), 2)
            else f"{min(gain):+.2f} to {max(gain):+.2f}")
at_05 = [c[True][0][0] for c in coverage.values()] + [c[False][0][0] for c in coverage.values()]
lead = [c[False][i][0] - c[True][i][0] for c in coverage.values() for i in range(len(LANES))]
reach = {name: next((lane for lane, v in zip(LANES, c[False]) if v[0] >= 0.8), None) for name, c in coverage.items()}
reach_txt = "; ".join(f"on {name} from lanes {lane} m apart" if lane else f"on {name} not even at {LANES[-1]} m"
                      for name, lane in reach.items())
recalls = [v[1] for c in coverage.values() for k in (True, False) for v in c[k]] + [c["measured"][1] for c in coverage.values()]
nb.markdown(f"""
**Hypothesis 4 holds within the walked area.** Both maps reproduce the arenas' layout: planks and
the hidden plates come out as stiff (low-score) regions, the mattress as 1. The uncertainty is
low along the walked lanes and returns to the prior away from them, which are the thesis'
observations for Figs 28 and 30. On the majority mattress
{sum(o['found'] for o in sm['objects'])} of {len(sm['objects'])} hidden plates are found, with
{sm['false_positive_blobs']} false-positive blobs. The incremental map equals scikit-learn's GP to
{worst:.0e}.

The IoU of the stiff cells is {mx['measured'][0]:.2f} on the mixed terrain and
{mm['measured'][0]:.2f} on the majority mattress, below the target of 0.8. The comparisons above
say why. Perfect perception on the same footfalls gains only {gain_txt}:
{sum(c['misread'] for c in coverage.values())} accepted footfalls of the two walks are misread, and
{sum(c['misread_border'] for c in coverage.values())} of them are feet on a border between
materials, read right for the foot but placed at its centre. Coverage
decides the rest. With lanes 0.5 m apart, as walked, even the synthetic footfalls give
{min(at_05):.2f} to {max(at_05):.2f}, and the IoU climbs as the lanes close up. One GP over all legs
reaches 0.8 ({reach_txt}); its IoU minus the per-leg map's is {min(lead):+.2f} to {max(lead):+.2f}. The
per-leg map remains the default, because the thesis' legs perceive differently (notebook 01).
Every hidden plate is found in every case (recall {min(recalls):.2f}; the mixed terrain hides
none). docs/simulation.md reports a physics walk with 0.2 m lanes over the mixed terrain, where
more feet land on plank edges and the gain is smaller than the synthetic one.
""")

# %%
print(f"notebook run time: {nb.elapsed():.0f} s")
