"""Kinematic gait for the planner: where the feet would land along a candidate path.

Stage: planning (pure; thesis 7.3's sampling function). A perfect-execution walk of the real
path follower (``gait.next_step``) and half-cycle planner (``gait.TripodGait``) that returns the
touch-down positions in M and which leg makes each; the CMA-ES objective puts a fantasy
observation at each of them. Split out of ``tercap_drake.planning.planner``, which re-exports it.
"""

import dataclasses
import math

import numpy as np

from tercap_drake.locomotion.gait import Follower, GaitConfig, TripodGait, next_step
from tercap_drake.messages import Path
from tercap_drake.robot import daisy as d

# ------------------------------------------------------------------------- kinematic gait

_TRIPOD_LEGS = np.array(d.TRIPODS, int)  # legs of tripod 0 and 1

@dataclasses.dataclass
class WalkState:
    """Where the kinematic walker stands: base pose (x, y, yaw) in M, the tripod that swung
    last, the feet in B (None: neutral stance) and the clock [s]."""
    pose: tuple = (0.0, 0.0, 0.0)
    swing_tripod: int = 1
    feet_B: np.ndarray | None = None
    time: float = 0.0


@dataclasses.dataclass(frozen=True)
class Footholds:
    """Touch-downs along a walked path: positions in M, legs, times, and the base poses at
    every half-cycle boundary (first row = start)."""
    xy: np.ndarray
    legs: np.ndarray
    time: np.ndarray
    poses: np.ndarray

    @property
    def distance(self) -> float:
        return float(np.sum(np.hypot(*np.diff(self.poses[:, :2], axis=0).T)))


def follow_fast(nodes, pose, cfg: GaitConfig, settle: bool = True, max_half_cycles: int = 5000):
    """The half cycles ``gait.next_step`` produces along ``nodes`` ((N, 3) x, y, yaw) from
    ``pose`` with perfect execution, plus the controller's settle cycles: a float-for-float
    transcription in plain Python floats (numpy's small-array calls make ``next_step`` ~9 us a
    call; this is ~1.5 us). Returns a list of (step_x, step_y, turn) in B, clamped like
    ``TripodGait.plan`` clamps a reachable step. ``tests/test_planner.py`` checks it against
    ``next_step`` on random paths."""
    nodes = np.asarray(nodes, float).tolist()
    x, y, yaw = (float(v) for v in pose)
    last, index, out, left = len(nodes) - 1, 0, [], 0
    pos_tol, head_tol, kx, kt = cfg.position_tolerance, cfg.heading_tolerance, cfg.k_px, cfg.k_ptheta
    reach, max_step, max_turn = cfg.max_step / max(kx, 1e-9), cfg.max_step, cfg.max_turn
    hypot, sqrt, cos, sin, atan2 = math.hypot, math.sqrt, math.cos, math.sin, math.atan2
    done = last < 0
    while len(out) < max_half_cycles:
        sx = sy = turn = 0.0
        if not done:
            while index <= last:
                nx, ny, nyaw = nodes[index]
                if hypot(nx - x, ny - y) < pos_tol and (index < last or nyaw == yaw or abs(
                        atan2(sin(nyaw - yaw), cos(nyaw - yaw))) < head_tol):
                    index += 1
                else:
                    break
            if index > last:
                done, index = True, last
            else:
                tx, ty, tyaw = nodes[index]
                if index < last and hypot(tx - x, ty - y) < reach:
                    ux, uy = nodes[index + 1][0] - tx, nodes[index + 1][1] - ty
                    seg = sqrt(ux * ux + uy * uy)
                    if seg > 1e-9:
                        ux, uy = ux / seg, uy / seg
                        wx, wy = tx - x, ty - y
                        b = wx * ux + wy * uy
                        t = min(seg, -b + sqrt(max(b * b - (wx * wx + wy * wy - reach * reach), 0.0)))
                        tx, ty, tyaw = tx + t * ux, ty + t * uy, nodes[index + 1][2]
                    index += 1
                ex, ey = tx - x, ty - y
                c, s = cos(-yaw), sin(-yaw)
                sx, sy = kx * (c * ex - s * ey), kx * (s * ex + c * ey)
                turn = 0.0 if tyaw == yaw else kt * atan2(sin(tyaw - yaw), cos(tyaw - yaw))
        if math.hypot(sx, sy) > 1e-4 or abs(turn) > 1e-4:
            left = 2 if settle else 0
        elif left > 0:
            left -= 1
        else:
            break
        nrm = math.hypot(sx, sy)
        if nrm > max_step:
            sx, sy = sx * max_step / nrm, sy * max_step / nrm
        turn = min(max(turn, -max_turn), max_turn)
        out.append((sx, sy, turn))
        c, s = math.cos(yaw), math.sin(yaw)
        x, y, yaw = x + c * sx - s * sy, y + s * sx + c * sy, yaw + turn
    return out


