"""What every run records and how long a walk takes: the base trajectory recorder, the walk's
judgement (distance, speed, end error, heading, body height), the map outputs and the gait's
timing estimates.

Stage: runs (reads the diagram's ports between simulator steps; no pipeline logic). Below
:mod:`tercap_drake.runs.run`, which uses it; :mod:`tercap_drake.runs.walking` holds the walking
recipe.
"""

import dataclasses
import math

import numpy as np
from pydrake.math import RollPitchYaw

from tercap_drake.locomotion.gait import limit_angle, planar_pose
from tercap_drake.robot import daisy as d
from tercap_drake.robot import sim_robot
from tercap_drake.runs.records import CsvRecorder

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
        estimate = sim.eval_port(sim.X_MB_port)
        truth = sim.handles is not None   # simulation: the plant's pose; otherwise the estimate
        X = sim.eval(sim.robot, "X_WB") if truth else estimate
        rpy = RollPitchYaw(X.rotation())
        p = X.translation()
        if sim.gait is not None:
            phase = sim.eval(sim.gait, "gait_phase").copy()
            prog = sim.eval(sim.gait, "path_progress")
            target, done = int(prog[1]), bool(prog[2] > 0.5)
        else:
            phase, target, done = np.zeros(d.NUM_LEGS), 0, False
        contact = truth and sim_robot.chassis_in_contact(sim.eval(sim.robot, "contact_results"), sim.handles)
        s = Sample(t, (p[0], p[1], p[2], rpy.roll_angle(), rpy.pitch_angle(), rpy.yaw_angle()),
                   phase, target, done, contact)
        est = planar_pose(estimate)
        odo = (planar_pose(sim.eval(sim.odometry_monitor, "X_MB"))
               if getattr(sim, "odometry_monitor", None) is not None else None)
        # Appended together, after every evaluation: a signal raised in between (Ctrl-C, SIGTERM)
        # must not leave the lists one sample apart (localisation_error pairs them).
        self.samples.append(s)
        self.estimates.append(est)
        if odo is not None:
            self.odometry.append(odo)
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
        n = min(len(self.samples), len(self.estimates))   # equal unless a signal fell between two appends
        if n == 0:
            return {}
        truth = np.array([[s.pose[0], s.pose[1]] for s in self.samples[:n]])
        est = np.array([[e[0], e[1]] for e in self.estimates[:n]])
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


def write_map_outputs(out_dir, smap, scenario, log, walked, title: str) -> None:
    """map.npz and map.png (ground truth | mean | std with the footfalls and the walked path)."""
    from tercap_drake.mapping.map_io import plot_map_png, write_map_npz
    from tercap_drake.runs.plots import map_png
    write_map_npz(out_dir / "map.npz", smap)
    ff = ({k: np.array([r[k] for r in log.rows], float) for k in ("x", "y", "rho", "accepted")}
          if log.rows else None)
    if scenario is not None:
        map_png(out_dir / "map.png", smap, scenario, footfalls=ff, walked=walked, title=title)
    else:
        plot_map_png(out_dir / "map.png", smap, footfalls=ff, walked=walked, title=title)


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
