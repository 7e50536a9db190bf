"""End-effector state observer (thesis 5.2, Fig 3, eq. 2).

Stage: perception. Turns joint-space feedback (q, v, tau: what the HEBI API reports) and the
localised base pose X_MB into Cartesian foot states:

* ``p_BF``: foot (sphere centre) positions in the body frame B by forward kinematics;
* ``p_MF``: the same in the map frame M, ``X_MB * p_BF``;
* ``v_BF``: foot velocities relative to B, ``J v``;
* ``F_B``: the force the ground exerts on each foot, in B, from the joint torques:
  ``F_B = -(J^T)^-1 (tau + tau_g - tau_a)``, where ``tau_g`` is the generalized gravity force on
  the leg's own links (gravity expressed in B through X_MB's rotation) and ``tau_a`` the torque
  that accelerates the leg itself, ``M(q) vdot + C(q, v) v`` (rigid links plus the actuators'
  reflected rotor inertia, chassis held still; ``vdot`` the backward difference of ``v`` over
  the last two ticks). Removing the leg's weight is what lets a raised leg read ~0 N instead of the
  thesis' -7..-10 N (Tables 2, 3); removing its inertia is what keeps a swinging or rising leg
  near 0 N (uncompensated it read up to 8-9 N when decelerating, enough for a phantom contact:
  on a recorded mixed-terrain walk the share of in-air ticks above 4 N fell from 6.7 % to
  0.3 %). ``ObserverConfig.dynamics = False`` drops the inertia term only (eq. 2 with the legs' weight
  still removed; no setting gives the thesis' plain eq. 2, whose raised legs read their weight).

The stage sees only what a real Daisy also gives; it never reads simulator internals. A leg at a
kinematic singularity (stretched straight, e.g. all-zero joint readings before the first real
feedback) gets NaN forces rather than a division by ~0.
"""

import dataclasses
import math

import numba
import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem, ValueProducer

from tercap_drake.config import MAX_RATE_HZ, field
from tercap_drake.robot import daisy as d
from tercap_drake.robot.daisy_kernels import foot_forces as foot_forces_kernel
from tercap_drake.robot.daisy_kernels import leg_inverse_dynamics

GRAVITY_M = np.array([0.0, 0.0, -d.GRAVITY])
SINGULAR_DET = 1e-6  # m^3; the nominal stance has |det J| ~ 0.03


@dataclasses.dataclass
class ObserverConfig:
    """``dynamics``: remove the legs' own inertial torques from the force estimate (needs ``v``
    at a steady rate: the update rate ``rate_hz``, the EFSM's 250 Hz)."""
    dynamics: bool = True
    rate_hz: float = field(250.0, rule="positive", max=MAX_RATE_HZ)


class LegDynamics:
    """Joint torques that move the legs themselves, ``M(q) vdot + C(q, v) v`` (18), from the
    Daisy model (``models/daisy/daisy.sdf``) with the chassis held still and gravity off
    (gravity is ``daisy.gravity_torques_all``'s part). The mass matrix includes Drake's reflected
    rotor inertia of the actuators, which the simulated and the real joints both have to drive.

    The model's joint frames, axes, spatial inertias and reflected inertias are read once from a
    Drake ``MultibodyPlant``; each call is then a compiled recursive Newton-Euler pass
    (``daisy_kernels.leg_inverse_dynamics``, ~2 us, where the plant's own ``CalcInverseDynamics``
    through pybind took ~15 us alone and ~55 us inside the running loop). Tests hold it to
    Drake's inverse dynamics of the floating robot."""

    def __init__(self):
        from pydrake.multibody.parsing import Parser
        from pydrake.multibody.plant import MultibodyPlant

        from tercap_drake.robot import daisy_model
        plant = MultibodyPlant(0.0)
        Parser(plant).AddModels(str(daisy_model.MODEL_PATH))
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("chassis"))
        plant.Finalize()
        self.params = _chain_parameters(plant)

    def torques(self, q, v, vdot) -> np.ndarray:
        return leg_inverse_dynamics(d.joint_vector(q), d.joint_vector(v), d.joint_vector(vdot), *self.params)


