"""Planner studies, the analysis (``tercap sweep``'s ``summary.json`` and
``recall_vs_distance.png``; docs/commands/sweep.md): scores at the budget per planner, paired
comparisons with Wilcoxon signed-rank p-values, the distance to full recall, and the figure.

Stage: runs (pure functions of sweep.csv's rows; no simulation, no files but the figure).
The rows come from ``tercap_drake.runs.sweep``, which runs the jobs and writes them.
"""

from __future__ import annotations

import math
import pathlib

#: sweep.csv's columns: those of the first version (scripts read them), then the map metrics and
#: the perception figures of each checkpoint (``tercap_drake.runs.sweep.COLUMNS``)
OLD_COLUMNS = ["arena", "planner", "seed", "budget_m", "checkpoint_m", "distance_m", "recall", "rmse",
               "iou_stiff", "false_positive_blobs", "footholds", "objects", "replans", "wall_s"]
METRIC_COLUMNS = ["weighted_rmse", "mean_log_loss", "covariance_trace"]
PERCEPTION_COLUMNS = ["accepted", "classification_accuracy", "efsm_complete_fraction", "realtime_factor"]

#: the scores per checkpoint summarised per planner at the budget (summary.json)
SUMMARY_METRICS = ("recall", "rmse", "iou_stiff", "false_positive_blobs", "distance_m", "footholds",
                   *METRIC_COLUMNS, *PERCEPTION_COLUMNS)


def distance_to_full_recall(run_rows: list[dict]) -> float | None:
    """The distance walked [m] at a run's first checkpoint with recall 1 (every buried object
    found), None if it never gets there."""
    for r in sorted(run_rows, key=lambda r: float(r["checkpoint_m"])):
        if float(r["recall"]) >= 1.0 - 1e-9:
            return float(r["distance_m"])
    return None


def wilcoxon_p(d) -> float | None:
    """Two-sided Wilcoxon signed-rank p-value of paired differences ``d`` (scipy.stats.wilcoxon,
    zero differences dropped): 1.0 when every difference is 0 (nothing to tell apart), None with
    no pairs."""
    import warnings

    import numpy as np
    from scipy import stats
    d = np.asarray(d, float)
    if len(d) == 0:
        return None
    if not np.any(d != 0):
        return 1.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # few pairs, ties: scipy says so, the p-value stands
        return float(stats.wilcoxon(d, zero_method="wilcox").pvalue)


def _stats(v) -> dict:
    import numpy as np
    v = np.asarray(v, float)
    with np.errstate(invalid="ignore"):  # inf (a never) - inf: nan, read as null
        return {"median": float(np.median(v)), "q25": float(np.percentile(v, 25)),
                "q75": float(np.percentile(v, 75)), "mean": float(np.mean(v))}


def _finite_or_none(v):
    return float(v) if v is not None and math.isfinite(float(v)) else None


def summarise(rows: list[dict]) -> dict:
    """Median and quartiles of the scores at the budget (last checkpoint) per planner, and
    paired comparisons on the same arena and seed.

    Per planner: ``runs``, and for each of :data:`SUMMARY_METRICS` at the budget the median,
    quartiles and mean (for the newer columns only over the runs that have a value, counted in
    their ``runs``; left out if none has: the perception figures of a measurement-model study).
    Per run (``runs``): recall and rmse at the budget and ``distance_to_full_recall_m``, and the
    newer columns at the budget (null where empty). Per
    planner also ``distance_to_full_recall_m``: ``reached`` (runs that found every object),
    quartiles over all runs with "never" counted as longer than any distance (null where the
    quantile falls on a never), and the mean over the runs that reached it. Per pair of planners
    (``paired``, "A_vs_B"): the counts, and for recall, rmse and distance to full recall the
    median difference A - B and ``p_value``, the Wilcoxon signed-rank test on the paired
    differences (distance: the pairs where both reached full recall)."""
    import math

    import numpy as np
    last, runs_rows = {}, {}
    for r in rows:
        key = (r["planner"], r["arena"], r["seed"])
        runs_rows.setdefault(key, []).append(r)
        if key not in last or float(r["checkpoint_m"]) > float(last[key]["checkpoint_m"]):
            last[key] = r
    full = {k: distance_to_full_recall(v) for k, v in runs_rows.items()}
    planners = sorted({k[0] for k in last})
    out = {"planners": {}, "arenas": len({k[1] for k in last}), "seeds": len({k[2] for k in last})}
    for p in planners:
        keys = [k for k in last if k[0] == p]
        runs = [last[k] for k in keys]
        entry = {"runs": len(runs)}
        for m in SUMMARY_METRICS:
            v = [float(r.get(m, math.nan)) for r in runs]
            if m in OLD_COLUMNS:
                entry[m] = _stats(v)
            elif any(math.isfinite(x) for x in v):  # (physics only; or shards of the first version)
                entry[m] = {**_stats([x for x in v if math.isfinite(x)]), "runs": sum(map(math.isfinite, v))}
        reached = [full[k] for k in keys if full[k] is not None]
        q = _stats([math.inf if full[k] is None else full[k] for k in keys])
        entry["distance_to_full_recall_m"] = {
            "reached": len(reached), **{k: (v if math.isfinite(v) else None) for k, v in q.items() if k != "mean"},
            "mean_of_reached": float(np.mean(reached)) if reached else None}
        out["planners"][p] = entry
    out["runs"] = [{"arena": k[1], "planner": k[0], "seed": k[2], "recall": float(last[k]["recall"]),
                    "rmse": float(last[k]["rmse"]), "distance_to_full_recall_m": full[k],
                    **{m: _finite_or_none(last[k].get(m)) for m in (*METRIC_COLUMNS, *PERCEPTION_COLUMNS)}}
                   for k in sorted(last, key=lambda k: (k[1], k[0], k[2]))]
    for a in planners:
        for b in planners:
            if a >= b:
                continue
            keys = [(ar, s) for (p, ar, s) in last if p == a and (b, ar, s) in last]
            if not keys:
                continue
            pairs = [(last[(a, *k)], last[(b, *k)]) for k in keys]
            entry = {"pairs": len(pairs),
                     "recall_wins": sum(float(x["recall"]) > float(y["recall"]) for x, y in pairs),
                     "recall_ties": sum(float(x["recall"]) == float(y["recall"]) for x, y in pairs),
                     "rmse_wins": sum(float(x["rmse"]) < float(y["rmse"]) for x, y in pairs)}
            p_value = {}
            for m in ("recall", "rmse"):
                d = [float(x[m]) - float(y[m]) for x, y in pairs]
                p_value[m] = wilcoxon_p(d)
                entry[m] = {"median_difference": float(np.median(d)), "p_value": p_value[m]}
            fa, fb = [full[(a, *k)] for k in keys], [full[(b, *k)] for k in keys]
            d = [x - y for x, y in zip(fa, fb) if x is not None and y is not None]
            p_value["distance_to_full_recall_m"] = wilcoxon_p(d)
            entry["distance_to_full_recall_m"] = {
                "pairs": len(d), "median_difference": float(np.median(d)) if d else None,
                "p_value": p_value["distance_to_full_recall_m"],
                "first_only_reached": sum(x is not None and y is None for x, y in zip(fa, fb)),
                "second_only_reached": sum(x is None and y is not None for x, y in zip(fa, fb))}
            entry["p_value"] = p_value
            out.setdefault("paired", {})[f"{a}_vs_{b}"] = entry
    return out


