"""Planner studies over many arenas (``tercap sweep``; docs/commands/sweep.md): the jobs, their
rows, resuming and merging ``sweep.csv``, the summary with its statistics, and the figure.

Stage: runs (a recipe over ``measurement_model.run_measurement_model`` and
``exploration.run_explore``; no argparse: ``tercap_drake.cli.sweep`` is the command line).

Each job is one (arena, planner, seed) of a :class:`Study`: the arena's scenario walked in
closed loop with a distance budget of ``budget_frac`` of the arena's full predetermined
lawnmower, either by the fast measurement model or (``physics``) by the full physics pipeline of
``tercap explore``, with the study's run configuration (``--config`` / ``--set``). Jobs are pure
and go through one ``joblib.Parallel`` (:func:`results`: loky, Dask or Ray); rows are written to
``sweep.csv`` as jobs finish (:func:`run_study`), then ``summary.json`` and
``recall_vs_distance.png`` (:func:`report`).
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import math
import pathlib
import logging
from typing import NamedTuple

_log = logging.getLogger("tercap.sweep")

#: the columns of sweep.csv (the first fourteen are those of the first version: scripts read them)
OLD_COLUMNS = ["arena", "planner", "seed", "budget_m", "checkpoint_m", "distance_m", "recall", "rmse",
               "iou_stiff", "false_positive_blobs", "footholds", "objects", "replans", "wall_s"]
METRIC_COLUMNS = ["weighted_rmse", "mean_log_loss", "covariance_trace"]
PERCEPTION_COLUMNS = ["accepted", "classification_accuracy", "efsm_complete_fraction", "realtime_factor"]
COLUMNS = OLD_COLUMNS + METRIC_COLUMNS + PERCEPTION_COLUMNS

BACKENDS = ("loky", "dask", "ray")
SWEEP_PLANNERS = ("cmaes", "cmaes_value_weighted", "greedy", "random", "lawnmower")

#: the most arenas (and seeds per arena) a sweep takes: its job list is built up front (a
#: measurement-model run takes seconds, so 100 000 of them is already weeks)
MAX_RUNS = 100_000

#: keys every job sets itself (a --set of them would be overwritten: refused)
JOB_KEYS = {"planner.kind": "--planners", "planner.planner.seed": "--seeds",
            "planner.planner.distance_budget": "--budget-frac", "planner.budget_fraction": "--budget-frac"}

#: the scores per checkpoint summarised per planner at the budget (summary.json)
SUMMARY_METRICS = ("recall", "rmse", "iou_stiff", "false_positive_blobs", "distance_m", "footholds",
                   *METRIC_COLUMNS, *PERCEPTION_COLUMNS)

INT_COLUMNS = ("arena", "seed", "footholds", "objects", "replans", "false_positive_blobs", "accepted")


@dataclasses.dataclass
class Study:
    """What every job of a sweep shares. ``arenas``: the arena numbers (the ``arena`` column):
    seeds of ``random_arena.random_scenario`` (or, with ``physics``, of
    ``random_physics_scenario``), or with ``scenario_files`` indexes into that list of scenario
    names or YAML files. ``config``: the run configuration (a ``RunConfig``; its planner kind,
    seed and distance budget are set per job). ``overrides``: PlannerConfig fields
    (``--iterations`` / ``--population``). ``runs_dir``: with ``physics``, each run's own
    outputs (map, footfalls, metrics) go to ``runs_dir/arena{A}_{planner}_seed{S}``."""
    arenas: tuple
    planners: tuple
    seeds: int = 1
    budget_frac: float = 0.5
    checkpoints: int = 10
    overrides: dict = dataclasses.field(default_factory=dict)
    physics: bool = False
    scenario_files: tuple = ()
    config: object = None
    runs_dir: str | None = None

    def run_config(self):
        from tercap_drake.run_config import RunConfig
        return self.config if self.config is not None else RunConfig().validate()

    def jobs(self) -> list["Job"]:
        return [Job(a, p, s, self) for a in self.arenas for s in range(1, self.seeds + 1) for p in self.planners]


class Job(NamedTuple):
    """One run of a study; ``job[:3]`` is its key (arena, planner, seed)."""
    arena: int
    planner: str
    seed: int
    study: Study


def study_config(path=None, sets=(), physics: bool = False):
    """The run configuration of every job: ``--config`` ``path``, then the ``--set`` texts,
    validated (ConfigError naming the key). A --set of a key the sweep sets per job is refused.
    With ``physics`` the planner runs ``inline`` in the job's process (``planner.worker``: a
    loky, Dask or Ray worker already has a core of its own, and Dask's worker processes may not
    start the ``process`` worker's child; the hand-over still waits ``planner.latency_s`` of
    simulated time, so the runs are the same) unless the file or a --set names ``planner.worker``."""
    from tercap_drake.config import ConfigError, parse_assignment
    from tercap_drake.run_config import load_run_config
    overrides = []
    for text in sets:
        key, value = parse_assignment(text)
        if key in JOB_KEYS:
            raise ConfigError(f"--set {text}: {key} is set per job by tercap sweep (use {JOB_KEYS[key]})")
        overrides.append((key, value, "--set"))
    config = load_run_config(path, overrides)
    if physics and not _names_worker(path, [k for k, _, _ in overrides]):
        config.planner.worker = "inline"
    return config


def _names_worker(path, keys) -> bool:
    if "planner.worker" in keys:
        return True
    if not path:
        return False
    import yaml
    try:
        data = yaml.safe_load(pathlib.Path(path).read_text()) or {}
    except (OSError, yaml.YAMLError):
        return False
    return isinstance(data.get("planner"), dict) and "worker" in data["planner"]


def scenario_of(study: Study, arena: int):
    """The scenario of arena number ``arena`` in ``study``."""
    if study.scenario_files:
        from tercap_drake.robot.scenario_catalog import load_scenario
        return load_scenario(study.scenario_files[arena])
    if study.physics:
        from tercap_drake.robot.random_arena import random_physics_scenario
        return random_physics_scenario(arena)
    from tercap_drake.robot.random_arena import random_scenario
    return random_scenario(arena)


def budget_of(study: Study, scenario) -> float:
    """The distance budget [m] of every run on ``scenario``: ``budget_frac`` of its full
    lawnmower with the study's planner settings (``measurement_model.full_lawnmower_length``)."""
    from tercap_drake.planning.measurement_model import full_lawnmower_length
    return study.budget_frac * full_lawnmower_length(scenario, study.run_config().planner.planner)


