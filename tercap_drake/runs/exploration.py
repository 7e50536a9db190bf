"""Closed-loop exploration (thesis chapter 7, Hypothesis 5): the whole pipeline with physics.

Stage: experiment (wiring from ``diagrams.simulation``, scoring from ``map_scoring``; this module
runs the loop and writes the run's files). Plant -> observer -> contact estimation -> EFSM ->
stiffness extractor -> GP mapper -> planner -> gait controller -> plant, until the planner has
spent its distance budget or finished its global path.

Files in the output folder, written as the run goes where they can be: ``footfalls.csv``
(per footfall), ``trajectory.csv`` (base pose); at the end (also after Ctrl-C or a fall):
``map.npz``, ``map.png``, ``footfalls.png``, ``replay.html`` and ``metrics.json``.
:func:`run_explore_measurement_model` is the same loop without physics (``--measurement-model``).
"""

import pathlib
import time
import types

import numpy as np

from tercap_drake.mapping import map_scoring
from tercap_drake.robot import scenario as scn
from tercap_drake.runs.footfall_log import FootfallLog
from tercap_drake.runs.meshcat_markers import FootfallMarkers
from tercap_drake.runs.plots import footfall_map
from tercap_drake.runs.walking import TrajectoryRecorder, open_run_log, run_until, write_map_outputs


def score_run(smap, scenario, log: FootfallLog, walked_radius: float = 0.3) -> dict:
    truth = scn.ground_truth(scenario)
    acc = [(r["x"], r["y"]) for r in log.rows if r["accepted"]]
    xy = np.array(acc) if acc else np.zeros((0, 2))
    s = map_scoring.score_map(np.asarray(smap.mean), truth, footfall_xy=xy, walked_radius=walked_radius)
    return {k: s[k] for k in ("objects", "recall", "false_positive_blobs", "iou_stiff", "rmse", "blobs",
                              "mask_cells")}


