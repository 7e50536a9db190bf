"""The HEBI Daisy as a Drake system: feedback to output ports, input ports to GroupCommands.

Stage: robot block (hardware). ``HebiHardwareSystem`` has the same ports, with the same names,
units and joint order, as the simulated robot (docs/ports.md), so swapping sim for hardware
changes one block of the diagram. It talks to a hebi-py group object handed to it (dependency
injection): ``connect_daisy(config)`` gets the real one from ``hebi.Lookup``; tests and
``--imitation`` runs pass ``hebi.util.create_imitation_group(18)`` or a wrapper around it.
It may touch the group (feedback, commands, group settings) and Python logging, nothing else.

One periodic discrete update (``rate_hz``, default 250 Hz) does, in order: poll feedback (a
fresh, finite sample goes into discrete state, so every output is state), run the watchdog,
and send exactly one ``GroupCommand`` built from the ``desired_state`` input as it is at that
tick (clamped to the model's limits), or the fault command once a fault has tripped. Faults
latch until the system is rebuilt. Run it under ``Simulator.set_target_realtime_rate(1.0)``.

Body orientation. The J1 (base) actuator housings are bolted to the chassis. HEBI reports each
module's orientation as the quaternion (w, x, y, z) of the module frame M in a gravity-aligned
frame W (z up): R_WM. With R_BM the module's mounting rotation in the body (config
``base_module_rpy``; HEBI's Daisy.hrdf mounts leg i's base actuator at Rz(mount angle i), z
along the J1 axis, i.e. up), each base module gives R_WB = R_WM R_BM^T. The six estimates are
fused as: tilt from the mean of their "up" directions, yaw from the first valid module (each
IMU's yaw drifts on its own, so yaws are not averaged). When no base module reports a finite
orientation (the imitation group reports NaN), ``body_orientation`` is the tilt implied by
``fallback_gravity_B`` (default straight down: identity) and ``orientation_valid`` reads 0.
"""

import contextlib
import dataclasses
import io
import logging
import math
import time

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RollPitchYaw, RotationMatrix
from pydrake.systems.framework import LeafSystem

from tercap_drake.hardware_interface import safety
from tercap_drake.hardware_interface.safety import FaultEvent, HardwareStartupError
from tercap_drake.robot import daisy
from tercap_drake.config import ConfigError

_log = logging.getLogger("tercap.hardware")
N = daisy.NUM_JOINTS


def import_hebi():
    """``import hebi`` without its "pynput not found" line on stdout."""
    with contextlib.redirect_stdout(io.StringIO()):
        import hebi
    return hebi


@dataclasses.dataclass
class HebiConfig:
    """How to find and drive the Daisy's 18 HEBI modules.

    ``names[i]`` is the module driving model joint i (model order, docs/ports.md).
    ``command_lifetime_ms`` (100 ms): a module drops a set point this old, so if this process
    stalls or dies the robot stops being driven within 0.1 s; 25 control ticks at 250 Hz
    leave ample room for Python jitter. The feedback watchdog uses the same time: no fresh,
    finite feedback for one command lifetime trips ``on_fault`` (``hold``: command the
    positions measured at the trip, zero velocity and effort; ``limp``: NaN set points).
    ``firmware_position_margin`` [rad] widens the model's position limits for the firmware's
    own limits. ``require_module_info``: refuse to start when the group answers no info
    request (so the actuator types cannot be checked); set false for the imitation group.
    ``base_module_rpy``: roll, pitch, yaw [rad] of R_BM for each leg's J1 module.
    ``fallback_gravity_B``: gravity in B assumed when no module orientation is available.

    What the modules and the loop accept (``validate_config``, refused before anything is sent):
    ``rate_hz`` finite and at least 4 commands per command lifetime, at most 1 kHz;
    ``command_lifetime_ms`` 10-5000 (hebi-py refuses more than 5000); ``feedback_frequency_hz``
    1-1000; ``firmware_position_margin`` 0-0.5 rad (the widened limits stay ordered).
    """
    family: str = "Daisy"
    names: list[str] = dataclasses.field(default_factory=daisy.joint_names)
    feedback_frequency_hz: float = 250.0
    command_lifetime_ms: int = 100
    rate_hz: float = 250.0
    on_fault: str = "hold"
    feedback_poll_timeout_ms: float = 2.0
    startup_feedback_timeout_ms: float = 500.0
    lookup_wait_s: float = 2.0
    lookup_timeout_ms: float = 1000.0
    send_firmware_limits: bool = True
    firmware_position_margin: float = 0.05
    check_actuator_types: bool = True
    require_module_info: bool = True
    base_module_rpy: list[list[float]] = dataclasses.field(
        default_factory=lambda: [[0.0, 0.0, float(a)] for a in daisy.MOUNT_ANGLES])
    fallback_gravity_B: list[float] = dataclasses.field(
        default_factory=lambda: [0.0, 0.0, -daisy.GRAVITY])