def run_job(job: Job) -> list[dict]:
    """One (arena, planner, seed) run; returns its rows, one per checkpoint (module level:
    picklable for every backend)."""
    sc = scenario_of(job.study, job.arena)
    budget = budget_of(job.study, sc)
    rows = (_physics_rows if job.study.physics else _measurement_model_rows)(job, sc, budget)
    base = {"arena": job.arena, "planner": job.planner, "seed": job.seed, "budget_m": budget, "objects": len(sc.buried)}
    return [{**base, **r} for r in rows]


def _measurement_model_rows(job: Job, sc, budget: float) -> list[dict]:
    import numpy as np

    from tercap_drake.mapping.map_metrics import map_metrics
    from tercap_drake.planning.measurement_model import run_measurement_model
    study = job.study
    config = study.run_config()
    cfg = dataclasses.replace(config.planner.planner, **study.overrides)
    r = run_measurement_model(sc, job.planner, job.seed, budget, planner_cfg=cfg, gp_cfg=config.mapping,
                              gait=config.gait, checkpoints=study.checkpoints, scores=map_metrics)
    accepted = np.concatenate([[0], np.cumsum([f["accepted"] for f in r["footfalls"]])]).astype(int)
    # (no physics, no EFSM or extractor: their figures stay empty; so does the realtime factor,
    # which would make the rows depend on the machine)
    return [{**row, "accepted": int(accepted[min(row["footholds"], len(accepted) - 1)]),
             "classification_accuracy": math.nan, "efsm_complete_fraction": math.nan, "realtime_factor": math.nan,
             "replans": r["replans"], "wall_s": r["wall_s"]} for row in r["rows"]]


