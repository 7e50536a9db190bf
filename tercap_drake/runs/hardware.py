"""Runs on the HEBI Daisy (``tercap hardware``): the pipeline with the HEBI system as the robot
block, paced on the wall clock, logged as it goes.

Stage: runs (a recipe on :class:`tercap_drake.runs.run.Run` with the hardware robot block).
"""

from __future__ import annotations


def run_hardware(group, scenario, config, *, path=None, planner: bool = False, duration: float = 10.0,
                 out_dir=None, meshcat=None, imitation: bool = False, progress=None, path_name: str = "",
                 sil=None, clock=None):
    """Walk ``path`` (or explore with the planner) on the robot behind ``group`` for ``duration``
    wall seconds; the run log ``run_log.jsonl`` is written as it goes (``tercap replay`` rebuilds
    footfalls and map from it). The run stops at a fault (the robot holds); however it ends
    (the duration, a fault, Ctrl-C, SIGTERM, an exception) the robot gets a hold command and the
    log says why. Raises HardwareStartupError before anything is sent when the robot refuses to
    start; returns the RunResult (metrics: commands, the loop's gaps, faults, the planner's)."""
    import pathlib

    from tercap_drake.hardware_interface.safety import HardwareStartupError
    from tercap_drake.runs.run import Run, RunSpec

    def faulted(run) -> bool:
        robot = run.pipe.robot
        # (not status(): that also summarises every command gap so far, at every sample)
        return robot.faulted(robot.GetMyContextFromRoot(run.simulator.get_context()))

    def add_tracker(pipe):  # software in the loop: the stand-in's pose is the tracker's
        if sil is not None and pipe.lcm is not None:
            from tercap_drake.hardware_interface.sil import AddSilTracker
            AddSilTracker(pipe, sil, config.perception)

    def finished(run) -> bool:
        if faulted(run):
            return True
        if run.pipe.planner is None:
            return False
        status = run.eval(run.pipe.planner, "planner_status")
        progress_ = run.eval(run.pipe.gait, "path_progress")
        return status[2] > 0.5 and progress_[0] == status[1] and progress_[2] > 0.5

    spec = RunSpec("hardware", config, scenario, robot="hardware", group=group, path=path, planner=planner,
                   duration=duration, stop_when_done=False, stop=finished, out_dir=out_dir, meshcat=meshcat,
                   realtime_rate=1.0, log_path=pathlib.Path(out_dir) / "run_log.jsonl" if out_dir else None,
                   clock=clock, add_systems=add_tracker)
    run = Run(spec)  # (refused starts are written to the run log by Run)
    robot = run.pipe.robot
    if run.writer is not None:
        run.writer.write_event(0.0, "run", {"imitation": bool(imitation), "sil": sil is not None, "path": path_name,
                                            "pose_source": config.perception.localisation})
    try:
        run.advance(progress)  # Initialize reads the first feedback: it refuses a bad start
    except HardwareStartupError as e:  # nothing was sent to the modules
        if run.writer is not None:
            run.writer.write_event(0.0, "startup_refused", {"error": str(e)})
        run.close()
        raise
    except BaseException as e:  # a bug or a failure: the robot holds before anything else
        robot.hold_now(f"exception: {type(e).__name__}: {e}", run.time)
        run.close()
        raise
    tm = run.timing
    reason = tm.get("signal") or ("fault" if faulted(run) else "error" if tm.get("error") else
                                  "budget walked" if planner and finished(run) else "end of run")
    robot.hold_now(reason, run.time)
    status = robot.status(robot.GetMyContextFromRoot(run.simulator.get_context()))
    base = run.base_metrics()
    hw = config.hardware
    wall = base["wall_time_s"]
    metrics = {"imitation": imitation, "sil": sil is not None, "duration_s": base["sim_time_s"], "wall_time_s": wall,
               "commands_sent": status["commands_sent"],
               "effective_command_rate_hz": status["commands_sent"] / max(wall, 1e-9),
               "control_rate_hz": hw.rate_hz, "fresh_feedback_samples": status["fresh_samples"],
               "faulted": status["faulted"], "fault_reason": status["fault_reason"],
               "faults": [f"t={f.time:.3f} s {f.kind}: {f.detail} -> {f.action}" for f in robot.fault_events],
               "stopped_by": reason,
               "interrupted": base["interrupted"], "signal": tm.get("signal"), "error": base["error"],
               "log": str(spec.log_path) if spec.log_path else None,
               "pose_source": config.perception.localisation,
               **{k: status[k] for k in ("command_gap_max_ms", "command_gap_p99_ms", "command_gaps_over_lifetime",
                                         "burst_max_commands_per_100ms", "catch_up_ticks_skipped",
                                         "command_gaps_over_20ms", "command_gaps_longest")}}
    if run.pipe.planner is not None:
        pctx = run.pipe.planner.GetMyContextFromRoot(run.simulator.get_context())
        pstatus = run.eval(run.pipe.planner, "planner_status")
        metrics.update({"paths_planned": int(pstatus[1]), "distance_walked_m": float(pstatus[0]),
                        "replan_s_max": max(run.pipe.planner.replan_times(pctx), default=0.0)})
    else:
        metrics.update({"paths_planned": 0, "replan_s_max": 0.0})
    if sil is not None:
        metrics.update(sil.report())
    for k in ("footfalls", "accepted", "rejected_by"):
        if k in base:
            metrics[k] = base[k]
    if run.pipe.mapper is not None and scenario is not None:
        from tercap_drake.runs.exploration import score_run
        metrics.update(score_run(run.stiffness_map(), scenario, run.footfall_log, run.spec.config.mapping))
    return run.finish(metrics)
