"""Closed-loop exploration (thesis chapter 7, Hypothesis 5; ``tercap explore``): the whole
pipeline with physics, and the same loop without it.

Stage: runs (a recipe on :class:`tercap_drake.runs.run.Run`; scoring from ``map_scoring``).
Plant -> observer -> contact estimation -> EFSM -> stiffness extractor -> GP mapper -> planner ->
gait controller -> plant, until the planner has spent its distance budget or finished its
global path. The run writes the standard outputs (``Run``), ``replay.html`` by default.
:func:`run_explore_measurement_model` is the same loop without physics (``--measurement-model``).
"""

import pathlib
import types

import numpy as np

from tercap_drake.mapping import map_scoring
from tercap_drake.mapping.mapper import prior_std
from tercap_drake.robot import scenario as scn
from tercap_drake.runs.footfall_log import FootfallLog
from tercap_drake.runs.plots import footfall_map, planner_words, words
from tercap_drake.runs.trajectory import write_map_outputs


def score_run(smap, scenario, log: FootfallLog, mapping, walked_radius: float = 0.3) -> dict:
    """The map against the scenario's truth over the cells within ``walked_radius`` of an
    accepted footfall; ``iou_stiff_walked`` over the cells whose std fell below 0.8 of the
    prior's (``mapping``: the run's GpMapConfig, which sets the prior std)."""
    truth = scn.ground_truth(scenario)
    acc = [(r["x"], r["y"]) for r in log.rows if r["accepted"]]
    xy = np.array(acc) if acc else np.zeros((0, 2))
    mean = np.asarray(smap.mean)
    s = map_scoring.score_map(mean, truth, footfall_xy=xy, walked_radius=walked_radius)
    out = {k: s[k] for k in ("objects", "recall", "false_positive_blobs", "iou_stiff", "rmse", "blobs",
                             "mask_cells", "false_positive_blobs_strict")}
    walked = map_scoring.score_map(mean, truth, mask=map_scoring.known_mask(smap.std, prior_std(mapping)))
    out["iou_stiff_walked"] = walked["iou_stiff"]
    return out


def distance_budget(config, scenario) -> float:
    """The distance an exploration walks [m]: ``planner.planner.distance_budget`` when set
    (``--budget-m``), else ``planner.budget_fraction`` of the length of the arena's full
    predetermined lawnmower (so an unknown arena of any size is covered about as well)."""
    from tercap_drake.config import ConfigError
    from tercap_drake.planning.measurement_model import full_lawnmower_length
    pc = config.planner
    if pc.planner.distance_budget > 0:
        return float(pc.planner.distance_budget)
    if pc.budget_fraction <= 0:
        raise ConfigError("planner.planner.distance_budget, planner.budget_fraction: both 0; an exploration "
                          "needs a distance budget (set --budget-m or a fraction > 0)")
    return float(pc.budget_fraction * full_lawnmower_length(scenario, pc.planner))


def with_budget(config, scenario):
    """``config`` with ``planner.planner.distance_budget`` resolved (:func:`distance_budget`)."""
    import copy
    budget = distance_budget(config, scenario)
    if budget == config.planner.planner.distance_budget:
        return config
    out = copy.deepcopy(config)
    out.planner.planner.distance_budget = budget
    return out


def explore_duration(config) -> float:
    """A cap on simulated time for an exploration: the budget at full steps, with turns,
    replans and a slow terrain (the run ends when the budget is walked)."""
    gait = config.gait
    half = gait.half_cycle_ticks * gait.dt
    return gait.start_delay + 3.0 * (config.planner.planner.distance_budget or 30.0) / gait.max_step * half + 20.0


def run_explore(scenario, config, *, duration: float | None = None, meshcat=None, out_dir=None,
                replay: str | pathlib.Path | None = "replay.html", progress=None, log_path=None):
    """Explore ``scenario`` with ``config.planner`` until the planner has spent its distance
    budget (or ``duration`` of simulated time); returns the RunResult (metrics: the planner's
    figures, the map's score against the ground truth, the footfall summary)."""
    from tercap_drake.runs.run import Run, RunSpec

    config = with_budget(config, scenario)

    def finished(run) -> bool:  # the final path handed over, and the gait done with that path
        status = run.eval(run.pipe.planner, "planner_status")
        progress_ = run.eval(run.pipe.gait, "path_progress")
        return status[2] > 0.5 and progress_[0] == status[1] and progress_[2] > 0.5

    spec = RunSpec("explore", config, scenario, planner=True, duration=duration or explore_duration(config),
                   stop_when_done=False, stop=finished, out_dir=out_dir, meshcat=meshcat, replay=replay,
                   log_path=log_path)
    run = Run(spec)
    run.advance(progress)
    smap = run.stiffness_map()
    status = run.eval(run.pipe.planner, "planner_status")
    pctx = run.pipe.planner.GetMyContextFromRoot(run.simulator.get_context())
    pc = config.planner
    metrics = {
        "scenario": scenario.name, "planner": pc.kind, "seed": pc.planner.seed,
        "distance_walked_m": float(status[0]), "distance_budget_m": pc.planner.distance_budget,
        "paths_planned": int(status[1]), "planner_finished": bool(status[2] > 0.5),
        "replan_s_max": max(run.pipe.planner.replan_times(pctx), default=0.0),
        "planner_wait_s": float(sum(run.pipe.planner.wait_times(pctx))),
        "map_observations": int(smap.n_obs),
    }
    metrics.update(run.base_metrics())
    metrics.update(score_run(smap, scenario, run.footfall_log, config.mapping))
    what = f"Exploration of {words(scenario.name)} with {planner_words(pc.kind)}"
    return run.finish(metrics, map_title=f"{what}: {score_words(metrics)}",
                      footfalls_title=f"Footfall stiffness scores: {what[0].lower()}{what[1:]}")


