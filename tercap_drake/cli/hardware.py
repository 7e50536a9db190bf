"""``tercap hardware``: the pipeline on a HEBI Daisy, or on hebi-py's imitation group."""

import dataclasses
import math
import sys
import time

from tercap_drake.locomotion import paths
from tercap_drake.cli import common
from tercap_drake.runs.records import write_json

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
    from tercap_drake.diagrams.hardware import HardwareDiagram
    from tercap_drake.hardware_interface.dry_run import dry_run, make_imitation_group
    from tercap_drake.hardware_interface.hebi_system import connect_daisy
    from tercap_drake.hardware_interface.safety import HardwareStartupError
    from tercap_drake.hardware_interface.run_log import RunLogWriter
    from tercap_drake.messages import Path

    scenario, config, out = common.setup(args)
    hw = config.hardware
    if args.dry_run:
        report = dry_run(hw)
        return 0 if report.ok else 1
    if args.imitation:
        group = make_imitation_group()
        hw.require_module_info = False  # the imitation group answers no info request
        print("hardware: hebi-py imitation group (18 modules, commands echoed as feedback, no physics)")
    else:
        try:
            group = connect_daisy(hw)
        except HardwareStartupError as e:
            print(f"tercap hardware: error: {e}\n  (`tercap hardware --dry-run` lists what the lookup sees; "
                  f"`--imitation` runs the same loop without a robot)", file=sys.stderr)
            return 1
        print(f"hardware: connected to {group.size} modules of family '{hw.family}'")
    # The CLI has no external pose source to connect to the camera chain's X_OP port: it runs
    # the vision-denied leg odometry (diagrams.hardware.HardwareDiagram takes a T265 source).
    config.perception.localisation = "odometry"
    with RunLogWriter(out / "run_log.jsonl", source="hardware", rate_hz=config.perception.efsm.rate_hz,
                      scenario=scenario.name, config=dataclasses.asdict(config)) as writer:
        writer.write_event(0.0, "run", {"imitation": bool(args.imitation), "path": args.path})
        meshcat = common.meshcat_if_asked(args)
        try:
            hd = HardwareDiagram(group, scenario, config, meshcat=meshcat, event_sink=writer.write_event)
            hd.add_gait()
            if args.path == "stand":
                path = Path.from_array([[*scenario.start.xy, scenario.start.yaw]], id=1)
            else:
                path = paths.make_path(args.path, scenario, length=args.length, angle=math.pi / 2)
            hd.add_fixed_path(path)
            hd.add_mapper()
            hd.add_run_logger(writer, config.perception.efsm.rate_hz)
            _, simulator = hd.build()
            simulator.Initialize()  # reads the first feedback: refuses to start on none or a bad one
        except HardwareStartupError as e:  # nothing was sent to the modules
            writer.write_event(0.0, "startup_refused", {"error": str(e)})
            print(f"tercap hardware: error: {e}", file=sys.stderr)
            return 1
        wall0 = time.time()
        try:
            simulator.AdvanceTo(args.duration)
        except KeyboardInterrupt:
            print("interrupted: the modules stop within one command lifetime; the log is kept")
    wall = time.time() - wall0
    ctx = hd.robot.GetMyContextFromRoot(simulator.get_context())
    status = hd.robot.status(ctx)
    sim_t = simulator.get_context().get_time()
    rate = status["commands_sent"] / max(wall, 1e-9)
    metrics = {"imitation": args.imitation, "duration_s": sim_t, "wall_time_s": wall,
               "commands_sent": status["commands_sent"], "effective_command_rate_hz": rate,
               "control_rate_hz": hw.rate_hz, "fresh_feedback_samples": status["fresh_samples"],
               "faulted": status["faulted"], "faults": [str(f) for f in hd.robot.fault_events],
               "log": str(out / "run_log.jsonl")}
    write_json(out / "metrics.json", metrics)
    print(f"ran {sim_t:.1f} s in {wall:.1f} s wall: {status['commands_sent']} commands, "
          f"effective command rate {rate:.1f} Hz (target {hw.rate_hz:.0f} Hz)"
          + (", FAULT: " + "; ".join(metrics["faults"]) if status["faulted"] else ""))
    print(f"  log: {out / 'run_log.jsonl'}  (tercap replay {out / 'run_log.jsonl'})\n  metrics: {out / 'metrics.json'}")
    return 1 if status["faulted"] else 0
