"""Stiffness-scale calibration (thesis 5.4.4, Table 5): walk on the reference material and take
each leg's mean regressed stiffness as its t_k.

Stage: experiment (runs the walking diagram; the statistics are the stiffness extractor's
``scale_from_measurements``). The scale file it writes is what the extractor loads by default
(``models/stiffness_scale.yaml``), so a calibration feeds the pipeline without hand editing.
"""

import math
import pathlib

import numpy as np

from tercap_drake.locomotion import paths
from tercap_drake.messages import Path
from tercap_drake.perception.stiffness import (
    THESIS_T_K,
    LegScaleStats,
    save_stiffness_scale,
    scale_from_measurements,
)
from tercap_drake.robot import daisy as d
from tercap_drake.runs.records import write_json
from tercap_drake.runs.walking import run_walk

# Thesis Table 5 (per leg: mean, SD, count) for the side-by-side print.
THESIS_TABLE5 = {"mean": THESIS_T_K, "sd": [425.97, 457.11, 252.46, 299.73, 471.18, 395.61],
                 "count": [180, 178, 170, 169, 175, 173], "acceptance_rate": 0.77}


def calibration_path(scenario, spacing: float = 0.4, margin: float = 0.7):
    """Lanes along x from the start pose, walked forwards and turning at the lane ends, so every
    leg meets the ground the same way (walking sideways or backwards loads the legs
    differently), and ``margin`` in from the arena edge so every foot stays on the material."""
    W, H = scenario.arena.size
    x0, y0 = scenario.start.xy
    step = spacing if y0 < H / 2 else -spacing
    lanes = [y0 + k * step for k in range(int(H / spacing) + 1) if margin <= y0 + k * step <= H - margin]
    nodes = []
    for i, y in enumerate(lanes):
        xs, heading = ((x0, W - margin), 0.0) if i % 2 == 0 else ((W - margin, x0), np.pi)
        nodes += [[xs[0], y, heading], [xs[1], y, heading]]
    nodes = np.array(nodes)
    paths.validate_in_arena(nodes, scenario, label="calibration path")
    return Path.from_array(nodes, id=1)


def calibrate(scenario, config, footfalls: int = 225, *, out_dir=None, meshcat=None, replay=None,
              progress=None) -> dict:
    """Walk until ``footfalls`` footfalls were measured after the warm-up; Table 5 statistics."""
    path = calibration_path(scenario)
    walk = run_walk(scenario, config, path, path_name="calibration lawnmower", meshcat=meshcat,
                    out_dir=out_dir, replay=replay, progress=progress, stop_after_footfalls=footfalls)
    m = walk.metrics
    warmup = m["warmup_s"]
    used = [x for x in walk.measurements if x.time > warmup][:footfalls]
    deformable = [x for x in used if x.accepted and not x.rigid]
    try:
        t_k, stats = scale_from_measurements(deformable, source=f"tercap calibrate on {scenario.name}")
        error = None
    except ValueError as e:  # a leg felt no deformable ground: no scale (e.g. a rigid scenario)
        error = (f"{str(e).removeprefix('scale_from_measurements: ')} on '{scenario.name}' "
                 f"({len(used)} footfalls, {sum(x.rigid for x in used)} read rigid); "
                 f"calibrate on the reference material (the mattress)")
        t_k, stats = None, [LegScaleStats() for _ in range(d.NUM_LEGS)]
    per_leg = []
    for leg, st in enumerate(stats):
        per_leg.append({"leg": leg, "mean": st.mean, "sd": st.sd, "min": st.min, "max": st.max,
                        "range": st.max - st.min, "count": st.count,
                        "sd_over_mean": st.sd / st.mean if st.mean else math.nan})
    rejected = {}
    for x in used:
        if not x.accepted:
            rejected[x.reject_reason] = rejected.get(x.reject_reason, 0) + 1
    result = {
        "scenario": scenario.name,
        "per_leg": per_leg,
        "t_k": t_k,
        "acceptance_rate": len([x for x in used if x.accepted]) / max(len(used), 1),
        "footfalls": len(used),
        "rigid": sum(x.rigid for x in used),
        "rejected_by": rejected,
        "warmup_s": warmup,
        "sim_time_s": m["sim_time_s"],
        "wall_time_s": m["wall_time_s"],
        "fell": m["fell"],
        "error": error,
        "thesis": THESIS_TABLE5,
        "provenance": m["provenance"],
        "_stats": stats,
        "_measurements": used,
    }
    if out_dir:  # replaces the calibration walk's own metrics.json with the Table 5 result
        write_json(pathlib.Path(out_dir) / "metrics.json", {k: v for k, v in result.items() if not k.startswith("_")})
    return result


