"""Writes the five experiment notebooks (``python notebooks/build_notebooks.py``).

The notebooks are generated from this file so their code can be reviewed and diffed as Python;
run them (Jupyter, or ``python notebooks/run_notebooks.py``) to fill in their outputs. Every
notebook has a short mode (``TERCAP_NOTEBOOK_SHORT=1``, set by the tests) that reuses recorded
data in ``notebooks/data/`` where the full mode reruns the physics.
"""

import pathlib

import nbformat
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

HERE = pathlib.Path(__file__).resolve().parent

SETUP = '''import json, os, pathlib, sys
import numpy as np
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
from IPython.display import Image, display

# Short mode (set by the tests): a few minutes, reusing recorded runs from notebooks/data/.
SHORT = os.environ.get("TERCAP_NOTEBOOK_SHORT", "") == "1"
FIG_DIR = pathlib.Path(os.environ.get("TERCAP_FIGURE_DIR", "figures"))
FIG_DIR.mkdir(parents=True, exist_ok=True)
DATA = pathlib.Path("data")
RUNS = pathlib.Path(os.environ.get("TERCAP_NOTEBOOK_RUNS", "runs"))
sys.path.insert(0, str(pathlib.Path.cwd().parent))

def show(fig, name):
    """Save a figure beside the notebook's outputs and display it."""
    path = FIG_DIR / f"{name}.png"
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    display(Image(filename=str(path)))
    return path

print("short mode" if SHORT else "full mode")'''


def nb(cells):
    out = new_notebook()
    out.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    out.cells = [new_markdown_cell(c[3:]) if c.startswith("md:") else new_code_cell(c) for c in cells]
    return out


# --------------------------------------------------------------------------- 01 static contact

NB01 = [
    """md:# 01 — Static contact: do the stance legs carry the robot's weight?

**Hypothesis 1** (thesis 5.3.3, research design matrix 8.1): *the sum of the ground reaction
forces of the legs that touch the ground equals the robot's weight.*

**Set-up.** The simulated Daisy (21 kg, as weighed in the thesis) stands still on the floor with
all six legs down, then with tripod 0 (legs 0, 3, 4) raised, then with tripod 1 (legs 1, 2, 5)
raised. In each case the vertical GRF of every leg is averaged over 0.5 s from two sources:

* the **end-effector state observer** — joint torques only, F = -(J^T)^-1 (tau + tau_g) (eq. 2,
  with the leg's own weight tau_g removed), which is what the real robot can measure;
* Drake's **ContactResults** — the physics engine's own contact forces, i.e. the truth.

In the thesis the robot stood on the lab floor; here `flat_floor`, and (full mode) the mattress.""",
    SETUP,
    """from tercap_drake import scenario as scn
from tercap_drake.robot.sim_robot import SimConfig
from tercap_drake.runs.static_contact import THESIS_TABLES, format_table, run_static_contact

scenarios = ["flat_floor"] if SHORT else ["flat_floor", "mattress"]
results = {}
for name in scenarios:
    m = run_static_contact(scn.load_scenario(name), SimConfig())
    m.pop("_sim")
    results[name] = m
    print(format_table(m), "\\n")""",
    """md:## GRF per leg: observer, physics and the thesis' robot (Tables 1-3)""",
    """fig, axes = plt.subplots(1, 3, figsize=(15, 4.2), sharey=True)
m = results["flat_floor"]
legs = np.arange(6)
for ax, case in zip(axes, m["cases"]):
    ax.bar(legs - 0.27, case["grf_observer_z"], 0.27, label="observer (joint torques)")
    ax.bar(legs, case["grf_contact_z"], 0.27, label="Drake ContactResults")
    ax.bar(legs + 0.27, THESIS_TABLES[case["name"]], 0.27, label="thesis (real Daisy)", color="0.6")
    ax.axhline(0, color="k", lw=0.5)
    ax.set_title(f"{case['name']}: stance legs {case['stance_legs']}")
    ax.set_xlabel("leg")
    ax.set_xticks(legs)
axes[0].set_ylabel("vertical GRF in B [N]")
axes[0].legend(fontsize=8)
show(fig, "01_static_contact")""",
    """md:## Result against the thesis""",
    """weight = m["weight_n"]
thesis_sums = {"all_legs": 143.28, "tripod0_raised": 231.38, "tripod1_raised": 202.72}
print(f"robot weight: {weight:.2f} N")
print(f"{'case':16s} {'scenario':11s} {'observer sum':>13s} {'vs weight':>9s} {'max |obs-contact|':>18s} {'thesis sum':>10s}")
for name, r in results.items():
    for c in r["cases"]:
        print(f"{c['name']:16s} {name:11s} {c['sum_observer_z']:11.2f} N {c['sum_error_pct']:+8.2f}% "
              f"{c['max_leg_error_n']:16.2f} N {thesis_sums[c['name']]:8.2f} N")
worst = max(abs(c["sum_error_pct"]) for r in results.values() for c in r["cases"])
print(f"\\nlargest deviation of a stance sum from the weight: {worst:.2f}% (thesis: -30% to +12%)")""",
    """md:**Conclusion.** In simulation Hypothesis 1 holds in every case: the stance legs' GRFs sum to
the weight within a fraction of a percent, and each leg's observer force matches the physics
within a few tenths of a newton. The thesis' robot summed to 143 N, 231 N and 203 N against its
206 N weight, and its raised legs read -7 to -10 N. The differences come from what the simulation
does not have: series-elastic actuators whose torque readings depend on the load (the thesis'
own explanation), and an observer that did not remove each leg's weight (the negative readings
of the raised legs are roughly a leg's weight). The thesis concluded that GRFs should be compared
within a leg, not across legs; the pipeline follows that (per-leg stiffness scale, per-leg GPs),
even though the simulated robot would allow more.""",
]

