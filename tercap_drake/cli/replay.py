"""``tercap replay LOG``: a recorded run through observer, EFSM, stiffness extractor and GP mapper
offline, writing the same outputs as a live run (footfalls.csv, map.npz, map.png)."""

import pathlib
import time

import yaml

from tercap_drake.cli import common
from tercap_drake.config import ConfigError, load_typed
from tercap_drake.runs.records import write_json

HELP = "feed a recorded log through the perception and mapping stages offline"


def add_arguments(parser) -> None:
    parser.add_argument("log", metavar="LOG", help="a run log (JSON lines) written with --log or by tercap hardware")
    parser.add_argument("--out", default="runs/replay", help="output folder (default: runs/replay)")
    parser.add_argument("--config", default=None,
                        help="run configuration YAML (default: the configuration recorded in the log)")
    parser.add_argument("--scenario", default=None,
                        help="scenario for the map grid and ground truth (default: the log's, if built in)")


def config_from_log(header: dict):
    from tercap_drake.run_config import RunConfig
    cfg = header.get("config") or {}
    if not cfg:
        return RunConfig().validate()
    return load_typed(RunConfig, text=yaml.safe_dump(cfg), label="run log header config").validate()


def run(args) -> int:
    from tercap_drake.diagrams.replay import ReplayDiagram
    from tercap_drake.hardware_interface.run_log import read_run_log
    from tercap_drake.robot import scenario as scn
    from tercap_drake.runs.footfall_log import FootfallLog
    from tercap_drake.runs.plots import footfall_map
    from tercap_drake.run_config import load_run_config
    from tercap_drake.runs.walking import write_map_outputs

    path = pathlib.Path(args.log)
    if not path.is_file():
        raise ConfigError(f"{path}: no such run log")
    try:
        log = read_run_log(path)
    except ValueError as e:
        raise ConfigError(str(e)) from None
    if log.X_MB is None:
        raise ConfigError(f"{path}: the log has no X_MB samples, so foot positions cannot be put in the map frame")
    config = load_run_config(args.config) if args.config else config_from_log(log.header)
    name = args.scenario or log.header.get("scenario") or ""
    scenario = scn.load_scenario(name) if name and (name in scn.available_scenarios() or pathlib.Path(name).is_file()) else None
    grid = scn.map_grid(scenario if scenario is not None else scn.Scenario())
    out = common.make_out_dir(args.out)
    rep = ReplayDiagram(log, config, grid)
    _, simulator = rep.build()
    simulator.Initialize()
    ff = FootfallLog(rep, out / "footfalls.csv", truth=False, scenario=scenario)
    wall0 = time.time()
    t, end = 0.0, rep.robot.end_time
    while t < end:
        t = min(end, t + 0.1)
        simulator.AdvanceTo(t)
        ff.poll()
    ff.close()
    smap = rep.eval(rep.mapper, "stiffness_map")
    walked = log.X_MB[:, :2, 3] if log.X_MB is not None else None
    write_map_outputs(out, smap, scenario, ff, walked, title=f"tercap replay {path.name}")
    if scenario is not None:
        footfall_map(out / "footfalls.png", scenario, ff.rows, walked, title=f"Replayed footfalls ({path.name})")
    metrics = {"log": str(path), "source": log.header.get("source"), "scenario": name, "samples": len(log),
               "log_truncated": log.truncated, "replayed_s": end, "wall_time_s": time.time() - wall0,
               "footfalls": len(ff.rows), "accepted": sum(bool(r["accepted"]) for r in ff.rows),
               "map_observations": int(smap.n_obs)}
    write_json(out / "metrics.json", metrics)
    print(f"replayed {len(log)} samples ({end:.1f} s) from {path}: {metrics['footfalls']} footfalls, "
          f"{metrics['accepted']} accepted, map of {smap.n_obs} observations")
    for f in ("footfalls.csv", "map.npz", "map.png", "metrics.json"):
        print(f"  {out / f}")
    return 0
