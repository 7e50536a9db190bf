"""One run of the pipeline, the road every command takes: build from a spec, advance, record,
write the standard outputs, return a :class:`RunResult`.

Stage: runs (uses ``diagrams`` for the wiring; no pipeline logic). A :class:`RunSpec` says which
robot block (simulated Daisy, HEBI robot, log playback), what drives the gait (a fixed path, a
planner, or a desired-state source such as a posture sequence), which stages run and where the
outputs go. :class:`Run` builds the diagram (``diagrams.pipeline``), then :meth:`Run.execute`
advances it in sample periods, stopping at the duration, when the path is done and the robot
stood still for one half cycle, when ``stop`` says so, when the robot fell, or when the
simulation failed (Drake raises in a step, or the base pose turns non-finite), and on Ctrl-C
(``interrupted``). Whatever ended it, everything measured until then is written:

* as it goes: ``trajectory.csv`` (base pose, at each sample) and ``footfalls.csv`` (each
  foothold measurement), and the run log (``log_path``) when asked;
* at the end: ``config.yaml`` (the effective configuration), ``metrics.json`` (the recipe's
  metrics and ``provenance``), ``map.npz`` / ``map.png`` with a mapper, ``footfalls.png`` on a
  scenario, and ``replay.html`` (Meshcat's standalone replay) when asked.

The recipes (``walking``, ``exploration``, ``calibration``, ``static_contact``, ``replay``,
``hardware``) are short: a spec and the metrics of their own kind.
"""

from __future__ import annotations

import dataclasses
import datetime
import gc
import logging
import math
import pathlib
import subprocess
import sys
import time
from typing import Callable

import numpy as np
from pydrake.systems.framework import DiagramBuilder

from tercap_drake.diagrams import pipeline as wiring
from tercap_drake.runs.records import write_json

_log = logging.getLogger("tercap.run")

SAMPLE_PERIOD = 0.02  # [s] how often a run reads the diagram (trajectory, footfalls, progress, stop)


def _log_footfall(m) -> None:
    """A footfall as a debug line (``-v``)."""
    if _log.isEnabledFor(logging.DEBUG):
        what = f"rho {m.rho:.2f} ({m.fit})" if m.accepted else f"rejected ({m.reject_reason})"
        _log.debug("footfall %d, leg %d at t = %.2f s, (%.2f, %.2f) m: K %.0f N/m, %s", m.id, m.leg, m.time, m.x, m.y,
                   m.K, what)


class Terminated(KeyboardInterrupt):
    """SIGTERM (what timeout, CI cancel, systemd and docker stop send), handled as Ctrl-C is."""


def on_sigterm(signum, frame):
    raise Terminated()


class SignalShield:
    """SIGINT and SIGTERM deferred while a run writes its final outputs: a second Ctrl-C or
    SIGTERM (an impatient user, ``timeout -k``, a CI cancel) no longer cuts metrics.json,
    map.png or replay.html short. The signals are only counted (``received``); a third one
    restores the previous handlers and interrupts, as an escape hatch. Main thread only
    (:meth:`take` returns None elsewhere, where Python delivers no signals anyway)."""

    def __init__(self, sigterm=None):
        import signal
        self.received: list[int] = []
        self._previous = {signal.SIGINT: signal.getsignal(signal.SIGINT),
                          signal.SIGTERM: sigterm if sigterm is not None else signal.getsignal(signal.SIGTERM)}
        for s in self._previous:
            signal.signal(s, self._defer)

    @classmethod
    def take(cls, sigterm=None):
        """The shield (None outside the main thread); ``sigterm``: the SIGTERM handler to restore
        on release, if not the one installed now."""
        import threading
        return cls(sigterm) if threading.current_thread() is threading.main_thread() else None

    def _defer(self, signum, frame):
        import signal
        self.received.append(signum)
        if len(self.received) >= 2:
            self.release()
            raise Terminated() if signum == signal.SIGTERM else KeyboardInterrupt()
        print("tercap: signal received while writing the outputs; finishing them first", file=sys.stderr, flush=True)

    def release(self) -> None:
        import signal
        for s, handler in self._previous.items():
            signal.signal(s, handler if handler is not None else signal.SIG_DFL)
        self._previous = {}


