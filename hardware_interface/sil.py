"""Software in the loop: a stand-in for the Daisy's hebi-py group, backed by the simulated Daisy.

Stage: hardware interface (a robot stand-in; the HEBI system and the rest of the hardware diagram
run unchanged on it: ``tercap hardware --sil``). :class:`SilGroup` offers what
``HebiHardwareSystem`` uses of a hebi-py group (``size``, ``request_info``, ``feedback_frequency``,
``command_lifetime``, ``get_next_feedback``, ``send_command``). Behind it, a process of its own
(spawned) steps the MultibodyPlant Daisy on the scenario (``tercap_drake.robot.sim_robot``, the
simulation's own contact model) on the wall clock, and behaves as the modules do:

* feedback (positions, velocities, efforts, the base modules' orientations from the chassis
  pose, a host receive time) at ``feedback_frequency``, only as the plant advances: when the
  plant falls behind real time its feedback goes stale, as a robot's would when its bus stalls;
* a set point older than the command lifetime is dropped and the joint goes limp (the plant's
  position controller is given the joint's own current state, so it applies no torque beyond a
  step's damping); NaN set points (``on_fault: limp``) do the same; until the first command
  arrives the stand-in holds the nominal stance, as a robot powered up in its stance would (its
  clock runs, and it gives feedback, from the moment it is ready);
* efforts are the plant's actuation, which the plant clamps to the modules' effort limits.

The simulated chassis pose is also the ground truth a motion-capture system would give:
:meth:`SilGroup.tracker_pose` returns it (with its time), and ``tercap hardware --sil`` publishes
it as the LCM pose (``perception.localisation: lcm``) so the stiffness readings see sinkage.
:meth:`SilGroup.report` gives ``sil_realtime_factor`` (simulated over wall seconds) and more.
"""

from __future__ import annotations

import multiprocessing
import time
import types
from multiprocessing import shared_memory

import numpy as np

from tercap_drake.robot import daisy

N = daisy.NUM_JOINTS
# Shared-memory layout (float64): one command slot, one feedback slot, status and control.
_CMD = slice(0, 2 + 3 * N)                 # [seq, wall time sent, position, velocity, effort]
_FB0 = _CMD.stop
_FB = slice(_FB0, _FB0 + 2 + 3 * N + 4 * N + 7)   # [seq, wall us, q, v, tau, orientation 18x4, X_WB 7]
_ST0 = _FB.stop
_ST = slice(_ST0, _ST0 + 8)                # [sim time, wall elapsed, limp ticks, steps, ready, error, fell, started]
_CT0 = _ST.stop
_CT = slice(_CT0, _CT0 + 3)                # [stop, lifetime s, feedback period s]
SIZE = _CT.stop


def _slot(buf, s):
    return buf[s.start:s.stop]