def run_explore(scenario, config, *, duration: float | None = None, meshcat=None, out_dir=None,
                replay: str | pathlib.Path | None = "replay.html", progress: bool = True,
                log_path=None) -> dict:
    """Explore ``scenario`` with ``config.planner``; returns the metrics (issue 6 keys + extras)."""
    from tercap_drake.diagrams.simulation import SimulationDiagram, make_meshcat
    from tercap_drake.runs.progress import SimProgress

    out = pathlib.Path(out_dir) if out_dir else None
    if out:
        out.mkdir(parents=True, exist_ok=True)
    if meshcat is None and replay:
        meshcat = make_meshcat()  # a recording needs a scene, even without a viewer
    sim = SimulationDiagram(scenario, config, meshcat=meshcat, perception=True)
    sim.add_gait()
    sim.add_mapper()
    sim.add_planner()
    writer = open_run_log(log_path, config, scenario) if log_path else None
    if writer is not None:
        sim.add_run_logger(writer, config.perception.efsm.rate_hz)
    sim.build()
    sim.simulator.Initialize()
    sim.start_recording()
    budget = config.planner.planner.distance_budget
    gait = config.gait
    if duration is None:
        # Walking speed ~ max_step per half cycle; allow turns, replans and a slow terrain.
        half = gait.half_cycle_ticks * gait.dt
        duration = (gait.start_delay + 3.0 * (budget or 30.0) / gait.max_step * half + 20.0)
    recorder = TrajectoryRecorder(sim, out / "trajectory.csv" if out else None)
    log = FootfallLog(sim, out / "footfalls.csv" if out else None)
    if meshcat is not None:
        markers = FootfallMarkers(meshcat, sim.visualizer)
        log.on_measurement.append(lambda m: markers.add(m, sim.simulator.get_context().get_time()))

    def finished() -> bool:
        status = sim.eval(sim.planner, "planner_status")
        progress_ = sim.eval(sim.gait, "path_progress")
        return status[2] > 0.5 and progress_[2] > 0.5

    def walked_m() -> float:
        return float(sim.eval(sim.planner, "planner_status")[0])

    def sim_time() -> str:
        return f"{sim.simulator.get_context().get_time():.1f} sim s"

    bar = tick = None
    if progress and budget:  # the job ends when the budget is walked: progress in metres
        bar = SimProgress(budget, f"explore {config.planner.kind}", status=sim_time, unit="m walked")

        def tick(t, total):
            bar(walked_m())
    elif progress:  # no budget (until the base path ends): simulated time against the cap
        bar = tick = SimProgress(duration, f"explore {config.planner.kind}",
                                 status=lambda: f"walked {walked_m():.1f} m")
    wall0 = time.time()
    interrupted = False
    timing = {"fell": False, "sim_time_s": 0.0}
    try:
        timing = run_until(sim, duration, recorder=recorder, progress=tick, stop_when_done=False,
                           on_sample=lambda s: log.poll(), stop=finished)
    except KeyboardInterrupt:
        interrupted = True  # keep going: everything measured so far is written below
        timing["sim_time_s"] = sim.simulator.get_context().get_time()
    finally:
        recorder.close()
        log.close()
        if writer is not None:
            writer.close()
        if bar:
            bar.close()
    wall = time.time() - wall0
    smap = sim.eval(sim.mapper, "stiffness_map")
    status = sim.eval(sim.planner, "planner_status")
    metrics = {
        "scenario": scenario.name,
        "planner": config.planner.kind,
        "seed": config.planner.planner.seed,
        "distance_walked_m": float(status[0]),
        "distance_budget_m": budget,
        "sim_time_s": float(timing["sim_time_s"]),
        "wall_time_s": wall,
        "realtime_factor": float(timing["sim_time_s"]) / max(wall, 1e-9),
        "paths_planned": int(status[1]),
        "planner_finished": bool(status[2] > 0.5),
        "fell": bool(timing.get("fell", False)),
        "interrupted": interrupted,
        "error": timing.get("error"),
        "map_observations": int(smap.n_obs),
    }
    metrics.update({k: v for k, v in log.summary(after=gait.start_delay).items()})
    metrics.update(score_run(smap, scenario, log))
    metrics.update(recorder.localisation_error())
    if out:
        walked = recorder.array()[:, 1:3]
        write_map_outputs(out, smap, scenario, log, walked,
                          title=f"tercap explore --planner {config.planner.kind} on {scenario.name}: "
                                f"recall {metrics['recall']:.2f}, IoU {metrics['iou_stiff']:.2f}")
        footfall_map(out / "footfalls.png", scenario, log.rows, walked,
                     title=f"Footfalls on {scenario.name} ({config.planner.kind})")
        if replay:
            sim.save_replay(out / replay if not pathlib.Path(replay).is_absolute() else replay)
    metrics["_sim"], metrics["_log"], metrics["_recorder"], metrics["_map"] = sim, log, recorder, smap
    return metrics


def run_explore_measurement_model(scenario, config, *, out_dir=None) -> dict:
    """``tercap explore --measurement-model`` (issue 6, fast measurement mode): the same planner
    and GP map without the physics. Footholds come from the gait's geometry along each planned
    path, and rho is drawn from the scenario's ground truth with the noise fitted to the physics
    runs (``measurement_model``). Returns the metrics of :func:`run_explore` (``sim_time_s`` is the
    kinematic walk's clock) plus ``mode`` and the map's ``checkpoints``. Writes footfalls.csv,
    map.npz, map.png, footfalls.png and leaves out replay.html and trajectory.csv, since nothing
    is simulated."""
    from tercap_drake.planning.measurement_model import run_measurement_model
    from tercap_drake.runs.records import FOOTFALL_COLUMNS, CsvRecorder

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
        "planner_finished": True, "fell": False, "interrupted": False, "error": None,
        "map_observations": int(smap.n_obs), "footfalls": len(rows),
        "accepted": int(sum(f["accepted"] for f in rows)),
    }
    metrics.update(score_run(smap, scenario, log))
    metrics["checkpoints"] = r["rows"]
    if out_dir:
        out = pathlib.Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        with CsvRecorder(out / "footfalls.csv", FOOTFALL_COLUMNS) as csv:
            for f in rows:
                csv.write(f)
        walked = r["poses"][:, :2]
        write_map_outputs(out, smap, scenario, log, walked,
                          title=f"tercap explore --measurement-model --planner {pc.kind} on {scenario.name}: "
                                f"recall {metrics['recall']:.2f}, IoU {metrics['iou_stiff']:.2f}")
        footfall_map(out / "footfalls.png", scenario, rows, walked,
                     title=f"Footfalls on {scenario.name} ({pc.kind}, measurement model)")
    return metrics