COMMANDS_PER_LIFETIME = 4        # a module must receive at least this many set points per lifetime
LIFETIME_RANGE_MS = (10, 5000)   # hebi-py refuses a command lifetime above 5000 ms
FEEDBACK_RANGE_HZ = (1.0, 1000.0)
MAX_RATE_HZ = 1000.0
MAX_POSITION_MARGIN = 0.5        # [rad]


def validate_config(cfg: HebiConfig) -> None:
    """Refuse a configuration the modules would not accept, or that could not keep them driven
    (ConfigError naming the key, before anything is sent)."""
    def bad(key, why):
        raise ConfigError(f"hebi.{key}: {why}")
    if cfg.on_fault not in safety.ON_FAULT_CHOICES:
        bad("on_fault", f"expected one of {', '.join(safety.ON_FAULT_CHOICES)}, got {cfg.on_fault!r}")
    if len(cfg.names) != N or len(set(cfg.names)) != N:
        bad("names", f"expected {N} distinct module names, got {len(cfg.names)}")
    for key in ("feedback_frequency_hz", "rate_hz", "command_lifetime_ms", "feedback_poll_timeout_ms",
                "startup_feedback_timeout_ms", "lookup_timeout_ms"):
        v = getattr(cfg, key)
        if not (np.isfinite(v) and v > 0):
            bad(key, f"must be a positive finite number, got {v!r}")
    lo, hi = LIFETIME_RANGE_MS
    if not lo <= cfg.command_lifetime_ms <= hi:
        bad("command_lifetime_ms", f"must be within {lo}-{hi} ms (what the modules accept), got {cfg.command_lifetime_ms}")
    lo, hi = FEEDBACK_RANGE_HZ
    if not lo <= cfg.feedback_frequency_hz <= hi:
        bad("feedback_frequency_hz", f"must be within {lo:g}-{hi:g} Hz, got {cfg.feedback_frequency_hz}")
    need = COMMANDS_PER_LIFETIME * 1000.0 / cfg.command_lifetime_ms
    if cfg.rate_hz < need:
        bad("rate_hz", f"{cfg.rate_hz:g} Hz sends fewer than {COMMANDS_PER_LIFETIME} commands per command lifetime "
                       f"({cfg.command_lifetime_ms} ms): at least {need:g} Hz")
    if cfg.rate_hz > MAX_RATE_HZ:
        bad("rate_hz", f"must be at most {MAX_RATE_HZ:g} Hz, got {cfg.rate_hz:g}")
    if not 0.0 <= cfg.firmware_position_margin <= MAX_POSITION_MARGIN:
        bad("firmware_position_margin", f"must be within 0-{MAX_POSITION_MARGIN} rad (it widens the model's "
                                        f"limits for the firmware), got {cfg.firmware_position_margin!r}")
    if np.shape(cfg.base_module_rpy) != (daisy.NUM_LEGS, 3):
        bad("base_module_rpy", f"expected {daisy.NUM_LEGS} rows of [roll, pitch, yaw]")
    g = np.asarray(cfg.fallback_gravity_B, float)
    if g.shape != (3,) or not np.linalg.norm(g) > 0:
        bad("fallback_gravity_B", "expected a non-zero 3-vector")