def _physics_rows(job: Job, sc, budget: float) -> list[dict]:
    """The closed-loop physics exploration of ``tercap explore`` (``exploration.run_explore``)
    with the distance budget set; the map is scored whenever the distance walked crosses a
    checkpoint (the map the robot has then, read between simulator steps) and at the end."""
    import numpy as np

    from tercap_drake.mapping.map_metrics import map_metrics
    from tercap_drake.mapping.map_scoring import score_map
    from tercap_drake.robot import scenario as scn
    from tercap_drake.runs.exploration import run_explore, walked_m
    from tercap_drake.runs.footfall_log import classification_accuracy
    study = job.study
    config = copy.deepcopy(study.run_config())
    pc = config.planner
    pc.kind, pc.planner.seed, pc.planner.distance_budget = job.planner, int(job.seed), float(budget)
    for k, v in study.overrides.items():
        setattr(pc.planner, k, v)
    truth = scn.ground_truth(sc)
    after = config.gait.start_delay
    marks = [budget * (k + 1) / study.checkpoints for k in range(study.checkpoints)]
    rows = []

    def row(mark, dist, smap, footfalls, efsm) -> dict:
        mean, std = np.asarray(smap.mean, float), np.asarray(smap.std, float)
        s = score_map(mean, truth, mask=np.ones(mean.shape, bool))
        return {"checkpoint_m": mark, "distance_m": dist, "recall": s["recall"], "rmse": s["rmse"],
                "iou_stiff": s["iou_stiff"], "false_positive_blobs": s["false_positive_blobs"],
                "footholds": len(footfalls), **map_metrics(mean, std, truth),
                "accepted": sum(bool(f["accepted"]) for f in footfalls),
                "classification_accuracy": classification_accuracy(footfalls), "efsm_complete_fraction": efsm}

    def progress(run):
        d = walked_m(run)
        while len(marks) > 1 and d >= marks[0] - 1e-9:  # (the last one: the map at the end)
            log = run.footfall_log
            rows.append(row(marks.pop(0), d, run.stiffness_map(), list(log.rows), log.efsm_complete_fraction(after)))

    out_dir = None
    if study.runs_dir:
        out_dir = pathlib.Path(study.runs_dir) / f"arena{job.arena}_{job.planner}_seed{job.seed}"
    result = run_explore(sc, config, out_dir=out_dir, replay=None, progress=progress)
    m = result.metrics
    for mark in marks:  # the budget, and any checkpoint the run ended before: the final map
        rows.append(row(mark, float(m["distance_walked_m"]), result.stiffness_map, result.footfalls,
                        float(m.get("efsm_complete_fraction", math.nan))))
    outcome = None  # (not a column: run_study reports it; the run's metrics.json has the details)
    if m.get("fell"):
        outcome = f"the robot fell at t = {m.get('sim_time_s', math.nan):.1f} s"
    elif m.get("error") or m.get("interrupted"):
        outcome = m.get("error") or "interrupted"
    for r in rows:
        r.update(replans=int(m["paths_planned"]), wall_s=float(m["wall_time_s"]),
                 realtime_factor=float(m["realtime_factor"]), outcome=outcome)
    return rows


def read_rows(path) -> list[dict]:
    """The rows of a sweep.csv, numbers parsed (ints for the counts, an empty field nan); a
    row with a field missing or unreadable, or a last line without its newline (cut by a crash),
    is left out; ``adaptive`` reads as ``cmaes_value_weighted``. A file of the first version
    (:data:`OLD_COLUMNS`) reads with the newer columns nan; the columns measured only with
    physics (classification accuracy, EFSM) are empty (nan) in measurement-model rows. ConfigError
    if the header is neither."""
    import csv
    import io
    import math

    from tercap_drake.config import ConfigError
    from tercap_drake.planning.planner import canonical_planner
    text = pathlib.Path(path).read_text()
    if not text.endswith("\n"):
        text = text[:text.rfind("\n") + 1]
    reader = csv.DictReader(io.StringIO(text))
    if reader.fieldnames is not None and reader.fieldnames not in (COLUMNS, OLD_COLUMNS):
        raise ConfigError(f"{path}: not a sweep.csv (columns {reader.fieldnames}, expected {COLUMNS})")
    missing = [] if reader.fieldnames is None else [c for c in COLUMNS if c not in reader.fieldnames]

    def value(k, v):
        if k == "planner":
            return v
        if k in INT_COLUMNS and v != "":
            return int(v)
        return math.nan if v == "" else float(v)
    rows = []
    for r in reader:
        try:
            row = {k: canonical_planner(r[k]) if k == "planner" else value(k, r[k]) for k in COLUMNS if k not in missing}
        except (TypeError, ValueError):
            continue
        rows.append({**row, **{k: math.nan for k in missing}})
    return rows


def complete_runs(rows: list[dict], checkpoints: int) -> dict:
    """{(arena, planner, seed): its rows} for the runs with exactly ``checkpoints`` rows, one per
    checkpoint (a run's rows are written together when it finishes; fewer means it was cut)."""
    runs: dict = {}
    for r in rows:
        runs.setdefault((r["arena"], r["planner"], r["seed"]), []).append(r)
    return {k: sorted(v, key=lambda r: r["checkpoint_m"]) for k, v in runs.items()
            if len(v) == checkpoints and len({r["checkpoint_m"] for r in v}) == checkpoints}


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


