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
# # 03 — The stiffness scale: does a foot meet soft ground like a linear spring?
#
# **Hypothesis 3** (thesis 5.4; design matrix 8.1, row 3): *the contact between a foot and a
# non-rigid surface can be modelled as a linear spring.* Then a footfall's stiffness K is the
# slope of the GRF against the foot's displacement into the terrain during landing (5.3.6,
# 5.4.3, eq. 8), and dividing a per-leg reference stiffness t_k by K gives a score
# rho = min(t_k / K, 1) in [0, 1]: 0 for rigid ground, 1 for ground as soft as the reference
# mattress (eq. 9).
#
# **Set-up**, in four parts:
#
# 1. one mattress footfall taken apart and regressed, like the thesis' Fig 22;
# 2. the per-leg stiffness scale t_k of Table 5: `tercap calibrate` walks the reference mattress
#    until 225 footfalls are measured after the first gait cycle (5.4.4);
# 3. which of the acceptance checks (5.4.2: Check 1 incomplete, Check 2 duration, Check 3 rigid,
#    Check 4 discontinuity, then the regression's RSE and MSE gates) rejected footfalls;
# 4. the scores of every footfall of a lawnmower walk over the mixed terrain (5.4.5, Figs 24-25).
#
# Parts 2 and 4 are long physics runs; the short mode reads them from `notebooks/data/`
# (`calibration_metrics.json`, `mixed_terrain_footfalls.csv`; `notebooks/data/README.md` says how
# each was made).

# %%
import json

import matplotlib.pyplot as plt
import numpy as np

from tercap_drake.locomotion import paths
from tercap_drake.perception.stiffness import displacement, fit_stiffness, fit_window, resolve_stiffness_scale
from tercap_drake.robot import scenario as scn
from tercap_drake.run_config import RunConfig
from tercap_drake.runs import notebooks as nb
from tercap_drake.runs.calibration import THESIS_TABLE5, calibrate
from tercap_drake.runs.walking import run_walk

SHORT = nb.start()
config = RunConfig().validate()
ex = config.perception.extractor
t_k, t_k_source = resolve_stiffness_scale(ex)
print(f"the pipeline's stiffness scale t_k = {np.round(t_k).astype(int).tolist()} N/m (from {t_k_source})")
print(f"checks: rigid if the foot sinks less than {ex.rigid_extension * 1000:.0f} mm; fit gates RSE <= {ex.max_rse}, "
      f"MSE <= {ex.max_mse} (thesis 5.4.3)")

# %% [markdown]
# ## 1. One footfall on the mattress (Fig 22)
#
# A short straight walk on the mattress; we take a footfall from the middle of the walk whose
# sequence the EFSM closed the regular way (WAS -> TKO).

# %%
mattress = scn.load_scenario("mattress")
walk = run_walk(mattress, config, paths.make_path("straight", mattress, length=0.45 if SHORT else 0.6),
                path_name="straight")
