"""Walking runs: advance a simulation while recording the base trajectory and judging the walk.

Stage: experiment support (reads the diagram's ports between simulator steps; no pipeline
logic). Used by ``tercap walk`` and, for the base trajectory, by ``tercap explore``.
"""

import dataclasses
import math
import time

import numpy as np
from pydrake.math import RollPitchYaw

from tercap_drake.robot import daisy as d
from tercap_drake.robot import sim_robot
from tercap_drake.locomotion.gait import limit_angle, planar_pose
from tercap_drake.runs.records import CsvRecorder, write_json

TRAJECTORY_COLUMNS = (["time", "x", "y", "z", "roll", "pitch", "yaw"]
                      + [f"phase_{i}" for i in range(d.NUM_LEGS)] + ["target_node"])
FALL_TILT_RAD = math.radians(30.0)


@dataclasses.dataclass
class Sample:
    t: float
    pose: tuple      # x, y, z, roll, pitch, yaw
    phase: np.ndarray
    target: int
    done: bool
    chassis_contact: bool


class TrajectoryRecorder:
    """Samples the robot block and gait controller, writes trajectory.csv as it goes."""

    def __init__(self, sim, csv_path=None):
        self.sim = sim
        self.samples: list[Sample] = []
        self.estimates: list[tuple] = []   # localisation's planar pose (x, y, yaw) per sample
        self.odometry: list[tuple] = []    # leg odometry's planar pose, when it runs
        self._csv = CsvRecorder(csv_path, TRAJECTORY_COLUMNS) if csv_path else None

    def sample(self) -> Sample:
        sim = self.sim
        t = sim.simulator.get_context().get_time()
        X = sim.eval(sim.robot, "X_WB")
        rpy = RollPitchYaw(X.rotation())
        p = X.translation()
        phase = sim.eval(sim.gait, "gait_phase")
        prog = sim.eval(sim.gait, "path_progress")
        contact = sim_robot.chassis_in_contact(sim.eval(sim.robot, "contact_results"), sim.handles)
        s = Sample(t, (p[0], p[1], p[2], rpy.roll_angle(), rpy.pitch_angle(), rpy.yaw_angle()),
                   phase.copy(), int(prog[1]), bool(prog[2] > 0.5), contact)
        self.samples.append(s)
        port = sim.X_MB_port
        self.estimates.append(planar_pose(port.Eval(port.get_system().GetMyContextFromRoot(
            sim.simulator.get_context()))))
        if getattr(sim, "odometry_monitor", None) is not None:
            self.odometry.append(planar_pose(sim.eval(sim.odometry_monitor, "X_MB")))
        if self._csv:
            self._csv.write([t, *s.pose, *phase, s.target])
        return s

    def fell(self, s: Sample) -> bool:
        roll, pitch = s.pose[3], s.pose[4]
        tilt = math.acos(max(-1.0, min(1.0, math.cos(roll) * math.cos(pitch))))
        return s.chassis_contact or tilt > FALL_TILT_RAD

    def close(self):
        if self._csv:
            self._csv.close()

    def localisation_error(self) -> dict:
        """Planar error of the pipeline's X_MB against the simulator's truth (final, largest),
        and the drift of leg odometry (the thesis' vision-denied localisation), final and per
        metre walked, when it ran (as the localisation or alongside it)."""
        truth = np.array([[s.pose[0], s.pose[1]] for s in self.samples])
        est = np.array([[e[0], e[1]] for e in self.estimates])
        err = np.linalg.norm(est - truth, axis=1)
        dist = float(np.sum(np.linalg.norm(np.diff(truth, axis=0), axis=1)))
        out = {"localisation_error_final_m": float(err[-1]), "localisation_error_max_m": float(err.max())}
        if len(self.odometry) == len(truth):
            odo = np.linalg.norm(np.array([[o[0], o[1]] for o in self.odometry]) - truth, axis=1)
            yaw = np.array([limit_angle(o[2] - s.pose[5]) for o, s in zip(self.odometry, self.samples)])
            out.update({"odometry_drift_m": float(odo[-1]), "odometry_drift_max_m": float(odo.max()),
                        "odometry_drift_per_m": float(odo[-1] / max(dist, 1e-9)),
                        "odometry_yaw_drift_rad": float(abs(yaw[-1]))})
        return out

    def array(self) -> np.ndarray:
        return np.array([[s.t, *s.pose] for s in self.samples])