@contextlib.contextmanager
def _ray_session(address: str | None, workers: int):
    """joblib's Ray backend registered, on the Ray cluster at ``address`` (``auto``, or
    ``ray://HOST:10001``) or on a local Ray of ``workers`` CPUs, shut down after the jobs;
    yields the cluster's CPUs."""
    from tercap_drake.config import ConfigError
    try:
        import ray
        from ray.util.joblib import register_ray
    except ImportError as e:
        raise ConfigError(f"--backend ray needs ray ({e}): pip install 'tercap-drake[ray]'") from None
    started = not ray.is_initialized()
    if started:
        try:
            if address is None:
                ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
            else:
                ray.init(address=address, log_to_driver=False)
        except (ConnectionError, RuntimeError, ValueError) as e:
            raise ConfigError(f"--scheduler {address}: cannot connect to Ray ({type(e).__name__}: {e})") from None
    register_ray()
    try:
        yield max(1, int(ray.cluster_resources().get("CPU", workers)))
    finally:
        if started:
            ray.shutdown()


def results(jobs: list, backend: str = "loky", workers: int = 2, scheduler: str | None = None):
    """The jobs' results (lists of rows) as they finish, in any order: one ``joblib.Parallel``
    on the loky backend (``workers`` processes; 1 runs them in this process), on joblib's Dask
    backend (every worker of the cluster) or on joblib's Ray backend (every CPU of the Ray
    cluster, or a local Ray of ``workers`` CPUs)."""
    import joblib
    with contextlib.ExitStack() as stack:
        if backend == "dask":
            stack.enter_context(_dask_client(scheduler, workers))
            stack.enter_context(joblib.parallel_config(backend="dask"))
            n_jobs = -1
        elif backend == "ray":
            cpus = stack.enter_context(_ray_session(scheduler, workers))
            stack.enter_context(joblib.parallel_config(backend="ray"))
            # joblib's Ray backend returns lists only (no generator): the jobs go in chunks of
            # two per CPU, each chunk's rows written when it is done
            chunk = 2 * cpus
            for k in range(0, len(jobs), chunk):
                yield from joblib.Parallel(n_jobs=cpus)(joblib.delayed(run_job)(j) for j in jobs[k:k + chunk])
            return
        else:
            n_jobs = workers
            stack.enter_context(joblib.parallel_config(backend="loky"))
        yield from joblib.Parallel(n_jobs=n_jobs, return_as="generator_unordered")(
            joblib.delayed(run_job)(j) for j in jobs)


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