by_id = {m.id: m for m in walk.measurements}
done = [s for s in walk.sequences if s.touchdown_observed and s.ended_by == "TKO" and by_id[s.id].accepted]
seq = done[len(done) // 2]
meas = by_id[seq.id]
print(f"{len(walk.sequences)} footfalls on the mattress, {len(done)} complete and accepted; "
      f"({walk.metrics['wall_time_s']:.0f} s wall)")
print(f"footfall {seq.id} (leg {seq.leg}): K = {meas.K:.0f} N/m, RSE = {meas.rse:.2f} N, MSE = {meas.mse:.2f} N^2, "
      f"rho = t_k / K = {t_k[seq.leg]:.0f} / {meas.K:.0f} = {meas.rho:.3f}")

# %%
dz = displacement(seq)
fz = np.asarray(seq.fz)
w = fit_window(seq, ex.peak_drop)
K, b, rse, mse = fit_stiffness(dz[w], fz[w])
assert abs(K - meas.K) < 1e-6 * abs(K), "the regression here is the extractor's"
t = np.asarray(seq.t) - seq.t[0]
fig, axes = plt.subplots(1, 3, figsize=(15, 4))
axes[0].plot(t, fz, "k")
axes[0].set_ylabel("normal GRF $F_z$ in B [N]")
axes[1].plot(t, 1000 * dz, "k")
axes[1].set_ylabel(r"displacement $\Delta z = R_z - z$ [mm] (eq. 8)")
for ax in axes[:2]:
    nb.shade_phases(ax, t, seq.phase)
    ax.axvspan(t[0], t[w.stop - 1], fill=False, hatch="//", edgecolor="tab:red", lw=0, label="fit window")
    ax.set_xlabel("time since touch-down [s]")
    ax.grid(alpha=0.3)
axes[0].legend(fontsize=8, loc="lower right")
axes[2].plot(1000 * dz, fz, ".", color="0.7", ms=3, label="whole sequence (LND + WAS)")
axes[2].plot(1000 * dz[w], fz[w], ".", color="tab:red", ms=4, label="touch-down to weight-acceptance peak")
xx = np.linspace(dz[w].min(), dz[w].max(), 10)
axes[2].plot(1000 * xx, K * xx + b, "b", label=f"F = {K:.0f} N/m x dz {b:+.1f} N")
axes[2].set_xlabel("displacement [mm]")
axes[2].set_ylabel("GRF [N]")
axes[2].grid(alpha=0.3)
axes[2].legend(fontsize=8)
fig.suptitle(f"Stiffness regression of one mattress footfall, leg {seq.leg} (the method of the thesis' Fig 22)")
nb.show(fig, "03_regression")

# %% [markdown]
# ## 2. The per-leg stiffness scale (Table 5)
#
# The calibration runs with `perception.extractor.scale_file: ""`, as `tercap calibrate` does:
# the regressed stiffness K does not depend on the scale, and a scale must not be built from
# scores that used it.

# %%
recorded = nb.data_dir() / "calibration_metrics.json"
if SHORT:
    cal = json.loads(nb.data_file(recorded.name).read_text())
    print(f"recorded calibration {recorded.name}")
else:
    cal_config = RunConfig().validate()
    cal_config.perception.extractor.scale_file = ""
    out = nb.runs_dir() / "calibrate"
    cal = calibrate(mattress, cal_config, 225, out_dir=out)
    print(f"calibration walk: {cal['sim_time_s']:.0f} s simulated, {cal['wall_time_s']:.0f} s wall; outputs in {out}")
    old = json.loads(recorded.read_text()) if recorded.is_file() else {}
    same = old.get("per_leg") == json.loads((out / "metrics.json").read_text())["per_leg"]
    print("  the same per-leg statistics as the recorded" if same else "  differs from the recorded",
          recorded.name)
sd_mean = [p["sd"] / p["mean"] for p in cal["per_leg"]]
print(f"\n{'leg':>3} {'mean':>7} {'SD':>6} {'SD/mean':>7} {'count':>5} | {'thesis mean':>11} {'SD':>5} {'SD/mean':>7} "
      f"{'count':>5}")
for p, r, tm, ts, tc in zip(cal["per_leg"], sd_mean, THESIS_TABLE5["mean"], THESIS_TABLE5["sd"], THESIS_TABLE5["count"]):
    print(f"{p['leg']:>3} {p['mean']:7.0f} {p['sd']:6.0f} {r:7.3f} {p['count']:5d} | {tm:11.0f} {ts:5.0f} "
          f"{ts / tm:7.3f} {tc:5d}")
print(f"accepted: {cal['acceptance_rate']:.1%} of {cal['footfalls']} footfalls (thesis: 77 % of 225); "
      f"rejected by {cal['rejected_by']}")
print("new t_k vs the pipeline's: " + ", ".join(f"{100 * (p['mean'] / tk - 1):+.1f} %" for p, tk in zip(cal["per_leg"], t_k)))

# %%
fig, axes = plt.subplots(1, 2, figsize=(13, 4.2))
legs = np.arange(6)
axes[0].errorbar(legs - 0.1, [p["mean"] for p in cal["per_leg"]], yerr=[p["sd"] for p in cal["per_leg"]], fmt="o",
                 capsize=4, label="simulation (mean +- SD)")
axes[0].errorbar(legs + 0.1, THESIS_TABLE5["mean"], yerr=THESIS_TABLE5["sd"], fmt="D", color="tab:orange", capsize=4,
                 label="thesis Table 5, real Daisy (mean +- SD)")
axes[0].set_xlabel("leg")
axes[0].set_ylabel("mattress stiffness t_k [N/m]")
axes[0].set_ylim(0, None)
axes[0].legend(fontsize=8, loc="lower right")
axes[0].set_title("Stiffness scale")
reasons = dict(cal["rejected_by"])
labels = ["accepted"] + sorted(reasons)
counts = [cal["footfalls"] - sum(reasons.values())] + [reasons[k] for k in sorted(reasons)]
bars = axes[1].bar(labels, counts, color=["tab:green"] + ["tab:red"] * len(reasons))
axes[1].bar_label(bars)
axes[1].set_ylabel("footfalls")
axes[1].set_title(f"Acceptance of the {cal['footfalls']} calibration footfalls")
for ax in axes:
    ax.grid(axis="y", alpha=0.3)
nb.show(fig, "03_stiffness_scale")

# %% [markdown]
# ## 3. Footfall scores over the mixed terrain (Figs 24-25)
#
# A lawnmower walk, lanes 0.5 m apart, over the mixed-terrain arena of mattress and planks.
# Each accepted footfall is drawn at its touch-down point, coloured by its score; the
# ground truth under the foot centre says whether it should read rigid.

# %%
mixed = scn.load_scenario("mixed_terrain")
rows = nb.lawnmower_walk("mixed_terrain")
from tercap_drake.runs.plots import footfall_map  # noqa: E402  (draws the Fig 25 style map)
nb.show_png(footfall_map(nb.figure_dir() / "03_footfalls_mixed.png", mixed, rows,
                         title="Footfall stiffness scores over the mixed terrain (thesis Fig 25)"))
c = nb.classification(rows)
plank, mat = c["rho_by_material"].get("plank", np.array([])), c["rho_by_material"]["mattress"]
print(f"{c['footfalls']} footfalls, {c['accepted']} accepted ({c['accepted'] / c['footfalls']:.1%}); rigid vs "
      f"deformable right for {c['accuracy']:.1%} of them, {c['accuracy_interior']:.1%} of the "
      f"{c['accepted'] - c['border']} whose foot lies on one material only")
print(f"rho on planks: mean {plank.mean():.3f} ({np.mean(plank == 0):.0%} exactly 0); "
      f"on mattress: mean {mat.mean():.3f} ({np.mean(mat == 1):.0%} exactly 1)")

# %% [markdown]
# ## Conclusion

# %%
fit_ok = [m for m in walk.measurements if m.accepted and not m.rigid]
rse_med = float(np.median([m.rse for m in fit_ok]))
thesis_ratio = [sd / mean for sd, mean in zip(THESIS_TABLE5["sd"], THESIS_TABLE5["mean"])]
nb.markdown(f"""
**Hypothesis 3 holds for the simulated mattress, over the loading range.** From touch-down to the
weight-acceptance peak a straight line fits the GRF against the displacement closely: the
footfall above has an RSE of {meas.rse:.1f} N, and the median over the {len(fit_ok)} deformable
footfalls of that walk is {rse_med:.1f} N, against the thesis' gate of {ex.max_rse:.0f} N.

The calibration kept {cal['acceptance_rate']:.0%} of {cal['footfalls']} footfalls (thesis: 77 %),
and each leg's stiffness varies less than on the real robot: SD/mean {min(sd_mean):.2f} to
{max(sd_mean):.2f}, against {min(thesis_ratio):.2f} to {max(thesis_ratio):.2f} in Table 5. The
simulated legs read {min(p['mean'] for p in cal['per_leg']):.0f} to
{max(p['mean'] for p in cal['per_leg']):.0f} N/m, stiffer than the real robot's
{min(THESIS_TABLE5['mean']):.0f} to {max(THESIS_TABLE5['mean']):.0f} N/m: the walking foot hands
the load over within about 0.15 s, and the terrain's damping and the body's dynamics then add to
the mattress' spring (docs/simulation.md). The per-leg scale absorbs that offset; that is its
job.

Over the mixed terrain, {np.mean(plank == 0):.0%} of the accepted footfalls on planks score exactly
0 (Check 3: the foot barely sinks), the mattress scores {mat.mean():.2f} on average, and rigid and
deformable are told apart for {c['accuracy']:.1%} of the accepted footfalls
({c['accuracy_interior']:.1%} away from material borders). As in Fig 25, the in-between scores
sit where a foot straddles a plank's edge.
""")

# %%
print(f"notebook run time: {nb.elapsed():.0f} s")
