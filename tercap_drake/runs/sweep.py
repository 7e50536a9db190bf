"""Planner studies over many arenas (``tercap sweep``; docs/commands/sweep.md): the jobs, their
rows, resuming and merging ``sweep.csv``; the summary's statistics and the figure are
``tercap_drake.runs.sweep_analysis``.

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
import logging
import math
import pathlib
from typing import NamedTuple

from tercap_drake.runs.sweep_analysis import (  # noqa: F401  (the summary and figure; names kept here)
    METRIC_COLUMNS,
    OLD_COLUMNS,
    PERCEPTION_COLUMNS,
    SUMMARY_METRICS,
    distance_to_full_recall,
    full_recall_share,
    plot,
    summarise,
    wilcoxon_p,
)

_log = logging.getLogger("tercap.sweep")

#: Planners whose physics run does not depend on the sweep's seed, which seeds only the planner
#: (the greedy planner and the lawnmower draw nothing at random, and the simulation is
#: deterministic): with ``--physics`` they run seed 1 only and its rows are written for every
#: seed (measured: their seed-2 runs repeated seed 1 to the last digit). The measurement model
#: draws its readings with the seed, so there every seed runs.
SEED_FREE_PHYSICS = ("greedy", "lawnmower")

#: the columns of sweep.csv (the first fourteen are those of the first version: scripts read them)
COLUMNS = OLD_COLUMNS + METRIC_COLUMNS + PERCEPTION_COLUMNS

BACKENDS = ("loky", "dask", "ray")
SWEEP_PLANNERS = ("cmaes", "cmaes_value_weighted", "greedy", "random", "lawnmower")

#: the most arenas (and seeds per arena) a sweep takes: its job list is built up front (a
#: measurement-model run takes seconds, so 100 000 of them is already weeks)
MAX_RUNS = 100_000

#: keys every job sets itself (a --set of them would be overwritten: refused)
JOB_KEYS = {"planner.kind": "--planners", "planner.planner.seed": "--seeds",
            "planner.planner.distance_budget": "--budget-frac", "planner.budget_fraction": "--budget-frac"}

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
        """Every (arena, planner, seed) to run: with ``physics``, a :data:`SEED_FREE_PHYSICS`
        planner runs seed 1 only (its rows stand for every seed, :meth:`seeds_of`)."""
        return [Job(a, p, s, self) for a in self.arenas for s in range(1, self.seeds + 1) for p in self.planners
                if s == 1 or not self.seed_free(p)]

    def seed_free(self, planner: str) -> bool:
        return self.physics and planner in SEED_FREE_PHYSICS

    def seeds_of(self, planner: str, seed: int) -> tuple:
        """The seeds whose rows a run of ``planner`` with ``seed`` gives: its own, or every seed
        for a seed-free one."""
        return tuple(range(1, self.seeds + 1)) if self.seed_free(planner) else (seed,)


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
    physics = extra.get("physics")
    if not isinstance(physics, bool):  # shards without a summary.json: physics rows have a realtime factor
        physics = any(math.isfinite(float(r.get("realtime_factor", math.nan))) for r in rows)
    plot(rows, out / "recall_vs_distance.png", physics=physics)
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
    # a seed-free run done before, whose other seeds' rows are not there yet: written below
    copy_only = [j for j in jobs if j[:3] in done
                 and any((j.arena, j.planner, s) not in done for s in study.seeds_of(j.planner, j.seed))]
    jobs = [j for j in jobs if j[:3] not in done]
    bar = SimProgress(len(jobs), "sweep" + (" (physics)" if study.physics else ""), unit="runs")

    def for_every_seed(result):
        """A run's rows for each seed it stands for whose rows are not in the file yet (its own,
        when it just ran; the copies of a seed-free run)."""
        if not result:
            return result
        a, p, own = result[0]["arena"], result[0]["planner"], result[0]["seed"]
        return [dict(r, seed=s) for s in study.seeds_of(p, own) for r in result if (a, p, s) not in done]

    try:
        with CsvRecorder(out / "sweep.csv", COLUMNS, append=resume) as csv:
            for job in copy_only:
                copies = for_every_seed([r for r in rows if (r["arena"], r["planner"], r["seed"]) == job[:3]])
                for row in copies:
                    csv.write(row)
                rows.extend(copies)
            for result in results(jobs, backend, workers, scheduler):
                result = for_every_seed(result)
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