def resume_rows(path: pathlib.Path, study: Study) -> list[dict]:
    """The complete runs' rows of an earlier sweep.csv; the file is rewritten with only them
    when it holds anything else (a run cut by a crash, a half-written line), so the rows appended
    after them are never duplicates. A row whose budget is not ``budget_frac`` of its arena's
    lawnmower, or whose checkpoint is not one of ``checkpoints``, is a usage error (another
    study's file, left as it is); so is a file of the first version's columns (its rows lack
    the newer metrics: summarise it with ``--summarise`` instead)."""
    import csv

    from tercap_drake.config import ConfigError
    from tercap_drake.runs.records import atomic_file, csv_value
    if not path.exists():
        return []
    with open(path, newline="") as fh:
        header = next(csv.reader(fh), None)
    if header == OLD_COLUMNS:
        raise ConfigError(f"--resume: {path} has the columns of an older tercap sweep (without "
                          f"{', '.join(METRIC_COLUMNS + PERCEPTION_COLUMNS)}); run it again without --resume, or "
                          "merge it with --summarise")
    rows = read_rows(path)
    want: dict = {}
    for r in rows:  # every row, also of cut runs: a file of another study is never trimmed
        a = r["arena"]
        if a not in want:
            if study.scenario_files and not 0 <= a < len(study.scenario_files):
                raise ConfigError(f"--resume: {path} has arena {a}, not one of the {len(study.scenario_files)} "
                                  "--scenario-files: another study's file")
            want[a] = budget_of(study, scenario_of(study, a))
        if not math.isclose(r["budget_m"], want[a], rel_tol=1e-9):
            raise ConfigError(f"--resume: {path} has arena {a} with budget {r['budget_m']:.3f} m, not --budget-frac "
                              f"{study.budget_frac} of its lawnmower ({want[a]:.3f} m): another study's file")
        k = r["checkpoint_m"] / want[a] * study.checkpoints
        if not math.isclose(k, round(k), abs_tol=1e-6) or not 1 <= round(k) <= study.checkpoints:
            raise ConfigError(f"--resume: {path} has a checkpoint at {r['checkpoint_m']:.3f} m of {want[a]:.3f} m, "
                              f"not one of --checkpoints {study.checkpoints}: another study's file")
    runs = complete_runs(rows, study.checkpoints)
    kept = [r for k in sorted(runs, key=str) for r in runs[k]]
    with open(path, newline="") as fh:
        lines = sum(1 for _ in fh) - 1
    if lines != len(kept):
        with atomic_file(path, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(COLUMNS)
            w.writerows([csv_value(r[c]) for c in COLUMNS] for r in kept)
    return kept


#: what summary.json says of the study beside the results (merged over shards by --summarise)
SETTINGS = ("budget_frac", "planner_overrides", "physics", "config", "set", "scenario_files")


def merge_shards(dirs) -> tuple[list[dict], dict]:
    """The rows of the shards' sweep.csv, each (arena, planner, seed, checkpoint) once, and
    what their summary.json files say of the study (:data:`SETTINGS`: one value if they
    agree, else the list). A row found in two shards must agree (wall_s aside), else
    ConfigError: the shards are of different studies."""
    import json

    from tercap_drake.config import ConfigError
    rows, seen, settings = [], {}, {k: [] for k in SETTINGS}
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
    plot(rows, out / "recall_vs_distance.png", physics=extra.get("physics") is True)
    for p, e in summary["planners"].items():
        print(f"  {p:10s} runs {e['runs']:3d}  recall median {e['recall']['median']:.3f} "
              f"(IQR {e['recall']['q25']:.3f}-{e['recall']['q75']:.3f}, mean {e['recall']['mean']:.3f})  "
              f"rmse median {e['rmse']['median']:.4f} (mean {e['rmse']['mean']:.4f})  full recall in "
              f"{e['distance_to_full_recall_m']['reached']} runs")
        more = [f"{m} {e[m]['median']:.4g}" for m in (*METRIC_COLUMNS, *PERCEPTION_COLUMNS) if m in e]
        if more:
            print(f"  {'':10s} medians: {', '.join(more)}")
    for k, v in summary.get("paired", {}).items():
        lost = v["pairs"] - v["recall_wins"] - v["recall_ties"]
        pv = {m: ("-" if x is None else f"{x:.3g}") for m, x in v["p_value"].items()}
        print(f"  {k:24s} recall won / tied / lost {v['recall_wins']} / {v['recall_ties']} / {lost} "
              f"(p {pv['recall']}), lower rmse {v['rmse_wins']} of {v['pairs']} (p {pv['rmse']}), "
              f"distance to full recall p {pv['distance_to_full_recall_m']}")
    return summary




def run_study(study: Study, out: pathlib.Path, *, resume: bool = False, backend: str = "loky", workers: int = 2,
              scheduler: str | None = None, extra: dict | None = None) -> dict:
    """Runs the study's jobs (with ``resume``, only those not complete in ``out/sweep.csv``,
    appending), writing their rows to ``out/sweep.csv`` as they finish, then ``report``;
    returns the summary. ``extra``: what summary.json says of the study (:data:`SETTINGS`)."""
    from tercap_drake.cli.common import SimProgress
    from tercap_drake.runs.records import CsvRecorder
    jobs = study.jobs()
    rows = resume_rows(out / "sweep.csv", study) if resume else []
    done = {(r["arena"], r["planner"], r["seed"]) for r in rows}
    if done:
        print(f"resume: {len(done)} runs already complete in {out / 'sweep.csv'}, "
              f"{sum(j[:3] not in done for j in jobs)} to run")
    jobs = [j for j in jobs if j[:3] not in done]
    bar = SimProgress(len(jobs), "sweep" + (" (physics)" if study.physics else ""), unit="runs")
    try:
        with CsvRecorder(out / "sweep.csv", COLUMNS, append=resume) as csv:
            for result in results(jobs, backend, workers, scheduler):
                for row in result:
                    csv.write(row)
                rows.extend(result)
                if result and result[0].get("outcome"):
                    r = result[0]
                    _log.warning("arena %s, %s, seed %s: %s (its rows are what was measured until then)",
                                 r["arena"], r["planner"], r["seed"], r["outcome"])
                bar(bar.done + 1)
    finally:
        bar.close()
    return report(rows, out, {"budget_frac": study.budget_frac, "planner_overrides": study.overrides, **(extra or {})})
