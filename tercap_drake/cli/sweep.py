"""``tercap sweep``: planner study over many random arenas with the fast measurement model.

Each job is one (arena, planner, seed): ``random_arena.random_scenario(arena)`` walked in
closed loop by ``measurement_model.run_measurement_model`` with a distance budget of
``--budget-frac`` of the arena's full predetermined lawnmower. Jobs go through
``joblib.Parallel``: ``--backend loky`` (processes on this machine; each worker builds its own
objects) or ``--backend dask`` (joblib's Dask backend on a ``distributed`` cluster, started with
``dask scheduler`` / ``dask worker``, or a local one); rows are written to ``sweep.csv`` as jobs
finish, then ``summary.json`` and ``recall_vs_distance.png``. docs/commands/sweep.md.
"""

import contextlib
import dataclasses
import pathlib

from tercap_drake.cli import common

HELP = "planner study over many random arenas with the fast measurement model"

COLUMNS = ["arena", "planner", "seed", "budget_m", "checkpoint_m", "distance_m", "recall", "rmse",
           "iou_stiff", "false_positive_blobs", "footholds", "objects", "replans", "wall_s"]


BACKENDS = ("loky", "dask")
SWEEP_PLANNERS = ("cmaes", "cmaes_value_weighted", "greedy", "random", "lawnmower")

#: the most arenas (and seeds per arena) a sweep takes: its job list is built up front (a
#: measurement-model run takes seconds, so 100 000 of them is already weeks)
MAX_RUNS = 100_000


def add_arguments(parser) -> None:
    parser.add_argument("--scenarios", type=common.int_up_to(MAX_RUNS, "arenas"), default=20, help="number of random arenas (default 20)")
    parser.add_argument("--first-scenario", type=common.seed0_int, default=0, help="seed of the first arena (default 0)")
    parser.add_argument("--planners", default="cmaes,cmaes_value_weighted,lawnmower",
                        help=f"comma-separated: {', '.join(SWEEP_PLANNERS)} (adaptive: an alias of "
                             "cmaes_value_weighted; default: cmaes,cmaes_value_weighted,lawnmower)")
    parser.add_argument("--seeds", type=common.int_up_to(MAX_RUNS, "seeds"), default=1, help="seeds per arena and planner (default 1)")
    parser.add_argument("--budget-frac", type=common.positive_float, default=0.5,
                        help="distance budget as a fraction of the full lawnmower path (default 0.5)")
    parser.add_argument("--checkpoints", type=common.positive_int, default=10, help="map scores per run (default 10)")
    parser.add_argument("--iterations", type=common.positive_int, default=None, help="CMA-ES iterations n (default: thesis 100)")
    parser.add_argument("--population", type=common.positive_int, default=None, help="CMA-ES population p (default: thesis 10)")
    parser.add_argument("--workers", type=common.positive_int, default=2,
                        help="loky: worker processes (1: in this process); dask without --scheduler: the local "
                             "cluster's workers (default 2)")
    parser.add_argument("--backend", choices=BACKENDS, default="loky",
                        help="joblib backend: loky (processes on this machine) or dask (a Dask distributed "
                             "cluster; default loky)")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="with --backend dask: the scheduler's address (e.g. tcp://10.0.0.1:8786, as "
                             "`dask scheduler` prints it); default: a local cluster of --workers processes")
    parser.add_argument("--resume", action="store_true",
                        help="keep the (arena, planner, seed) runs already complete in OUT/sweep.csv, run only "
                             "the others and append their rows")
    parser.add_argument("--summarise", nargs="+", default=None, metavar="DIR",
                        help="run nothing: merge the sweep.csv of these folders (shards of one study) into one "
                             "summary.json and recall_vs_distance.png in --out")
    parser.add_argument("--out", default="runs/sweep", help="output folder (default runs/sweep)")


INT_COLUMNS = ("arena", "seed", "footholds", "objects", "replans", "false_positive_blobs")


