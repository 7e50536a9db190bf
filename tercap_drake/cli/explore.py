"""``tercap explore``: the main job, closed-loop exploration with the GP map and a planner."""

from tercap_drake.cli import common

HELP = "the main job: closed-loop exploration with the GP map and the CMA-ES planner"
PLANNERS = ("cmaes", "cmaes_value_weighted", "adaptive", "greedy", "random", "lawnmower")


def add_arguments(parser) -> None:
    common.add_scenario_arg(parser, "majority_mattress")
    parser.add_argument("--planner", choices=PLANNERS, default=None,
                        help="cmaes (thesis objective, eq. 12), cmaes_value_weighted (alias adaptive: "
                             "variance weighted by how undecided the stiff call is), greedy (the best of fixed "
                             "local paths), random (random local paths) or lawnmower (the thesis' "
                             "predetermined path); default: the config's planner.kind (cmaes)")
    parser.add_argument("--budget-m", type=common.positive_float, default=None,
                        help="distance to walk [m] (default: planner.budget_fraction, 0.9, of the arena's full "
                             "lawnmower path: 27.5 m on the built-in 4.6 m arenas)")
    parser.add_argument("--seed", type=common.seed_int, default=None,
                        help="planner seed (positive integer; default: the config's planner.planner.seed, 1)")
    parser.add_argument("--duration", type=common.positive_float, default=None, help="cap on simulated seconds")
    parser.add_argument("--log", default=None, metavar="FILE",
                        help="record a run log (robot outputs, X_MB, footfalls) for `tercap replay`")
    parser.add_argument("--measurement-model", action="store_true",
                        help="skip the physics: footholds from the gait geometry along each planned path, "
                             "rho drawn from the scenario's ground truth with the physics runs' noise "
                             "(seconds instead of minutes; for planner studies, see `tercap sweep`)")
    common.add_output_args(parser, "runs/explore", replay=False)


def run(args) -> int:
    from tercap_drake.runs.exploration import run_explore

    flags = [(key, value, flag) for key, value, flag in (
        ("planner.kind", args.planner, "--planner"), ("planner.planner.distance_budget", args.budget_m, "--budget-m"),
        ("planner.planner.seed", args.seed, "--seed")) if value is not None]
    scenario, config, out = common.setup(args, flags)
    from tercap_drake.runs.exploration import with_budget
    config = with_budget(config, scenario)
    if args.measurement_model:
        return _run_measurement_model(args, scenario, config, out)
    from tercap_drake.runs.exploration import explore_duration, walked_m
    meshcat = common.meshcat_if_asked(args)
    sim_time = [0.0]
    bar = common.SimProgress(config.planner.planner.distance_budget, f"explore {config.planner.kind}",
                             unit="m walked", status=lambda: f"{sim_time[0]:.1f} sim s")

    def progress(run):  # the job ends when the budget is walked: progress in metres
        sim_time[0] = run.time
        bar(walked_m(run))
    try:
        result = run_explore(scenario, config, duration=args.duration or explore_duration(config), meshcat=meshcat,
                             out_dir=out, log_path=args.log, progress=progress)
    finally:
        bar.close()
    m = result.metrics
    _report(m, out, f"with {m['planner']}: walked {m['distance_walked_m']:.1f} m in {m['sim_time_s']:.0f} s "
                    f"simulated ({m['wall_time_s']:.0f} s wall, RTF {m['realtime_factor']:.2f})",
                    *(f for f in ("config.yaml", "replay.html") if f in result.files))
    return common.run_status(result)


def _run_measurement_model(args, scenario, config, out) -> int:
    from tercap_drake.config import ConfigError
    from tercap_drake.runs.exploration import run_explore_measurement_model
    unused = [f for f, v in (("--meshcat", args.meshcat), ("--log", args.log), ("--duration", args.duration)) if v]
    if unused:
        raise ConfigError(f"{', '.join(unused)}: not with --measurement-model (nothing is simulated)")
    result = run_explore_measurement_model(scenario, config, out_dir=out)
    m = result.metrics
    if m["interrupted"]:
        print(f"interrupted ({m['signal']}): the map so far is written")
    _report(m, out, f"with {m['planner']} (measurement model, no physics): walked {m['distance_walked_m']:.1f} m "
                    f"in {m['wall_time_s']:.1f} s wall, {m['paths_planned']} paths planned", "config.yaml")
    return result.status if m["interrupted"] else 0


def _report(m: dict, out, how: str, *extra_files: str) -> None:
    """Print the run's summary and files (the run wrote them, metrics.json too)."""
    found = sum(o["found"] for o in m["objects"])
    objects = (f"buried objects found {found}/{len(m['objects'])} (recall {m['recall']:.2f})" if m["objects"]
               else "no buried objects in the scenario")
    print(f"explored {m['scenario']} {how}")
    print(f"  footfalls {m['footfalls']} (accepted {m['accepted']}), {objects}, "
          f"false-positive blobs {m['false_positive_blobs']}, IoU {m['iou_stiff']:.2f}")
    for name in ("metrics.json", "map.png", "map.npz", "footfalls.csv", "footfalls.png", *extra_files):
        print(f"  {out / name}")
