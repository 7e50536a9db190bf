"""``tercap walk``: walk a path with the tripod gait on a scenario and judge the walk."""

import math

from tercap_drake.cli import common
from tercap_drake.locomotion import paths

HELP = "walk a path with the tripod gait and measure the footfalls"


def add_arguments(parser) -> None:
    parser.add_argument("--path", default="straight",
                        help="straight | turn | square | lawnmower | FILE (waypoints: YAML, or .csv rows x, y[, yaw])")
    common.add_scenario_arg(parser, "flat_floor")
    parser.add_argument("--duration", type=common.positive_float, default=None,
                        help="simulated seconds (default: long enough to finish the path)")
    parser.add_argument("--length", type=common.finite_float, default=2.0, help="straight path length [m]")
    parser.add_argument("--angle", type=common.finite_float, default=90.0, help="turn angle [deg]")
    parser.add_argument("--side", type=common.positive_float, default=1.0, help="square side [m]")
    parser.add_argument("--spacing", type=common.positive_float, default=0.5, help="lawnmower lane spacing [m]")
    parser.add_argument("--log", default=None, metavar="FILE",
                        help="record a run log (robot outputs, X_MB, footfalls) for `tercap replay`")
    common.add_output_args(parser, "runs/walk")


def run(args) -> int:
    from tercap_drake.runs.walking import estimate_duration, run_walk
    scenario, config, out = common.setup(args)
    path = paths.make_path(args.path, scenario, length=args.length, angle=math.radians(args.angle),
                           side=args.side, spacing=args.spacing)
    meshcat = common.meshcat_if_asked(args)
    duration = args.duration or estimate_duration(path, config.gait)
    bar = common.SimProgress(duration, f"walk {args.path}")
    try:
        result = run_walk(scenario, config, path, path_name=args.path, duration=duration, meshcat=meshcat,
                          out_dir=out, replay=args.replay, log_path=args.log, progress=lambda run: bar(run.time))
    finally:
        bar.close()
    metrics = result.metrics
    keys = ("sim_time_s", "wall_time_s", "realtime_factor", "distance_m", "mean_speed_mps",
            "final_position_error_m", "final_heading_error_rad", "max_heading_error_rad",
            "min_body_height_m", "fell", "footfalls", "accepted", "classification_accuracy",
            "classification_accuracy_interior", "efsm_complete_fraction", "odometry_drift_m")
    for k in keys:
        v = metrics.get(k)
        print(f"  {k:32s} {v:.4f}" if isinstance(v, float) else f"  {k:32s} {v}")
    print(f"metrics: {out / 'metrics.json'}\ntrajectory: {out / 'trajectory.csv'}\n"
          f"footfalls: {out / 'footfalls.csv'}\ntop view: {out / 'top_view.png'}\n"
          f"footfall map: {out / 'footfalls.png'}")
    return common.run_status(result)
