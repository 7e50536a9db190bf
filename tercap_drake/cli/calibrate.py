"""``tercap calibrate``: rebuild the per-leg stiffness scale t_k (thesis 5.4.4, Table 5)."""

import sys

from tercap_drake.cli import common
from tercap_drake.perception.stiffness import DEFAULT_SCALE_FILE

HELP = "rebuild the per-leg stiffness scale t_k on the reference material (thesis 5.4.4)"


def add_arguments(parser) -> None:
    common.add_scenario_arg(parser, "mattress")
    parser.add_argument("--footfalls", type=common.positive_int, default=225,
                        help="footfalls to measure after the first gait cycle (thesis: 225)")
    parser.add_argument("--scale-out", default=str(DEFAULT_SCALE_FILE),
                        help="where to write the scale the pipeline loads (default: %(default)s;"
                             " a copy always goes to DIR/stiffness_scale.yaml)")
    common.add_output_args(parser, "runs/calibrate")


def run(args) -> int:
    from tercap_drake.runs.calibration import calibrate, format_table, plot_scale, scale_problem, write_scale

    scenario, config, out = common.setup(args)
    if args.footfalls < 6:
        raise SystemExit("tercap calibrate: --footfalls must be at least 6 (one per leg)")
    meshcat = common.meshcat_if_asked(args)
    # Calibrate against the raw regression: the scale being rebuilt must not feed itself.
    config.perception.extractor.scale_file = ""
    result = calibrate(scenario, config, args.footfalls, out_dir=out, meshcat=meshcat, replay=args.replay)
    print(format_table(result))
    plot_scale(out / "stiffness_scale.png", result)
    print(f"metrics: {out / 'metrics.json'}")  # written by calibrate()
    problem = scale_problem(result)
    if result["t_k"]:
        print(f"this run's scale: {write_scale(out / 'stiffness_scale.yaml', result)}")
    if problem:  # the scale the pipeline loads is kept as it was
        print(f"tercap calibrate: error: {problem}; {args.scale_out or 'no scale file'} left unchanged",
              file=sys.stderr)
        return 1
    if args.scale_out:
        print(f"stiffness scale: {write_scale(args.scale_out, result)}")
    return 0
