"""Localisation: the body pose X_MB in the map frame M (thesis 5.1, eq. 1).

Stage: perception, first block. The thesis tracks the robot with a RealSense T265 camera P,
whose pose is reported in its own odometry frame O. Two static transforms close the chain: the
odometry frame's pose in the map, X_MO, and the body's pose in the camera frame, X_PB (the camera
is bolted to the chassis). Eq. 1 in Drake's monogram notation is

    X_MB = X_MO * X_OP * X_PB.

This module holds

* the pure core: pose helpers, the chain, the camera noise model, one leg-odometry step and a
  drift report for logged poses;
* :class:`Localisation`, the thin system of eq. 1 (input ``X_OP``, output ``X_MB``);
* :class:`TrackingCameraSim`, simulation only: it turns the plant's ground truth ``X_WB`` into
  the camera's ``X_OP``. In simulation the world W is the map M, so it inverts the chain,
  ``X_OP = X_MO^-1 * X_WB_noisy * X_PB^-1``, with the same configured X_MO and X_PB; with zero
  noise and drift, :class:`Localisation` then reproduces the truth exactly. Noise is white
  (per sample) plus a random walk (drift), both applied to the true body pose in W (position
  added, roll/pitch/yaw composed on the left, i.e. about world axes);
* :class:`LegOdometry`, the vision-denied alternative: it dead-reckons X_MB from the stance
  feet's kinematics and a gravity-aligned orientation (yaw relative to its first value).

Randomness: each camera sample k draws from ``numpy.random.default_rng([seed, tag, k])``, so a
run is reproducible bit for bit and a sample does not depend on how often the context was
cloned or re-simulated.
"""

import dataclasses

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.systems.framework import LeafSystem

from tercap_drake.config import MAX_RATE_HZ, MAX_SEED, field
from tercap_drake.robot.daisy import NUM_LEGS, foot_positions

_CAMERA_STREAM = 0x7CA3  # separates the camera's random stream from other seeded sims


# --------------------------------------------------------------------------- configuration

@dataclasses.dataclass
class PoseConfig:
    """A rigid transform as position [m] and roll, pitch, yaw [rad] (Drake's RollPitchYaw)."""
    xyz: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0, 0.0])
    rpy: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0, 0.0])

    def to_rigid_transform(self) -> RigidTransform:
        return RigidTransform(RollPitchYaw(*map(float, self.rpy)), np.asarray(self.xyz, float))


@dataclasses.dataclass
class LocalisationConfig:
    """Static transforms of eq. 1: the odometry frame in the map (X_MO) and the body in the
    camera frame (X_PB). Identity by default (camera frame aligned with and centred on B)."""
    X_MO: PoseConfig = dataclasses.field(default_factory=PoseConfig)
    X_PB: PoseConfig = dataclasses.field(default_factory=PoseConfig)


@dataclasses.dataclass
class LcmPoseConfig:
    """An external pose for eq. 1 over LCM (``perception.localisation: lcm``): a tracker (motion
    capture, a VIO camera) publishes the camera's pose in its odometry frame, X_OP, on ``channel``
    as a ``drake.lcmt_viewer_draw`` message holding one link (``link``: position x y z [m] and
    quaternion w x y z). ``url``: the LCM network (``udpm://239.255.76.67:7667?ttl=0`` is LCM's
    default multicast; ``memq://`` stays in this process, for tests and software in the loop).
    A pose older than ``max_age_s`` (wall clock) is stale: X_MB holds the last pose and the run's
    ``pose_stale_s`` metric counts the time."""
    url: str = "udpm://239.255.76.67:7667?ttl=0"
    channel: str = "TERCAP_POSE"
    link: str = "camera"
    max_age_s: float = field(0.1, rule="positive")


