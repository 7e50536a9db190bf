"""``tercap explore``: the main job, closed-loop exploration with the GP map and a planner."""

from tercap_drake.cli import common
from tercap_drake.runs.records import write_json

HELP = "the main job: closed-loop exploration with the GP map and the CMA-ES planner"
PLANNERS = ("cmaes", "adaptive", "lawnmower")


def add_arguments(parser) -> None:
    common.add_scenario_arg(parser, "majority_mattress")
    parser.add_argument("--planner", choices=PLANNERS, default="adaptive",
                        help="cmaes (thesis objective, eq. 12), adaptive (variance weighted by the "
                             "chance of stiff ground) or lawnmower (the thesis' predetermined path)")
    parser.add_argument("--budget-m", type=common.positive_float, default=None,
                        help="distance to walk [m] (default: the config's planner.planner.distance_budget, "
                             "or 12 m)")
    parser.add_argument("--seed", type=common.positive_int, default=None, help="planner seed (positive integer)")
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

    scenario, config, out = common.setup(args)
    config.planner.kind = args.planner
    if args.budget_m is not None:
        config.planner.planner.distance_budget = args.budget_m
    elif not config.planner.planner.distance_budget:
        config.planner.planner.distance_budget = 12.0
    if args.seed is not None:
        config.planner.planner.seed = args.seed
    if args.measurement_model:
        return _run_measurement_model(args, scenario, config, out)
    meshcat = common.meshcat_if_asked(args)
    m = run_explore(scenario, config, duration=args.duration, meshcat=meshcat, out_dir=out, log_path=args.log)
    for k in ("_sim", "_log", "_recorder", "_map"):
        m.pop(k)
    _report(m, out, f"with {m['planner']}: walked {m['distance_walked_m']:.1f} m in {m['sim_time_s']:.0f} s "
                    f"simulated ({m['wall_time_s']:.0f} s wall, RTF {m['realtime_factor']:.2f})", "replay.html")
    return common.run_status(m)


def _run_measurement_model(args, scenario, config, out) -> int:
    from tercap_drake.config import ConfigError
    from tercap_drake.runs.exploration import run_explore_measurement_model
    unused = [f for f, v in (("--meshcat", args.meshcat), ("--log", args.log), ("--duration", args.duration)) if v]
    if unused:
        raise ConfigError(f"{', '.join(unused)}: not with --measurement-model (nothing is simulated)")
    m = run_explore_measurement_model(scenario, config, out_dir=out)
    _report(m, out, f"with {m['planner']} (measurement model, no physics): walked {m['distance_walked_m']:.1f} m "
                    f"in {m['wall_time_s']:.1f} s wall, {m['paths_planned']} paths planned")
    return 0


def _report(m: dict, out, how: str, *extra_files: str) -> None:
    """Write metrics.json and print the run's summary and files."""
    write_json(out / "metrics.json", m)
    found = sum(o["found"] for o in m["objects"])
    print(f"explored {m['scenario']} {how}")
    print(f"  footfalls {m['footfalls']} (accepted {m['accepted']}), buried objects found {found}/{len(m['objects'])}"
          f" (recall {m['recall']:.2f}), false-positive blobs {m['false_positive_blobs']}, IoU {m['iou_stiff']:.2f}")
    for name in ("metrics.json", "map.png", "map.npz", "footfalls.csv", "footfalls.png", *extra_files):
        print(f"  {out / name}")