def read_rows(path) -> list[dict]:
    """The rows of a sweep.csv, numbers parsed (ints for the counts, an empty field nan); a
    row with a field missing or unreadable, or a last line without its newline (cut by a crash),
    is left out; ``adaptive`` reads as ``cmaes_value_weighted``. ConfigError if the header is not :data:`COLUMNS`."""
    import csv
    import io
    import math

    from tercap_drake.config import ConfigError
    from tercap_drake.planning.planner import canonical_planner
    text = pathlib.Path(path).read_text()
    if not text.endswith("\n"):
        text = text[:text.rfind("\n") + 1]
    reader = csv.DictReader(io.StringIO(text))
    if reader.fieldnames is not None and reader.fieldnames != COLUMNS:
        raise ConfigError(f"{path}: not a sweep.csv (columns {reader.fieldnames}, expected {COLUMNS})")

    def value(k, v):
        if k == "planner":
            return v
        if k in INT_COLUMNS:
            return int(v)
        return math.nan if v == "" else float(v)
    rows = []
    for r in reader:
        try:
            rows.append({k: canonical_planner(r[k]) if k == "planner" else value(k, r[k]) for k in COLUMNS})
        except (TypeError, ValueError):
            continue
    return rows


def complete_runs(rows: list[dict], checkpoints: int) -> dict:
    """{(arena, planner, seed): its rows} for the runs with exactly ``checkpoints`` rows, one per
    checkpoint (a run's rows are written together when it finishes; fewer means it was cut)."""
    runs: dict = {}
    for r in rows:
        runs.setdefault((r["arena"], r["planner"], r["seed"]), []).append(r)
    return {k: sorted(v, key=lambda r: r["checkpoint_m"]) for k, v in runs.items()
            if len(v) == checkpoints and len({r["checkpoint_m"] for r in v}) == checkpoints}


def _job(job: tuple) -> list[dict]:
    """One (arena, planner, seed) run; returns its CSV rows (module level: picklable)."""
    arena, planner, seed, frac, checkpoints, overrides = job
    from tercap_drake.planning.measurement_model import (
        full_lawnmower_length,
        run_measurement_model,
    )
    from tercap_drake.planning.planner import PlannerConfig
    from tercap_drake.robot.random_arena import random_scenario
    sc = random_scenario(arena)
    budget = frac * full_lawnmower_length(sc)
    cfg = dataclasses.replace(PlannerConfig(), **overrides)
    r = run_measurement_model(sc, planner, seed, budget, planner_cfg=cfg, checkpoints=checkpoints)
    base = {"arena": arena, "planner": planner, "seed": seed, "budget_m": budget, "objects": len(sc.buried),
            "replans": r["replans"], "wall_s": r["wall_s"]}
    return [{**base, **row} for row in r["rows"]]


@contextlib.contextmanager
def _dask_client(scheduler: str | None, workers: int):
    """A ``distributed.Client`` on the scheduler at ``scheduler``, or on a ``LocalCluster`` of
    ``workers`` single-threaded processes that lives as long as the client."""
    from tercap_drake.config import ConfigError
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError as e:
        raise ConfigError(f"--backend dask needs dask[distributed] ({e}): pip install 'tercap-drake[cluster]'")
    import logging
    logging.getLogger("distributed").setLevel(logging.WARNING)  # not its INFO lines between the runs
    with contextlib.ExitStack() as stack:
        if scheduler is None:
            target = stack.enter_context(LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                                      dashboard_address=None))
        else:
            target = scheduler
        try:
            client = stack.enter_context(Client(target, timeout="20s"))
        except (OSError, TimeoutError, ValueError) as e:
            raise ConfigError(f"--scheduler {scheduler}: cannot connect ({type(e).__name__}: {e})")
        yield client


def results(jobs: list, backend: str = "loky", workers: int = 2, scheduler: str | None = None):
    """The jobs' results (lists of rows) as they finish, in any order: one ``joblib.Parallel``
    on the loky backend (``workers`` processes; 1 runs them in this process) or on joblib's Dask
    backend (every worker of the cluster)."""
    import joblib
    with contextlib.ExitStack() as stack:
        if backend == "dask":
            stack.enter_context(_dask_client(scheduler, workers))
            stack.enter_context(joblib.parallel_config(backend="dask"))
            n_jobs = -1
        else:
            n_jobs = workers
            stack.enter_context(joblib.parallel_config(backend="loky"))
        yield from joblib.Parallel(n_jobs=n_jobs, return_as="generator_unordered")(
            joblib.delayed(_job)(j) for j in jobs)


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