class KinematicGait:
    """The tripod gait walked kinematically: the controller's follower and touch-down targets,
    executed perfectly (the base lands where each half cycle sends it; the swing tripod lands
    on ``TripodGait``'s touch-down targets).

    ``exact`` walks with the real ``gait.next_step`` and ``TripodGait.plan``, which also shrinks
    a step until every foot is reachable (~0.4 ms a half cycle): the measurement model's
    choice. The fast mode (the planner's: 1000 candidates a replan) runs :func:`follow_fast`
    and clamps steps to ``max_step``/``max_turn`` as ``plan`` does, without the reachability
    shrink; the two agree unless a path turns by more than ~110 degrees within one step or the
    heading must change by more than ~0.15 rad in one step (``tests/test_planner.py``), where
    the real controller takes shorter steps. ``settle`` adds
    the controller's two zero-step half cycles after a *final* path ends (they make footfalls
    too, and leave the robot on its neutral stance, ``feet_B`` None); a non-final path is
    followed by the next one without stopping (the planner system replans on arrival)."""

    def __init__(self, config: GaitConfig | None = None, exact: bool = False, settle: bool = True):
        self.config = config or GaitConfig()
        self.gait = TripodGait(self.config)
        self.exact, self.settle = exact, settle
        self.half_cycle_s = self.config.half_cycle_ticks * self.config.dt
        self.swing_s = self.config.swing_points * self.config.dt
        # Touch-down targets without a turn are affine in the step: T0 + sx Tx + sy Ty.
        td = self.gait.touchdown_targets
        self._T0 = td(np.zeros(3), 0.0)[:, :2].copy()
        self._Tx = td(np.array([1.0, 0.0, 0.0]), 0.0)[:, :2] - self._T0
        self._Ty = td(np.array([0.0, 1.0, 0.0]), 0.0)[:, :2] - self._T0
        probe = np.array([0.11, -0.07, 0.0])
        self._affine = np.allclose(td(probe, 0.0)[:, :2], self._T0 + 0.11 * self._Tx - 0.07 * self._Ty,
                                   atol=1e-12)

    def walk(self, path: Path, state: WalkState) -> tuple[Footholds, WalkState]:
        """Walk one path from ``state``; returns the footholds and the state at the end."""
        if not self.exact:
            return self.walk_many([path.as_array()], state, final=path.final)[0]
        cfg, gait = self.config, self.gait
        settling = self.settle and path.final
        follower = Follower(path, 0, False)
        x, y, yaw = (float(v) for v in state.pose)
        swing, settle = state.swing_tripod, 0
        feet = gait.neutral if state.feet_B is None else state.feet_B
        end_of = getattr(gait, "end_of", lambda hc: gait.feet(hc, 1.0)[0])
        poses, tds, swings = [(x, y, yaw)], [], []
        while len(swings) < 5000:
            step, turn = next_step(follower, (x, y, yaw), cfg)
            if math.hypot(step[0], step[1]) > 1e-4 or abs(turn) > 1e-4:
                settle = 2 if settling else 0
            elif settle > 0:
                settle -= 1
            else:
                break
            swing = 1 - swing
            hc = gait.plan(swing, feet, step, turn)
            tds.append(hc.p_touchdown[:, :2])
            feet = end_of(hc)
            sb, c, s = hc.step_B, math.cos(yaw), math.sin(yaw)
            x, y, yaw = x + c * sb[0] - s * sb[1], y + s * sb[0] + c * sb[1], yaw + hc.turn
            poses.append((x, y, yaw))
            swings.append(swing)
        fh = self._footholds(np.array(poses), np.array(tds).reshape(-1, 6, 2), swings, state.time)
        feet = None if settling and swings else feet
        return fh, WalkState((x, y, yaw), swing, feet, state.time + len(swings) * self.half_cycle_s)

    def walk_many(self, node_arrays, state: WalkState, final: bool = False) -> list[tuple[Footholds, WalkState]]:
        """Walk each of several paths ((N, 3) node arrays; ``final`` ones settle at the end)
        from the same state, fast mode (``exact`` walks them one by one): one vectorised
        touch-down computation for all."""
        if self.exact:
            return [self.walk(Path.from_array(n, final=final), state) for n in node_arrays]
        fh_all, poses, swings, bounds = self._walk_flat(node_arrays, state, final)
        x0, y0, yaw0 = (float(v) for v in state.pose)
        out = []
        for a, b in zip(bounds[:-1], bounds[1:]):
            pz = np.vstack([[x0, y0, yaw0], poses[a:b]])
            t = state.time + self.half_cycle_s * np.arange(b - a) + self.swing_s
            fh = Footholds(fh_all.xy[3 * a:3 * b], fh_all.legs[3 * a:3 * b], np.repeat(t, 3), pz)
            feet = state.feet_B if b == a else None  # (fast mode does not track the feet)
            out.append((fh, WalkState(tuple(pz[-1]), int(swings[b - 1]) if b > a else state.swing_tripod,
                                      feet, state.time + (b - a) * self.half_cycle_s)))
        return out

    def touchdowns_many(self, node_arrays, state: WalkState, final: bool = False):
        """Only the touch-downs of :meth:`walk_many` (fast mode), all paths in one array: xy
        (F, 2) in M, legs (F,) and footholds per path (P,). The planner's objective needs no
        more, and building one ``Footholds`` per candidate costs as much as its walk."""
        if self.exact:
            walks = [fh for fh, _ in self.walk_many(node_arrays, state, final)]
            return (np.concatenate([fh.xy for fh in walks]).reshape(-1, 2),
                    np.concatenate([fh.legs for fh in walks]).astype(int), np.array([len(fh.legs) for fh in walks]))
        fh_all, _, _, bounds = self._walk_flat(node_arrays, state, final)
        return fh_all.xy, fh_all.legs, 3 * np.diff(bounds)

    def _walk_flat(self, node_arrays, state: WalkState, final: bool):
        """Fast-mode walks of all paths, concatenated: the touch-downs (``Footholds`` with
        poses and clock from 0), the base pose after each half cycle (H, 3), the tripod of each
        and the half-cycle bounds of each path (P + 1,)."""
        cfg, (x0, y0, yaw0) = self.config, (float(v) for v in state.pose)
        settling = self.settle and final
        runs = [np.array(follow_fast(n, (x0, y0, yaw0), cfg, settling), float).reshape(-1, 3)
                for n in node_arrays]
        allst = np.concatenate(runs)
        bounds = np.cumsum([0] + [len(r) for r in runs])
        td = self._T0 + allst[:, 0, None, None] * self._Tx + allst[:, 1, None, None] * self._Ty
        for j in np.nonzero(allst[:, 2] != 0.0)[0] if self._affine else range(len(allst)):
            td[j] = self.gait.touchdown_targets(np.array([allst[j, 0], allst[j, 1], 0.0]), allst[j, 2])[:, :2]
        # Integrate the base pose along each run (cumulative sums restarted at each run).
        starts = np.unique(bounds[:-1][bounds[:-1] < len(allst)])
        first = np.zeros(len(allst), bool)
        first[starts] = True
        run = np.cumsum(first) - 1

        def restart(v):
            cs = np.cumsum(v)
            return cs - (cs - v)[starts][run]
        yaw = yaw0 + restart(allst[:, 2])
        ya = yaw - allst[:, 2]
        c, s = np.cos(ya), np.sin(ya)
        poses = np.column_stack([x0 + restart(c * allst[:, 0] - s * allst[:, 1]),
                                 y0 + restart(s * allst[:, 0] + c * allst[:, 1]), yaw])
        swings = np.concatenate([(state.swing_tripod + 1 + np.arange(len(r))) % 2 for r in runs]).astype(int)
        fh_all = self._footholds(np.vstack([[x0, y0, yaw0], poses]), td, swings, 0.0)
        return fh_all, poses, swings, bounds

    def _footholds(self, poses, td, swings, t0) -> Footholds:
        """Touch-down points in M from the end pose of each half cycle and the targets in B."""
        h = len(swings)
        legs = _TRIPOD_LEGS[np.asarray(swings, int)].reshape(h, 3)
        c, s = np.cos(poses[1:, 2])[:, None], np.sin(poses[1:, 2])[:, None]
        px = np.take_along_axis(td[:, :, 0], legs, 1)
        py = np.take_along_axis(td[:, :, 1], legs, 1)
        xy = np.stack([poses[1:, :1] + c * px - s * py, poses[1:, 1:2] + s * px + c * py], -1)
        t = t0 + self.half_cycle_s * np.arange(h) + self.swing_s
        return Footholds(xy.reshape(-1, 2), legs.ravel(), np.repeat(t, 3), poses)