def run_until(sim, duration: float, *, recorder: TrajectoryRecorder, sample_period: float = 0.02,
              progress=None, stop_when_done: bool = True, on_sample=None, stop=None) -> dict:
    """Advance to ``duration`` (or until the path is done and the robot stood still for one half
    cycle, or it fell, or ``stop()`` returns True). Returns timing info; if the simulation fails
    (Drake raises in a step, or the base pose turns non-finite) it stops there with ``error``
    set, so the caller still writes everything measured up to then."""
    simulator = sim.simulator
    t = simulator.get_context().get_time()
    wall0 = time.time()
    done_since = None
    fell, error = False, None
    half = half_cycle_time(sim.gait.config)
    while t < duration - 1e-9:
        t = min(duration, t + sample_period)
        try:
            simulator.AdvanceTo(t)
        except RuntimeError as e:  # a solver or geometry failure inside Drake
            t = simulator.get_context().get_time()
            error = f"the simulation failed at t = {t:.3f} s: {e}"
            break
        s = recorder.sample()
        if not all(math.isfinite(v) for v in s.pose):
            error = f"the simulated base pose became non-finite at t = {t:.3f} s"
            break
        if on_sample:
            on_sample(s)
        if progress:
            progress(t, duration)
        if recorder.fell(s):
            fell = True
            break
        if stop is not None and stop():
            break
        if stop_when_done and s.done:
            done_since = t if done_since is None else done_since
            if t - done_since >= half:
                break
        else:
            done_since = None
    return {"wall_time_s": time.time() - wall0, "fell": fell, "sim_time_s": t, "error": error}


def walk_metrics(recorder: TrajectoryRecorder, path, start_delay: float) -> dict:
    """The walk's judgement: distance, speed, end error, heading error, body height, falls."""
    S = recorder.samples
    A = recorder.array()
    nodes = path.as_array()
    t = A[:, 0]
    xy = A[:, 1:3]
    moving = t >= start_delay
    steps = np.linalg.norm(np.diff(xy[moving], axis=0), axis=1)
    distance = float(steps.sum())
    # Walking time: from the start delay to the first sample where the path reads done.
    t_done = next((s.t for s in S if s.done and s.t > start_delay), t[-1])
    walk_time = max(t_done - start_delay, 1e-9)
    final = S[-1]
    goal = nodes[-1]
    heading_errors = []
    for s, v in zip(S[1:], np.linalg.norm(np.diff(xy, axis=0), axis=1) / np.maximum(np.diff(t), 1e-9)):
        if s.t > start_delay and v > 0.02 and not s.done:
            heading_errors.append(abs(limit_angle(s.pose[5] - nodes[min(s.target, len(nodes) - 1), 2])))
    i0 = int(np.searchsorted(t, start_delay))
    z_nominal = float(A[min(i0, len(A) - 1), 3])
    z = A[i0:, 3] if i0 < len(A) else A[-1:, 3]
    return {
        "distance_m": distance,
        "mean_speed_mps": distance / walk_time,
        "final_position_error_m": float(math.hypot(final.pose[0] - goal[0], final.pose[1] - goal[1])),
        "final_heading_error_rad": float(abs(limit_angle(final.pose[5] - goal[2]))),
        "max_heading_error_rad": float(max(heading_errors) if heading_errors else 0.0),
        "min_body_height_m": float(z.min()),
        "nominal_body_height_m": z_nominal,
        "max_body_height_deviation_m": float(np.max(np.abs(z - z_nominal))),
        "path_done": bool(final.done),
        "path_length_m": path.length(),
    }


def open_run_log(path, config, scenario):
    """A run log (hardware_interface.run_log) of a simulated run, with the run config."""
    from tercap_drake.hardware_interface.run_log import RunLogWriter
    return RunLogWriter(path, source="sim", rate_hz=config.perception.efsm.rate_hz,
                        scenario=scenario.name, config=dataclasses.asdict(config))


def write_map_outputs(out_dir, smap, scenario, log, walked, title: str) -> None:
    """map.npz and map.png (ground truth | mean | std with the footfalls and the walked path)."""
    from tercap_drake.robot import scenario as scn
    from tercap_drake.mapping.map_io import plot_map_png, write_map_npz
    write_map_npz(out_dir / "map.npz", smap)
    ff = ({k: np.array([r[k] for r in log.rows], float) for k in ("x", "y", "rho", "accepted")}
          if log.rows else None)
    truth = scn.ground_truth(scenario).rho if scenario is not None else None
    plot_map_png(out_dir / "map.png", smap, truth_rho=truth, footfalls=ff, walked=walked, title=title)


def warmup_time(gait_config) -> float:
    """Start delay plus the first gait cycle: footfalls before it begin from standing (the
    EFSM never saw those feet land), so calibration statistics start after it."""
    return gait_config.start_delay + 2 * half_cycle_time(gait_config)


def half_cycle_time(gait_config) -> float:
    """Swing plus weight shift [s]."""
    return gait_config.half_cycle_ticks * gait_config.dt


def estimate_duration(path, gait_config) -> float:
    """Enough simulated time to walk ``path`` at full steps, with turns and slack."""
    nodes = path.as_array()
    half = half_cycle_time(gait_config)
    dist = path.length()
    turns = float(np.sum(np.abs([limit_angle(b - a) for a, b in zip(nodes[:-1, 2], nodes[1:, 2])])))
    halves = dist / gait_config.max_step + turns / gait_config.max_turn
    return gait_config.start_delay + 1.4 * halves * half + 4 * half + 2.0