def full_recall_share(rows: list[dict], planner: str) -> tuple[list[float], list[float]]:
    """The share of a planner's runs that have found every object, against the distance walked:
    (distances, shares) at each run's distance to full recall (runs that never get there keep
    the share below 1)."""
    runs: dict = {}
    for r in rows:
        if r["planner"] == planner:
            runs.setdefault((r["arena"], r["seed"]), []).append(r)
    reached = sorted(d for d in (distance_to_full_recall(v) for v in runs.values()) if d is not None)
    return reached, [(k + 1) / len(runs) for k in range(len(reached))]


def plot(rows: list[dict], path: pathlib.Path, physics: bool = False) -> None:
    """Median and IQR band of recall and RMSE against the distance walked, per planner, and the
    mean as a dashed line (recall is quantised per arena: medians of similar planners tie); and
    the share of runs at full recall against the distance walked."""
    import numpy as np

    from tercap_drake.runs.plots import new_figure, planner_words, save
    fig = new_figure((15, 4.6))
    axes = fig.subplots(1, 3)
    for p in sorted({r["planner"] for r in rows}):
        sel = [r for r in rows if r["planner"] == p]
        marks = sorted({round(float(r["checkpoint_m"]) / float(r["budget_m"]), 6) for r in sel})
        for ax, metric in zip(axes, ("recall", "rmse")):
            med, lo, hi, dist, mean = [], [], [], [], []
            for m in marks:
                pts = [r for r in sel if round(float(r["checkpoint_m"]) / float(r["budget_m"]), 6) == m]
                v = np.array([float(r[metric]) for r in pts])
                med.append(np.median(v))
                mean.append(np.mean(v))
                lo.append(np.percentile(v, 25))
                hi.append(np.percentile(v, 75))
                dist.append(np.median([float(r["distance_m"]) for r in pts]))
            name = planner_words(p).removeprefix("the ").removesuffix(" planner")
            line, = ax.plot(dist, med, marker="o", ms=3, label=f"{name} median")
            ax.plot(dist, mean, ls="--", lw=1, color=line.get_color(), label=f"{name} mean")
            ax.fill_between(dist, lo, hi, color=line.get_color(), alpha=0.2)
        d, share = full_recall_share(rows, p)
        budget = max(float(r["budget_m"]) for r in sel)
        axes[2].step([0.0, *d, budget], [0.0, *share, share[-1] if share else 0.0], where="post",
                     color=line.get_color())
    axes[0].set_ylabel("recall of buried objects [-]")
    axes[1].set_ylabel("map RMSE against the ground truth [\u03c1]")
    axes[2].set_ylabel("share of runs with every object found [-]")
    axes[2].set_ylim(-0.02, 1.02)
    for ax in axes:
        ax.set_xlabel("distance walked [m]")
        ax.grid(alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()  # one legend for both, under them
    fig.legend(handles, labels, loc="outside lower center", ncol=3, fontsize=9, frameon=False)
    n = len({(r["arena"], r["seed"]) for r in rows})
    fig.suptitle(f"Median (IQR band) and mean (dashed) over {n} arena x seed runs per planner "
                 f"({'closed-loop physics' if physics else 'fast measurement model'})")
    save(fig, path, dpi=120)
