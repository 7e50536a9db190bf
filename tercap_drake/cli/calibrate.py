"""``tercap calibrate``: rebuild the per-leg stiffness scale t_k (thesis 5.4.4, Table 5)."""

from tercap_drake.cli import common
from tercap_drake.config import ConfigError
from tercap_drake.perception.stiffness import installed_scale_file

HELP = "rebuild the per-leg stiffness scale t_k on the reference material (thesis 5.4.4)"


def add_arguments(parser) -> None:
    common.add_scenario_arg(parser, "mattress")
    parser.add_argument("--footfalls", type=common.positive_int, default=225,
                        help="footfalls to measure after the first gait cycle (thesis: 225)")
    parser.add_argument("--install", action="store_true",
                        help="adopt the new scale as the one every later run loads (writes it to "
                             "$TERCAP_DATA_DIR, default ~/.local/share/tercap; the scale always goes to "
                             "DIR/stiffness_scale.yaml)")
    parser.add_argument("--scale-out", default=None,
                        help="also write the scale to this file (e.g. a checkout's models/stiffness_scale.yaml)")
    common.add_output_args(parser, "runs/calibrate")


def run(args) -> int:
    from tercap_drake.runs.calibration import (
        calibrate,
        format_table,
        plot_scale,
        scale_problem,
        write_scale,
    )
    from tercap_drake.runs.walking import warmup_time

    # Calibrate against the raw regression: the scale being rebuilt must not feed itself.
    if args.footfalls < 6:
        raise ConfigError(f"--footfalls: must be at least 6 (one per leg), got {args.footfalls}")
    scenario, config, out = common.setup(args, [("perception.extractor.scale_file", "", "calibrate")])
    meshcat = common.meshcat_if_asked(args)
    bar = common.SimProgress(args.footfalls, "calibrate", unit="footfalls")

    def progress(run):
        bar(sum(r["time"] > warmup_time(config.gait) for r in run.footfall_log.rows))
    try:
        result = calibrate(scenario, config, args.footfalls, out_dir=out, meshcat=meshcat, replay=args.replay,
                           progress=progress)
    finally:
        bar.close()
    print(format_table(result))
    plot_scale(out / "stiffness_scale.png", result)
    print(f"metrics: {out / 'metrics.json'}")  # written by calibrate()
    problem = scale_problem(result)
    if result["t_k"]:
        print(f"this run's scale: {write_scale(out / 'stiffness_scale.yaml', result)}")
    targets = ([installed_scale_file()] if args.install else []) + ([args.scale_out] if args.scale_out else [])
    if problem:  # the scale the pipeline loads is kept as it was
        kept = ", ".join(map(str, targets)) or "the scale the pipeline loads"
        common.log.error("no scale: %s; %s left unchanged", problem, kept)
        return 1
    for target in targets:
        print(f"stiffness scale: {write_scale(target, result)}")
    if args.install:
        print("installed: every later run loads this scale (perception.extractor.scale_file: auto); "
              f"delete {installed_scale_file()} to go back to the package's")
    elif result["t_k"]:
        print(f"to use it: tercap calibrate ... --install, or --set perception.extractor.scale_file="
              f"{out / 'stiffness_scale.yaml'}")
    return 0
