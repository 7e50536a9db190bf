"""Tripod gait controller (thesis 7.5, eq. 13-15; Figs 34-35).

Stage: planning -> robot. Moves the base along a path of 2D nodes with the alternating tripod
gait: tripod 0 = legs {0, 3, 4} and tripod 1 = legs {1, 2, 5} swap between swing and stance
every half cycle.

Each half cycle starts by comparing the measured base pose X_MB with the current target node:
the step is ``L = k_px |p_tgt - p_curr|`` toward the target and the turn is
``theta = k_ptheta * limit_angle(theta_tgt - theta_curr)`` (eq. 13, 14), both clamped to what
the legs can reach (the step is shrunk until every foot target has an inverse-kinematics
solution at both ends of the stance). Intermediate nodes are passed without stopping: when a
node is closer than one full step, the target slides along the path to the next segment.

Timing. The thesis gives T = 1.5 s, dt = 1/240 s and n = 120 points per swing, while its own
eq. 15 n = T / (2 dt) gives 180, and its Check 2 (5.4.2) calls 1.5 s the period of *half* a gait
cycle. We keep eq. 15: a swing has n = T / (2 dt) = 180 points (0.75 s), and each swing is
followed by a weight shift of ``double_support`` = 0.75 s with all six feet down, so a half cycle
lasts the 1.5 s of Check 2. T, dt, the clearance c and the shift are configurable; n is derived.

Weight shift. A blind robot on soft ground cannot know where the surface is, and a tripod that
lifts off while carrying its share of the body hands its load over in a jolt that bounces the
body on the soft terrain. So, like a careful walker, the landing tripod touches down
``shift_height`` above its stance height and, during the double support, sinks to it while the
other tripod rises by ``lift_height`` (more than a foot sinks into the softest preset, so it
really leaves the ground), handing over the load smoothly (smoothstep profile).
This is the EFSM's LND phase (thesis 5.3.5): the stance leg's force grows from touch-down to
full weight acceptance quasi-statically, which is what the stiffness regression wants.

The rise waits for the ground (when the contact estimate B is connected). The EFSM ends a
stance (WAS -> TKO, Table 4) only at a moment when all six feet read contact, and with six feet
down, moving one against the others shifts load. So the handover goes leg by leg
(:class:`Handover`), from the second half of the swing on:

* a landing foot stops where it comes to carry ``touch_force`` (with the force estimate F_B
  connected; without it, where it first reads contact), coming to rest within ``probe_stop``
  (one tick); the others follow the nominal sink;
* the stance tripod starts to rise once every landing foot reads contact and none is still
  moving on its own (on soft ground the feet land early and sink on while it rises, which
  loads them quasi-statically);
* a foot not yet down at ``lift_wait`` of the shift - on a flat floor the feet reach the ground
  only at the end of the sink; where a tripod straddles a plank and the mattress one foot's
  ground is centimetres lower - reaches further down at ``probe_speed`` while the shift's clock
  waits, until it carries ``touch_force`` (a first light contact rests right at the contact
  threshold and flickers) or ``probe_depth`` is spent (a hole: the shift goes on without it).

During the rise the landing feet go from where they rest to the stance height. A half cycle that
waited is longer by the wait, about 0.2 s on a flat floor.

Swing trajectory. The thesis' eq. 16-19 carry typos (eq. 17 reads ``r (t - cos t)``). We use the
true cycloid, for phase s in [0, 1]:

    horizontal progress  chi(s) = s - sin(2 pi s) / (2 pi)        (0 -> 1, zero slope at both ends)
    height               h(s)   = c (1 - cos(2 pi s)) / 2          (0 -> c -> 0, zero slope at ends)

so the foot leaves and reaches the ground with zero velocity. Stance feet move linearly in the
body frame by the opposite of the body's planar motion, so the body advances by the step.
Touch-down targets are placed half a step ahead of the neutral stance (assuming the next step
equals this one), which keeps the feet centred on the neutral stance over a cycle.
"""

import copy
import dataclasses
import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, LeafSystem

from tercap_drake.config import field
from tercap_drake.locomotion import gait_kernels as _gk
from tercap_drake.messages import Path
from tercap_drake.robot import daisy as d