def pose_message(X_OP: RigidTransform, utime_us: int, link: str = "camera"):
    """The lcmt_viewer_draw a tracker publishes for X_OP (what :class:`LcmPoseDecoder` reads)."""
    from drake import lcmt_viewer_draw
    msg = lcmt_viewer_draw()
    msg.timestamp = int(utime_us)
    msg.num_links = 1
    msg.link_name = [link]
    msg.robot_num = [0]
    msg.position = [list(map(float, X_OP.translation()))]
    msg.quaternion = [list(map(float, X_OP.rotation().ToQuaternion().wxyz()))]
    return msg


def pose_from_message(msg, link: str = "camera") -> RigidTransform | None:
    """X_OP from a lcmt_viewer_draw (None if it does not carry ``link`` or is not finite)."""
    if link not in msg.link_name:
        return None
    i = list(msg.link_name).index(link)
    p, q = np.asarray(msg.position[i], float), np.asarray(msg.quaternion[i], float)
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(q)) and np.linalg.norm(q) > 0.5):
        return None
    return RigidTransform(Quaternion(q / np.linalg.norm(q)), p)


@dataclasses.dataclass
class TrackingCameraConfig:
    """Simulated T265. Noise defaults to zero (an ideal camera); std values are per sample,
    drift values are random-walk intensities (m/sqrt(s), rad/sqrt(s)); rpy order roll, pitch, yaw."""
    rate_hz: float = field(200.0, rule="positive", max=MAX_RATE_HZ)
    position_std: float = field(0.0, rule="non-negative")
    rpy_std: list[float] = field(factory=lambda: [0.0, 0.0, 0.0], rule="non-negative")
    position_drift: float = field(0.0, rule="non-negative")
    rpy_drift: list[float] = field(factory=lambda: [0.0, 0.0, 0.0], rule="non-negative")
    seed: int = field(0, max=MAX_SEED)


@dataclasses.dataclass
class LegOdometryConfig:
    """Vision-denied dead reckoning: update rate and the body's initial pose in M (position and
    yaw; roll and pitch come from the gravity-aligned orientation input)."""
    rate_hz: float = field(250.0, rule="positive", max=MAX_RATE_HZ)
    initial_xyz: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0, 0.0])
    initial_yaw: float = 0.0


# --------------------------------------------------------------------------- pure core

def compose_map_pose(X_MO: RigidTransform, X_OP: RigidTransform, X_PB: RigidTransform) -> RigidTransform:
    """Eq. 1: X_MB = X_MO X_OP X_PB."""
    return X_MO @ X_OP @ X_PB


def camera_pose_from_body(X_MO: RigidTransform, X_MB: RigidTransform, X_PB: RigidTransform) -> RigidTransform:
    """Eq. 1 solved for the camera: X_OP = X_MO^-1 X_MB X_PB^-1."""
    return X_MO.inverse() @ X_MB @ X_PB.inverse()


def perturb_pose(X: RigidTransform, dp, drpy) -> RigidTransform:
    """Add ``dp`` to the position and rotate by RollPitchYaw(drpy) about the outer frame's axes."""
    R = RollPitchYaw(*map(float, drpy)).ToRotationMatrix() @ X.rotation()
    return RigidTransform(R, X.translation() + np.asarray(dp, float))


def camera_noise(config: TrackingCameraConfig, k: int, drift: np.ndarray):
    """Sample k of the camera error: returns (new drift (6), total error (6) = drift + white).

    The drift random walk advances from sample k-1 to k (not at k = 0, the first sample)."""
    drift = np.array(drift, float)
    rng = np.random.default_rng([int(config.seed), _CAMERA_STREAM, int(k)])
    n = rng.standard_normal(12)
    if k > 0:
        rate = np.concatenate([[config.position_drift] * 3, config.rpy_drift])
        drift = drift + rate * np.sqrt(1.0 / config.rate_hz) * n[6:]
    white = np.concatenate([[config.position_std] * 3, config.rpy_std]) * n[:6]
    return drift, drift + white