# --------------------------------------------------------------------------- 02 dynamic contact

NB02 = [
    """md:# 02 — Dynamic contact: force profiles on floor and foam

**Hypothesis 2** (thesis 5.3.4): *the force profiles a foot measures while walking differ
between terrains of different stiffness.*

**Set-up.** The simulated Daisy walks straight with the tripod gait (T = 1.5 s, weight shift
0.75 s) on `flat_floor` and on `foam`. At 250 Hz we record, for the front-right leg (leg 1 in
HEBI's order), the observer's normal GRF, the foot's height in the map frame and the EFSM phase
(LND, WAS, TKO, SWG; thesis 5.3.5-5.3.7), like the thesis' Figs 5-7 and 17.""",
    SETUP,
    """from diagrams.simulation import SimulationDiagram
from tercap_drake.locomotion import paths
from tercap_drake.robot import scenario as scn
from tercap_drake.run_config import RunConfig

LEG = 1  # front right
def record_walk(name, length):
    sc = scn.load_scenario(name)
    sim = SimulationDiagram(sc, RunConfig().validate(), perception=True)
    sim.add_gait()
    sim.add_fixed_path(paths.make_path("straight", sc, length=length))
    sim.build()
    sim.simulator.Initialize()
    rows = []
    T = 0.5 + (length / 0.15 + 3) * 1.5
    for t in np.arange(0.004, T, 0.004):
        sim.simulator.AdvanceTo(t)
        F = sim.eval(sim.observer, "F_B").reshape(6, 3)
        p = sim.eval(sim.observer, "p_MF").reshape(6, 3)
        rows.append([t, F[LEG, 2], p[LEG, 2], sim.eval(sim.efsm, "phase")[LEG], sim.eval(sim.contact, "contact")[LEG]])
    return np.array(rows)

length = 0.3 if SHORT else 1.2
traces = {name: record_walk(name, length) for name in ("flat_floor", "foam")}
for name, A in traces.items():
    print(f"{name}: {len(A)} samples over {A[-1, 0]:.1f} s")""",
    """md:## GRF and foot height over time, with the EFSM's phases""",
    """PHASE_COLORS = {0: ("LND", "tab:orange"), 1: ("WAS", "tab:green"), 2: ("TKO", "tab:purple"), 3: ("SWG", "0.9")}
def shade(ax, A):
    ph = A[:, 3].astype(int)
    starts = np.flatnonzero(np.diff(np.r_[-1, ph]))
    for i, s in enumerate(starts):
        e = starts[i + 1] if i + 1 < len(starts) else len(ph) - 1
        ax.axvspan(A[s, 0], A[e, 0], color=PHASE_COLORS[ph[s]][1], alpha=0.25, lw=0)

fig, axes = plt.subplots(2, 2, figsize=(15, 7), sharex=True)
for col, (name, A) in enumerate(traces.items()):
    for row, (k, label) in enumerate(((1, "normal GRF F_z in B [N]"), (2, "foot height z in M [m]"))):
        ax = axes[row, col]
        shade(ax, A)
        ax.plot(A[:, 0], A[:, k], "k", lw=1)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0, col].set_title(f"{name}: leg {LEG} (front right)")
    axes[1, col].set_xlabel("time [s]")
from matplotlib.patches import Patch
axes[0, 0].legend(handles=[Patch(color=c, alpha=0.4, label=n) for n, c in PHASE_COLORS.values()], fontsize=8, loc="upper right")
show(fig, "02_dynamic_contact")""",
    """md:## One stance decomposed (thesis Fig 7): landing, weight acceptance, take-off""",
    """def stance_stats(A):
    ph = A[:, 3].astype(int)
    lnd = np.flatnonzero(ph == 0)
    if not len(lnd):
        return None
    # the last complete stance: from its LND start to the next SWG
    starts = [i for i in range(1, len(ph)) if ph[i] == 0 and ph[i - 1] == 3]
    s = starts[-2] if len(starts) > 1 else starts[-1]
    e = s + np.argmax(ph[s:] == 3)
    seg = A[s:e]
    return {"duration_s": seg[-1, 0] - seg[0, 0], "peak_N": seg[:, 1].max(),
            "sinkage_mm": 1000 * (seg[0, 2] - seg[:, 2].min()),
            **{PHASE_COLORS[k][0] + "_s": 0.004 * np.sum(seg[:, 3] == k) for k in (0, 1, 2)}}

for name, A in traces.items():
    st = stance_stats(A)
    print(name, {k: round(float(v), 3) for k, v in st.items()})""",
    """md:**Conclusion.** The periodic shape of the force profile is the same on both terrains — the
same weight has to be carried — which is what the thesis saw in Figs 5 and 6. What differs is
how the foot gets there: on the floor the load goes on with the foot barely moving (sinkage
well under a millimetre), on foam the foot sinks centimetres while the load builds up. That is
invisible in the force trace alone and only shows in force *against* displacement, which is why
the thesis (and this pipeline) decompose the stance into LND / WAS / TKO and regress force on
displacement during landing (notebook 03). The simulated robot adds a weight shift after each
swing (all feet down), so LND lasts long enough for a clean regression; the thesis' robot landed
and took off with little double support, and its transitions were erratic (bouncing on the
floor), which the simulation does not reproduce.""",
]