# --------------------------------------------------------------------------- orientation core

def _quat_to_matrix(wxyz) -> np.ndarray:
    q = np.asarray(wxyz, float)
    return RotationMatrix(Quaternion(q / np.linalg.norm(q))).matrix()


def _matrix_to_quat(R) -> np.ndarray:
    wxyz = RotationMatrix(R).ToQuaternion().wxyz()
    return wxyz if wxyz[0] >= 0 else -wxyz


def tilt_rotation(up_B) -> np.ndarray:
    """The yaw-free rotation R_WB that maps the body-frame "up" direction ``up_B`` onto +z."""
    u = np.asarray(up_B, float) / np.linalg.norm(up_B)
    k, c = np.array([u[1], -u[0], 0.0]), float(u[2])  # u x e_z, u . e_z
    s = np.hypot(u[0], u[1])
    if s < 1e-12:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + K + K @ K * ((1.0 - c) / (s * s))


def body_orientation_from_modules(module_wxyz, R_BM, fallback_gravity_B):
    """Fuse base-module orientations into (quaternion wxyz of R_WB, number of modules used)."""
    module_wxyz = np.asarray(module_wxyz, float).reshape(-1, 4)
    estimates = [_quat_to_matrix(q) @ R.T for q, R in zip(module_wxyz, R_BM)
                 if np.all(np.isfinite(q)) and np.linalg.norm(q) > 0.5]
    if not estimates:
        return _matrix_to_quat(tilt_rotation(-np.asarray(fallback_gravity_B, float))), 0
    up = np.sum([R_WB[2, :] for R_WB in estimates], axis=0)  # R_WB^T e_z: "up" expressed in B
    R_tilt = tilt_rotation(up)
    M = estimates[0] @ tilt_rotation(estimates[0][2, :]).T  # pure yaw of the reference module
    yaw = np.arctan2(M[1, 0], M[0, 0])
    return _matrix_to_quat(RotationMatrix.MakeZRotation(yaw).matrix() @ R_tilt), len(estimates)


# --------------------------------------------------------------------------- lookup

def lookup_entries(lookup) -> list[tuple[str, str]]:
    """(family, name) of every module a ``hebi.Lookup`` currently lists."""
    return [(e.family, e.name) for e in lookup.entrylist if e is not None]


def connect_daisy(config: HebiConfig | None = None, *, lookup=None):
    """The hebi-py group of the Daisy's modules, in model joint order.

    Raises ``HardwareStartupError`` naming the missing modules and what the lookup saw.
    ``lookup`` is injectable (tests); by default a ``hebi.Lookup`` is made and given
    ``lookup_wait_s`` to discover the network first.
    """
    cfg = config or HebiConfig()
    if lookup is None:
        lookup = import_hebi().Lookup()
        time.sleep(cfg.lookup_wait_s)
    group = lookup.get_group_from_names([cfg.family], list(cfg.names),
                                        timeout_ms=cfg.lookup_timeout_ms)
    if group is None:
        raise HardwareStartupError("cannot connect to the Daisy: " + safety.describe_lookup_failure(
            cfg.family, list(cfg.names), lookup_entries(lookup)))
    return group


# --------------------------------------------------------------------------- the system