@dataclasses.dataclass
class RunSpec:
    """What to run. ``robot``: ``sim`` (on ``scenario``), ``hardware`` (``group``: a hebi-py
    group) or ``playback`` (``log``: a RunLog). The gait follows ``path`` (a fixed Path), the
    planner (``planner=True``) or nothing; ``commands`` instead drives the robot from a
    desired-state source system (then there is no gait)."""
    name: str                                   # the recipe: walk, explore, calibrate, stand, replay, hardware
    config: object                              # RunConfig
    scenario: object = None
    robot: str = "sim"
    group: object = None
    info: object = None
    event_sink: object = None
    log: object = None
    path: object = None
    planner: bool = False
    commands: object = None                     # a System with a desired-state (36) output
    perception: bool = True
    mapping: bool = True
    odometry_monitor: bool = False
    duration: float | None = None
    stop_when_done: bool = True
    stop: Callable | None = None                # stop(run) -> bool, read at every sample
    out_dir: object = None
    meshcat: object = None                      # live Meshcat, sent every frame (also what a replay records)
    replay: object = None                       # replay.html path (relative: in out_dir)
    log_path: object = None                     # run log (JSON lines) for `tercap replay`
    realtime_rate: float = 0.0                  # 1.0 paces the run on the wall clock (hardware)
    sample_period: float = SAMPLE_PERIOD
    add_systems: Callable | None = None         # add_systems(pipeline): more systems, before the build
    clock: Callable | None = None               # the hardware's watchdog clock (default: monotonic wall clock)


@dataclasses.dataclass
class RunResult:
    """What a run produced: its metrics (as in metrics.json), the files it wrote and the data."""
    metrics: dict
    out_dir: pathlib.Path | None
    files: dict                                   # name -> path
    footfalls: list                               # footfalls.csv rows (dicts)
    measurements: list                            # FootholdMeasurement messages
    sequences: list                               # FootfallSequence messages (the EFSM's)
    trajectory: np.ndarray                        # (N, 7): t, x, y, z, roll, pitch, yaw
    stiffness_map: object = None                  # StiffnessMap at the end (with a mapper)
    stances: list = dataclasses.field(default_factory=list)  # true stance intervals (simulation)
    odometry: np.ndarray | None = None

    @property
    def status(self) -> int:
        """Exit status: 0, or 1 if the robot fell or the simulation failed; 130 after Ctrl-C,
        143 after SIGTERM (the shell's 128 + signal)."""
        if self.metrics.get("interrupted"):
            return 143 if self.metrics.get("signal") == "SIGTERM" else 130
        return 1 if self.metrics.get("fell") or self.metrics.get("error") else 0