class SilGroup:
    """The stand-in group (module docstring). ``scenario``: a scenario name or file;
    ``sim_config``: a SimConfig (default: the simulation's)."""

    size = N

    def __init__(self, scenario: str, sim_config=None, *, names=None, start_timeout_s: float = 60.0):
        from tercap_drake.robot.sim_robot import SimConfig
        self.names = list(names or daisy.joint_names())
        self._shm = shared_memory.SharedMemory(create=True, size=SIZE * 8)
        self._buf = np.ndarray((SIZE,), dtype=np.float64, buffer=self._shm.buf)
        self._buf[:] = 0.0
        self._buf[_CT.start + 1] = 0.1
        self._buf[_CT.start + 2] = 1.0 / 250.0
        self._lock = multiprocessing.get_context("spawn").Lock()
        self._last_seq = 0.0
        self._cmd_seq = 0
        ctx = multiprocessing.get_context("spawn")
        self._proc = ctx.Process(target=_sil_main, args=(self._shm.name, self._lock, scenario,
                                                          sim_config or SimConfig()), daemon=True)
        self._proc.start()
        deadline = time.monotonic() + start_timeout_s
        while self._status(4) < 0.5:  # the plant is built and standing
            if not self._proc.is_alive() or time.monotonic() > deadline:
                self.close()
                raise RuntimeError("the software-in-the-loop plant did not start "
                                   f"({'it exited' if not self._proc.is_alive() else 'timeout'})")
            time.sleep(0.05)

    # ------------------------------------------------------------------ hebi-py group API
    @property
    def feedback_frequency(self) -> float:
        return 1.0 / self._buf[_CT.start + 2]

    @feedback_frequency.setter
    def feedback_frequency(self, hz: float) -> None:
        self._buf[_CT.start + 2] = 1.0 / float(hz)

    @property
    def command_lifetime(self) -> int:
        return int(round(self._buf[_CT.start + 1] * 1000))

    @command_lifetime.setter
    def command_lifetime(self, ms: int) -> None:
        self._buf[_CT.start + 1] = float(ms) / 1000.0

    def request_info(self, *args, **kwargs):
        """What a Daisy's modules report: names in model order and their actuator types."""
        types_ = [daisy.ACTUATOR_TYPES[i % daisy.JOINTS_PER_LEG] for i in range(N)]
        return types.SimpleNamespace(name=list(self.names), mechanical_type=types_, electrical_type=types_)

    def send_command(self, cmd) -> bool:
        position = np.asarray(cmd.position, float)
        velocity = np.asarray(cmd.velocity, float)
        effort = np.asarray(cmd.effort, float)
        self._cmd_seq += 1
        with self._lock:
            c = _slot(self._buf, _CMD)
            c[0], c[1] = self._cmd_seq, time.monotonic()
            c[2:2 + N], c[2 + N:2 + 2 * N], c[2 + 2 * N:2 + 3 * N] = position, velocity, effort
        return self._proc.is_alive()

    def get_next_feedback(self, timeout_ms=None, reuse_fbk=None):
        """The next feedback sample, waiting up to ``timeout_ms``; None when none came."""
        deadline = time.monotonic() + (timeout_ms or 0.0) / 1000.0
        while True:
            with self._lock:
                f = _slot(self._buf, _FB).copy()
            if f[0] > self._last_seq:
                self._last_seq = f[0]
                k = 2
                q, v, tau = f[k:k + N], f[k + N:k + 2 * N], f[k + 2 * N:k + 3 * N]
                orientation = f[k + 3 * N:k + 7 * N].reshape(N, 4)
                return types.SimpleNamespace(position=q, velocity=v, effort=tau, orientation=orientation,
                                             receive_time_us=np.full(N, f[1]))
            if time.monotonic() >= deadline or not self._proc.is_alive():
                return None
            time.sleep(0.0002)

    # ------------------------------------------------------------------ for the run
    def tracker_pose(self):
        """(X_WB as x y z qw qx qy qz, receive wall time in s) of the last feedback sample."""
        with self._lock:
            f = _slot(self._buf, _FB).copy()
        k = 2 + 7 * N
        return f[k:k + 7], f[1] / 1e6

    def _status(self, i: int) -> float:
        return float(self._buf[_ST.start + i])

    def report(self) -> dict:
        sim_t, wall = self._status(0), self._status(1)
        return {"sil_realtime_factor": sim_t / wall if wall > 0 else 0.0, "sil_sim_time_s": sim_t,
                "sil_limp_ticks": int(self._status(2)), "sil_fell": bool(self._status(6)),
                "sil_error": bool(self._status(5))}

    def close(self) -> None:
        if getattr(self, "_buf", None) is None:
            return
        self._buf[_CT.start] = 1.0
        if self._proc.is_alive():
            self._proc.join(timeout=5.0)
            if self._proc.is_alive():
                self._proc.terminate()
        buf, self._buf = self._buf, None
        del buf
        try:
            self._shm.close()
            self._shm.unlink()
        except (FileNotFoundError, BufferError):
            pass

    def __del__(self):
        try:
            self.close()
        except Exception:  # noqa: BLE001 - at interpreter exit
            pass


# --------------------------------------------------------------------------- the tracker

def AddSilTracker(pipe, group: SilGroup, pcfg, rate_hz: float = 200.0):
    """Publish the stand-in's chassis pose as the tracker would (LCM pose message on the
    pipeline's DrakeLcm, ``perception.lcm_pose``), so the pipeline localises as on a robot with
    motion capture (added before the diagram is built)."""
    from pydrake.systems.framework import LeafSystem

    from tercap_drake.perception.localisation import camera_pose_from_body, pose_message
    from pydrake.common.eigen_geometry import Quaternion
    from pydrake.math import RigidTransform

    X_MO = pcfg.frames.X_MO.to_rigid_transform()
    X_PB = pcfg.frames.X_PB.to_rigid_transform()

    class SilTracker(LeafSystem):
        def __init__(self):
            super().__init__()
            self._last = -1.0
            self.DeclarePeriodicPublishEvent(1.0 / rate_hz, 0.0, self._publish)

        def _publish(self, context):
            x, t_rx = group.tracker_pose()
            if t_rx <= self._last or not np.all(np.isfinite(x)) or np.linalg.norm(x[3:]) < 0.5:
                return
            self._last = t_rx
            X_WB = RigidTransform(Quaternion(x[3:] / np.linalg.norm(x[3:])), x[:3])
            msg = pose_message(camera_pose_from_body(X_MO, X_WB, X_PB), int(t_rx * 1e6), pcfg.lcm_pose.link)
            pipe.lcm.Publish(pcfg.lcm_pose.channel, msg.encode())

    return pipe.builder.AddNamedSystem("sil_tracker", SilTracker())


# --------------------------------------------------------------------------- the plant's process