def score_words(metrics: dict) -> str:
    """The map's score in words, for a figure title."""
    n = len(metrics["objects"])
    found = sum(o["found"] for o in metrics["objects"])
    objects = (f"{found} of {n} buried object{'s' if n != 1 else ''} found" if n else "no buried objects in the scenario")
    return f"{objects}, stiff-area overlap (IoU) {metrics['iou_stiff']:.2f}"


def walked_m(run) -> float:
    """Distance walked so far, as the planner counts it (for progress bars)."""
    return float(run.eval(run.pipe.planner, "planner_status")[0])


def run_explore_measurement_model(scenario, config, *, out_dir=None):
    """``tercap explore --measurement-model`` (the fast measurement mode): the same planner
    and GP map without the physics. Footholds come from the gait's geometry along each planned
    path, and rho is drawn from the scenario's ground truth with the noise fitted to the physics
    runs (``measurement_model``). Returns a RunResult with the metrics of :func:`run_explore`
    (``sim_time_s`` is the kinematic walk's clock) plus ``mode`` and the map's ``checkpoints``.
    Writes footfalls.csv, map.npz, map.png, footfalls.png, config.yaml and metrics.json and leaves
    out replay.html and trajectory.csv, since nothing is simulated."""
    import datetime

    from tercap_drake.planning.measurement_model import run_measurement_model
    from tercap_drake.runs.run import RunResult, RunSpec, provenance

    started = datetime.datetime.now(datetime.timezone.utc)
    out = pathlib.Path(out_dir) if out_dir else None
    if out:
        out.mkdir(parents=True, exist_ok=True)

    config = with_budget(config, scenario)
    pc = config.planner
    budget = pc.planner.distance_budget
    r = run_measurement_model(scenario, pc.kind, pc.planner.seed, budget, planner_cfg=pc.planner,
                              gp_cfg=config.mapping, gait=config.gait)
    smap, rows = r["map"], r["footfalls"]
    log = types.SimpleNamespace(rows=rows)  # what the scoring and the plots read of a FootfallLog
    metrics = {
        "scenario": scenario.name, "planner": pc.kind, "seed": pc.planner.seed, "mode": "measurement_model",
        "distance_walked_m": r["walked_m"], "distance_budget_m": budget,
        "sim_time_s": r["time_s"], "wall_time_s": r["wall_s"],
        "realtime_factor": r["time_s"] / max(r["wall_s"], 1e-9), "paths_planned": r["replans"],
        "planner_finished": not r["interrupted"], "fell": False, "interrupted": bool(r["interrupted"]),
        "error": None,
        "map_observations": int(smap.n_obs), "footfalls": len(rows),
        "accepted": int(sum(f["accepted"] for f in rows)),
    }
    metrics.update(score_run(smap, scenario, log, config.mapping))
    metrics["checkpoints"] = r["rows"]
    metrics["provenance"] = provenance(RunSpec("explore", config, scenario), started)
    if r["interrupted"]:
        metrics["signal"] = r["interrupted"]
    files = {}
    from tercap_drake.runs.run import SignalShield
    shield = SignalShield.take() if out else None  # a second signal does not cut the writes short
    try:
        _write_measurement_model_outputs(out, files, config, scenario, pc, smap, log, rows, r, metrics)
    finally:
        if shield is not None:
            shield.release()
    return RunResult(metrics=metrics, out_dir=out, files=files, footfalls=rows, measurements=[], sequences=[],
                     trajectory=np.column_stack([np.zeros(len(r["poses"])), r["poses"][:, :2],
                                                 np.zeros((len(r["poses"]), 3)), r["poses"][:, 2]]),
                     stiffness_map=smap)


def _write_measurement_model_outputs(out, files, config, scenario, pc, smap, log, rows, r, metrics) -> None:
    from tercap_drake.runs.records import FOOTFALL_COLUMNS, CsvRecorder, write_json
    from tercap_drake.runs.run import write_config_yaml
    if out:
        files["config.yaml"] = write_config_yaml(out / "config.yaml", config)
        with CsvRecorder(out / "footfalls.csv", FOOTFALL_COLUMNS) as csv:
            for f in rows:
                csv.write(f)
        walked = r["poses"][:, :2]
        what = f"exploration of {words(scenario.name)} with {planner_words(pc.kind)} (measurement model, no physics)"
        write_map_outputs(out, smap, scenario, log, walked, title=f"{what[0].upper()}{what[1:]}: {score_words(metrics)}")
        footfall_map(out / "footfalls.png", scenario, rows, walked, title=f"Footfall stiffness scores: {what}")
        files.update({name: out / name for name in ("footfalls.csv", "map.npz", "map.png", "footfalls.png")})
        files["metrics.json"] = write_json(out / "metrics.json", metrics)