# The swing legs of each tripod as a mask (gait_kernels.feet).
_SWING = tuple(np.isin(np.arange(d.NUM_LEGS), t) for t in d.TRIPODS)


@dataclasses.dataclass
class GaitConfig:
    period: float = field(1.5, rule="positive", max=60.0)            # T: full gait cycle [s] (both tripods swing once)
    dt: float = field(1.0 / 240.0, rule="positive", max=0.1)        # control period [s]
    double_support: float = field(0.75, rule="non-negative", max=60.0)     # weight-shift time after each swing, all feet down [s]
    shift_height: float = field(0.03, rule="non-negative", max=1.0)       # touch-down height above the stance height [m]
    lift_height: float = field(0.07, rule="positive", max=1.0)        # how far the unloading tripod rises in the weight shift [m]
    clearance: float = field(0.06, rule="non-negative", max=1.0)          # c: swing apex above the stance height [m]
    k_px: float = field(1.0, rule="positive", max=100.0)                # step gain (eq. 13)
    k_ptheta: float = field(1.0, rule="positive", max=100.0)            # turn gain (eq. 14)
    max_step: float = field(0.15, rule="positive", max=10.0)           # largest body translation per half cycle [m]
    max_turn: float = field(0.3, rule="positive", max=10.0)            # largest body rotation per half cycle [rad]
    stance_radius: float = field(d.NOMINAL_STANCE_RADIUS, rule="positive", max=10.0)
    body_height: float = field(d.NOMINAL_BODY_HEIGHT, rule="positive", max=10.0)
    position_tolerance: float = field(0.02, rule="positive", max=10.0)   # a node is reached within this distance [m]
    heading_tolerance: float = field(0.03, rule="positive", max=10.0)    # ... and this heading error [rad]
    start_delay: float = field(0.5, rule="non-negative", max=3600.0)           # stand this long first so the body settles [s]
    # Shift phase from which landing feet still in the air reach down while the shift waits; the
    # stance tripod's 7 cm rise then still takes at least 0.3 s: compressed into 0.15 s (0.8) the
    # legs' deceleration read 9-12 N in the observer, a phantom touch-down on planks.
    lift_wait: float = field(0.6, rule="non-negative", max=60.0)
    # A landing foot that is not down by lift_wait reaches further at probe_speed, up to
    # probe_depth below its target, while the weight shift waits, so the stance tripod only rises
    # once all six feet are down (the EFSM's WAS -> TKO needs sum(B) = 6, Table 4).
    probe_speed: float = field(0.05, rule="non-negative", max=10.0)          # [m/s]
    probe_depth: float = field(0.05, rule="non-negative", max=1.0)          # [m]
    # A foot that touched stops within this time [s]: 4 ms is one tick, i.e. at once. With 20 ms
    # a foot landing on a plank, centimetres above where the swing expected the ground, kept
    # pressing and lifted the body off a mattress stance foot (16 of 22 EFSM misses on the
    # mixed-terrain lawnmower); 90 s there: efsm_complete_fraction 0.975 -> 1.0.
    probe_stop: float = field(0.004, rule="non-negative", max=60.0)
    # With the force estimate F_B connected, a landing foot counts as down once it carries this
    # much (not at the first light contact, which rests right at the contact threshold) [N].
    touch_force: float = field(15.0, rule="positive", max=1e5)

    @property
    def swing_points(self) -> int:
        """n = T / (2 dt) (eq. 15)."""
        return int(round(self.period / (2.0 * self.dt)))

    @property
    def half_cycle_ticks(self) -> int:
        return self.swing_points + int(round(self.double_support / self.dt))


def limit_angle(a: float) -> float:
    """Wrap an angle to (-pi, pi] (eq. 14's limit_angle; the thesis writes (0, 2 pi), which would
    always turn the same way round: the shorter turn is meant)."""
    return math.atan2(math.sin(a), math.cos(a))


