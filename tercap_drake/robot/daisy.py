"""Daisy kinematics core (numpy only), shared by the simulated and the real robot.

Stage: robot description. Nothing here knows about Drake or hebi-py; the Drake model
(`models/daisy/daisy.sdf`, written by `tercap_drake.robot.daisy_model`) and the observer, the gait
controller and the hardware system all take their geometry from this module.

Geometry follows HEBI's public Daisy description (six 3-DoF legs, J1 yaw X8-9, J2 shoulder
X8-16, J3 elbow X8-9, two 0.325 m links; thesis section 4, Fig. 4):

* Body frame B: origin on the plane of the leg mounts, x forward, y left, z up.
* Leg i is mounted at yaw ``MOUNT_ANGLES[i]`` and radius ``MOUNT_RADII[i]``. Legs at positive
  angles (0, 2, 4) are the left-handed build, the others the mirrored right-handed build.
* In the leg frame (after J1's yaw) the shoulder axis J2 is 0.1001 m above the mount, the elbow
  J3 is one link further out, and the foot a second link beyond; the actuators' widths put the
  foot a constant 0.0625 m sideways of the leg plane.
* Joint signs are HEBI's: on a left leg +q2 lowers the thigh and +q3 raises the shank; a right
  leg is the mirror image, so its signs flip.

Joint vectors are 18 long, leg-major: ``[L1_J1, L1_J2, L1_J3, L2_J1, ...]``, which is both the
order of HEBI's module names and the actuator order of the Drake model.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from tercap_drake.robot import daisy_kernels as _k

NUM_LEGS = 6
JOINTS_PER_LEG = 3
NUM_JOINTS = NUM_LEGS * JOINTS_PER_LEG

# HEBI Daisy: mount yaw [rad], mount radius [m], handedness (+1 left build, -1 right build).
MOUNT_ANGLES = np.deg2rad([30.0, -30.0, 90.0, -90.0, 150.0, -150.0])
MOUNT_RADII = np.array([0.2375, 0.2375, 0.1875, 0.1875, 0.2375, 0.2375])
SIDES = np.array([1.0, -1.0, 1.0, -1.0, 1.0, -1.0])
TRIPODS = ((0, 3, 4), (1, 2, 5))

# Leg chain (leg frame, after J1's yaw; values from left.hrdf / right.hrdf through hebi-py).
J1_OUTPUT_HEIGHT = 0.0451  # X8 actuator output face above its input face
SHOULDER_HEIGHT = 0.1001   # J2 axis above the mount plane
LINK_LENGTHS = (0.325, 0.325)
FOOT_LATERAL = 0.0625      # |y| of the foot in the leg frame; sign is -side
FOOT_RADIUS = 0.025        # sphere foot, 0.05 m diameter

JOINT_SUFFIXES = ("J1_base", "J2_shoulder", "J3_elbow")
ACTUATOR_TYPES = ("X8-9", "X8-16", "X8-9")
EFFORT_LIMITS = np.tile([23.0, 44.0, 23.0], NUM_LEGS)        # N·m, X8-9 / X8-16 peak
VELOCITY_LIMITS = np.tile([4.08, 2.09, 4.08], NUM_LEGS)      # rad/s

# Masses from the HRDFs (kg): per leg J1 housing 0.48 (rides on the chassis), bracket 0.215 +
# J2 housing 0.5 (move with J1), link 0.329 + J3 housing 0.48 (move with J2), link 0.329 +
# foot 0.06 (move with J3). The chassis in the HRDF is 5.0 kg; the thesis weighs the robot at
# 21 kg (section 5.3.3), so the chassis carries the difference.
ROBOT_MASS = 21.0
LEG_BODY_MASSES = (0.715, 0.809, 0.389)   # coxa (after J1), femur (after J2), tibia (after J3)
CHASSIS_MASS = ROBOT_MASS - NUM_LEGS * sum(LEG_BODY_MASSES)
GRAVITY = 9.81

# Joint position limits [rad] for the model and the firmware (soft, well inside the travel
# HEBI's X-series allow; chosen to keep the legs out of the chassis and of each other).
POSITION_LIMITS_LOWER = np.tile([-1.0, -1.7, -2.8], NUM_LEGS)
POSITION_LIMITS_UPPER = np.tile([1.0, 1.7, 2.8], NUM_LEGS)

# HEBI's Daisy demo stance: feet on a 0.55 m circle, chassis 0.21 m above the ground.
NOMINAL_STANCE_RADIUS = 0.55
NOMINAL_BODY_HEIGHT = 0.21


def joint_names(prefix: str = "") -> list[str]:
    """HEBI module names in model order: L1_J1_base, L1_J2_shoulder, ..., L6_J3_elbow."""
    return [f"{prefix}L{leg + 1}_{s}" for leg in range(NUM_LEGS) for s in JOINT_SUFFIXES]


def leg_slice(leg: int) -> slice:
    return slice(JOINTS_PER_LEG * leg, JOINTS_PER_LEG * leg + JOINTS_PER_LEG)


def _rot_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def mount_position(leg: int) -> np.ndarray:
    """p_BJ1: the J1 axis on the mount plane, in B."""
    a = MOUNT_ANGLES[leg]
    return MOUNT_RADII[leg] * np.array([np.cos(a), np.sin(a), 0.0])


class UnreachableTargetError(ValueError):
    """A foot target the leg cannot reach; the message names the leg, target and reason."""

    def __init__(self, leg: int, p_BF: np.ndarray, reason: str):
        self.leg, self.p_BF, self.reason = leg, np.asarray(p_BF, float), reason
        super().__init__(
            f"leg {leg}: foot target p_BF={np.round(self.p_BF, 4).tolist()} m is unreachable: {reason}"
        )


# --------------------------------------------------------------------------- forward kinematics

def _planar(q2: float, q3: float, side: float):
    """Thigh and shank angles below the horizontal, measured in the leg plane."""
    th2 = side * q2
    th23 = side * (q2 - q3)
    return th2, th23


def leg_fk_in_leg_frame(q_leg: np.ndarray, side: float) -> np.ndarray:
    """Foot position in the yawed leg frame (after J1) — for the planar geometry."""
    l1, l2 = LINK_LENGTHS
    th2, th23 = _planar(q_leg[1], q_leg[2], side)
    return np.array([
        l1 * np.cos(th2) + l2 * np.cos(th23),
        -side * FOOT_LATERAL,
        SHOULDER_HEIGHT - l1 * np.sin(th2) - l2 * np.sin(th23),
    ])


def leg_fk(leg: int, q_leg: np.ndarray) -> np.ndarray:
    """p_BF: foot (sphere centre) of one leg in the body frame."""
    p_L = leg_fk_in_leg_frame(q_leg, SIDES[leg])
    return mount_position(leg) + _rot_z(MOUNT_ANGLES[leg] + q_leg[0]) @ p_L


def _axis_rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def tibia_rotation(leg: int, q_leg: np.ndarray) -> np.ndarray:
    """R_BT: orientation of the tibia body in B (the model's tibia frame is aligned with B at
    q = 0; J1 turns about z, J2 and J3 about the leg's side axis, models/daisy/daisy.sdf)."""
    y_axis = _rot_z(MOUNT_ANGLES[leg])[:, 1]
    side = SIDES[leg]
    return (_axis_rotation([0.0, 0.0, 1.0], q_leg[0]) @ _axis_rotation(side * y_axis, q_leg[1])
            @ _axis_rotation(-side * y_axis, q_leg[2]))


def leg_jacobian(leg: int, q_leg: np.ndarray) -> np.ndarray:
    """J = d p_BF / d q_leg (3x3), analytic."""
    side = SIDES[leg]
    l1, l2 = LINK_LENGTHS
    th2, th23 = _planar(q_leg[1], q_leg[2], side)
    x = l1 * np.cos(th2) + l2 * np.cos(th23)
    y = -side * FOOT_LATERAL
    # Derivatives of the leg-frame foot (x, y, z) w.r.t. q2 and q3.
    dx_dq2 = side * (-l1 * np.sin(th2) - l2 * np.sin(th23))
    dz_dq2 = side * (-l1 * np.cos(th2) - l2 * np.cos(th23))
    dx_dq3 = side * l2 * np.sin(th23)
    dz_dq3 = side * l2 * np.cos(th23)
    psi = MOUNT_ANGLES[leg] + q_leg[0]
    R = _rot_z(psi)
    J = np.zeros((3, 3))
    # J1 yaws the whole leg-frame vector.
    J[:, 0] = np.array([-np.sin(psi) * x - np.cos(psi) * y, np.cos(psi) * x - np.sin(psi) * y, 0.0])
    J[:, 1] = R @ np.array([dx_dq2, 0.0, dz_dq2])
    J[:, 2] = R @ np.array([dx_dq3, 0.0, dz_dq3])
    return J


def foot_positions(q: np.ndarray) -> np.ndarray:
    """p_BF for all six feet (6x3) from the 18 joint positions."""
    q = np.asarray(q, float)
    return np.array([leg_fk(i, q[leg_slice(i)]) for i in range(NUM_LEGS)])


def foot_jacobians(q: np.ndarray) -> np.ndarray:
    """Per-leg 3x3 foot Jacobians (6x3x3)."""
    q = np.asarray(q, float)
    return np.array([leg_jacobian(i, q[leg_slice(i)]) for i in range(NUM_LEGS)])


# --------------------------------------------------------------------------- inverse kinematics

def leg_ik(leg: int, p_BF: np.ndarray, *, clamp: bool = False,
           check_limits: bool = True) -> np.ndarray:
    """Joint angles that put leg ``leg``'s foot at ``p_BF`` (knee-up branch).

    With ``clamp=False`` an unreachable target raises :class:`UnreachableTargetError`. With
    ``clamp=True`` the target is pulled back onto the reachable workspace (and joints onto their
    limits) and the closest solution is returned: the gait uses this so a too-long step is
    shortened instead of crashing the controller.
    """
    p_BF = np.asarray(p_BF, float)
    if not np.all(np.isfinite(p_BF)):
        raise UnreachableTargetError(leg, p_BF, "target is not finite")
    side = SIDES[leg]
    l1, l2 = LINK_LENGTHS
    p = _rot_z(-MOUNT_ANGLES[leg]) @ (p_BF - mount_position(leg))
    d = -side * FOOT_LATERAL
    r2 = p[0] ** 2 + p[1] ** 2
    rho_min = 0.05  # keep the foot out of the J1 axis singularity
    if r2 < d * d + rho_min ** 2:
        if not clamp:
            raise UnreachableTargetError(leg, p_BF, "target is too close to the J1 axis")
        scale = np.sqrt((d * d + rho_min ** 2) / max(r2, 1e-12))
        p[:2] = p[:2] * scale if r2 > 1e-12 else np.array([np.sqrt(d * d + rho_min ** 2), 0.0])
        r2 = p[0] ** 2 + p[1] ** 2
    rho = np.sqrt(r2 - d * d)
    q1 = np.arctan2(p[1], p[0]) - np.arctan2(d, rho)
    h = SHOULDER_HEIGHT - p[2]  # depth of the foot below the shoulder axis
    dist = np.hypot(rho, h)
    reach_max = (l1 + l2) * 0.999
    reach_min = 0.08
    if dist > reach_max or dist < reach_min:
        if not clamp:
            why = (f"{dist:.4f} m from the shoulder, beyond the {l1 + l2:.3f} m reach"
                   if dist > reach_max else f"{dist:.4f} m from the shoulder, inside the leg")
            raise UnreachableTargetError(leg, p_BF, why)
        target = np.clip(dist, reach_min, reach_max)
        rho, h = rho * target / max(dist, 1e-12), h * target / max(dist, 1e-12)
        dist = target
    cos_phi = (dist ** 2 - l1 ** 2 - l2 ** 2) / (2 * l1 * l2)
    phi = np.arccos(np.clip(cos_phi, -1.0, 1.0))  # elbow bend, >0: shank below thigh line
    th2 = np.arctan2(h, rho) - np.arctan2(l2 * np.sin(phi), l1 + l2 * np.cos(phi))
    th23 = th2 + phi
    q2 = side * th2
    q3 = q2 - side * th23
    q1 = (q1 + np.pi) % (2 * np.pi) - np.pi
    q = np.array([q1, q2, q3])
    if check_limits:
        lo = POSITION_LIMITS_LOWER[leg_slice(leg)]
        hi = POSITION_LIMITS_UPPER[leg_slice(leg)]
        if np.any(q < lo) or np.any(q > hi):
            if not clamp:
                bad = [JOINT_SUFFIXES[j] for j in range(3) if not lo[j] <= q[j] <= hi[j]]
                raise UnreachableTargetError(
                    leg, p_BF, f"needs {np.round(q, 3).tolist()} rad, outside the limits of {bad}")
            q = np.clip(q, lo, hi)
    return q


def inverse_kinematics(p_BF: np.ndarray, *, clamp: bool = False) -> np.ndarray:
    """18 joint angles for six foot targets (6x3 in B)."""
    p_BF = np.asarray(p_BF, float).reshape(NUM_LEGS, 3)
    return np.concatenate([leg_ik(i, p_BF[i], clamp=clamp) for i in range(NUM_LEGS)])


def nominal_foot_positions(radius: float = NOMINAL_STANCE_RADIUS,
                           body_height: float = NOMINAL_BODY_HEIGHT) -> np.ndarray:
    """Feet on a circle of ``radius`` along the mount directions, sphere bottoms on z = -height."""
    z = -body_height + FOOT_RADIUS
    return np.array([[radius * np.cos(a), radius * np.sin(a), z] for a in MOUNT_ANGLES])


def nominal_joint_positions(**kwargs) -> np.ndarray:
    return inverse_kinematics(nominal_foot_positions(**kwargs))


# --------------------------------------------------------------------------- mass properties

@dataclasses.dataclass(frozen=True)
class PointMass:
    """One HRDF element: mass [kg] at a centre of mass given in the leg frame at q = 0."""
    mass: float
    p_LCm: tuple[float, float, float]
    body: int  # 0 chassis, 1 coxa (after J1), 2 femur (after J2), 3 tibia (after J3)


# HRDF element centres of mass at q = 0 in the leg frame, per build (hebi-py's 'com' frames of
# left.hrdf / right.hrdf). The right build is not a plain mirror: the twisted link flips which
# side of the link the J2 and J3 housings' centres sit on.
_LEG_MASSES = {
    1.0: [(0.480, (-0.0145, -0.0031, 0.0242), 0),   # J1 X8-9 housing
          (0.215, (0.0, -0.0200, 0.0726), 1),       # X5 heavy bracket
          (0.500, (-0.0145, 0.0017, 0.1032), 1),    # J2 X8-16 housing
          (0.329, (0.1625, 0.0426, 0.1001), 2),     # first X5 link
          (0.480, (0.3105, -0.0016, 0.0970), 2),    # J3 X8-9 housing
          (0.329, (0.4875, -0.0425, 0.1001), 3),    # second X5 link
          (0.060, (0.6500, -0.0625, 0.1001), 3)],   # foot
    -1.0: [(0.480, (-0.0145, -0.0031, 0.0242), 0),
           (0.215, (0.0, 0.0200, 0.0726), 1),
           (0.500, (-0.0145, -0.0017, 0.0970), 1),
           (0.329, (0.1625, -0.0426, 0.1001), 2),
           (0.480, (0.3105, 0.0016, 0.1032), 2),
           (0.329, (0.4875, 0.0425, 0.1001), 3),
           (0.060, (0.6500, 0.0625, 0.1001), 3)],
}


def leg_point_masses(side: float) -> list[PointMass]:
    """HRDF element masses of one leg and their centres at q = 0 (leg frame)."""
    return [PointMass(m, p, b) for m, p, b in _LEG_MASSES[float(side)]]


def _element_position(side: float, pm: PointMass, q_leg: np.ndarray) -> np.ndarray:
    """Element centre in the yawed leg frame for joint angles q_leg."""
    p = np.array(pm.p_LCm, float)
    if pm.body <= 1:
        return p
    l1 = LINK_LENGTHS[0]
    th2, th23 = _planar(q_leg[1], q_leg[2], side)
    # Rotation about +y by angle t sends x -> (cos t, -sin t) in (x, z).
    def rot(v, t, pivot):
        dx, dz = v[0] - pivot[0], v[2] - pivot[1]
        c, s_ = np.cos(t), np.sin(t)
        return np.array([pivot[0] + c * dx + s_ * dz, v[1], pivot[1] - s_ * dx + c * dz])
    if pm.body == 2:
        return rot(p, th2, (0.0, SHOULDER_HEIGHT))
    # Tibia elements: rotate about the elbow by th23 with the elbow carried by the thigh.
    elbow = np.array([l1 * np.cos(th2), SHOULDER_HEIGHT - l1 * np.sin(th2)])
    rel = np.array([p[0] - l1, p[1], p[2] - SHOULDER_HEIGHT])
    c, s_ = np.cos(th23), np.sin(th23)
    return np.array([elbow[0] + c * rel[0] + s_ * rel[2], p[1], elbow[1] - s_ * rel[0] + c * rel[2]])


def leg_gravity_torques(leg: int, q_leg: np.ndarray, g_B: np.ndarray) -> np.ndarray:
    """Generalized gravity force on the leg's joints, tau_g = sum_k J_k^T m_k g_B (3,).

    ``g_B`` is the gravity acceleration expressed in B (for a level body (0, 0, -9.81)). The
    joint torques needed to hold the leg against gravity are ``-tau_g``. Each revolute column of
    an element's Jacobian is ``a x (p - c)`` for the joint axis ``a`` through ``c``, so the
    torque is ``(a x (p - c)) . m g``.
    """
    side = SIDES[leg]
    q_leg = np.asarray(q_leg, float)
    g_B = np.asarray(g_B, float)
    psi = MOUNT_ANGLES[leg] + q_leg[0]
    R = _rot_z(psi)
    m0 = mount_position(leg)
    th2, _ = _planar(q_leg[1], q_leg[2], side)
    y_axis = R[:, 1]
    axes = (np.array([0.0, 0.0, 1.0]), side * y_axis, -side * y_axis)
    l1 = LINK_LENGTHS[0]
    pivots = (m0, m0 + R @ np.array([0.0, 0.0, SHOULDER_HEIGHT]),
              m0 + R @ np.array([l1 * np.cos(th2), 0.0, SHOULDER_HEIGHT - l1 * np.sin(th2)]))
    tau = np.zeros(3)
    for pm in leg_point_masses(side):
        if pm.body == 0:
            continue
        p = m0 + R @ _element_position(side, pm, q_leg)
        f = pm.mass * g_B
        for j in range(pm.body):  # an element on body b moves with joints 1..b
            tau[j] += np.dot(np.cross(axes[j], p - pivots[j]), f)
    return tau


def gravity_torques(q: np.ndarray, g_B: np.ndarray) -> np.ndarray:
    q = np.asarray(q, float)
    return np.concatenate([leg_gravity_torques(i, q[leg_slice(i)], g_B) for i in range(NUM_LEGS)])


# --------------------------------------------------------------------------- all legs at once
# The same geometry as the per-leg functions above, on all six legs at once: the gait controller
# and the observer call these at 240-250 Hz, so they run compiled (tercap_drake.robot.daisy_kernels).

def joint_vector(q) -> np.ndarray:
    """18 joint values as a fresh, writable float array for the compiled kernels; a ValueError
    for another size (the kernels check no bounds). Always a copy: numba compiles a kernel
    again for a read-only array (a slice of Drake's state, say), and that first call would hold
    a real-time loop for seconds."""
    a = np.array(q, float)
    if a.size != NUM_JOINTS:
        raise ValueError(f"expected {NUM_JOINTS} joint values, got an array of shape {a.shape}")
    return a.reshape(NUM_JOINTS)


def foot_jacobians_all(q: np.ndarray) -> np.ndarray:
    """Per-leg 3x3 foot Jacobians (6x3x3); equals ``foot_jacobians``."""
    return _k.foot_jacobians(joint_vector(q), MOUNT_ANGLES, SIDES, *LINK_LENGTHS, FOOT_LATERAL)


def inverse_kinematics_clamped(p_BF: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Clamped IK for all legs: (18 joint angles, per-leg bool 'was clamped').

    Same branch and clamping rules as ``leg_ik(..., clamp=True)``; the flags say which legs'
    targets had to be pulled back onto the workspace or the joint limits.
    """
    p = np.ascontiguousarray(np.asarray(p_BF, float).reshape(NUM_LEGS, 3))
    return _k.inverse_kinematics_clamped(p, MOUNT_ANGLES, MOUNT_RADII, SIDES, *LINK_LENGTHS, FOOT_LATERAL,
                                         SHOULDER_HEIGHT, POSITION_LIMITS_LOWER, POSITION_LIMITS_UPPER)


def joint_targets_all(p_BF: np.ndarray, dp_BF: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Joint targets for foot targets (6x3 positions in B and their rates) in one compiled call:
    the clamped IK's q (18) and v solving J(q) v = dp per leg, clipped to the speed limits
    (zero if a leg is singular)."""
    p = np.array(p_BF, float).reshape(NUM_LEGS, 3)
    dp = np.array(dp_BF, float).reshape(NUM_LEGS, 3)
    return _k.joint_targets(p, dp, MOUNT_ANGLES, MOUNT_RADII, SIDES, *LINK_LENGTHS, FOOT_LATERAL, SHOULDER_HEIGHT,
                            POSITION_LIMITS_LOWER, POSITION_LIMITS_UPPER, VELOCITY_LIMITS)


def foot_positions_all(q: np.ndarray) -> np.ndarray:
    """p_BF for all feet (6x3); equals ``foot_positions``."""
    return _k.foot_positions(joint_vector(q), MOUNT_ANGLES, MOUNT_RADII, SIDES, *LINK_LENGTHS, FOOT_LATERAL,
                             SHOULDER_HEIGHT)


def _body_mass_table():
    """Per leg and moving body (coxa, femur, tibia): mass and centre of mass at q = 0 (leg frame)."""
    m = np.zeros((NUM_LEGS, 3))
    c = np.zeros((NUM_LEGS, 3, 3))
    for leg in range(NUM_LEGS):
        for pm in leg_point_masses(SIDES[leg]):
            if pm.body:
                m[leg, pm.body - 1] += pm.mass
                c[leg, pm.body - 1] += pm.mass * np.array(pm.p_LCm)
    return m, c / m[..., None]


_BODY_MASS, _BODY_COM = _body_mass_table()


def gravity_torques_all(q: np.ndarray, g_B: np.ndarray) -> np.ndarray:
    """Generalized gravity force on all 18 joints; equals ``gravity_torques``.

    With S_j the mass-weighted centre of everything joint j carries and M_j its mass, the torque
    about axis a_j through c_j is ``a_j . ((S_j - M_j c_j) x g)``.
    """
    return _k.gravity_torques(joint_vector(q), np.asarray(g_B, float), MOUNT_ANGLES, MOUNT_RADII, SIDES,
                              LINK_LENGTHS[0], SHOULDER_HEIGHT, _BODY_MASS, _BODY_COM)


#: A leg chain for ``observe_all`` without dynamics (the kernel's arguments keep one type).
_NO_CHAIN = (np.tile(np.eye(3), (6, 3, 1, 1)), np.zeros((6, 3, 3)), np.zeros((6, 3, 3)), np.zeros((6, 3)),
             np.zeros((6, 3, 3)), np.zeros((6, 3, 3, 3)), np.zeros(NUM_JOINTS))


def observe_all(q, v, tau, R_MB, p_MB, g_M, singular_det: float, vdot=None, chain=None) -> np.ndarray:
    """The end-effector state observer's kinematics and statics in one compiled call:
    ``[p_BF, p_MF, v_BF, F_B]`` (4x6x3) from joint feedback, the base pose (R_MB, p_MB) and
    gravity in M (see ``tercap_drake.perception.observer.observe``, its readable form). With a
    leg ``chain`` (``perception.observer.LegDynamics.params``) and ``vdot``, the legs' own
    inertial torques are removed from the forces first."""
    dynamics = chain is not None
    # Fresh (writable) copies, as joint_vector's (a RigidTransform's translation is read-only);
    # copying six small arrays costs ~2 us.
    R, p, g = np.array(R_MB, float, order="C"), np.array(p_MB, float), np.array(g_M, float)
    if R.shape != (3, 3) or p.shape != (3,) or g.shape != (3,):
        raise ValueError(f"observe_all: R_MB must be 3x3, p_MB and g_M 3-vectors; got {R.shape}, {p.shape}, {g.shape}")
    return _k.observe(joint_vector(q), joint_vector(v), joint_vector(tau), R, p, g, joint_vector(vdot) if dynamics else joint_vector(v), dynamics,
                      *(chain if dynamics else _NO_CHAIN),
                      MOUNT_ANGLES, MOUNT_RADII, SIDES, *LINK_LENGTHS, FOOT_LATERAL, SHOULDER_HEIGHT,
                      _BODY_MASS, _BODY_COM, float(singular_det))


def warm_up_kernels() -> float:
    """Load the compiled kernels (first call: ~0.25 s, from numba's cache) and return the seconds
    it took. Real-time loops call this before their clock starts: a first call inside the 250 Hz
    loop would hold it longer than a command's lifetime."""
    import time
    t0 = time.perf_counter()
    q = nominal_joint_positions()
    J = foot_jacobians_all(q)
    inverse_kinematics_clamped(foot_positions_all(q))
    rhs = np.ascontiguousarray(gravity_torques_all(q, np.array([0.0, 0.0, -9.81])))
    _k.foot_forces(J, rhs, 1e-9)
    return time.perf_counter() - t0
