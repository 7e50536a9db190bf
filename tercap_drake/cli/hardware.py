"""``tercap hardware``: the pipeline on a HEBI Daisy, on hebi-py's imitation group, or in the loop
with the simulated Daisy standing in for the modules (``--sil``)."""

import math
import sys

from tercap_drake.cli import common
from tercap_drake.locomotion import paths

HELP = "run the pipeline on a HEBI Daisy (or hebi-py's imitation group, or the simulated Daisy in the loop)"
PLANNERS = ("cmaes", "cmaes_value_weighted", "adaptive", "lawnmower")


def add_arguments(parser) -> None:
    robot = parser.add_mutually_exclusive_group()
    robot.add_argument("--imitation", action="store_true",
                       help="drive hebi-py's imitation group (18 simulated modules, no physics) instead of the robot")
    robot.add_argument("--sil", action="store_true",
                       help="software in the loop: the simulated Daisy on --scenario stands in for the modules, "
                            "on the wall clock in a process of its own; its chassis pose is the tracker's")
    robot.add_argument("--dry-run", action="store_true",
                       help="only look the robot up and print what was found (sends no command)")
    parser.add_argument("--duration", type=common.positive_float, default=None,
                        help="wall seconds to run (default: 10, or for --path explore until the budget is walked, "
                             "at most 600)")
    parser.add_argument("--path", default="straight",
                        help="straight | turn | square | lawnmower | FILE | stand | explore (the closed-loop "
                             "exploration of tercap explore)")
    parser.add_argument("--length", type=common.finite_float, default=1.0, help="straight path length [m]")
    parser.add_argument("--planner", choices=PLANNERS, default=None,
                        help="with --path explore: the planner (default: the config's planner.kind, cmaes)")
    parser.add_argument("--budget-m", type=common.positive_float, default=None,
                        help="with --path explore: distance to walk [m] (default: planner.budget_fraction of the arena's "
                             "full lawnmower, as tercap explore)")
    parser.add_argument("--seed", type=common.seed_int, default=None,
                        help="with --path explore: planner seed (default: planner.planner.seed, 1)")
    common.add_scenario_arg(parser, "mattress")
    common.add_output_args(parser, "runs/hardware", replay=False)


def _pose_flags(args, config_localisation: str):
    """The pose source on the robot: an LCM tracker when configured, else leg odometry (the
    default 'camera' needs a tracker, which the robot has only through LCM); --sil's stand-in is
    the tracker, on this process's memq LCM."""
    if args.sil and config_localisation in ("camera", "lcm"):
        return [("perception.localisation", "lcm", "--sil"), ("perception.lcm_pose.url", "memq://", "--sil")]
    if config_localisation == "camera":
        return [("perception.localisation", "odometry", "hardware")]
    return []


def run(args) -> int:
    from tercap_drake.hardware_interface.dry_run import dry_run, make_imitation_group
    from tercap_drake.hardware_interface.hebi_system import connect_daisy
    from tercap_drake.hardware_interface.safety import HardwareStartupError
    from tercap_drake.messages import Path
    from tercap_drake.runs.hardware import run_hardware

    explore = args.path == "explore"
    if not explore and any(v is not None for v in (args.planner, args.budget_m, args.seed)):
        from tercap_drake.config import ConfigError
        raise ConfigError("--planner, --budget-m, --seed: only with --path explore")
    first = common.run_config(args)
    flags = _pose_flags(args, first.perception.localisation)
    if args.imitation or args.sil:
        flags.append(("hardware.require_module_info", False, "--imitation") if args.imitation else
                     ("hardware.require_module_info", True, "--sil"))
    flags += [(key, value, flag) for key, value, flag in (
        ("planner.kind", args.planner, "--planner"), ("planner.planner.distance_budget", args.budget_m, "--budget-m"),
        ("planner.planner.seed", args.seed, "--seed")) if value is not None]
    scenario, config, out = common.setup(args, flags)
    if explore:
        from tercap_drake.runs.exploration import with_budget
        config = with_budget(config, scenario)
    hw = config.hardware
    if args.dry_run:
        report = dry_run(hw)
        return 0 if report.ok else 1
    sil = None
    if args.imitation:
        group = make_imitation_group()
        common.log.info("hardware: hebi-py imitation group (18 modules, commands echoed as feedback, no physics)")
    elif args.sil:
        from tercap_drake.hardware_interface.sil import SilGroup
        common.log.info("hardware: software in the loop, the simulated Daisy on '%s' (starting its process...)",
                        scenario.name)
        group = sil = SilGroup(args.scenario, config.sim)
    else:
        try:
            group = connect_daisy(hw)
        except HardwareStartupError as e:
            print(f"tercap hardware: error: {e}\n  (`tercap hardware --dry-run` lists what the lookup sees; "
                  f"`--imitation` or `--sil` run the same loop without a robot)", file=sys.stderr)
            return 1
        common.log.info("hardware: connected to %d modules of family '%s'", group.size, hw.family)
    source = config.perception.localisation
    if source == "odometry":
        common.log.warning("pose source: leg odometry. It assumes stance feet do not move, so stiffness readings "
                           "cannot see sinkage (soft ground reads rigid); feed a tracker's pose over LCM: "
                           "--set perception.localisation=lcm (docs/commands/hardware.md)")
    else:
        common.log.info("pose source: %s (%s on %s)", source, config.perception.lcm_pose.channel,
                        config.perception.lcm_pose.url)
    if explore:
        path = None
    elif args.path == "stand":
        path = Path.from_array([[*scenario.start.xy, scenario.start.yaw]], id=1)
    else:
        path = paths.make_path(args.path, scenario, length=args.length, angle=math.pi / 2)
    duration = args.duration or (600.0 if explore else 10.0)
    meshcat = common.meshcat_if_asked(args)
    try:
        result = run_hardware(group, scenario, config, path=path, planner=explore, duration=duration, out_dir=out,
                              meshcat=meshcat, imitation=args.imitation, path_name=args.path, sil=sil)
    except HardwareStartupError as e:  # nothing was sent to the modules
        print(f"tercap hardware: error: {e}", file=sys.stderr)
        return 1
    finally:
        if sil is not None:
            sil.close()
    m = result.metrics
    if m["interrupted"]:
        common.log.warning("interrupted (%s): the robot was sent a hold; the log is kept", m.get("signal"))
    print(f"ran {m['duration_s']:.1f} s in {m['wall_time_s']:.1f} s wall: {m['commands_sent']} commands, "
          f"effective command rate {m['effective_command_rate_hz']:.1f} Hz (target {hw.rate_hz:.0f} Hz), "
          f"largest gap {m['command_gap_max_ms']:.1f} ms"
          + (f", {m['paths_planned']} paths planned, {m.get('distance_walked_m', 0):.1f} m walked" if explore else "")
          + (f", plant at {m['sil_realtime_factor']:.2f} x real time" if sil is not None else "")
          + (", FAULT: " + "; ".join(m["faults"]) if m["faulted"] else ""))
    if "footfalls" in m:
        print(f"  footfalls {m['footfalls']} (accepted {m['accepted']})"
              + (f", buried objects found {sum(o['found'] for o in m['objects'])}/{len(m['objects'])}"
                 if "objects" in m else ""))
    print(f"  log: {out / 'run_log.jsonl'}  (tercap replay {out / 'run_log.jsonl'})\n  metrics: {out / 'metrics.json'}")
    return 1 if m["faulted"] or m.get("sil_fell") else (result.status if m["interrupted"] else 0)