# --------------------------------------------------------------------------- 03 stiffness scale

NB03 = [
    """md:# 03 — The stiffness scale: is foot-terrain contact a linear spring?

**Hypothesis 3** (thesis 5.4): *the contact between the foot and a non-rigid surface can be
modelled as a linear spring*, so a footfall's stiffness is the slope of GRF against the foot's
displacement into the terrain, and a per-leg scale turns it into a score rho in [0, 1] (eq. 9).

**Set-up.** (1) One footfall on the mattress, regressed like the thesis' Fig 22. (2) The
stiffness scale of Table 5, from `tercap calibrate` on the mattress (225 footfalls; the short
mode reads the committed calibration in `notebooks/data/`). (3) Which checks reject footfalls.
(4) Footfall scores over the mixed terrain of Figs 24-25 (lawnmower walk; recorded in
`notebooks/data/` for the short mode).""",
    SETUP,
    """from tercap_drake import paths, scenario as scn
from tercap_drake.run_config import RunConfig
from tercap_drake.perception.stiffness import displacement, extract, fit_stiffness, fit_window, resolve_stiffness_scale
from tercap_drake.runs.walking import run_walk

cfg = RunConfig().validate()
sc = scn.load_scenario("mattress")
m = run_walk(sc, cfg, paths.make_path("straight", sc, length=0.6), path_name="straight", progress=False)
seqs = [s for s in m["_log"].sequences if s.touchdown_observed and s.ended_by == "TKO"]
seq = seqs[len(seqs) // 2]
meas = extract(seq, cfg.perception.extractor, t_k=resolve_stiffness_scale(cfg.perception.extractor)[0])
print(f"footfall of leg {seq.leg}: K = {meas.K:.0f} N/m, RSE = {meas.rse:.2f}, MSE = {meas.mse:.2f}, rho = {meas.rho:.3f}")""",
    """dz = displacement(seq)
w = fit_window(seq, cfg.perception.extractor.peak_drop)
K, b, rse, mse = fit_stiffness(dz[w], np.asarray(seq.fz)[w])
fig, axes = plt.subplots(1, 3, figsize=(15, 4))
t = np.asarray(seq.t) - seq.t[0]
axes[0].plot(t, seq.fz, "k"); axes[0].set_ylabel("GRF F_z [N]")
axes[1].plot(t, 1000 * dz, "k"); axes[1].set_ylabel("displacement dz = R_z - z [mm]")
for ax in axes[:2]:
    ax.axvspan(t[0], t[w.stop - 1], color="tab:orange", alpha=0.2, label="fit window (touch-down to weight-acceptance peak)")
    ax.set_xlabel("time since touch-down [s]")
axes[0].legend(fontsize=8)
axes[2].plot(1000 * dz, seq.fz, ".", color="0.7", ms=3, label="whole sequence")
axes[2].plot(1000 * dz[w], np.asarray(seq.fz)[w], ".", ms=3, label="fit window")
xx = np.linspace(dz[w].min(), dz[w].max(), 10)
axes[2].plot(1000 * xx, K * xx + b, "r", label=f"F = {K:.0f} N/m x dz + {b:.1f}")
axes[2].set_xlabel("displacement [mm]"); axes[2].set_ylabel("GRF [N]"); axes[2].legend(fontsize=8)
fig.suptitle(f"Stiffness regression of one mattress footfall (leg {seq.leg}); thesis Fig 22 found 1833 N/m on foam")
show(fig, "03_regression")""",
    """md:## Table 5: the per-leg stiffness scale""",
    """from tercap_drake.runs.calibration import THESIS_TABLE5
if SHORT:
    cal = json.loads((DATA / "calibration_metrics.json").read_text())
else:
    from tercap_drake.runs.calibration import calibrate
    cal_cfg = RunConfig().validate()
    cal_cfg.perception.extractor.scale_file = ""  # the raw regression: the scale must not feed itself
    cal = calibrate(scn.load_scenario("mattress"), cal_cfg, 225, out_dir=RUNS / "calibrate", progress=False)
    cal = {k: v for k, v in cal.items() if not k.startswith("_")}
print(f"{'leg':>3} {'mean':>7} {'SD':>6} {'SD/mean':>7} {'count':>5} | {'thesis mean':>11} {'thesis SD':>9} {'SD/mean':>7}")
for p, tm, ts in zip(cal["per_leg"], THESIS_TABLE5["mean"], THESIS_TABLE5["sd"]):
    print(f"{p['leg']:>3} {p['mean']:7.0f} {p['sd']:6.0f} {p['sd'] / p['mean']:7.3f} {p['count']:5d} | {tm:11.0f} {ts:9.0f} {ts / tm:7.3f}")
print(f"acceptance: {cal['acceptance_rate']:.0%} of {cal['footfalls']} footfalls (thesis: 77% of 225)")""",
    """fig, axes = plt.subplots(1, 2, figsize=(13, 4))
legs = np.arange(6)
axes[0].errorbar(legs - 0.1, [p["mean"] for p in cal["per_leg"]], yerr=[p["sd"] for p in cal["per_leg"]], fmt="o", capsize=4, label="simulation (mean +- SD)")
axes[0].errorbar(legs + 0.1, THESIS_TABLE5["mean"], yerr=THESIS_TABLE5["sd"], fmt="D", color="tab:orange", capsize=4, label="thesis Table 5 (real Daisy)")
axes[0].set_xlabel("leg"); axes[0].set_ylabel("mattress stiffness t_k [N/m]"); axes[0].legend(fontsize=8)
axes[0].set_title("Stiffness scale")
reasons = dict(cal["rejected_by"])
labels = ["accepted"] + sorted(reasons)
counts = [cal["footfalls"] - sum(reasons.values())] + [reasons[k] for k in sorted(reasons)]
axes[1].bar(labels, counts, color=["tab:green"] + ["tab:red"] * len(reasons))
axes[1].set_ylabel("footfalls"); axes[1].set_title("Acceptance by check (calibration walk)")
show(fig, "03_stiffness_scale")""",
    """md:## Footfall scores over the mixed terrain (thesis Fig 25)""",
    """from tercap_drake.runs.plots import footfall_map
from tercap_drake.runs.records import read_csv
mixed = scn.load_scenario("mixed_terrain")
run_dir = RUNS / "mixed_terrain_lawnmower"   # shared with notebook 04 (delete it to rerun)
if SHORT:
    rows = read_csv(DATA / "mixed_terrain_footfalls.csv")
else:
    if not (run_dir / "metrics.json").is_file():
        run_walk(mixed, RunConfig().validate(), paths.make_path("lawnmower", mixed, spacing=0.5),
                 path_name="lawnmower", out_dir=run_dir, progress=False)
    rows = read_csv(run_dir / "footfalls.csv")
def num(r, k):
    return float(r[k]) if r[k] not in ("", None) else float("nan")
rows = [{**r, "x": num(r, "x"), "y": num(r, "y"), "rho": num(r, "rho"), "accepted": r["accepted"] == "1"} for r in rows]
p = footfall_map(FIG_DIR / "03_footfalls_mixed.png", mixed, rows, title="Footfall stiffness scores over mixed terrain")
display(Image(filename=str(p)))
acc = [r for r in rows if r["accepted"]]
right = sum((r["rho"] < 0.5) == (r["truth_rigid"] in ("1", "True")) for r in acc)
on_plank = [r["rho"] for r in acc if r["truth_material"] == "plank"]
on_mattress = [r["rho"] for r in acc if r["truth_material"] == "mattress"]
print(f"{len(rows)} footfalls, {len(acc)} accepted; rigid-vs-deformable accuracy {right / len(acc):.3f}")
print(f"rho on planks: mean {np.mean(on_plank):.3f} ({np.mean(np.array(on_plank) == 0):.0%} exactly 0); "
      f"on mattress: mean {np.mean(on_mattress):.3f} ({np.mean(np.array(on_mattress) == 1):.0%} exactly 1)")""",
    """md:**Conclusion.** On the mattress a straight line fits force against displacement over the
landing well (RSE of a few newtons), so within the loading range the linear-spring model holds,
as the thesis concluded. The simulated robot's per-leg stiffnesses are more repeatable than the
real one's (SD/mean about 0.1 against 0.1-0.2) and more footfalls pass the checks (the thesis
kept 77%). Its absolute values are higher than Table 5: the walking foot loads the terrain
within about 0.15 s, and the terrain's damping adds to the spring (a static press gives the
thesis' 2.4 kN/m, see docs/simulation.md); the per-leg scale absorbs this, which is exactly its
purpose. Over mixed terrain, planks score 0 (Check 3, rigid), mattress 1, and footfalls that
straddle a plank edge get intermediate scores, as in Fig 25.""",
]

