"""``tercap sweep``: planner study over many random arenas, with the fast measurement model or
(``--physics``) the full closed-loop physics pipeline.

The command line only: the study (jobs, rows, resume, merging shards, statistics, the figure)
is ``tercap_drake.runs.sweep``, whose names are also importable from here. Each job is one
(arena, planner, seed) with a distance budget of ``--budget-frac`` of the arena's full
predetermined lawnmower and the run configuration of ``--config`` / ``--set``; jobs go through
``joblib.Parallel`` on ``--backend loky`` (processes on this machine), ``dask`` (a Dask
distributed cluster, or a local one) or ``ray`` (joblib's Ray backend; the ``ray`` extra).
docs/commands/sweep.md.
"""

from tercap_drake.cli import common
from tercap_drake.runs.sweep import (  # noqa: F401  (the study's names, as before the move)
    BACKENDS,
    COLUMNS,
    INT_COLUMNS,
    MAX_RUNS,
    METRIC_COLUMNS,
    OLD_COLUMNS,
    PERCEPTION_COLUMNS,
    SWEEP_PLANNERS,
    Job,
    Study,
    complete_runs,
    distance_to_full_recall,
    full_recall_share,
    merge_shards,
    plot,
    read_rows,
    report,
    results,
    run_job,
    study_config,
    summarise,
    wilcoxon_p,
)

HELP = "planner study over many random arenas with the fast measurement model"

#: arenas of a sweep when neither --scenarios nor --scenario-files is given
DEFAULT_SCENARIOS = 20


def add_arguments(parser) -> None:
    parser.add_argument("--scenarios", type=common.int_up_to(MAX_RUNS, "arenas"), default=None,
                        help=f"number of random arenas (default {DEFAULT_SCENARIOS})")
    parser.add_argument("--first-scenario", type=common.seed0_int, default=None, help="seed of the first arena (default 0)")
    parser.add_argument("--physics", action="store_true",
                        help="run every job as the full closed-loop physics exploration of `tercap explore` "
                             "(minutes a run instead of seconds); arenas: random_arena.random_physics_scenario "
                             "(physics_SEED) unless --scenario-files")
    parser.add_argument("--scenario-files", nargs="+", default=None, metavar="F",
                        help="the arenas: these scenario YAML files or names (arena i is the i-th), instead of "
                             "random ones")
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
                        help="loky: worker processes (1: in this process); dask or ray without --scheduler: the "
                             "local cluster's workers (default 2)")
    parser.add_argument("--backend", choices=BACKENDS, default="loky",
                        help="joblib backend: loky (processes on this machine), dask (a Dask distributed "
                             "cluster) or ray (a Ray cluster; pip install 'tercap-drake[ray]'); default loky")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="with --backend dask: the scheduler's address (e.g. tcp://10.0.0.1:8786, as "
                             "`dask scheduler` prints it); with --backend ray: the Ray cluster's address (auto, "
                             "or ray://HOST:10001); default: a local cluster of --workers processes")
    parser.add_argument("--resume", action="store_true",
                        help="keep the (arena, planner, seed) runs already complete in OUT/sweep.csv, run only "
                             "the others and append their rows")
    parser.add_argument("--summarise", nargs="+", default=None, metavar="DIR",
                        help="run nothing: merge the sweep.csv of these folders (shards of one study) into one "
                             "summary.json and recall_vs_distance.png in --out")
    common.add_config_args(parser)
    parser.add_argument("--out", default="runs/sweep", help="output folder (default runs/sweep)")


def _study(args):
    """The study the flags describe (ConfigError for a usage error)."""
    from tercap_drake.config import ConfigError
    from tercap_drake.planning.planner import canonical_planner
    given = [p.strip() for p in args.planners.split(",") if p.strip()]
    bad = [p for p in given if canonical_planner(p) not in SWEEP_PLANNERS]
    if bad or not given:
        raise ConfigError(f"--planners: unknown {bad or given} (choose from {', '.join(SWEEP_PLANNERS)}; "
                          "adaptive is cmaes_value_weighted)")
    planners = tuple(dict.fromkeys(canonical_planner(p) for p in given))  # rows name the planner, not the alias
    overrides = {k: v for k, v in (("iterations", args.iterations), ("population", args.population)) if v}
    files = tuple(args.scenario_files or ())
    if files:
        given_flags = [f for f, v in (("--scenarios", args.scenarios), ("--first-scenario", args.first_scenario))
                       if v is not None]
        if given_flags:
            raise ConfigError(f"{', '.join(given_flags)}: not with --scenario-files (the arenas are the files)")
        import pathlib

        from tercap_drake.robot.scenario_catalog import load_scenario
        for f in files:  # now, not in a worker
            load_scenario(f)
        # a file by its absolute path: a worker may run in another folder (names stay names)
        files = tuple(str(pathlib.Path(f).resolve()) if pathlib.Path(f).is_file() else f for f in files)
        arenas = tuple(range(len(files)))
    else:
        n = DEFAULT_SCENARIOS if args.scenarios is None else args.scenarios
        first = args.first_scenario or 0
        if first + n - 1 > common.MAX_SEED:
            raise ConfigError(f"--first-scenario {first} + --scenarios {n}: arena seeds "
                              f"must stay at most {common.MAX_SEED}")
        arenas = tuple(range(first, first + n))
    config = study_config(args.config, args.overrides, physics=args.physics)
    return Study(arenas=arenas, planners=planners, seeds=args.seeds, budget_frac=args.budget_frac,
                 checkpoints=args.checkpoints, overrides=overrides, physics=args.physics, scenario_files=files,
                 config=config)


def run(args) -> int:
    from tercap_drake.config import ConfigError
    from tercap_drake.runs.sweep import run_study
    if args.summarise:
        if args.resume:
            raise ConfigError("--summarise runs nothing: not with --resume")
        rows, settings = merge_shards(args.summarise)
        out = common.make_out_dir(args.out)
        report(rows, out, {**settings, "shards": [str(d) for d in args.summarise]})
        print(f"summary: {out / 'summary.json'}\nplot: {out / 'recall_vs_distance.png'}")
        return 0
    if args.scheduler is not None and args.backend not in ("dask", "ray"):
        raise ConfigError(f"--scheduler {args.scheduler}: only with --backend dask or ray")
    study = _study(args)
    if study.physics and study.config.planner.worker == "process" and not (args.backend == "loky" and args.workers == 1):
        # (the spawned planner process of a job inside a loky worker dies at start: it inherits
        # loky's start method, which plain multiprocessing cannot find; Dask's workers are daemonic)
        raise ConfigError("planner.worker process: a physics job's planner process cannot start inside the "
                          "sweep's worker processes; use inline (the sweep's default) or thread, or --workers 1")
    out = common.make_out_dir(args.out)
    if study.physics:
        study.runs_dir = str((out / "runs").resolve())
    extra = {"physics": study.physics, "config": args.config, "set": list(args.overrides)}
    if study.scenario_files:
        extra["scenario_files"] = list(args.scenario_files)  # (as given)
    run_study(study, out, resume=args.resume, backend=args.backend, workers=args.workers, scheduler=args.scheduler,
              extra=extra)
    print(f"csv: {out / 'sweep.csv'}\nsummary: {out / 'summary.json'}\nplot: {out / 'recall_vs_distance.png'}")
    if study.physics:
        print(f"runs: {out / 'runs'} (each physics run's map, footfalls and metrics)")
    return 0