def _chain_parameters(plant):
    """The six 3-joint chains of a Daisy plant as ``leg_inverse_dynamics`` reads them."""
    R_PF, p_PF, axis = np.zeros((6, 3, 3, 3)), np.zeros((6, 3, 3)), np.zeros((6, 3, 3))
    mass, com, inertia = np.zeros((6, 3)), np.zeros((6, 3, 3)), np.zeros((6, 3, 3, 3))
    reflected = np.zeros(d.NUM_JOINTS)
    by_joint = {plant.get_joint_actuator(i).joint().name(): plant.get_joint_actuator(i)
                for i in plant.GetJointActuatorIndices()}
    names = d.joint_names()
    for k, name in enumerate(names):
        leg, j = divmod(k, d.JOINTS_PER_LEG)
        joint = plant.GetJointByName(name)
        # (the pass assumes each leg is a serial chain of revolute joints on the chassis)
        parent = joint.frame_on_parent().body()
        expected = "chassis" if j == 0 else plant.GetJointByName(names[k - 1]).frame_on_child().body().name()
        if joint.type_name() != "revolute" or parent.name() != expected:
            raise ValueError(f"LegDynamics: joint {name} ({joint.type_name()}) hangs from {parent.name()}, "
                             f"not from {expected}: the model is not six serial revolute legs")
        X_PF = joint.frame_on_parent().GetFixedPoseInBodyFrame()  # in the parent body's frame
        if j > 0:  # re-expressed in the parent joint's child frame M (the RNEA's body frame)
            X_PF = plant.GetJointByName(names[k - 1]).frame_on_child().GetFixedPoseInBodyFrame().inverse() @ X_PF
        X_CM = joint.frame_on_child().GetFixedPoseInBodyFrame()
        M_CMo_M = (joint.frame_on_child().body().default_spatial_inertia()
                   .Shift(X_CM.translation()).ReExpress(X_CM.rotation().inverse()))
        R_PF[leg, j], p_PF[leg, j] = X_PF.rotation().matrix(), X_PF.translation()
        axis[leg, j] = joint.revolute_axis()
        mass[leg, j], com[leg, j] = M_CMo_M.get_mass(), M_CMo_M.get_com()
        inertia[leg, j] = M_CMo_M.CalcRotationalInertia().CopyToFullMatrix3()
        reflected[k] = by_joint[name].default_reflected_inertia() if name in by_joint else 0.0
    return R_PF, p_PF, axis, mass, com, inertia, reflected


@numba.njit(cache=True, nogil=True)
def remember_velocity(old, v, t):
    """The observer's discrete state after a tick at time ``t`` with velocity ``v``: [v (18),
    vdot (18), t, 1], ``vdot = (v - v_prev) / (t - t_prev)`` once a previous tick is known
    (zero before, and zero for a non-finite value: NaN feedback gets no inertia)."""
    n = v.shape[0]
    x = np.empty(2 * n + 2)
    dt = t - old[2 * n]
    known = old[2 * n + 1] > 0.5 and dt > 1e-9
    for i in range(n):
        a = (v[i] - old[i]) / dt if known else 0.0
        x[i] = v[i]
        x[n + i] = a if math.isfinite(a) else 0.0
    x[2 * n], x[2 * n + 1] = t, 1.0
    return x


def foot_forces(q: np.ndarray, tau: np.ndarray, R_MB: np.ndarray, tau_a=None, J=None) -> np.ndarray:
    """F_B (6x3): ground force on each foot in B from joint torques (eq. 2, gravity removed,
    and the legs' own inertial torques ``tau_a`` (18) when given). ``J``: the foot Jacobians,
    when the caller has them already."""
    q = np.asarray(q, float)
    tau = np.asarray(tau, float)
    if tau_a is not None:
        tau = tau - np.asarray(tau_a, float)
    g_B = np.asarray(R_MB, float).T @ GRAVITY_M
    J = d.foot_jacobians_all(q) if J is None else J
    rhs = np.ascontiguousarray(tau + d.gravity_torques_all(q, g_B))
    # A stretched or folded leg (|det J| ~ 0) cannot tell its foot force from its torques: its
    # row is NaN (read as "no contact" downstream) instead of a huge, meaningless number.
    return foot_forces_kernel(J, rhs, SINGULAR_DET)


def observe(q, v, tau, X_MB: RigidTransform, tau_a=None):
    """All observer outputs at once: p_BF, p_MF, v_BF, F_B (each 6x3); ``tau_a`` as in
    :func:`foot_forces`."""
    q = np.asarray(q, float)
    v = np.asarray(v, float)
    R = X_MB.rotation().matrix()
    p_BF = d.foot_positions_all(q)
    J = d.foot_jacobians_all(q)
    v_BF = np.einsum("lij,lj->li", J, v.reshape(d.NUM_LEGS, 3))
    p_MF = p_BF @ R.T + X_MB.translation()
    return p_BF, p_MF, v_BF, foot_forces(q, tau, R, tau_a, J)