def run_walk(scenario, config, path, *, path_name: str = "", duration: float | None = None,
             meshcat=None, out_dir=None, replay=None, progress: bool = True,
             perception: bool = True, stop_after_footfalls: int | None = None,
             log_path=None) -> dict:
    """Build the walking diagram (robot, perception, gait), walk ``path``, write
    trajectory.csv, footfalls.csv, top_view.png and footfalls.png in ``out_dir`` and return the
    metrics (the issue's keys plus extras). With perception the GP mapper runs too and map.npz /
    map.png are written. With ``stop_after_footfalls`` the walk ends once that many footfalls were
    measured after the warm-up (the first gait cycle). ``log_path``: a run log for `tercap replay`."""
    import pathlib

    from tercap_drake.diagrams.simulation import SimulationDiagram
    from tercap_drake.runs.progress import SimProgress
    from tercap_drake.runs.footfall_log import FootfallLog
    from tercap_drake.runs.meshcat_markers import FootfallMarkers
    from tercap_drake.runs.plots import footfall_map, walk_top_view

    out_dir = pathlib.Path(out_dir) if out_dir else None
    sim = SimulationDiagram(scenario, config, meshcat=meshcat, perception=perception)
    sim.add_gait(config.gait)
    sim.add_fixed_path(path)
    if perception:
        sim.add_mapper()
        sim.add_odometry_monitor(config.perception, [*scenario.start.xy, d.NOMINAL_BODY_HEIGHT],
                                 scenario.start.yaw)
    writer = open_run_log(log_path, config, scenario) if log_path else None
    if writer is not None:
        sim.add_run_logger(writer, config.perception.efsm.rate_hz)
    sim.build()
    sim.simulator.Initialize()
    sim.start_recording()
    duration = duration or estimate_duration(path, config.gait)
    recorder = TrajectoryRecorder(sim, out_dir / "trajectory.csv" if out_dir else None)
    log = FootfallLog(sim, out_dir / "footfalls.csv" if out_dir and perception else None) if perception else None
    if log is not None and meshcat is not None:
        markers = FootfallMarkers(meshcat, sim.visualizer)
        log.on_measurement.append(lambda m: markers.add(m, sim.simulator.get_context().get_time()))
    bar = SimProgress(duration, f"walk {path_name}") if progress else None
    warmup = warmup_time(config.gait)
    def enough_footfalls():
        return sum(r["time"] > warmup for r in log.rows) >= stop_after_footfalls
    stop = enough_footfalls if stop_after_footfalls and log is not None else None
    try:
        timing = run_until(sim, duration, recorder=recorder, progress=bar,
                           on_sample=(lambda s: log.poll()) if log else None, stop=stop)
    finally:
        recorder.close()
        if log:
            log.close()
        if writer is not None:
            writer.close()
        if bar:
            bar.close()
    metrics = {"path": path_name, "scenario": scenario.name, "sim_time_s": timing["sim_time_s"],
               "wall_time_s": timing["wall_time_s"],
               "realtime_factor": timing["sim_time_s"] / max(timing["wall_time_s"], 1e-9)}
    metrics.update(walk_metrics(recorder, path, config.gait.start_delay))
    metrics["fell"] = timing["fell"]
    metrics["error"] = timing.get("error")
    metrics.update(recorder.localisation_error())
    if log is not None:
        metrics.update(log.summary(after=config.gait.start_delay))
        metrics["warmup_s"] = warmup
    metrics["time_step_s"] = config.sim.time_step
    metrics["contact_model"] = config.sim.contact.model
    metrics["localisation"] = config.perception.localisation if perception else "truth"
    if out_dir:
        # What `tercap walk` writes too; also marks a finished run for the notebooks' reuse.
        write_json(out_dir / "metrics.json", {k: v for k, v in metrics.items() if not k.startswith("_")})
        A = recorder.array()
        walk_top_view(out_dir / "top_view.png", scenario, path.as_array(), A[:, [1, 2, 6]],
                      title=f"tercap walk --path {path_name} on {scenario.name}")
        if log is not None:
            footfall_map(out_dir / "footfalls.png", scenario, log.rows, A[:, 1:3],
                         title=f"Footfall stiffness on {scenario.name} ({path_name})")
            write_map_outputs(out_dir, sim.eval(sim.mapper, "stiffness_map"), scenario, log, A[:, 1:3],
                              title=f"GP stiffness map after tercap walk --path {path_name} on {scenario.name}")
    if replay:
        sim.save_replay(replay)
    metrics["_sim"] = sim
    metrics["_recorder"] = recorder
    metrics["_log"] = log
    return metrics