class Run:
    """A run built from a :class:`RunSpec` (module docstring)."""

    def __init__(self, spec: RunSpec):
        self.spec = spec
        cfg = spec.config
        if spec.robot == "sim" and hasattr(cfg, "check_sim_step"):
            cfg.check_sim_step()
        self.out = pathlib.Path(spec.out_dir) if spec.out_dir else None
        if self.out:
            from tercap_drake.runs.records import lock_out_dir
            self.out.mkdir(parents=True, exist_ok=True)
            lock_out_dir(self.out)  # (re-entrant: the CLI took it already) released by close()
        self._locked = self.out
        meshcat = spec.meshcat
        if meshcat is None and spec.replay and spec.robot == "sim":
            from tercap_drake.diagrams.simulation import make_meshcat
            meshcat = make_meshcat()  # a recording needs a scene, even without a viewer
        self.started_at = datetime.datetime.now(datetime.timezone.utc)
        pcfg = cfg.perception
        self.writer = None
        if spec.log_path:
            from tercap_drake.hardware_interface.run_log import RunLogWriter
            self.writer = RunLogWriter(spec.log_path, source=spec.robot, rate_hz=pcfg.efsm.rate_hz,
                                       scenario=getattr(spec.scenario, "name", ""), config=dataclasses.asdict(cfg))
        self._replanner = None
        if spec.planner:  # its worker process imports (~2 s) while the rest is built
            from tercap_drake.planning.planner_system import start_replanner
            self._replanner = start_replanner(spec.scenario, cfg.planner, cfg.gait, cfg.mapping)
        from tercap_drake.locomotion import gait
        from tercap_drake.perception import contact, observer
        for warm_up in (gait.warm_up_kernels, observer.warm_up_kernels, contact.warm_up_kernels):
            warm_up()  # ~0.5 s once (from numba's cache): never inside a real-time loop's first command period
        try:
            self._build(spec, meshcat)
        except BaseException as e:
            self._unlock()
            if self._replanner is not None:
                self._replanner.close()
            if self.writer is not None:  # a robot that refused to start: say so in its log
                from tercap_drake.hardware_interface.safety import HardwareStartupError
                if isinstance(e, HardwareStartupError):
                    self.writer.write_event(0.0, "startup_refused", {"error": str(e)})
                self.writer.close()
            raise
        self.timing: dict = {}
        self._closed = False
        self._shield = None
        self._write_error: OSError | None = None

    def _build(self, spec: RunSpec, meshcat) -> None:
        from tercap_drake.runs.footfall_log import FootfallLog
        from tercap_drake.runs.trajectory import TrajectoryRecorder
        cfg, pcfg = spec.config, spec.config.perception
        event_sink = spec.event_sink or (self.writer.write_event if self.writer is not None else None)
        self.pipe = pipe = wiring.Pipeline(DiagramBuilder(), meshcat=meshcat)
        wiring.AddRobot(pipe, wiring.RobotSpec(spec.robot, scenario=spec.scenario, sim=getattr(cfg, "sim", None),
                                               group=spec.group, hardware=getattr(cfg, "hardware", None),
                                               info=spec.info, event_sink=event_sink, log=spec.log,
                                               clock=spec.clock))
        wiring.AddObserver(pipe, pcfg.observer)
        if spec.robot != "playback":
            wiring.AddLocalisation(pipe, pcfg, source=pcfg.localisation if spec.perception else
                                   ("truth" if spec.robot == "sim" else "odometry"))
        if spec.perception:
            wiring.AddPerception(pipe, pcfg, cfg.gait)
            if spec.odometry_monitor:
                wiring.AddOdometryMonitor(pipe, pcfg)
        if spec.robot == "hardware":
            from tercap_drake.diagrams.hardware import AddMeasuredRobotVisualizer
            AddMeasuredRobotVisualizer(pipe)
        if spec.commands is not None:
            cmd = pipe.builder.AddNamedSystem("commands", spec.commands)
            wiring.ConnectDesiredState(pipe, cmd.get_output_port())
        elif spec.path is not None or spec.planner:
            wiring.AddGait(pipe, cfg.gait)
        if spec.perception and spec.mapping:
            from tercap_drake.robot.scenario import Scenario, map_grid
            wiring.AddMapping(pipe, cfg.mapping, map_grid(spec.scenario if spec.scenario is not None else Scenario()))
        if spec.planner:
            wiring.AddPlanner(pipe, spec.scenario, cfg.planner, cfg.gait, cfg.mapping,
                              clock="wall" if spec.robot == "hardware" else "sim", replanner=self._replanner)
        elif spec.path is not None:
            wiring.AddFixedPath(pipe, spec.path)
        if self.writer is not None:
            wiring.AddRunLogger(pipe, self.writer, pcfg.efsm.rate_hz)
        if spec.add_systems is not None:
            spec.add_systems(pipe)
        pipe.Build(realtime_rate=spec.realtime_rate)
        self.recorder = TrajectoryRecorder(pipe, self.out / "trajectory.csv" if self.out else None)
        self.footfall_log = (FootfallLog(pipe, self.out / "footfalls.csv" if self.out else None,
                                         truth=spec.robot == "sim", scenario=spec.scenario)
                             if spec.perception else None)
        if self.footfall_log is not None:
            self.footfall_log.on_measurement.append(_log_footfall)
        self.markers = self.path_markers = None
        if meshcat is not None and pipe.visualizer is not None:
            from tercap_drake.runs import meshcat_markers as mm
            if spec.scenario is not None:
                mm.frame_arena(meshcat, spec.scenario, std_panel=pipe.map_visualizer is not None)
                mm.outline_rigid_patches(meshcat, spec.scenario)
            if self.footfall_log is not None:
                self.markers = mm.FootfallMarkers(meshcat, pipe.visualizer)
                self.footfall_log.on_measurement.append(lambda m: self.markers.add(m, self.time))
            if pipe.gait is not None:
                self.path_markers = mm.PathMarkers(meshcat)

    # ------------------------------------------------------------------ running
    @property
    def time(self) -> float:
        return self.pipe.simulator.get_context().get_time()

    @property
    def simulator(self):
        return self.pipe.simulator

    def eval(self, system, port: str):
        return self.pipe.eval(system, port)

    def eval_input(self, system, port: str):
        """An input port's value (None while it has none)."""
        p = system.GetInputPort(port)
        ctx = system.GetMyContextFromRoot(self.simulator.get_context())
        return p.Eval(ctx) if p.HasValue(ctx) else None

    def default_duration(self) -> float:
        from tercap_drake.runs.trajectory import estimate_duration
        if self.spec.duration:
            return float(self.spec.duration)
        if self.spec.path is not None:
            return estimate_duration(self.spec.path, self.spec.config.gait)
        raise ValueError(f"run '{self.spec.name}': give a duration (nothing bounds it)")

    def advance(self, progress: Callable | None = None, on_sample: Callable | None = None) -> dict:
        """Advance to the duration or until a stop condition (module docstring). ``progress(run)``
        and ``on_sample(run, sample)`` are called at every sample. Returns the timing."""
        spec, pipe = self.spec, self.pipe
        simulator = pipe.simulator
        simulator.Initialize()
        # Everything built so far lives as long as the run: keep it out of the collector's full
        # passes (a gen-2 collection over Drake's, scikit-learn's and our objects took ~0.1 s,
        # a stall longer than a command lifetime in a 250 Hz loop).
        gc.freeze()
        if spec.realtime_rate > 0:
            simulator.ResetStatistics()  # pace from now (Initialize reads the first feedback), no catch-up
        pipe.start_recording(live=spec.meshcat is not None)  # (a scene made for the replay alone has no viewer)
        if self.path_markers is not None:
            self.path_markers.recording = True  # (the Meshcat records from here on)
        duration = self.default_duration()
        half = (spec.config.gait.half_cycle_ticks * spec.config.gait.dt) if pipe.gait is not None else 0.0
        t = simulator.get_context().get_time()
        wall0 = time.time()
        _log.info("%s: %s robot%s, up to %.1f s%s", spec.name, spec.robot,
                 f" on {spec.scenario.name}" if getattr(spec.scenario, "name", "") else "", duration,
                 f", writing to {self.out}" if self.out else "")
        done_since, fell, error, interrupted, signal_name = None, False, None, False, None
        last_path = None
        ended = "the duration was reached"
        import signal
        import threading
        previous = None
        if threading.current_thread() is threading.main_thread():
            previous = signal.signal(signal.SIGTERM, on_sigterm)
        try:
            while t < duration - 1e-9:
                t = min(duration, t + spec.sample_period)
                try:
                    simulator.AdvanceTo(t)
                except RuntimeError as e:  # a solver or geometry failure inside Drake, a dead worker
                    t = simulator.get_context().get_time()
                    error = f"the simulation failed at t = {t:.3f} s: {e}"
                    ended = "the simulation failed"
                    break
                s = self.recorder.sample()
                if spec.robot == "sim" and not all(math.isfinite(v) for v in s.pose):
                    error = f"the simulated base pose became non-finite at t = {t:.3f} s"
                    ended = "the simulation failed"
                    break
                if self.footfall_log is not None:
                    self.footfall_log.poll()
                if pipe.gait is not None:
                    path = self.eval_input(pipe.gait, "path")
                    if path is not None and path.id != last_path:
                        last_path = path.id
                        _log.info("%s: path %d at t = %.1f s: %d nodes, %.2f m%s", spec.name, path.id, t,
                                  len(path.nodes), path.length(), " (the last)" if path.final else "")
                    if self.path_markers is not None:
                        self.path_markers.add(path, t)
                if on_sample:
                    on_sample(self, s)
                if progress:
                    progress(self)
                if spec.robot == "sim" and self.recorder.fell(s):
                    fell = True
                    ended = "the robot fell"
                    break
                if spec.stop is not None and spec.stop(self):
                    ended = "its stop condition was met"
                    break
                if spec.stop_when_done and pipe.gait is not None and s.done:
                    done_since = t if done_since is None else done_since
                    if t - done_since >= half:
                        ended = "the path was done"
                        break
                else:
                    done_since = None
        except KeyboardInterrupt as e:
            interrupted = True  # everything measured so far is written by finish()
            signal_name = "SIGTERM" if isinstance(e, Terminated) else "SIGINT"
            t = simulator.get_context().get_time()
            ended = f"it was interrupted ({signal_name})"
        except OSError as e:  # an output that cannot be written (a full disk): stop, keep what is written
            self._write_error = e
            error = f"cannot write the outputs at t = {simulator.get_context().get_time():.3f} s: {e}"
            ended = "an output could not be written"
        except BaseException:
            if previous is not None:
                signal.signal(signal.SIGTERM, previous)
            raise
        # From here to the end of finish() (or close()) a signal waits for the writes; the shield
        # takes over from the loop's SIGTERM handler with no gap and restores the one the run found.
        if self._shield is None:
            self._shield = SignalShield.take(sigterm=previous)
        elif previous is not None:
            signal.signal(signal.SIGTERM, previous)
        _log.info("%s: ended at t = %.2f s simulated (%.1f s wall): %s", spec.name,
                  simulator.get_context().get_time(), time.time() - wall0, ended)
        self.timing = {"wall_time_s": time.time() - wall0, "sim_time_s": float(simulator.get_context().get_time()),
                       "fell": fell, "error": error, "interrupted": interrupted, "signal": signal_name}
        return self.timing

    # ------------------------------------------------------------------ results
    def base_metrics(self) -> dict:
        """Metrics every run has: timing, outcome, footfalls, localisation."""
        spec, tm = self.spec, self.timing
        m = {"scenario": getattr(spec.scenario, "name", None), "sim_time_s": tm["sim_time_s"],
             "wall_time_s": tm["wall_time_s"],
             "realtime_factor": tm["sim_time_s"] / max(tm["wall_time_s"], 1e-9),
             "fell": tm["fell"], "interrupted": tm["interrupted"], "error": tm["error"]}
        if tm.get("signal"):
            m["signal"] = tm["signal"]
        if self.footfall_log is not None:
            m.update(self.footfall_log.summary(after=spec.config.gait.start_delay))
        if self.pipe.efsm is not None:  # perception ticks that had no finite feedback (no footfall across them)
            efsm = self.pipe.efsm
            m["nonfinite_feedback_samples"] = efsm.nonfinite_ticks(efsm.GetMyContextFromRoot(self.simulator.get_context()))
        if self.recorder.samples and spec.robot == "sim":
            m.update(self.recorder.localisation_error())
        if spec.robot == "sim":
            m["time_step_s"] = spec.config.sim.time_step
            m["contact_model"] = spec.config.sim.contact.model
            m["foot_geometry"] = spec.config.sim.contact.foot_geometry
        m["localisation"] = spec.config.perception.localisation if spec.perception else "truth"
        return m

    def stiffness_map(self):
        return self.eval(self.pipe.mapper, "stiffness_map") if self.pipe.mapper is not None else None

    def finish(self, metrics: dict, *, map_title: str = "", footfalls_title: str = "") -> RunResult:
        """Close the recorders and write the standard outputs; returns the RunResult. A signal
        during the writes waits until they are done (:class:`SignalShield`, taken by
        :meth:`advance`); an output that cannot be written (a full disk) does not stop the
        others: the first such OSError is raised once all were tried, metrics.json last."""
        try:
            return self._finish(metrics, map_title, footfalls_title)
        finally:
            self._unlock()
            if self._shield is not None:
                self._shield.release()
                self._shield = None

    def _finish(self, metrics: dict, map_title: str, footfalls_title: str) -> RunResult:
        from tercap_drake.runs.trajectory import write_map_outputs
        failed: list[OSError] = [self._write_error] if self._write_error is not None else []

        def attempt(write, *a, **kw):
            try:
                return write(*a, **kw)
            except OSError as e:
                failed.append(e)
                return None

        attempt(self._close_recorders)
        out, files = self.out, {}
        smap = self.stiffness_map()
        walked = self.recorder.array()[:, 1:3] if self.recorder.samples else None
        rows = self.footfall_log.rows if self.footfall_log is not None else []
        metrics = dict(metrics)
        metrics["provenance"] = provenance(self.spec, self.started_at)
        if out:
            files["config.yaml"] = attempt(write_config_yaml, out / "config.yaml", self.spec.config)
            if self.recorder.samples:
                files["trajectory.csv"] = out / "trajectory.csv"
            if self.footfall_log is not None:
                files["footfalls.csv"] = out / "footfalls.csv"
            if smap is not None:
                attempt(write_map_outputs, out, smap, self.spec.scenario, self.footfall_log, walked,
                        title=map_title or f"Stiffness map after the {self.spec.name} run")
                files["map.npz"], files["map.png"] = out / "map.npz", out / "map.png"
            if self.spec.scenario is not None and self.footfall_log is not None and walked is not None:
                from tercap_drake.runs.plots import footfall_map
                files["footfalls.png"] = attempt(footfall_map, out / "footfalls.png", self.spec.scenario, rows, walked,
                                                 title=footfalls_title or f"Footfall stiffness scores ({self.spec.name} run)")
        if self.spec.replay:
            replay = pathlib.Path(self.spec.replay)
            if out and not replay.is_absolute() and replay.parent == pathlib.Path("."):
                replay = out / replay
            from tercap_drake.diagrams.simulation import CONTACT_N_PER_M
            from tercap_drake.runs.meshcat_markers import replay_legend_html
            written = attempt(self.pipe.save_replay, replay, legend_html=replay_legend_html(
                contact_scale=CONTACT_N_PER_M if self.pipe.contact_visualizer is not None else None))
            if written is not None:
                files["replay.html"] = written
                _log.info("replay: %s (%.1f MB)", written, written.stat().st_size / 1e6)
        if failed and not metrics.get("error"):
            metrics["error"] = f"cannot write the outputs: {failed[0]}"
        if out:
            files["metrics.json"] = attempt(write_json, out / "metrics.json", metrics)
        files = {k: v for k, v in files.items() if v is not None and pathlib.Path(v).exists()}
        if failed:
            raise failed[0]
        log = self.footfall_log
        return RunResult(metrics=metrics, out_dir=out, files=files, footfalls=rows,
                         measurements=list(log.measurements) if log else [],
                         sequences=list(log.sequences) if log else [],
                         trajectory=self.recorder.array() if self.recorder.samples else np.zeros((0, 7)),
                         stiffness_map=smap, stances=list(log.stances) if log else [],
                         odometry=np.array(self.recorder.odometry) if self.recorder.odometry else None)

    def close(self) -> None:
        """Close the recorders and release the output folder and the signal shield (finish()
        does all this itself; call it on a run that will not be finished)."""
        try:
            self._close_recorders()
        finally:
            self._unlock()
            if self._shield is not None:
                self._shield.release()
                self._shield = None

    def _close_recorders(self) -> None:
        if self._closed:
            return
        self._closed = True
        self.recorder.close()
        if self.footfall_log is not None:
            self.footfall_log.close()
        if self.writer is not None:
            self.writer.close()

    def _unlock(self) -> None:
        if self._locked is not None:
            from tercap_drake.runs.records import unlock_out_dir
            unlock_out_dir(self._locked)
            self._locked = None


