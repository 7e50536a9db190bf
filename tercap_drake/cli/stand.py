"""``tercap stand``: the static contact experiment (thesis 5.3.3, Tables 1-3)."""

from tercap_drake.cli import common
from tercap_drake.runs.static_contact import (
    StaticContactConfig,
    format_table,
    run_static_contact,
)

HELP = "static contact experiment: observer GRFs vs Drake contact forces (thesis 5.3.3)"


def add_arguments(parser) -> None:
    common.add_scenario_arg(parser, "flat_floor")
    common.add_output_args(parser, "runs/stand")
    parser.add_argument("--lift", type=common.positive_float, default=StaticContactConfig.lift_height,
                        help="how high the raised tripod's feet go [m]")


def run(args) -> int:
    scenario, config, out = common.setup(args)
    meshcat = common.meshcat_if_asked(args)
    cfg = StaticContactConfig(lift_height=args.lift)
    bar = common.SimProgress(6.5, "stand")
    try:
        result = run_static_contact(scenario, config, cfg, meshcat=meshcat, progress=lambda run: bar(run.time),
                                    out_dir=out, replay=args.replay)
    finally:
        bar.close()
    if "replay.html" in result.files:
        print(f"replay: {result.files['replay.html']}")
    print(format_table(result.metrics))
    print(f"\nmetrics: {result.files['metrics.json']}")
    return common.run_status(result)
