"""Offline replay (``tercap replay``): a recorded run log through the observer, contact
estimation, EFSM, stiffness extractor and GP mapper, writing what a live run writes.

Stage: runs (a recipe on :class:`tercap_drake.runs.run.Run` with the log-playback robot block;
the log's recorded X_MB stands in for the localisation).
"""

from __future__ import annotations


def run_replay(log, config, scenario=None, *, out_dir=None, progress=None, log_name: str = ""):
    """Play ``log`` (a RunLog) back through perception and mapping; ``scenario`` (optional) gives
    the map grid and the ground truth of the footfalls. Returns the RunResult."""
    from tercap_drake.runs.run import Run, RunSpec
    spec = RunSpec("replay", config, scenario, robot="playback", log=log, duration=float(log.t[-1]),
                   sample_period=0.1, out_dir=out_dir)
    run = Run(spec)
    run.advance(progress)
    smap = run.stiffness_map()
    base = run.base_metrics()
    metrics = {"log": log_name, "source": log.header.get("source"), "scenario": getattr(scenario, "name", ""),
               "samples": len(log), "log_truncated": log.truncated,
               "skipped_samples": int(log.skipped), "skipped_by": dict(log.skipped_by), "replayed_s": float(log.t[-1]),
               **{k: base[k] for k in ("wall_time_s", "interrupted", "error", "footfalls", "accepted", "rejected_by",
                                        "nonfinite_feedback_samples", "signal") if k in base},
               "map_observations": int(smap.n_obs)}
    return run.finish(metrics, map_title=f"tercap replay {log_name}",
                      footfalls_title=f"Replayed footfalls ({log_name})")