# --------------------------------------------------------------------------- provenance

# The command line that started this process's runs: the tercap CLI records its own argv here
# (a library caller's runs record sys.argv).
INVOCATION: list[str] | None = None

def git_commit() -> str | None:
    """The commit of the checkout this package runs from (None for an installed package)."""
    here = pathlib.Path(__file__).resolve().parents[1]
    try:
        top = subprocess.run(["git", "-C", str(here), "rev-parse", "--show-toplevel"], capture_output=True,
                             text=True, timeout=5)
        if top.returncode != 0 or pathlib.Path(top.stdout.strip()) / "tercap_drake" != here:
            return None
        head = subprocess.run(["git", "-C", str(here), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5)
        dirty = subprocess.run(["git", "-C", str(here), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=5)
        return head.stdout.strip() + ("-dirty" if dirty.stdout.strip() else "") if head.returncode == 0 else None
    except (OSError, subprocess.SubprocessError):
        return None


def provenance(spec: RunSpec, started_at) -> dict:
    """How the run was made: enough to run it again."""
    import platform

    import tercap_drake
    try:
        from importlib.metadata import version
        drake = version("drake")
    except Exception:  # noqa: BLE001 - a Drake built from source
        drake = None
    return {"version": tercap_drake.__version__, "command": list(INVOCATION or sys.argv), "run": spec.name,
            "started_at": started_at.isoformat(timespec="seconds"),
            "scenario": getattr(spec.scenario, "name", None), "git_commit": git_commit(),
            "python": platform.python_version(), "drake": drake, "platform": platform.platform()}


def write_config_yaml(path, config) -> pathlib.Path:
    """The effective configuration, every key (Drake's typed YAML: ``--config`` reads it back)."""
    from pydrake.common.yaml import yaml_dump_typed
    from tercap_drake.runs.records import write_text
    return write_text(path, yaml_dump_typed(config))