# --------------------------------------------------------------------------- 04 gp map

NB04 = [
    """md:# 04 — The GP stiffness map

**Hypothesis 4** (thesis 6.2-6.3): *a Gaussian process over the footfall scores, with uncertainty,
gives a usable terrain stiffness map.*

**Set-up.** The two thesis experiments: a lawnmower walk over the mixed terrain (Figs 27-28) and
over the majority-mattress arena with plates hidden under the mattress (Figs 29-30). The map is
the pipeline's exact incremental GP (Matern nu = 1.5, length scale 0.16 m, white noise 0.18,
0.05 m cells, one GP per leg combined; prior: the majority terrain, rho = 1), fed the accepted
footfalls in time order. Full mode reruns both walks with physics (about half an hour each);
the short mode maps the footfalls recorded from those runs.""",
    SETUP,
    """from tercap_drake import paths, scenario as scn
from tercap_drake.mapping.gp_map import GpMapConfig, Observation, StiffnessGpMap
from tercap_drake.mapping.map_scoring import score_map
from tercap_drake.mapping.map_io import plot_map_png
from tercap_drake.runs.records import read_csv
from tercap_drake.run_config import RunConfig
from tercap_drake.runs.walking import run_walk

def footfalls(name):
    if SHORT:
        return read_csv(DATA / f"{name}_footfalls.csv")
    run_dir = RUNS / f"{name}_lawnmower"   # notebook 03 may have walked it already (delete to rerun)
    if not (run_dir / "metrics.json").is_file():
        sc = scn.load_scenario(name)
        run_walk(sc, RunConfig().validate(), paths.make_path("lawnmower", sc, spacing=0.5), path_name="lawnmower",
                 out_dir=run_dir, progress=False)
    return read_csv(run_dir / "footfalls.csv")

def build_map(sc, rows, cfg=GpMapConfig()):
    gmap = StiffnessGpMap(cfg, scn.map_grid(sc))
    for r in rows:
        if r["accepted"] == "1" and r["rho"] != "":
            gmap.push(Observation(float(r["time"]), int(r["leg"]), float(r["x"]), float(r["y"]), float(r["rho"])))
    gmap.process()
    return gmap, gmap.snapshot()

maps = {}
for name in ("mixed_terrain", "majority_mattress"):
    sc = scn.load_scenario(name)
    rows = footfalls(name)
    gmap, smap = build_map(sc, rows)
    truth = scn.ground_truth(sc)
    acc = [r for r in rows if r["accepted"] == "1"]
    xy = np.array([[float(r["x"]), float(r["y"])] for r in acc])
    score = score_map(np.asarray(smap.mean), truth, footfall_xy=xy)
    maps[name] = (sc, rows, smap, truth, score)
    print(f"{name}: {len(rows)} footfalls, {smap.n_obs} in the map; IoU of stiff cells {score['iou_stiff']:.3f}, "
          f"RMSE {score['rmse']:.3f}, buried objects found {[o['found'] for o in score['objects']]}, "
          f"false-positive blobs {score['false_positive_blobs']}")""",
    """md:## Ground truth | predicted mean | predicted std (thesis Figs 28, 30)""",
    """for name, (sc, rows, smap, truth, score) in maps.items():
    ff = {k: np.array([float(r[k]) if r[k] != "" else np.nan for r in rows]) for k in ("x", "y", "rho", "accepted")}
    p = plot_map_png(FIG_DIR / f"04_{name}.png", smap, truth_rho=truth.rho, footfalls=ff,
                     title=f"{name}: IoU {score['iou_stiff']:.2f}, objects found "
                           f"{sum(o['found'] for o in score['objects'])}/{len(score['objects'])}")
    display(Image(filename=str(p)))
import shutil
shutil.copy(FIG_DIR / "04_majority_mattress.png", FIG_DIR / "04_gp_map.png")""",
    """md:## The map is exactly scikit-learn's GP (checked on these data)""",
    """from sklearn.gaussian_process import GaussianProcessRegressor
from tercap_drake.mapping.gp_map import sklearn_kernel
sc, rows, smap, truth, score = maps["majority_mattress"]
cfg = GpMapConfig()
gmap, _ = build_map(sc, rows)
grid = scn.map_grid(sc).points()
for leg in range(6):
    acc = [r for r in rows if r["accepted"] == "1" and r["rho"] != "" and int(r["leg"]) == leg]
    X = np.array([[float(r["x"]), float(r["y"])] for r in acc]); y = np.array([float(r["rho"]) for r in acc])
    gpr = GaussianProcessRegressor(sklearn_kernel(cfg), optimizer=None).fit(X, y - cfg.prior_mean)
    mu, sd = gpr.predict(grid, return_std=True)
    field = gmap.fields[leg]  # the leg's GP before the per-leg layer is clipped to [0, 1]
    print(f"leg {leg}: {len(acc)} footfalls; largest difference to scikit-learn: mean "
          f"{np.max(np.abs(field.mean_grid().ravel() - mu - cfg.prior_mean)):.1e}, std "
          f"{np.max(np.abs(field.std_grid(include_noise=True).ravel() - sd)):.1e}")""",
    """md:## What limits the IoU: coverage, then perception

Two controlled comparisons, each changing one thing. (1) The recorded footfalls with their
measured scores against the *same* footfalls labelled from the ground truth at the footfall
centre (perfect perception): the difference is what perception costs. (2) Synthetic lawnmower
footfalls (`map_scoring.lawnmower_observations`: tripod footfalls every 0.15 m of body travel,
the gait's largest step, labelled from the truth plus N(0, 0.1) noise; not physics) for lanes
0.5 m apart, as walked, down to 0.15 m: how far coverage limits the map, for the per-leg map
(the thesis' and the default) and for one GP over all legs (`per_leg: false`).""",
    """from tercap_drake.mapping.map_scoring import lawnmower_observations

def iou_of(sc, obs, per_leg=True):
    gmap = StiffnessGpMap(GpMapConfig(per_leg=per_leg), scn.map_grid(sc))
    for o in obs:
        gmap.push(o)
    gmap.process()
    xy = np.array([[o.x, o.y] for o in obs])
    s = score_map(np.asarray(gmap.snapshot().mean), scn.ground_truth(sc), footfall_xy=xy)
    return s["iou_stiff"], s["recall"]

LANES = (0.5, 0.35, 0.25, 0.2, 0.15)
coverage = {}
for name, (sc, rows, smap, truth, score) in maps.items():
    acc = [r for r in rows if r["accepted"] == "1" and r["rho"] != ""]
    measured = [Observation(float(r["time"]), int(r["leg"]), float(r["x"]), float(r["y"]), float(r["rho"])) for r in acc]
    perfect = [o._replace(rho=1.0 - float(r["truth_rigid"])) for o, r in zip(measured, acc)]
    c = coverage[name] = {"measured": iou_of(sc, measured), "perfect": iou_of(sc, perfect)}
    for per_leg in (True, False):
        c[per_leg] = [iou_of(sc, lawnmower_observations(sc, lane=w, step=0.15), per_leg) for w in LANES]
    print(f"{name}: recorded footfalls, IoU (recall) with measured scores {c['measured'][0]:.3f} ({c['measured'][1]:.2f}), "
          f"with perfect labels {c['perfect'][0]:.3f} ({c['perfect'][1]:.2f})")
    for i, w in enumerate(LANES):
        print(f"  synthetic, lanes {w:.2f} m: per-leg map {c[True][i][0]:.3f} ({c[True][i][1]:.2f}), "
              f"one GP {c[False][i][0]:.3f} ({c[False][i][1]:.2f})")

fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), sharey=True)
for ax, (name, c) in zip(axes, coverage.items()):
    ax.plot(LANES, [v[0] for v in c[True]], "o-", label="synthetic, per-leg map")
    ax.plot(LANES, [v[0] for v in c[False]], "s--", label="synthetic, one GP")
    ax.plot([0.5], [c["measured"][0]], "k*", ms=12, label="physics walk, measured")
    ax.plot([0.5], [c["perfect"][0]], "kx", ms=10, label="physics walk, perfect labels")
    ax.axhline(0.8, color="r", lw=0.8, ls=":", label="issue target 0.8")
    ax.invert_xaxis(); ax.set_xlabel("lane spacing [m]"); ax.set_title(name); ax.grid(alpha=0.3)
axes[0].set_ylabel("IoU of stiff cells (walked area)")
axes[1].legend(fontsize=8, loc="lower right")
show(fig, "04_iou_vs_coverage")""",
    """md:**Conclusion.** The GP map reproduces the layout of both arenas inside the walked area:
planks and the hidden plates appear as low-score (stiff) regions, mattress as 1, with the
uncertainty low along the walked lanes and back at the prior away from them — the thesis'
observations for Figs 28 and 30. The issue's target for this experiment is an IoU of at least
0.8 for the stiff cells inside the walked area and every plate a stiff blob; the numbers above
are the measured ones, and the IoU stays below it. The comparisons above say why. Perfect
perception on the same footfalls gains about 0.05: the misread footfalls are foot disks that
straddle a plank edge and are carried by the plank. Coverage decides the rest: with lanes
0.5 m apart, as walked, even perfect labels give 0.54-0.64, and the IoU climbs as the lanes
close up. One GP over all legs reaches 0.8 at lanes about 0.2 m apart (2.5 times the walking);
the per-leg map (the thesis' choice, since legs perceive differently; the default) trails it by
0.04-0.14 and reaches 0.8 only on the mixed terrain at 0.15 m. Every hidden plate is found
(recall, in brackets, 1.0; the mixed terrain hides none) in every case. A physics lawnmower with
0.2 m lanes over the mixed terrain gains less than the synthetic one: 0.616 (per-leg) and 0.749
(one GP) against 0.574 / 0.670 at 0.5 m (docs/simulation.md). More feet land on plank edges,
and their readings, right for the foot but placed at its centre, widen the blobs.""",
]