MIN_PER_LEG = 5  # accepted deformable footfalls per leg before a scale replaces the pipeline's


def scale_problem(result: dict) -> str | None:
    """Why this calibration must not replace the scale the pipeline loads, or None."""
    if result.get("error"):
        return result["error"]
    if result["fell"]:
        return "the robot fell during the calibration walk"
    few = [p["leg"] for p in result["per_leg"] if p["count"] < MIN_PER_LEG]
    if few:
        return f"legs {few} have fewer than {MIN_PER_LEG} accepted deformable footfalls"
    return None


def write_scale(path, result: dict):
    return save_stiffness_scale(path, result["t_k"], result["_stats"],
                                source=f"tercap calibrate on {result['scenario']}: "
                                       f"{result['footfalls']} footfalls, acceptance "
                                       f"{result['acceptance_rate']:.2f}")


def format_table(result: dict) -> str:
    rows = ["Stiffness scale (thesis Table 5) on '%s': %d footfalls, %.0f%% accepted (thesis 77%%)"
            % (result["scenario"], result["footfalls"], 100 * result["acceptance_rate"])]
    rows.append(f"  {'leg':>3} {'mean':>8} {'SD':>7} {'SD/mean':>7} {'min':>8} {'max':>8} {'range':>7} {'count':>5}"
                f"   {'thesis mean':>11} {'thesis SD':>9}")
    for p, tm, ts in zip(result["per_leg"], THESIS_TABLE5["mean"], THESIS_TABLE5["sd"]):
        rows.append(f"  {p['leg']:>3} {p['mean']:8.1f} {p['sd']:7.1f} {p['sd_over_mean']:7.3f} {p['min']:8.1f}"
                    f" {p['max']:8.1f} {p['range']:7.1f} {p['count']:5d}   {tm:11.1f} {ts:9.1f}")
    rows.append("  t_k = [" + ", ".join(f"{v:.0f}" for v in result["t_k"]) + "] N/m" if result["t_k"]
                else "  t_k: none (no scale from this walk)")
    if result["rejected_by"]:
        rows.append("  rejected by: " + ", ".join(f"{k} {v}" for k, v in sorted(result["rejected_by"].items())))
    return "\n".join(rows)


def plot_scale(path_png, result: dict):
    """Per-leg stiffness distributions next to the thesis' Table 5 means."""
    from tercap_drake.runs.plots import new_figure, save, words

    fig = new_figure((7.5, 4.4))
    ax = fig.subplots()
    data = [[x.K for x in result["_measurements"] if x.leg == leg and x.accepted and not x.rigid]
            for leg in range(d.NUM_LEGS)]
    ax.boxplot(data, positions=np.arange(d.NUM_LEGS), widths=0.5, label="this run's footfalls (quartiles)")
    ax.plot(np.arange(d.NUM_LEGS), THESIS_TABLE5["mean"], "D", color="tab:orange",
            label="thesis Table 5 mean (real Daisy)")
    if result["t_k"]:
        ax.plot(np.arange(d.NUM_LEGS), result["t_k"], "_", ms=22, mew=2, color="tab:blue", label="t_k (this run)")
    ax.set_xticks(np.arange(d.NUM_LEGS))
    ax.set_xlabel("leg")
    ax.set_ylabel("regressed stiffness K [N/m]")
    ax.set_title(f"Per-leg stiffness scale on {words(result['scenario'])} ({result['footfalls']} footfalls)")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    return save(fig, path_png)