def _rot2(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def cycloid(s: float) -> tuple[float, float, float, float]:
    """chi, dchi/ds, h/c, d(h/c)/ds of the swing at phase s (see module docstring)."""
    w = 2.0 * math.pi
    return (s - math.sin(w * s) / w, 1.0 - math.cos(w * s),
            0.5 * (1.0 - math.cos(w * s)), 0.5 * w * math.sin(w * s))


@dataclasses.dataclass(frozen=True)
class HalfCycle:
    """One half cycle: which tripod swings, the planar body motion, and the foot end points."""
    swing_tripod: int
    step_B: np.ndarray        # body translation over the half cycle, in the start body frame (3,)
    turn: float               # body rotation over the half cycle [rad]
    p_start: np.ndarray       # foot positions in B at s = 0 (6x3)
    p_touchdown: np.ndarray   # swing feet targets in B at s = 1 (6x3; stance rows unused)
    handover: bool = True     # during the weight shift the stance tripod rises (False: settle)
    skip_swing: bool = False  # a settle half cycle only lowers the raised tripod


def smoothstep(u: float) -> tuple[float, float]:
    """3u^2 - 2u^3 and its slope: 0 -> 1 with zero velocity at both ends."""
    u = min(max(u, 0.0), 1.0)
    return u * u * (3.0 - 2.0 * u), 6.0 * u * (1.0 - u)


class TripodGait:
    """Pure core: plans half cycles and evaluates foot and joint targets at a phase."""

    def __init__(self, config: GaitConfig):
        self.config = config
        self.neutral = d.nominal_foot_positions(config.stance_radius, config.body_height)
        self.q_neutral = d.inverse_kinematics(self.neutral)
        # (read at every tick: the config's properties recompute them)
        self.swing_points, self.half_cycle_ticks = config.swing_points, config.half_cycle_ticks
        self.t_swing = self.swing_points * config.dt

    # ---------------------------------------------------------------- stepping
    def stance_position(self, p0: np.ndarray, step_B: np.ndarray, turn: float, s: float) -> np.ndarray:
        """Where a ground-fixed point p0 (start body frame) is in the body frame at phase s."""
        return (p0 - s * step_B) @ _rot2(-s * turn).T

    def touchdown_targets(self, step_B: np.ndarray, turn: float) -> np.ndarray:
        p = self.neutral @ _rot2(0.5 * turn).T + 0.5 * step_B
        p[:, 2] += self.config.shift_height
        return p

    def reachable(self, plan: HalfCycle) -> bool:
        swing = d.TRIPODS[plan.swing_tripod]
        for s in (0.0, 1.0, 2.0):
            if s == 2.0:
                p = self.shift_feet(plan, 1.0)[0]
            else:
                p = self.stance_position(plan.p_start, plan.step_B, plan.turn, s)
                p[list(swing)] = plan.p_touchdown[list(swing)] if s == 1.0 else plan.p_start[list(swing)]
            for leg in range(d.NUM_LEGS):
                try:
                    d.leg_ik(leg, p[leg])
                except d.UnreachableTargetError:
                    return False
        return True

    def plan(self, swing_tripod: int, p_start: np.ndarray, step_B, turn: float) -> HalfCycle:
        """A half cycle with the requested step, shrunk until every foot target is reachable."""
        cfg = self.config
        step_B = np.array([step_B[0], step_B[1], 0.0], float)
        norm = np.linalg.norm(step_B)
        if norm > cfg.max_step:
            step_B *= cfg.max_step / norm
        turn = float(np.clip(turn, -cfg.max_turn, cfg.max_turn))
        for _ in range(12):
            plan = HalfCycle(swing_tripod, step_B, turn, p_start, self.touchdown_targets(step_B, turn))
            if self.reachable(plan):
                return plan
            step_B, turn = 0.7 * step_B, 0.7 * turn
        return HalfCycle(swing_tripod, np.zeros(3), 0.0, p_start, self.touchdown_targets(np.zeros(3), 0.0))

    def feet(self, plan: HalfCycle, s: float) -> tuple[np.ndarray, np.ndarray]:
        """Foot positions in B and their rates d/ds at phase s in [0, 1]: stance feet as
        :meth:`stance_position`, swing feet on the cycloid (compiled: gait_kernels.feet)."""
        return _gk.feet(plan.p_start, plan.step_B, float(plan.turn), plan.p_touchdown,
                        _SWING[plan.swing_tripod], float(self.config.clearance), float(s))

    def shift_feet(self, plan: HalfCycle, u: float, u_lift: float | None = None,
                   lift_rate: float = 1.0, landing_z=None) -> tuple[np.ndarray, np.ndarray]:
        """Foot positions in B and rates d/du during the weight shift, u in [0, 1]: the landed
        tripod sinks to the stance height, the other rises by lift_height (unless the plan only
        settles the raised tripod back down). ``u_lift`` (default ``u``) is the rise's own
        progress, which may start later (see TripodGaitController), ``lift_rate`` du_lift/du.
        ``landing_z = (z_from, z_to)`` (6-vectors, landing rows used): the landing feet go from
        where they came to rest to their final heights with the rise's profile instead of
        sinking with u (see :class:`Handover`)."""
        if plan.skip_swing:
            p = plan.p_start.copy()
        else:
            p, _ = self.feet(plan, 1.0)
        dp = np.zeros_like(p)
        f, df = smoothstep(u)
        z_stance = self.neutral[0, 2]
        landing = list(d.TRIPODS[plan.swing_tripod])
        for leg in landing:
            drop = z_stance - p[leg, 2]
            p[leg, 2] += drop * f
            dp[leg, 2] = drop * df
        if plan.handover:
            rise = self.config.lift_height
            g, dg = smoothstep(u if u_lift is None else u_lift)
            dg *= lift_rate if u_lift is not None else 1.0
            for leg in d.TRIPODS[1 - plan.swing_tripod]:
                p[leg, 2] += rise * g
                dp[leg, 2] = rise * dg
            if landing_z is not None:
                z_from, z_to = (np.asarray(z)[landing] for z in landing_z)
                p[landing, 2] = z_from + (z_to - z_from) * g
                dp[landing, 2] = (z_to - z_from) * dg
        return p, dp

    def targets(self, plan: HalfCycle, tau: float, lift_from: float = 0.0,
                landing_z=None) -> tuple[np.ndarray, np.ndarray]:
        """Foot positions in B and velocities [m/s] at time ``tau`` into the half cycle; the
        stance tripod's rise in the weight shift starts at shift phase ``lift_from``;
        ``landing_z`` as in :meth:`shift_feet`."""
        cfg = self.config
        t_swing = self.t_swing
        t_shift = cfg.double_support
        if tau < t_swing and not plan.skip_swing:
            p, dp = self.feet(plan, tau / t_swing)
            return p, dp / t_swing
        if t_shift <= 0.0:
            return (plan.p_start.copy() if plan.skip_swing else self.feet(plan, 1.0)[0]), np.zeros((6, 3))
        u = (tau - t_swing) / t_shift
        if lift_from > 0.0:
            rate = 1.0 / max(1.0 - lift_from, 1e-6)
            p, dp = self.shift_feet(plan, u, min(max((u - lift_from) * rate, 0.0), 1.0), rate, landing_z)
        else:
            p, dp = self.shift_feet(plan, u, landing_z=landing_z)
        return p, dp / t_shift

    def end_of(self, plan: HalfCycle, landing_z=None) -> np.ndarray:
        cfg = self.config
        return self.targets(plan, self.t_swing + cfg.double_support + 1e-9,
                            landing_z=landing_z)[0]

    def settle(self, swing_tripod: int, p_now: np.ndarray) -> HalfCycle:
        """A half cycle without a swing that brings the raised tripod back down to stance."""
        return HalfCycle(swing_tripod, np.zeros(3), 0.0, p_now, p_now, handover=False, skip_swing=True)

    def joints(self, p_BF: np.ndarray, dp_BF_dt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Joint positions (IK, clamped) and velocities (J^-1 pdot, clipped to the speed
        limits; zero if a leg is singular) for foot targets."""
        # (IK, Jacobians and the solve in one compiled call: three calls cost 2x at 240 Hz)
        return d.joint_targets_all(p_BF, dp_BF_dt)


# -------------------------------------------------------------------- path following

@dataclasses.dataclass
class Follower:
    """Which node of which path the controller is heading for (mutable, owned by the system)."""
    path: Path | None = None
    index: int = 0
    done: bool = True


def warm_up_kernels() -> float:
    """Load the gait's and the kinematics' compiled kernels before a real-time clock starts
    (``tercap_drake.robot.daisy.warm_up_kernels``); returns the seconds it took."""
    import time
    t0 = time.perf_counter()
    d.warm_up_kernels()
    gait = TripodGait(GaitConfig())
    plan = gait.plan(0, d.nominal_foot_positions(), np.array([0.01, 0.0, 0.0]), 0.0)
    p, dp = gait.feet(plan, 0.5)
    gait.joints(p, dp)
    return time.perf_counter() - t0


def planar_pose(X_MB: RigidTransform) -> tuple[float, float, float]:
    p = X_MB.translation()
    R = X_MB.rotation().matrix()
    return float(p[0]), float(p[1]), math.atan2(R[1, 0], R[0, 0])


def next_step(follower: Follower, pose, config: GaitConfig) -> tuple[np.ndarray, float]:
    """Step (in B) and turn for the next half cycle toward the follower's target (eq. 13-14)."""
    if follower.path is None or follower.done or not follower.path.nodes:
        return np.zeros(2), 0.0
    nodes = follower.path.nodes
    x, y, yaw = pose
    last = len(nodes) - 1
    # Pass nodes that are already reached (position and heading).
    while follower.index <= last:
        n = nodes[follower.index]
        near = math.hypot(n.x - x, n.y - y) < config.position_tolerance
        aligned = abs(limit_angle(n.yaw - yaw)) < config.heading_tolerance
        if near and (aligned or follower.index < last):
            follower.index += 1
        else:
            break
    if follower.index > last:
        follower.done = bool(follower.path.final)
        follower.index = last
        return np.zeros(2), 0.0
    n = nodes[follower.index]
    tx, ty, tyaw = n.x, n.y, n.yaw
    dist = math.hypot(tx - x, ty - y)
    reach = config.max_step / max(config.k_px, 1e-9)
    if dist < reach and follower.index < last:
        # Slide the target along the next segment so intermediate nodes do not stop the robot.
        nxt = nodes[follower.index + 1]
        seg = np.array([nxt.x - tx, nxt.y - ty])
        seg_len = float(np.linalg.norm(seg))
        if seg_len > 1e-9:
            u = seg / seg_len
            # Point on the segment at distance `reach` from the robot (circle-line intersection).
            w = np.array([tx - x, ty - y])
            b = float(w @ u)
            disc = b * b - (w @ w - reach * reach)
            t = min(seg_len, -b + math.sqrt(max(disc, 0.0)))
            tx, ty = tx + t * u[0], ty + t * u[1]
            tyaw = nxt.yaw
        follower.index += 1
    e_M = np.array([tx - x, ty - y])
    c, s = math.cos(-yaw), math.sin(-yaw)
    e_B = np.array([c * e_M[0] - s * e_M[1], s * e_M[0] + c * e_M[1]])
    step = config.k_px * e_B
    turn = config.k_ptheta * limit_angle(tyaw - yaw)
    return step, turn


class Handover:
    """One weight shift's landing, leg by leg (pure core of the contact-gated handover; see the
    module docstring). Feed it the shift phase ``u``, the contact estimate ``B`` and the nominal
    landing heights and velocities each control tick; it says where the landing feet go, whether
    the shift's clock must wait, and when the stance tripod may rise (``lift_from``)."""

    def __init__(self, config: GaitConfig, landing, z_stance: float):
        self.config, self.landing, self.z_stance = config, tuple(landing), z_stance
        self.down: set[int] = set()          # latched: flickers of a light first contact are ignored
        self.z = np.full(6, np.nan)          # commanded height of a foot off the nominal sink
        self.speed = np.zeros(6)             # its downward speed [m/s]
        self.decel = np.zeros(6)
        self.z_floor = np.full(6, -np.inf)   # the deepest a reaching foot may go
        self.lift_from = -1.0                # shift phase at which the rise started (-1: not yet)
        self.landing_z = None                # (z_from, z_to) once the rise started
        self.waited_ticks = 0                # ticks the shift's clock waited for reaching feet

    def copy(self) -> "Handover":
        new = copy.copy(self)
        new.down = set(self.down)
        for name in ("z", "speed", "decel", "z_floor"):
            setattr(new, name, getattr(self, name).copy())
        return new

    def step(self, u: float, B, z_nom: np.ndarray, vz_nom: np.ndarray, fz=None) -> bool:
        """One tick before the rise, from the second half of the swing on (``u`` < 0 there:
        a foot that meets the ground before its swing ends stops there too, instead of
        pressing on to the end of the cycloid and tipping the body off a stance foot).
        ``z_nom``/``vz_nom``: the landing feet's nominal height and vertical velocity [m/s]
        (6-vectors). ``fz`` (optional, 6): the feet's normal force estimates; a foot then
        latches only once it carries ``touch_force``. Returns True when the clock must wait."""
        cfg, dt = self.config, self.config.dt
        waiting = u >= cfg.lift_wait
        moving = False
        for leg in self.landing:
            if leg not in self.down and B[leg] > 0.5 and (fz is None or fz[leg] >= cfg.touch_force):
                self.down.add(leg)
                if np.isnan(self.z[leg]):   # touched on the nominal sink: carry on from there
                    self.z[leg], self.speed[leg] = z_nom[leg], max(-vz_nom[leg], 0.0)
                self.decel[leg] = self.speed[leg] / max(cfg.probe_stop, dt)
            if leg in self.down:           # slow to rest instead of stopping dead (a rebound)
                self.speed[leg] = max(self.speed[leg] - self.decel[leg] * dt, 0.0)
            elif waiting:                  # still in the air at lift_wait: reach further down
                if np.isnan(self.z[leg]):
                    self.z[leg] = z_nom[leg]
                    self.z_floor[leg] = z_nom[leg] - cfg.probe_depth
                self.speed[leg] = cfg.probe_speed if self.z[leg] > self.z_floor[leg] else 0.0
            else:
                continue
            self.z[leg] = max(self.z[leg] - self.speed[leg] * dt, self.z_floor[leg])
            moving |= self.speed[leg] > 0.0
        # The rise starts once every landing foot reads contact and none is still reaching or
        # slowing down (a foot in contact but below touch_force before lift_wait keeps sinking
        # with the nominal profile; waiting, it reaches on until it carries touch_force).
        all_contact = all(leg in self.down or B[leg] > 0.5 for leg in self.landing)
        if not moving and (all_contact or waiting) and u >= 0.0:
            self.start_rise(min(u, cfg.lift_wait), z_nom)
            return False
        if waiting:
            self.waited_ticks += 1
        return waiting

    def start_rise(self, lift_from: float, z_nom: np.ndarray) -> None:
        """From here the landing feet go from where they rest to the stance height, as the
        nominal sink would, so the body follows the ground under the new stance tripod.
        (Keeping their touch heights' differences instead lets the body's tilt wander from
        step to step; levelling them in the next swing measured no better on mixed terrain.)"""
        self.lift_from = lift_from
        z_from = np.where(np.isnan(self.z), z_nom, self.z)
        self.landing_z = (z_from, np.full(6, self.z_stance))

    def apply(self, p: np.ndarray, dp_dt: np.ndarray, waiting: bool) -> None:
        """Overwrite the nominal targets (in place) before the rise: landing feet off the
        nominal sink, and no motion of the others while the clock waits."""
        if waiting:
            dp_dt[:] = 0.0
        for leg in self.landing:
            if not np.isnan(self.z[leg]):
                p[leg, 2] = self.z[leg]
                dp_dt[leg, 2] = -self.speed[leg]


# -------------------------------------------------------------------- the system

@dataclasses.dataclass
class _GaitState:
    tick: int = 0
    half_cycle: HalfCycle | None = None   # the current (or, when standing, the last) half cycle
    swing_tripod: int = 1
    follower: Follower = dataclasses.field(default_factory=Follower)
    last_path_id: int = -1
    settle_cycles: int = 0           # neutralising half cycles still owed after stopping
    raised: bool = False             # a tripod hovers shift_height up after its handover
    half_cycles: int = 0
    handover: Handover | None = None  # the contact-gated landing of this half cycle's shift

    def __deepcopy__(self, memo):
        # Drake clones abstract state every update; the half cycle is immutable and the follower
        # is small, so a shallow copy with its own follower and handover is enough.
        new = dataclasses.replace(self)
        new.follower = dataclasses.replace(self.follower)
        new.handover = self.handover.copy() if self.handover is not None else None
        return new

    @property
    def hold_ticks(self) -> int:
        """Ticks this half cycle's clock waited for landing feet to reach down."""
        return self.handover.waited_ticks if self.handover is not None else 0


class TripodGaitController(LeafSystem):
    """Inputs ``path`` (abstract Path) and ``X_MB``, optionally ``contact`` (B, 6) and ``F_B``
    (18) for the contact-gated handover; outputs ``desired_state`` (36 = [q_d; v_d]),
    ``gait_phase`` (6: 1 swinging, 0 in stance), ``gait_progress`` (2: phase s in the half cycle,
    swinging tripod or -1 when standing) and ``path_progress`` (3: path id, target node index,
    done flag). Runs a periodic update every ``dt``."""

    def __init__(self, config: GaitConfig | None = None):
        super().__init__()
        self.config = config or GaitConfig()
        self.core = TripodGait(self.config)
        self._path = self.DeclareAbstractInputPort("path", AbstractValue.Make(Path(())))
        self._X = self.DeclareAbstractInputPort("X_MB", AbstractValue.Make(RigidTransform()))
        # Optional: the contact estimate. When connected, the stance tripod keeps its load in the
        # weight shift until every foot of the landing tripod is down (Handover), so there is a
        # moment with six feet down (the EFSM's WAS -> TKO, Table 4).
        self._contact = self.DeclareVectorInputPort("contact", 6)
        # Optional: the observer's foot forces F_B (18); landing feet then press on to touch_force.
        self._F_B = self.DeclareVectorInputPort("F_B", 3 * d.NUM_LEGS)
        q0 = self.core.q_neutral
        self._xd = self.DeclareDiscreteState(np.concatenate([q0, np.zeros(d.NUM_JOINTS), np.zeros(6), [0.0, -1.0], [-1.0, 0.0, 1.0], [0.0]]))
        standing = HalfCycle(1, np.zeros(3), 0.0, self.core.neutral, self.core.neutral)
        self._state = self.DeclareAbstractState(AbstractValue.Make(
            _GaitState(tick=self.config.half_cycle_ticks, half_cycle=standing, swing_tripod=1)))
        self.DeclarePeriodicUnrestrictedUpdateEvent(self.config.dt, 0.0, self._Update)
        self.DeclareVectorOutputPort("desired_state", 2 * d.NUM_JOINTS, self.CalcDesiredState,
                                     prerequisites_of_calc={self.xd_ticket(), self.time_ticket()})
        self.DeclareVectorOutputPort("gait_phase", 6, lambda c, o: o.SetFromVector(self._disc(c)[36:42]),
                                     prerequisites_of_calc={self.xd_ticket()})
        self.DeclareVectorOutputPort("gait_progress", 2, lambda c, o: o.SetFromVector(self._disc(c)[42:44]),
                                     prerequisites_of_calc={self.xd_ticket()})
        self.DeclareVectorOutputPort("path_progress", 3, lambda c, o: o.SetFromVector(self._disc(c)[44:47]),
                                     prerequisites_of_calc={self.xd_ticket()})

    def _disc(self, context):
        return context.get_discrete_state(self._xd).value()

    def CalcDesiredState(self, context, output: BasicVector):
        # First-order hold between control ticks: q_d advances with v_d, so the joint PD sees a
        # smooth reference even when the plant's step does not divide the control period
        # (a plain zero-order hold puts torque spikes into the measured efforts).
        # (written in place: the plant reads this at every step, ~480 times a simulated second)
        x = self._disc(context)
        tau = min(max(context.get_time() - x[47], 0.0), self.config.dt)  # x[47]: tick time
        out = output.get_mutable_value()
        out[:] = x[:36]
        out[:18] += tau * x[18:36]

    def _next_half_cycle(self, gs: "_GaitState", pose) -> bool:
        """Choose what follows a finished half cycle; False means stand still."""
        cfg = self.config
        p_now = self.core.end_of(gs.half_cycle, self._landing_z(gs))
        gs.handover = None
        step, turn = next_step(gs.follower, pose, cfg)
        moving = np.linalg.norm(step) > 1e-4 or abs(turn) > 1e-4
        if moving:
            gs.settle_cycles = 2  # afterwards two zero steps bring both tripods back to neutral
        if moving or gs.settle_cycles > 0:
            if not moving:
                gs.settle_cycles -= 1
            gs.swing_tripod = 1 - gs.swing_tripod
            gs.half_cycle = self.core.plan(gs.swing_tripod, p_now, step, turn)
            gs.tick = 0
            gs.raised = cfg.shift_height > 0
        elif gs.raised:
            # The tripod that took over the load last is stance; the other one still hovers
            # shift_height up: lower it so the robot stands on all six feet.
            gs.half_cycle = self.core.settle(1 - gs.swing_tripod, p_now)
            gs.tick = self.core.swing_points
            gs.raised = False
        else:
            return False
        gs.half_cycles += 1
        return True

    @staticmethod
    def _landing_z(gs: "_GaitState"):
        return gs.handover.landing_z if gs.handover is not None else None

    def _Update(self, context, state):
        cfg = self.config
        gs: _GaitState = state.get_mutable_abstract_state(int(self._state)).get_value()
        path = self._path.Eval(context)
        if path.id != gs.last_path_id and path.nodes:
            gs.follower = Follower(path, 0, False)
            gs.last_path_id = path.id
        standing = False
        core = self.core
        if gs.tick - gs.hold_ticks >= core.half_cycle_ticks:
            if context.get_time() + 1e-9 < cfg.start_delay:
                standing = True
            else:
                standing = not self._next_half_cycle(gs, planar_pose(self._X.Eval(context)))
        xd = state.get_mutable_discrete_state(self._xd).get_mutable_value()
        plan = gs.half_cycle
        if standing:
            q, _ = core.joints(core.end_of(plan, self._landing_z(gs)), np.zeros((6, 3)))
            xd[:36] = np.concatenate([q, np.zeros(d.NUM_JOINTS)])
            xd[36:42] = 0.0
            xd[42:44] = [0.0, -1.0]
        else:
            tick = gs.tick - gs.hold_ticks  # the half cycle's own clock stops while it waits
            tau = tick * cfg.dt
            t_swing = core.t_swing
            gated = plan.handover and self._contact.HasValue(context) and cfg.double_support > 0
            if gated and tau >= 0.5 * t_swing:
                if gs.handover is None:
                    gs.handover = Handover(cfg, d.TRIPODS[plan.swing_tripod], core.neutral[0, 2])
                ho = gs.handover
                if ho.lift_from < 0:
                    p, dp = core.targets(plan, tau, 1.0)       # nominal sink, no rise yet
                    fz = self._F_B.Eval(context)[2::3] if self._F_B.HasValue(context) else None
                    waiting = ho.step((tau - t_swing) / cfg.double_support, self._contact.Eval(context),
                                      p[:, 2], dp[:, 2], fz)
                    if ho.lift_from < 0:
                        ho.apply(p, dp, waiting)   # (a waiting tick stops the half cycle's clock)
                if ho.lift_from >= 0:
                    p, dp = core.targets(plan, tau, ho.lift_from, ho.landing_z)
            else:
                p, dp = core.targets(plan, tau)
            xd[:18], xd[18:36] = core.joints(p, dp)
            xd[36:42] = 0.0
            if tick < core.swing_points and not plan.skip_swing:
                xd[36:42][list(d.TRIPODS[plan.swing_tripod])] = 1.0
            xd[42], xd[43] = tick / core.half_cycle_ticks, plan.swing_tripod
            gs.tick += 1
        xd[47] = context.get_time()
        f = gs.follower
        xd[44:47] = [gs.last_path_id, f.index, 1.0 if (f.done and standing) or f.path is None else 0.0]