def _sil_main(shm_name: str, lock, scenario_name: str, sim_config) -> None:
    """Step the simulated Daisy on the wall clock, reading commands, writing feedback."""
    from pydrake.systems.analysis import Simulator

    from tercap_drake.hardware_interface.hebi_system import HebiConfig
    from tercap_drake.robot import scenario_catalog
    from tercap_drake.robot import sim_robot
    from pydrake.math import RollPitchYaw, RotationMatrix
    from pydrake.common.eigen_geometry import Quaternion

    shm = shared_memory.SharedMemory(name=shm_name)
    buf = np.ndarray((SIZE,), dtype=np.float64, buffer=shm.buf)
    try:
        sc = scenario_catalog.load_scenario(scenario_name)
        diagram, h = sim_robot.build_simulated_daisy(sc, sim_config)
        sim = Simulator(diagram)
        ctx = sim.get_mutable_context()
        sim_robot.set_initial_state(h, ctx, sc, sim_config)
        d_port, ff_port = diagram.GetInputPort("desired_state"), diagram.GetInputPort("tau_feedforward")
        q_nominal = daisy.nominal_joint_positions()
        d_port.FixValue(ctx, np.concatenate([q_nominal, np.zeros(N)]))
        ff_port.FixValue(ctx, np.zeros(N))
        sim.Initialize()
        q_port, v_port, tau_port = (diagram.GetOutputPort(p) for p in ("q", "v", "tau"))
        X_port, cr_port = diagram.GetOutputPort("X_WB"), diagram.GetOutputPort("contact_results")
        R_BM = [RollPitchYaw(rpy).ToRotationMatrix().matrix() for rpy in HebiConfig().base_module_rpy]
        base = [daisy.leg_slice(leg).start for leg in range(daisy.NUM_LEGS)]
        dt = sim_config.time_step
        sim.AdvanceTo(dt)  # the first step builds the solver's caches: not on the real-time clock
        daisy.warm_up_kernels()
        with lock:
            buf[_ST.start + 4] = 1.0  # ready
        t0 = time.monotonic()  # the plant's clock: from now on, in real time
        next_fb, fb_seq, steps, limp_ticks, started = 0.0, 0, 0, 0, False
        while buf[_CT.start] < 0.5:
            now = time.monotonic()
            with lock:
                c = _slot(buf, _CMD).copy()
            if c[0] > 0 and not started:
                started = True
                buf[_ST.start + 7] = 1.0
            t_sim = ctx.get_time()
            target = now - t0
            if t_sim > target:  # ahead of real time: wait (a real robot cannot run early)
                time.sleep(min(t_sim - target, 0.002))
                continue
            if started:  # before the first command the modules hold the stance they powered up in
                lifetime = buf[_CT.start + 1]
                q, v = q_port.Eval(ctx), v_port.Eval(ctx)
                position, velocity, effort = c[2:2 + N], c[2 + N:2 + 2 * N], c[2 + 2 * N:2 + 3 * N]
                stale = now - c[1] > lifetime
                limp = stale | ~np.isfinite(position) | ~np.isfinite(velocity)
                # The modules run the position set point on with the velocity set point between
                # commands (a held position under a moving velocity set point fights itself);
                # a limp joint gets its own state as the set point (no torque beyond a step's damping).
                ahead = min(max(now - c[1], 0.0), lifetime)
                q_d = np.where(limp, q + dt * v, position + ahead * velocity)
                v_d = np.where(limp, v, velocity)
                ff = np.where(limp | ~np.isfinite(effort), 0.0, effort)
                limp_ticks += int(limp.any())
                d_port.FixValue(ctx, np.concatenate([q_d, v_d]))
                ff_port.FixValue(ctx, ff)
            sim.AdvanceTo(t_sim + dt)
            steps += 1
            t_sim = ctx.get_time()
            if t_sim + 1e-9 >= next_fb:
                next_fb = t_sim + buf[_CT.start + 2]
                X = X_port.Eval(ctx)
                R_WB = X.rotation().matrix()
                orientation = np.full((N, 4), np.nan)
                for leg, j in enumerate(base):
                    wxyz = RotationMatrix(R_WB @ R_BM[leg]).ToQuaternion().wxyz()
                    orientation[j] = wxyz if wxyz[0] >= 0 else -wxyz
                quat = Quaternion(X.rotation().ToQuaternion().wxyz()).wxyz()
                fb_seq += 1
                with lock:
                    f = _slot(buf, _FB)
                    f[0], f[1] = fb_seq, time.monotonic() * 1e6
                    f[2:2 + N], f[2 + N:2 + 2 * N] = q_port.Eval(ctx), v_port.Eval(ctx)
                    f[2 + 2 * N:2 + 3 * N] = tau_port.Eval(ctx)
                    f[2 + 3 * N:2 + 7 * N] = orientation.ravel()
                    f[2 + 7 * N:2 + 7 * N + 7] = np.concatenate([X.translation(), quat])
                    st = _slot(buf, _ST)
                    st[0], st[1], st[2], st[3] = t_sim, time.monotonic() - t0, limp_ticks, steps
                if sim_robot.chassis_in_contact(cr_port.Eval(ctx), h):
                    buf[_ST.start + 6] = 1.0
    except Exception:  # noqa: BLE001 - the control side sees the process gone and its feedback stop
        buf[_ST.start + 5] = 1.0
        import traceback
        traceback.print_exc()
    finally:
        del buf
        shm.close()
