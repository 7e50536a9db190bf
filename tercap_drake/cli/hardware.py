"""``tercap hardware``: the pipeline on a HEBI Daisy, or on hebi-py's imitation group."""

import math
import sys

from tercap_drake.cli import common
from tercap_drake.locomotion import paths

HELP = "run the pipeline on a HEBI Daisy (or hebi-py's imitation group)"


def add_arguments(parser) -> None:
    parser.add_argument("--imitation", action="store_true",
                        help="drive hebi-py's imitation group (18 simulated modules, no physics) instead of the robot")
    parser.add_argument("--dry-run", action="store_true",
                        help="only look the robot up and print what was found (sends no command)")
    parser.add_argument("--duration", type=common.positive_float, default=10.0, help="seconds to run (wall clock)")
    parser.add_argument("--path", default="straight",
                        help="straight | turn | square | lawnmower | FILE | stand (default: straight)")
    parser.add_argument("--length", type=common.finite_float, default=1.0, help="straight path length [m]")
    common.add_scenario_arg(parser, "mattress")
    common.add_output_args(parser, "runs/hardware", replay=False)


def run(args) -> int:
    from tercap_drake.hardware_interface.dry_run import dry_run, make_imitation_group
    from tercap_drake.hardware_interface.hebi_system import connect_daisy
    from tercap_drake.hardware_interface.safety import HardwareStartupError
    from tercap_drake.messages import Path
    from tercap_drake.runs.hardware import run_hardware

    # The CLI has no external pose source to connect to the camera chain's X_OP port: it runs
    # the vision-denied leg odometry (the camera chain exports X_OP for a tracker). The imitation
    # group answers no info request.
    flags = [("perception.localisation", "odometry", "hardware")]
    if args.imitation:
        flags.append(("hardware.require_module_info", False, "--imitation"))
    scenario, config, out = common.setup(args, flags)
    hw = config.hardware
    if args.dry_run:
        report = dry_run(hw)
        return 0 if report.ok else 1
    if args.imitation:
        group = make_imitation_group()
        print("hardware: hebi-py imitation group (18 modules, commands echoed as feedback, no physics)")
    else:
        try:
            group = connect_daisy(hw)
        except HardwareStartupError as e:
            print(f"tercap hardware: error: {e}\n  (`tercap hardware --dry-run` lists what the lookup sees; "
                  f"`--imitation` runs the same loop without a robot)", file=sys.stderr)
            return 1
        print(f"hardware: connected to {group.size} modules of family '{hw.family}'")
    if args.path == "stand":
        path = Path.from_array([[*scenario.start.xy, scenario.start.yaw]], id=1)
    else:
        path = paths.make_path(args.path, scenario, length=args.length, angle=math.pi / 2)
    meshcat = common.meshcat_if_asked(args)
    try:
        result = run_hardware(group, scenario, config, path=path, duration=args.duration, out_dir=out,
                              meshcat=meshcat, imitation=args.imitation, path_name=args.path)
    except HardwareStartupError as e:  # nothing was sent to the modules
        print(f"tercap hardware: error: {e}", file=sys.stderr)
        return 1
    m = result.metrics
    if m["interrupted"]:
        print("interrupted: the modules stop within one command lifetime; the log is kept")
    print(f"ran {m['duration_s']:.1f} s in {m['wall_time_s']:.1f} s wall: {m['commands_sent']} commands, "
          f"effective command rate {m['effective_command_rate_hz']:.1f} Hz (target {hw.rate_hz:.0f} Hz)"
          + (", FAULT: " + "; ".join(m["faults"]) if m["faulted"] else ""))
    print(f"  log: {out / 'run_log.jsonl'}  (tercap replay {out / 'run_log.jsonl'})\n  metrics: {out / 'metrics.json'}")
    return 1 if m["faulted"] else 0
