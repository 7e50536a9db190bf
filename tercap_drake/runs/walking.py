"""Walking runs (``tercap walk``): the walking recipe on :class:`tercap_drake.runs.run.Run`.

Stage: runs. The trajectory recorder and the walk's judgement it uses live in
:mod:`tercap_drake.runs.trajectory` (imported here too, for the callers that import them
from this module).
"""

from tercap_drake.runs.trajectory import (  # noqa: F401 - re-exported
    Sample,
    TrajectoryRecorder,
    estimate_duration,
    half_cycle_time,
    walk_metrics,
    warmup_time,
    write_map_outputs,
)


def run_walk(scenario, config, path, *, path_name: str = "", duration: float | None = None,
             meshcat=None, out_dir=None, replay=None, progress=None, perception: bool = True,
             stop_after_footfalls: int | None = None, log_path=None):
    """Walk ``path`` on ``scenario`` (robot, perception, GP map, gait) and judge the walk: a
    :class:`~tercap_drake.runs.run.RunResult` whose metrics are the walk's judgement, the
    footfall summary and the run's timing. With ``stop_after_footfalls`` the walk ends once that
    many footfalls were measured after the warm-up (the first gait cycle). ``progress(run)`` is
    called at every sample; ``log_path``: a run log for `tercap replay`."""
    from tercap_drake.runs.plots import walk_top_view
    from tercap_drake.runs.run import Run, RunSpec

    warmup = warmup_time(config.gait)

    def enough_footfalls(run) -> bool:
        return sum(r["time"] > warmup for r in run.footfall_log.rows) >= stop_after_footfalls

    spec = RunSpec("walk", config, scenario, path=path, perception=perception, mapping=perception,
                   odometry_monitor=perception, duration=duration or estimate_duration(path, config.gait),
                   stop=enough_footfalls if stop_after_footfalls and perception else None,
                   out_dir=out_dir, meshcat=meshcat, replay=replay, log_path=log_path)
    run = Run(spec)
    run.advance(progress)
    metrics = {"path": path_name, **run.base_metrics()}
    metrics.update(walk_metrics(run.recorder, path, config.gait.start_delay))
    if perception:
        metrics["warmup_s"] = warmup
    from tercap_drake.locomotion.paths import BUILTIN as BUILTIN_PATHS
    from tercap_drake.runs.plots import words
    walk = f"a {words(path_name)} path" if path_name in BUILTIN_PATHS else f"the path {path_name}"
    where = f"{walk} on {words(scenario.name)}"
    on = f"walking {where}"
    result = run.finish(metrics, map_title=f"Stiffness map after {on}",
                        footfalls_title=f"Footfall stiffness scores after {on}")
    if result.out_dir is not None and len(result.trajectory):
        A = result.trajectory
        result.files["top_view.png"] = walk_top_view(result.out_dir / "top_view.png", scenario, path.as_array(),
                                                     A[:, [1, 2, 6]], title=f"Base path, commanded and walked: {where}")
    return result
