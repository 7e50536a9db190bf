"""``tercap replay LOG``: a recorded run through observer, EFSM, stiffness extractor and GP mapper
offline, writing the same outputs as a live run (footfalls.csv, map.npz, map.png)."""

import pathlib

import yaml

from tercap_drake.cli import common
from tercap_drake.config import ConfigError, load_typed

HELP = "feed a recorded log through the perception and mapping stages offline"


def add_arguments(parser) -> None:
    parser.add_argument("log", metavar="LOG", help="a run log (JSON lines) written with --log or by tercap hardware")
    parser.add_argument("--out", default="runs/replay", help="output folder (default: runs/replay)")
    parser.add_argument("--config", default=None,
                        help="run configuration YAML (default: the configuration recorded in the log)")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="set one configuration key, after the log's or --config's (repeatable)")
    parser.add_argument("--scenario", default=None,
                        help="scenario for the map grid and ground truth (default: the log's, if built in)")
    parser.add_argument("--repair", action="store_true",
                        help="leave bad samples out (out of order, duplicated, non-finite, missing fields, "
                             "lines that are not records) and say how many, instead of refusing the log")


# Keys older logs recorded that are derived now, not set (the extractor's Check 2 timing).
_DERIVED = {"perception": {"extractor": ("half_cycle", "wait_allowance")}}


def config_from_log(header: dict, overrides=(), label: str = "run log header"):
    from tercap_drake.config import set_key
    from tercap_drake.run_config import RunConfig
    cfg = header.get("config") or {}
    if not isinstance(cfg, dict):
        raise ConfigError(f"{label}: config: expected a mapping of keys, got {type(cfg).__name__}")
    for section, subs in _DERIVED.items():
        for sub, keys in subs.items():
            for k in keys:
                part = cfg.get(section)
                part = part.get(sub) if isinstance(part, dict) else None
                if isinstance(part, dict):
                    part.pop(k, None)
    config = load_typed(RunConfig, text=yaml.safe_dump(cfg), label=f"{label} config") if cfg else RunConfig()
    for key, value, flag in overrides:
        set_key(config, key, value, label=flag)
    try:
        return config.validate()
    except ConfigError as e:
        raise ConfigError(f"{label} config: {e}" if not overrides else str(e)) from None


def run(args) -> int:
    from tercap_drake.hardware_interface.run_log import read_run_log
    from tercap_drake.robot import scenario as scn
    from tercap_drake.robot import scenario_catalog
    from tercap_drake.run_config import load_run_config
    from tercap_drake.runs.replay import run_replay

    path = pathlib.Path(args.log)
    if not path.is_file():
        raise ConfigError(f"{path}: no such run log")
    scenario = scenario_catalog.load_scenario(args.scenario) if args.scenario else None  # a bad --scenario: exit 2 first
    try:
        log = read_run_log(path, repair=args.repair)
    except (ValueError, OSError) as e:
        raise ConfigError(str(e)) from None
    if len(log) == 0:
        raise ConfigError(f"{path}: no sample to replay" + (f" ({log.skipped} bad samples left out)" if log.skipped else ""))
    if log.X_MB is None:
        raise ConfigError(f"{path}: the log has no X_MB samples, so foot positions cannot be put in the map frame")
    from tercap_drake.config import parse_assignment
    overrides = [(*parse_assignment(text), "--set") for text in args.overrides]
    config = (load_run_config(args.config, overrides) if args.config
              else config_from_log(log.header, overrides, label=f"{path}:1 (header)"))
    name = log.header.get("scenario") or ""
    if scenario is None and isinstance(name, str) and name in scn.available_scenarios():
        scenario = scn.load_scenario(name)
    out = common.make_out_dir(args.out)
    if log.skipped:
        print(f"{path}: left out {log.skipped} bad samples ("
              + ", ".join(f"{k} {n}" for k, n in sorted(log.skipped_by.items())) + ")")
    result = run_replay(log, config, scenario, out_dir=out, log_name=path.name)
    m = result.metrics
    print(f"replayed {len(log)} samples ({m['replayed_s']:.1f} s) from {path}: {m['footfalls']} footfalls, "
          f"{m['accepted']} accepted, map of {m['map_observations']} observations")
    for f in ("footfalls.csv", "map.npz", "map.png", "metrics.json"):
        print(f"  {out / f}")
    return common.run_status(result)
