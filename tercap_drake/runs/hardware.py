"""Runs on the HEBI Daisy (``tercap hardware``): the pipeline with the HEBI system as the robot
block, paced on the wall clock, logged as it goes.

Stage: runs (a recipe on :class:`tercap_drake.runs.run.Run` with the hardware robot block).
"""

from __future__ import annotations


def run_hardware(group, scenario, config, *, path=None, planner: bool = False, duration: float = 10.0,
                 out_dir=None, meshcat=None, imitation: bool = False, progress=None, path_name: str = ""):
    """Walk ``path`` (or explore with the planner) on the robot behind ``group`` for ``duration``
    wall seconds; the run log ``run_log.jsonl`` is written as it goes (``tercap replay`` rebuilds
    footfalls and map from it). Raises HardwareStartupError before anything is sent when the
    robot refuses to start; returns the RunResult (metrics: commands, rates, faults)."""
    import pathlib

    from tercap_drake.hardware_interface.safety import HardwareStartupError
    from tercap_drake.runs.run import Run, RunSpec
    spec = RunSpec("hardware", config, scenario, robot="hardware", group=group, path=path, planner=planner,
                   duration=duration, stop_when_done=False, out_dir=out_dir, meshcat=meshcat, realtime_rate=1.0,
                   log_path=pathlib.Path(out_dir) / "run_log.jsonl" if out_dir else None)
    run = Run(spec)  # (refused starts are written to the run log by Run)
    if run.writer is not None:
        run.writer.write_event(0.0, "run", {"imitation": bool(imitation), "path": path_name})
    try:
        run.advance(progress)  # Initialize reads the first feedback: it refuses a bad start
    except HardwareStartupError as e:  # nothing was sent to the modules
        if run.writer is not None:
            run.writer.write_event(0.0, "startup_refused", {"error": str(e)})
        run.close()
        raise
    robot = run.pipe.robot
    status = robot.status(robot.GetMyContextFromRoot(run.simulator.get_context()))
    base = run.base_metrics()
    hw = config.hardware
    wall = base["wall_time_s"]
    metrics = {"imitation": imitation, "duration_s": base["sim_time_s"], "wall_time_s": wall,
               "commands_sent": status["commands_sent"],
               "effective_command_rate_hz": status["commands_sent"] / max(wall, 1e-9),
               "control_rate_hz": hw.rate_hz, "fresh_feedback_samples": status["fresh_samples"],
               "faulted": status["faulted"], "faults": [str(f) for f in robot.fault_events],
               "interrupted": base["interrupted"], "error": base["error"],
               "log": str(spec.log_path) if spec.log_path else None,
               "pose_source": config.perception.localisation}
    for k in ("footfalls", "accepted", "rejected_by"):
        if k in base:
            metrics[k] = base[k]
    return run.finish(metrics)