class EndEffectorStateObserver(LeafSystem):
    """Inputs ``q``, ``v``, ``tau`` (18) and ``X_MB``; outputs ``p_BF``, ``p_MF``, ``v_BF``,
    ``F_B`` (18 each, leg-major 6x3). Outputs are computed on demand from the inputs and cached
    together, so one evaluation serves all four ports. With ``config.dynamics`` a periodic update
    at ``rate_hz`` keeps ``v`` and ``vdot = (v - v_prev) / (t - t_prev)`` of the ticks in
    discrete state, and ``F_B`` uses the last stored ``vdot``: every reader (update events,
    publishers, a test after ``AdvanceTo``) gets the same value, and a replayed log the same
    numbers. The acceleration is thus one tick (4 ms) old; zero until two ticks were seen."""

    def __init__(self, config: ObserverConfig | None = None):
        super().__init__()
        self.config = config or ObserverConfig()
        self._q = self.DeclareVectorInputPort("q", d.NUM_JOINTS)
        self._v = self.DeclareVectorInputPort("v", d.NUM_JOINTS)
        self._tau = self.DeclareVectorInputPort("tau", d.NUM_JOINTS)
        self._X = self.DeclareAbstractInputPort("X_MB", AbstractValue.Make(RigidTransform()))
        inputs = {p.ticket() for p in (self._q, self._v, self._tau, self._X)}
        self._dyn = None
        if self.config.dynamics:
            if not self.config.rate_hz > 0:
                raise ValueError(f"ObserverConfig.rate_hz must be positive, got {self.config.rate_hz}")
            self._dyn = LegDynamics()
            # [v (18), vdot (18), t, v valid]
            self._xd = self.DeclareDiscreteState(2 * d.NUM_JOINTS + 2)
            # unrestricted, like the contact estimator and the EFSM: it reads v in the same
            # context as they do (a discrete update would see a discrete plant's next state)
            self.DeclarePeriodicUnrestrictedUpdateEvent(1.0 / self.config.rate_hz, 0.0, self._Remember)
            inputs.add(self.xd_ticket())
        self._cache = self.DeclareCacheEntry(
            "observation",
            ValueProducer(allocate=lambda: AbstractValue.Make(np.zeros((4, d.NUM_LEGS, 3))),
                          calc=self._CalcObservation),
            prerequisites_of_calc=inputs)
        cache_ticket = {self._cache.ticket()}
        for k, name in enumerate(("p_BF", "p_MF", "v_BF", "F_B")):
            self.DeclareVectorOutputPort(
                name, d.NUM_JOINTS, lambda ctx, out, k=k: out.SetFromVector(
                    self._cache.Eval(ctx)[k].ravel()), prerequisites_of_calc=cache_ticket)

    def _Remember(self, context, state):
        # (writable copies: a read-only array would make numba compile the kernel again, in the loop)
        state.get_mutable_discrete_state().set_value(remember_velocity(
            np.array(context.get_discrete_state_vector().get_value()), d.joint_vector(self._v.Eval(context)),
            context.get_time()))

    def _CalcObservation(self, context, value):
        # One compiled pass with observe's numbers (tests/test_observer.py): the numpy form and
        # Drake's inverse dynamics through pybind cost ~0.15 ms a tick inside the running loop.
        X_MB = self._X.Eval(context)
        if self._dyn is None:
            vdot = chain = None
        else:
            vdot = context.get_discrete_state_vector().get_value()[d.NUM_JOINTS:2 * d.NUM_JOINTS]
            chain = self._dyn.params
        value.set_value(d.observe_all(self._q.Eval(context), self._v.Eval(context), self._tau.Eval(context),
                                      X_MB.rotation().matrix(), X_MB.translation(), GRAVITY_M, SINGULAR_DET,
                                      vdot, chain))


def warm_up_kernels() -> float:
    """Load the observer's compiled passes (the kinematics and statics with the legs' inverse
    dynamics, the velocity memory) before a real-time clock starts; returns the seconds it took
    (the first call of each reads it from numba's cache, ~0.1-0.3 s: longer than a command's
    lifetime inside a 250 Hz loop)."""
    import time
    t0 = time.perf_counter()
    q, z = d.nominal_joint_positions(), np.zeros(d.NUM_JOINTS)
    d.observe_all(q, z, z, np.eye(3), np.zeros(3), GRAVITY_M, SINGULAR_DET)  # (one signature, with or without dynamics)
    remember_velocity(np.zeros(2 * d.NUM_JOINTS + 2), z, 0.0)
    return time.perf_counter() - t0