def summarise(rows: list[dict]) -> dict:
    """Median and quartiles of the scores at the budget (last checkpoint) per planner, and
    paired comparisons on the same arena and seed.

    Per run (``runs``): recall and rmse at the budget and ``distance_to_full_recall_m``. Per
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
        for m in ("recall", "rmse", "iou_stiff", "false_positive_blobs", "distance_m", "footholds"):
            entry[m] = _stats([float(r[m]) for r in runs])
        reached = [full[k] for k in keys if full[k] is not None]
        q = _stats([math.inf if full[k] is None else full[k] for k in keys])
        entry["distance_to_full_recall_m"] = {
            "reached": len(reached), **{k: (v if math.isfinite(v) else None) for k, v in q.items() if k != "mean"},
            "mean_of_reached": float(np.mean(reached)) if reached else None}
        out["planners"][p] = entry
    out["runs"] = [{"arena": k[1], "planner": k[0], "seed": k[2], "recall": float(last[k]["recall"]),
                    "rmse": float(last[k]["rmse"]), "distance_to_full_recall_m": full[k]}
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


def plot(rows: list[dict], path: pathlib.Path) -> None:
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
                 "(fast measurement model)")
    save(fig, path, dpi=120)


def _resume(path: pathlib.Path, args) -> list[dict]:
    """The complete runs' rows of an earlier sweep.csv; the file is rewritten with only them
    when it holds anything else (a run cut by a crash, a half-written line), so the rows appended
    after them are never duplicates. A row whose budget is not ``--budget-frac`` of its arena's
    lawnmower, or whose checkpoint is not one of ``--checkpoints``, is a usage error (another
    study's file, left as it is)."""
    import math

    from tercap_drake.config import ConfigError
    from tercap_drake.planning.measurement_model import full_lawnmower_length
    from tercap_drake.robot.random_arena import random_scenario
    from tercap_drake.runs.records import atomic_file
    if not path.exists():
        return []
    rows = read_rows(path)
    want: dict = {}
    for r in rows:  # every row, also of cut runs: a file of another study is never trimmed
        a = r["arena"]
        if a not in want:
            want[a] = args.budget_frac * full_lawnmower_length(random_scenario(a))
        if not math.isclose(r["budget_m"], want[a], rel_tol=1e-9):
            raise ConfigError(f"--resume: {path} has arena {a} with budget {r['budget_m']:.3f} m, not --budget-frac "
                              f"{args.budget_frac} of its lawnmower ({want[a]:.3f} m): another study's file")
        k = r["checkpoint_m"] / want[a] * args.checkpoints
        if not math.isclose(k, round(k), abs_tol=1e-6) or not 1 <= round(k) <= args.checkpoints:
            raise ConfigError(f"--resume: {path} has a checkpoint at {r['checkpoint_m']:.3f} m of {want[a]:.3f} m, "
                              f"not one of --checkpoints {args.checkpoints}: another study's file")
    runs = complete_runs(rows, args.checkpoints)
    kept = [r for k in sorted(runs, key=str) for r in runs[k]]
    with open(path, newline="") as fh:
        lines = sum(1 for _ in fh) - 1
    if lines != len(kept):
        import csv

        from tercap_drake.runs.records import csv_value
        with atomic_file(path, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(COLUMNS)
            w.writerows([csv_value(r[c]) for c in COLUMNS] for r in kept)
    return kept


def merge_shards(dirs) -> tuple[list[dict], dict]:
    """The rows of the shards' sweep.csv, each (arena, planner, seed, checkpoint) once, and
    what their summary.json files say of the study (budget_frac, planner_overrides: one value
    if they agree, else the list). A row found in two shards must agree (wall_s aside), else
    ConfigError: the shards are of different studies."""
    import json

    from tercap_drake.config import ConfigError
    rows, seen, settings = [], {}, {"budget_frac": [], "planner_overrides": []}
    for d in dirs:
        path = pathlib.Path(d) / "sweep.csv"
        if not path.is_file():
            raise ConfigError(f"--summarise {d}: no sweep.csv there")
        for r in read_rows(path):
            key = (r["arena"], r["planner"], r["seed"], r["checkpoint_m"])
            same = {k: v for k, v in r.items() if k != "wall_s"}
            if key in seen:
                if seen[key] != same:
                    raise ConfigError(f"--summarise {d}: arena {key[0]}, {key[1]}, seed {key[2]} differs from "
                                      "the same run in an earlier folder (shards of different studies?)")
                continue
            seen[key] = same
            rows.append(r)
        try:
            s = json.loads((pathlib.Path(d) / "summary.json").read_text())
        except (OSError, ValueError):
            continue
        for k in settings:
            if k in s and s[k] not in settings[k]:
                settings[k].append(s[k])
    if not rows:
        raise ConfigError(f"--summarise {' '.join(map(str, dirs))}: no complete rows in their sweep.csv")
    return rows, {k: (v[0] if len(v) == 1 else v) for k, v in settings.items() if v}


def report(rows: list[dict], out: pathlib.Path, extra: dict) -> dict:
    """Writes summary.json (with ``extra``) and recall_vs_distance.png, prints the table."""
    from tercap_drake.runs.records import write_json
    summary = summarise(rows)
    summary.update(extra)
    write_json(out / "summary.json", summary)
    plot(rows, out / "recall_vs_distance.png")
    for p, e in summary["planners"].items():
        print(f"  {p:10s} runs {e['runs']:3d}  recall median {e['recall']['median']:.3f} "
              f"(IQR {e['recall']['q25']:.3f}-{e['recall']['q75']:.3f}, mean {e['recall']['mean']:.3f})  "
              f"rmse median {e['rmse']['median']:.4f} (mean {e['rmse']['mean']:.4f})  full recall in "
              f"{e['distance_to_full_recall_m']['reached']} runs")
    for k, v in summary.get("paired", {}).items():
        lost = v["pairs"] - v["recall_wins"] - v["recall_ties"]
        pv = {m: ("-" if x is None else f"{x:.3g}") for m, x in v["p_value"].items()}
        print(f"  {k:24s} recall won / tied / lost {v['recall_wins']} / {v['recall_ties']} / {lost} "
              f"(p {pv['recall']}), lower rmse {v['rmse_wins']} of {v['pairs']} (p {pv['rmse']}), "
              f"distance to full recall p {pv['distance_to_full_recall_m']}")
    return summary


def run(args) -> int:
    from tercap_drake.config import ConfigError
    from tercap_drake.runs.records import CsvRecorder
    if args.summarise:
        if args.resume:
            raise ConfigError("--summarise runs nothing: not with --resume")
        rows, settings = merge_shards(args.summarise)
        out = common.make_out_dir(args.out)
        report(rows, out, {**settings, "shards": [str(d) for d in args.summarise]})
        print(f"summary: {out / 'summary.json'}\nplot: {out / 'recall_vs_distance.png'}")
        return 0
    from tercap_drake.planning.planner import canonical_planner
    given = [p.strip() for p in args.planners.split(",") if p.strip()]
    bad = [p for p in given if canonical_planner(p) not in SWEEP_PLANNERS]
    if bad or not given:
        raise ConfigError(f"--planners: unknown {bad or given} (choose from {', '.join(SWEEP_PLANNERS)}; "
                          "adaptive is cmaes_value_weighted)")
    planners = list(dict.fromkeys(canonical_planner(p) for p in given))  # rows name the planner, not the alias
    overrides = {k: v for k, v in (("iterations", args.iterations), ("population", args.population)) if v}
    if args.first_scenario + args.scenarios - 1 > common.MAX_SEED:
        raise ConfigError(f"--first-scenario {args.first_scenario} + --scenarios {args.scenarios}: arena seeds "
                          f"must stay at most {common.MAX_SEED}")
    if args.scheduler is not None and args.backend != "dask":
        raise ConfigError(f"--scheduler {args.scheduler}: only with --backend dask")
    out = common.make_out_dir(args.out)
    jobs = [(a, p, s, args.budget_frac, args.checkpoints, overrides)
            for a in range(args.first_scenario, args.first_scenario + args.scenarios)
            for s in range(1, args.seeds + 1) for p in planners]
    rows = _resume(out / "sweep.csv", args) if args.resume else []
    done = {(r["arena"], r["planner"], r["seed"]) for r in rows}
    if done:
        print(f"resume: {len(done)} runs already complete in {out / 'sweep.csv'}, "
              f"{sum(j[:3] not in done for j in jobs)} to run")
    jobs = [j for j in jobs if j[:3] not in done]
    bar = common.SimProgress(len(jobs), "sweep", unit="runs")
    with CsvRecorder(out / "sweep.csv", COLUMNS, append=args.resume) as csv:
        def take(result):
            for row in result:
                csv.write(row)
            rows.extend(result)
            bar(bar.done + 1)
        for result in results(jobs, args.backend, args.workers, args.scheduler):
            take(result)
    bar.close()
    report(rows, out, {"budget_frac": args.budget_frac, "planner_overrides": overrides})
    print(f"csv: {out / 'sweep.csv'}\nsummary: {out / 'summary.json'}\nplot: {out / 'recall_vs_distance.png'}")
    return 0