class HebiHardwareSystem(LeafSystem):
    """The real Daisy (or hebi-py's imitation group) behind the robot block's ports.

    Inputs: ``desired_state`` (36 = [q_d; v_d], rad, rad/s), ``tau_feedforward`` (18, N·m,
    optional: unconnected reads zero). Outputs (all discrete state, updated at each tick):
    ``q``, ``v``, ``tau`` (18; rad, rad/s, N·m; the last good feedback), ``body_orientation``
    (4, wxyz of R_WB), ``module_orientation`` (72 = 18 x wxyz, raw, NaN where unavailable),
    ``feedback_age`` (1, s since the last fresh, finite feedback), ``orientation_valid`` (1:
    1 if measured, 0 if the fallback is in use), ``fault`` (1: 0 ok, 1 tripped).

    ``info``: a hebi-py ``GroupInfo`` or any object with list-valued ``mechanical_type`` /
    ``electrical_type`` (and optionally ``name``) attributes; default ``group.request_info()``.
    ``event_sink(t, kind, data)``: called for every fault and notice (e.g. ``RunLogWriter.
    write_event``). ``fault_events`` lists the faults, oldest first (kept on the system
    object, like the group itself: one system drives one run).
    """

    def __init__(self, group, config: HebiConfig | None = None, *, info=None, event_sink=None, clock=None):
        super().__init__()
        cfg = self._config = config or HebiConfig()
        validate_config(cfg)
        self._group = group
        self._event_sink = event_sink
        # The watchdog and the command pacing run on this clock (seconds, monotonic): the wall
        # clock on the robot; tests may hand in the simulation's time.
        self._clock = clock or time.monotonic
        self.loop = safety.LoopStats(cfg.command_lifetime_ms / 1000.0)
        self._min_spacing = safety.MIN_SPACING_FRACTION / cfg.rate_hz
        self._last_q = None
        self.fault_events: list[FaultEvent] = []
        self._notices: set[str] = set()
        if group.size != N:
            raise HardwareStartupError(f"the group has {group.size} modules, the Daisy needs {N}")
        self._check_modules(group.request_info() if info is None else info)
        group.feedback_frequency = cfg.feedback_frequency_hz
        group.command_lifetime = int(cfg.command_lifetime_ms)
        self._lifetime_s = cfg.command_lifetime_ms / 1000.0
        self._R_BM = [RollPitchYaw(rpy).ToRotationMatrix().matrix() for rpy in cfg.base_module_rpy]
        self._base = [daisy.leg_slice(leg).start for leg in range(daisy.NUM_LEGS)]
        self._cmd = import_hebi().GroupCommand(N)
        if cfg.send_firmware_limits:
            for field, value in safety.firmware_limits(cfg.firmware_position_margin).items():
                setattr(self._cmd, field, value)  # rides along with every command sent
        self._fb = None

        self._desired = self.DeclareVectorInputPort("desired_state", 2 * N)
        self._tau_ff = self.DeclareVectorInputPort("tau_feedforward", N)
        groups = {"q": N, "v": N, "tau": N, "body_orientation": 4, "module_orientation": 4 * N,
                  "feedback_age": 1, "orientation_valid": 1, "fault": 1}
        self._xd = {}
        for name, size in groups.items():
            init = np.array([1.0, 0, 0, 0]) if name == "body_orientation" else np.zeros(size)
            self._xd[name] = self.DeclareDiscreteState(init)
            self.DeclareStateOutputPort(name, self._xd[name])
        self._xd["q_hold"] = self.DeclareDiscreteState(N)
        # [t_last_good, last receive_time_us, ticks, commands sent ok, fresh samples]
        self._xd["internal"] = self.DeclareDiscreteState(5)
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(1.0 / cfg.rate_hz, 0.0, self._tick)

    # ------------------------------------------------------------------ start checks
    def _check_modules(self, info) -> None:
        cfg = self._config
        if info is None:
            if cfg.require_module_info:
                raise HardwareStartupError(
                    "module info unavailable: the group answered no info request (hebi-py's "
                    "imitation group never does), so the actuator types cannot be checked; set "
                    "require_module_info: false to run without this check")
            _log.warning("no module info from the group: actuator types not checked")
            return
        names = getattr(info, "name", None)
        if names is not None and list(names) != list(cfg.names):
            raise HardwareStartupError(
                f"modules are not in model order: expected {list(cfg.names)}, got {list(names)}")
        if cfg.check_actuator_types:
            reported = safety.reported_actuator_types(info)
            problems = (["module info names no actuator type"] if reported is None
                        else safety.actuator_type_mismatches(reported, list(cfg.names)))
            if problems:
                raise HardwareStartupError("actuator type mismatch: " + "; ".join(problems))

    # ------------------------------------------------------------------ feedback
    def _poll(self, timeout_ms: float):
        """(q, v, tau, orientation 18x4, receive_time_us max) of a fresh sample, or None."""
        fb = self._group.get_next_feedback(timeout_ms=timeout_ms, reuse_fbk=self._fb)
        if fb is None:
            return None
        self._fb = fb
        return (np.array(fb.position, float), np.array(fb.velocity, float),
                np.array(fb.effort, float), np.array(fb.orientation, float).reshape(N, 4),
                float(np.max(np.asarray(fb.receive_time_us, float), initial=0.0)))

    def _store(self, xd, sample, t: float) -> str | None:
        """Write a fresh sample into state; returns a problem sentence if it was not finite."""
        q, v, tau, orientation, rx_us = sample
        xd.get_mutable_vector(self._xd["module_orientation"]).SetFromVector(orientation.ravel())
        internal = xd.get_mutable_vector(self._xd["internal"])
        internal.SetAtIndex(1, rx_us)
        internal.SetAtIndex(4, internal.GetAtIndex(4) + 1)
        problem = safety.feedback_problem(q, v, tau)
        if problem is not None:
            return problem
        for name, x in (("q", q), ("v", v), ("tau", tau)):
            xd.get_mutable_vector(self._xd[name]).SetFromVector(x)
        wxyz, n_used = body_orientation_from_modules(
            orientation[self._base], self._R_BM, self._config.fallback_gravity_B)
        xd.get_mutable_vector(self._xd["body_orientation"]).SetFromVector(wxyz)
        xd.get_mutable_vector(self._xd["orientation_valid"]).SetAtIndex(0, float(n_used > 0))
        if n_used == 0:
            self._notice(t, "orientation_fallback", "no base module reports a finite orientation: "
                         "body_orientation is the fallback from fallback_gravity_B")
        internal.SetAtIndex(0, t)
        return None

    def _is_fresh(self, context, sample) -> bool:
        """A sample is fresh unless its host receive time did not advance (0 = not reported)."""
        rx_us = sample[4]
        return rx_us <= 0 or rx_us > context.get_discrete_state(self._xd["internal"]).GetAtIndex(1)

    def _initialize(self, context, xd):
        sample = self._poll(self._config.startup_feedback_timeout_ms)
        if sample is None:
            raise HardwareStartupError(
                f"no feedback from the modules within {self._config.startup_feedback_timeout_ms} ms")
        problem = self._store(xd, sample, context.get_time())
        if problem is not None:
            raise HardwareStartupError(f"first feedback is unusable: {problem}")
        xd.get_mutable_vector(self._xd["q_hold"]).SetFromVector(sample[0])
        self._last_q = np.array(sample[0], float)
        self._good_wall = self._clock()

    # ------------------------------------------------------------------ control tick
    def _tick(self, context, xd):
        t = context.get_time()
        now = self._clock()
        stall = self.loop.stall(now)
        if stall is not None:  # the loop itself stopped: the modules may have dropped their set points
            self._trip(xd, t, "loop_stall", stall)
        sample = self._poll(self._config.feedback_poll_timeout_ms)
        problem = None
        if sample is not None and self._is_fresh(context, sample):
            problem = self._store(xd, sample, t)
            if problem is None:
                self._good_wall, self._last_q = now, np.array(sample[0], float)
        # feedback age on the wall clock: a stalled process cannot hide it
        age = now - self._good_wall
        xd.get_mutable_vector(self._xd["feedback_age"]).SetAtIndex(0, age)
        internal = xd.get_mutable_vector(self._xd["internal"])
        if problem is not None:
            self._trip(xd, t, "nan_feedback", problem)
        else:
            stale = safety.watchdog_fault(now, self._good_wall, self._lifetime_s)
            if stale is not None:
                self._trip(xd, t, "stale_feedback", stale)

        if not self._desired.HasValue(context):
            raise RuntimeError("HebiHardwareSystem: the desired_state input is not connected")
        desired = self._desired.Eval(context)
        tau_ff = self._tau_ff.Eval(context) if self._tau_ff.HasValue(context) else np.zeros(N)
        if not (np.all(np.isfinite(desired)) and np.all(np.isfinite(tau_ff))):
            self._trip(xd, t, "nonfinite_command", "desired_state or tau_feedforward is not finite")

        faulted = xd.get_vector(self._xd["fault"]).GetAtIndex(0) > 0
        internal.SetAtIndex(2, internal.GetAtIndex(2) + 1)
        # Ticks that come faster than the rate (the simulator catching up after a stall) send
        # nothing: the next command goes out with the present's set point, never a burst of late
        # ones. A fault's first command always goes out.
        if self.loop.too_soon(now, self._min_spacing) and not (faulted and not self.loop.fault_sent):
            self.loop.skipped += 1
            return
        if faulted:
            position, velocity, effort = safety.fault_command(
                self._config.on_fault, xd.get_vector(self._xd["q_hold"]).CopyToVector())
            self.loop.fault_sent = True
        else:
            position, velocity, effort = safety.clamp_command(desired[:N], desired[N:], tau_ff)
        sent = self._send(position, velocity, effort, now)
        internal.SetAtIndex(3, internal.GetAtIndex(3) + sent)

    def _send(self, position, velocity, effort, now: float) -> bool:
        self._cmd.position = position
        self._cmd.velocity = velocity
        self._cmd.effort = effort
        sent = bool(self._group.send_command(self._cmd))
        self.loop.sent(now)
        return sent

    def hold_now(self, reason: str, t: float = math.nan) -> None:
        """Safe stop: send a hold command (the last good measured positions, zero velocity and
        effort; ``limp`` sends NaN) at once, outside the control tick, and log why (Ctrl-C,
        SIGTERM, an exception, the end of a run)."""
        if self._last_q is None:
            return
        position, velocity, effort = safety.fault_command(self._config.on_fault, self._last_q)
        self._send(position, velocity, effort, self._clock())
        _log.warning("safe stop (%s): %s sent", reason, self._config.on_fault)
        if self._event_sink is not None:
            self._event_sink(float(t), "safe_stop", {"reason": reason, "action": self._config.on_fault})

    def _trip(self, xd, t: float, kind: str, detail: str) -> None:
        fault = xd.get_mutable_vector(self._xd["fault"])
        if fault.GetAtIndex(0) == 0:
            fault.SetAtIndex(0, 1.0)
            xd.get_mutable_vector(self._xd["q_hold"]).SetFromVector(
                xd.get_vector(self._xd["q"]).CopyToVector())
        elif any(e.kind == kind for e in self.fault_events):
            return  # latched: report each kind once
        event = FaultEvent(float(t), kind, detail, self._config.on_fault)
        self.fault_events.append(event)
        _log.error("t=%.3f s: %s: %s -> %s", t, kind, detail, event.action)
        if self._event_sink is not None:
            self._event_sink(float(t), "fault", event.as_dict())

    def _notice(self, t: float, kind: str, detail: str) -> None:
        if kind in self._notices:
            return
        self._notices.add(kind)
        _log.warning("t=%.3f s: %s", t, detail)
        if self._event_sink is not None:
            self._event_sink(float(t), kind, {"detail": detail})

    # ------------------------------------------------------------------ for callers
    @property
    def config(self) -> HebiConfig:
        return self._config

    def faulted(self, context) -> bool:
        """Whether this context's loop has faulted (cheap: the runs check it at every sample)."""
        return bool(context.get_discrete_state(self._xd["fault"]).GetAtIndex(0))

    def status(self, context) -> dict:
        """Counters of a context: ticks, commands sent (accepted by hebi-py), fresh samples, the
        loop's command gaps on the wall clock, and the first fault's kind and detail."""
        internal = context.get_discrete_state(self._xd["internal"]).CopyToVector()
        first = self.fault_events[0] if self.fault_events else None
        return {"ticks": int(internal[2]), "commands_sent": int(internal[3]),
                "fresh_samples": int(internal[4]), "t_last_good": float(internal[0]),
                "faulted": self.faulted(context),
                "fault_reason": f"{first.kind}: {first.detail}" if first else None,
                **self.loop.summary()}