# --------------------------------------------------------------------------- 05 planning

NB05 = [
    """md:# 05 — Informative planning: does minimising the covariance trace explore?

**Hypothesis 5** (thesis 7.3): *a planner that minimises the trace of the map's covariance
(under a path budget) leads the robot to the regions it knows least.*

**Set-up.** (1) One CMA-ES replan (B = 1.5 m, h = 0.8 m, p = 10, n = 100) on a map built from
part of a lawnmower walk: candidate paths during the optimisation and the chosen one (Fig 32).
(2) The map after closed-loop exploration with physics (Fig 33; short mode: the recorded run).
(3) The planners compared on many random arenas with the fast measurement model: recall of
buried objects against distance walked, for the thesis' objective (`cmaes`), the adaptive
variant and the thesis' predetermined lawnmower.""",
    SETUP,
    """from tercap_drake import scenario as scn
from tercap_drake.locomotion.gait import GaitConfig
from tercap_drake.mapping.gp_map import GpMapConfig, Observation, StiffnessGpMap
from tercap_drake.planning.planner import KinematicGait, LocalPlanner, PlannerConfig, WalkState
from tercap_drake.runs.records import read_csv

sc = scn.load_scenario("majority_mattress")
rows = [r for r in read_csv(DATA / "majority_mattress_footfalls.csv") if r["accepted"] == "1" and r["rho"] != ""]
gmap = StiffnessGpMap(GpMapConfig(), scn.map_grid(sc))
for r in rows[: len(rows) // 3]:   # the first third of the lawnmower walk
    gmap.push(Observation(float(r["time"]), int(r["leg"]), float(r["x"]), float(r["y"]), float(r["rho"])))
gmap.process()
smap = gmap.snapshot()
pcfg = PlannerConfig()
local = LocalPlanner(pcfg, KinematicGait(GaitConfig()), sc.arena.size, GpMapConfig())
last = rows[len(rows) // 3]
start = WalkState((float(last["x"]), float(last["y"]) + 0.3, 0.0))
end = np.array([start.pose[0] + 0.8, start.pose[1] + 0.3, 0.0])
history = []
plan = local.plan(smap, start, end, seed=1, history=history)
print(f"replan: {plan.evaluations} evaluations in {plan.iterations} iterations; trace {plan.trace:.1f}")""",
    """fig, axes = plt.subplots(1, 2, figsize=(13, 5.5), layout="constrained")
ext = (smap.x[0] - 0.025, smap.x[-1] + 0.025, smap.y[0] - 0.025, smap.y[-1] + 0.025)
gen20 = min(history, key=lambda h: abs(h[0] - 20))
for ax, (title, paths_) in zip(axes, (("candidates at iteration %d" % gen20[0], gen20[1]), ("chosen after iteration %d" % history[-1][0], [plan.nodes]))):
    im = ax.imshow(np.asarray(smap.std), origin="lower", extent=ext, cmap="viridis", vmin=0, vmax=1)
    for nodes in paths_:
        ax.plot(nodes[:, 0], nodes[:, 1], "-o", color="magenta", ms=3, lw=1.2, alpha=0.8)
    ax.plot(*start.pose[:2], "ws", ms=8, label="local start"); ax.plot(*end[:2], "w^", ms=8, label="local end (on P_g)")
    ax.set_xlim(start.pose[0] - 1.5, start.pose[0] + 2.3); ax.set_ylim(start.pose[1] - 1.6, start.pose[1] + 1.6)
    ax.set_title(title); ax.set_xlabel("x [m]"); ax.set_ylabel("y [m]")
axes[0].legend(fontsize=8, loc="lower left")
fig.colorbar(im, ax=axes, fraction=0.03, label="map std (score units)")
fig.suptitle("CMA-ES local path over the map's uncertainty (thesis Fig 32)")
show(fig, "05_cmaes_candidates")""",
    """md:## Closed-loop exploration with physics (thesis Fig 33)""",
    """from tercap_drake.mapping.map_io import read_map_npz, plot_map_png
if SHORT:
    ex_metrics = json.loads((DATA / "explore_metrics.json").read_text())
    ex_map = read_map_npz(DATA / "explore_map.npz")
else:
    from tercap_drake.runs.exploration import run_explore
    from tercap_drake.run_config import RunConfig
    cfg = RunConfig().validate()
    cfg.planner.kind = "adaptive"
    cfg.planner.planner.distance_budget = 16.0
    res = run_explore(sc, cfg, out_dir=RUNS / "explore", progress=False)
    ex_map = res["_map"]
    ex_metrics = {k: v for k, v in res.items() if not k.startswith("_")}
truth = scn.ground_truth(sc)
p = plot_map_png(FIG_DIR / "05_explore_map.png", ex_map, truth_rho=truth.rho,
                 title=f"explore ({ex_metrics['planner']}, {ex_metrics['distance_walked_m']:.1f} m): recall {ex_metrics['recall']:.2f}")
display(Image(filename=str(p)))
print({k: ex_metrics[k] for k in ("planner", "distance_walked_m", "footfalls", "accepted", "recall", "false_positive_blobs", "iou_stiff")})""",
    """md:## Planners compared (measurement-model sweep)""",
    """from tercap_drake.planning.measurement_model import full_lawnmower_length, run_measurement_model
from tercap_drake.robot.random_arena import random_scenario
n_arenas = 2 if SHORT else 20
planners = ("cmaes", "adaptive", "lawnmower")
curves = {p: [] for p in planners}
for a in range(n_arenas):
    arena = random_scenario(a)
    budget = (0.15 if SHORT else 0.5) * full_lawnmower_length(arena)
    for p in planners:
        r = run_measurement_model(arena, p, seed=1 + a, budget_m=budget, checkpoints=5)
        curves[p].append([(row["distance_m"] / budget, row["recall"]) for row in r["rows"]])
fig, ax = plt.subplots(figsize=(7, 4.5))
for p, runs in curves.items():
    R = np.array([[rc for _, rc in run][:5] for run in runs])
    f = np.linspace(0.2, 1.0, R.shape[1])
    ax.plot(f, np.median(R, axis=0), "-o", label=p)
    ax.fill_between(f, np.percentile(R, 25, axis=0), np.percentile(R, 75, axis=0), alpha=0.15)
ax.set_xlabel("distance walked / budget (budget = %s of the full lawnmower)" % ("15%" if SHORT else "half"))
ax.set_ylabel("recall of buried objects (median, IQR)")
ax.set_title(f"Planners on {n_arenas} random arenas (measurement model)")
ax.legend()
show(fig, "05_informative_planning")
for p in planners:
    print(p, "final recall median", np.median([run[-1][1] for run in curves[p]]))""",
    """md:**Conclusion.** The optimiser spreads its candidates over the budget's reach and picks the
path that crosses the most uncertain part of the map (left panel vs right), the thesis' Fig 32
behaviour. Minimising the covariance trace finds buried objects sooner than the predetermined
lawnmower at the same distance: in the sweep above (20 arenas, one seed each; the printed
medians) and in the larger `tercap sweep --scenarios 30 --seeds 2` (docs/commands/sweep.md: at
half the lawnmower's distance, median recall CMA-ES 1.00, adaptive 1.00, lawnmower 0.50; means
0.83 / 0.86 / 0.59). The thesis' objective is blind to the measured values (only variances
enter), so its path is the same on every arena for a given seed; the adaptive variant weights
each cell by how open its stiff/soft call still is (level set). It leads plain CMA-ES in mean
recall and in paired wins over the 60 runs (9 won, 5 lost), but not in median recall or median
RMSE, and with one seed per arena, as above, it can fall behind in the median: the difference
lies inside the spread between arenas. With physics, the exploration above is the check of
Hyp. 5: the robot heads from its start corner into the unmeasured part of the arena, and the
printed recall and false-positive blobs say what the map found of the plates it walked over.""",

]


def main() -> None:
    for name, cells in (("01_static_contact", NB01), ("02_dynamic_contact", NB02),
                        ("03_stiffness_scale", NB03), ("04_gp_map", NB04),
                        ("05_informative_planning", NB05)):
        nbformat.write(nb(cells), HERE / f"{name}.ipynb")
        print(f"wrote {name}.ipynb")


if __name__ == "__main__":
    main()
