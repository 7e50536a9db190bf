"""``tercap stand``: the static contact experiment (thesis 5.3.3, Tables 1-3)."""

from tercap_drake.cli import common
from tercap_drake.runs.records import write_json
from tercap_drake.runs.static_contact import StaticContactConfig, format_table, run_static_contact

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
    metrics = run_static_contact(scenario, config.sim, cfg, meshcat=meshcat, progress=bar)
    bar.close()
    sim = metrics.pop("_sim")
    if args.replay:
        path = sim.save_replay(args.replay)
        print(f"replay: {path}")
    print(format_table(metrics))
    path = write_json(out / "metrics.json", metrics)
    print(f"\nmetrics: {path}")
    return 0