def quaternion_to_rotation(wxyz) -> np.ndarray:
    """3x3 rotation of a (not necessarily unit) quaternion w, x, y, z."""
    w, x, y, z = np.asarray(wxyz, float) / np.linalg.norm(wxyz)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def yaw_of(R: np.ndarray) -> float:
    """Heading of a rotation matrix (the yaw of its z-y-x Euler decomposition)."""
    return float(np.arctan2(R[1, 0], R[0, 0]))


def rot_z(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def leg_odometry_step(p_MB: np.ndarray, R_MB_prev: np.ndarray, R_MB: np.ndarray,
                      p_BF_prev: np.ndarray, p_BF: np.ndarray, stance) -> np.ndarray:
    """New body position in M from feet that do not slip.

    A stance foot is fixed in M: ``p_MB + R_MB p_BF`` is the same before and after, so the body
    moves by minus the change of ``R_MB p_BF``; the mean over the stance feet is used. With no
    stance foot the position is held. ``p_BF`` arrays are 6x3; ``stance`` six booleans."""
    stance = np.asarray(stance, bool)
    if not stance.any():
        return np.array(p_MB, float)
    prev = np.asarray(p_BF_prev, float).reshape(NUM_LEGS, 3)[stance] @ R_MB_prev.T
    now = np.asarray(p_BF, float).reshape(NUM_LEGS, 3)[stance] @ R_MB.T
    return np.asarray(p_MB, float) - np.mean(now - prev, axis=0)


@dataclasses.dataclass(frozen=True)
class DriftReport:
    """Odometry error against the truth over a log: position distances [m], heading errors
    [rad] (nan without yaw), the truth's travelled path length [m] and the final error as a
    percentage of it (nan for a standing robot)."""
    final: float
    max: float
    mean: float
    path_length: float
    final_percent: float
    yaw_final: float
    yaw_max: float


def _as_xyz_yaw(poses) -> np.ndarray:
    if len(poses) and isinstance(poses[0], RigidTransform):
        return np.array([[*X.translation(), yaw_of(X.rotation().matrix())] for X in poses])
    a = np.asarray(poses, float)
    if a.ndim != 2 or a.shape[1] not in (3, 4):
        raise ValueError(f"poses: expected RigidTransforms or an (N, 3|4) array, got shape {a.shape}")
    return a if a.shape[1] == 4 else np.hstack([a, np.full((len(a), 1), np.nan)])


def odometry_drift(estimate, truth) -> DriftReport:
    """Drift of logged poses (RigidTransforms, or arrays of x, y, z[, yaw]) against the truth,
    sample by sample (both logs at the same times)."""
    e, t = _as_xyz_yaw(estimate), _as_xyz_yaw(truth)
    if len(e) != len(t) or len(e) == 0:
        raise ValueError(f"odometry_drift: need two non-empty logs of equal length, got {len(e)} and {len(t)}")
    d = np.linalg.norm(e[:, :3] - t[:, :3], axis=1)
    dyaw = np.abs((e[:, 3] - t[:, 3] + np.pi) % (2 * np.pi) - np.pi)
    path = float(np.sum(np.linalg.norm(np.diff(t[:, :3], axis=0), axis=1)))
    return DriftReport(final=float(d[-1]), max=float(d.max()), mean=float(d.mean()), path_length=path,
                       final_percent=100.0 * float(d[-1]) / path if path > 0 else float("nan"),
                       yaw_final=float(dyaw[-1]), yaw_max=float(np.max(dyaw)))


# --------------------------------------------------------------------------- systems

def _transform_output(system: LeafSystem, name: str, calc, prerequisites) -> None:
    system.DeclareAbstractOutputPort(name, lambda: AbstractValue.Make(RigidTransform()), calc,
                                     prerequisites_of_calc=prerequisites)


def _transform_from_state(x: np.ndarray) -> RigidTransform:
    """RigidTransform from a state slice [x, y, z, qw, qx, qy, qz]."""
    q = np.asarray(x[3:7], float)
    return RigidTransform(Quaternion(q / np.linalg.norm(q)), np.asarray(x[:3], float))


class Localisation(LeafSystem):
    """Eq. 1 as a system: input ``X_OP`` (RigidTransform), output ``X_MB`` (RigidTransform)."""

    def __init__(self, config: LocalisationConfig = LocalisationConfig()):
        super().__init__()
        self.X_MO = config.X_MO.to_rigid_transform()
        self.X_PB = config.X_PB.to_rigid_transform()
        u = self.DeclareAbstractInputPort("X_OP", AbstractValue.Make(RigidTransform()))
        _transform_output(self, "X_MB", self.CalcX_MB, {u.ticket()})

    def CalcX_MB(self, context, output):
        X_OP = self.get_input_port(0).Eval(context)
        output.set_value(compose_map_pose(self.X_MO, X_OP, self.X_PB))


class LcmPoseDecoder(LeafSystem):
    """The tracker's message (abstract ``lcmt_viewer_draw``, from Drake's LcmSubscriberSystem) ->
    ``X_OP`` (RigidTransform): the last good pose is held; before the first one, identity."""

    def __init__(self, config: LcmPoseConfig = LcmPoseConfig()):
        super().__init__()
        from drake import lcmt_viewer_draw
        self.config = config
        self._msg = self.DeclareAbstractInputPort("lcmt_viewer_draw", AbstractValue.Make(lcmt_viewer_draw()))
        self._X = self.DeclareAbstractState(AbstractValue.Make(RigidTransform()))
        self._last = self.DeclareDiscreteState(2)  # [message timestamp, poses received]
        self.DeclarePeriodicUnrestrictedUpdateEvent(1.0 / 250.0, 0.0, self._update)
        _transform_output(self, "X_OP", self.CalcX_OP, {self.abstract_state_ticket(self._X)})

    def _update(self, context, state):
        msg = self._msg.Eval(context)
        last = context.get_discrete_state(self._last).value()
        if msg.timestamp == last[0] and last[1] > 0:
            return
        X = pose_from_message(msg, self.config.link)
        if X is None:
            return
        state.get_mutable_abstract_state(self._X).set_value(X)
        state.get_mutable_discrete_state(self._last).set_value([msg.timestamp, last[1] + 1])

    def poses_received(self, context) -> int:
        return int(context.get_discrete_state(self._last).value()[1])

    def CalcX_OP(self, context, output):
        output.set_value(context.get_abstract_state(self._X).get_value())


class TrackingCameraSim(LeafSystem):
    """Simulated tracking camera: input ``X_WB`` (truth), output ``X_OP`` (sample and hold at
    ``config.rate_hz``). State: discrete [k, drift (6)] and the held X_OP (abstract, so reading
    it costs no conversion)."""

    def __init__(self, config: TrackingCameraConfig = TrackingCameraConfig(),
                 localisation: LocalisationConfig = LocalisationConfig()):
        super().__init__()
        if config.rate_hz <= 0:
            raise ValueError(f"TrackingCameraConfig.rate_hz must be positive, got {config.rate_hz}")
        self.config = config
        self.X_MO = localisation.X_MO.to_rigid_transform()
        self.X_PB = localisation.X_PB.to_rigid_transform()
        self._noisy = bool(config.position_std or config.position_drift or any(config.rpy_std)
                           or any(config.rpy_drift))
        self.DeclareAbstractInputPort("X_WB", AbstractValue.Make(RigidTransform()))
        self._xd = self.DeclareDiscreteState(np.zeros(7))
        self._X_OP = self.DeclareAbstractState(AbstractValue.Make(
            camera_pose_from_body(self.X_MO, RigidTransform(), self.X_PB)))
        self.DeclareInitializationUnrestrictedUpdateEvent(self._sample)
        self.DeclarePeriodicUnrestrictedUpdateEvent(1.0 / config.rate_hz, 0.0, self._sample)
        _transform_output(self, "X_OP", self.CalcX_OP, {self.abstract_state_ticket(self._X_OP)})

    def _sample(self, context, state):
        x = context.get_discrete_state(self._xd).value()
        k = int(round(x[0]))
        X_WB = self.get_input_port(0).Eval(context)
        if self._noisy:
            drift, err = camera_noise(self.config, k, x[1:7])
            X_WB = perturb_pose(X_WB, err[:3], err[3:])
        else:  # an ideal camera (the default): the truth, through the frame chain
            drift = x[1:7]
        state.get_mutable_discrete_state(self._xd).set_value(np.concatenate([[k + 1], drift]))
        state.get_mutable_abstract_state(self._X_OP).set_value(camera_pose_from_body(self.X_MO, X_WB, self.X_PB))

    def CalcX_OP(self, context, output):
        output.set_value(context.get_abstract_state(self._X_OP).get_value())


# LegOdometry state layout (one discrete group).
_P, _Q, _FEET, _CONTACT, _YAW0, _INIT = slice(0, 3), slice(3, 7), slice(7, 25), slice(25, 31), 31, 32


class LegOdometry(LeafSystem):
    """Dead-reckoned X_MB from the stance feet (vision-denied localisation).

    Inputs ``q`` (18), ``body_orientation`` (4, w x y z of B in a gravity-aligned frame),
    ``contact`` (6, 0/1); output ``X_MB`` (RigidTransform, from state). A foot counts as stance
    when it is in contact at both the previous and the current sample. The first update (at
    initialisation) latches the yaw offset so that the initial heading is ``initial_yaw``.

    Caveat for stiffness mapping: the no-slip assumption also means no *sinking*. While one
    tripod carries the robot its feet are held fixed in M by construction, so p_MF computed from
    this X_MB shows (almost) no displacement into soft ground: use it for x, y and heading, and
    the camera chain (or the simulator's truth) for the heights the stiffness extractor needs."""

    def __init__(self, config: LegOdometryConfig = LegOdometryConfig()):
        super().__init__()
        self.config = config
        self.DeclareVectorInputPort("q", 18)
        self.DeclareVectorInputPort("body_orientation", 4)
        self.DeclareVectorInputPort("contact", NUM_LEGS)
        x0 = np.zeros(33)
        x0[_P] = config.initial_xyz
        x0[_Q] = RotationMatrix.MakeZRotation(config.initial_yaw).ToQuaternion().wxyz()
        self._xd = self.DeclareDiscreteState(x0)
        self.DeclareInitializationDiscreteUpdateEvent(self._update)
        self.DeclarePeriodicDiscreteUpdateEvent(1.0 / config.rate_hz, 0.0, self._update)
        _transform_output(self, "X_MB", self.CalcX_MB, {self.discrete_state_ticket(self._xd)})

    def _update(self, context, discrete_state):
        x = np.array(context.get_discrete_state(self._xd).value())
        q = self.get_input_port(0).Eval(context)
        R_GB = quaternion_to_rotation(self.get_input_port(1).Eval(context))
        contact = np.asarray(self.get_input_port(2).Eval(context)) > 0.5
        p_BF = foot_positions(q).ravel()
        if x[_INIT] < 0.5:
            x[_YAW0] = self.config.initial_yaw - yaw_of(R_GB)
            x[_INIT] = 1.0
            R_MB_prev = rot_z(x[_YAW0]) @ R_GB
            stance = np.zeros(NUM_LEGS, bool)
        else:
            R_MB_prev = quaternion_to_rotation(x[_Q])
            stance = contact & (x[_CONTACT] > 0.5)
        R_MB = rot_z(x[_YAW0]) @ R_GB
        x[_P] = leg_odometry_step(x[_P], R_MB_prev, R_MB, x[_FEET], p_BF, stance)
        x[_Q] = RotationMatrix(R_MB).ToQuaternion().wxyz()
        x[_FEET] = p_BF
        x[_CONTACT] = contact
        discrete_state.set_value(self._xd, x)

    def CalcX_MB(self, context, output):
        x = context.get_discrete_state(self._xd).value()
        output.set_value(_transform_from_state(x[:7]))
