"""Informative path planner: CMA-ES over local paths that shrink the GP map's covariance trace.

Stage: planning (thesis 7.1-7.4; objective eq. 12 on the GP of 6.2, eq. 10-11). Pure numpy,
scipy and pycma: no Drake system or context here (``tercap_drake.planner_system`` holds the
LeafSystems; the follower comes from ``tercap_drake.gait``, whose module also imports pydrake).

Pipeline of one replan (thesis Fig. 31). A global base path ``P_g`` (a coarse lawnmower, lanes
wider than the robot's footprint) is followed in pieces: the local start is the robot's pose,
the local end the point ``h`` further along ``P_g``. CMA-ES (``p`` candidates, ``n`` iterations,
pycma ask/tell) optimises the ``nodes`` intermediate nodes of the local path. A candidate is
scored by

    f = Tr_w(P | footholds) * penalty(length) * (1 + w_p e / B^2),
    penalty = 1 + w_p (max(0, length - B) / B)^2

where the footholds are those the robot would make along the candidate (:class:`KinematicGait`:
the real follower ``gait.next_step`` and ``TripodGait.touchdown_targets``, perfect execution),
each fantasised as an observation (mock value k = 1.0; values do not enter the covariance) of
its own leg's GP, and ``Tr_w`` is the weighted sum over the grid of the map's combined std^2
after them, combined across legs exactly as :meth:`gp_map.StiffnessGpMap.layers` does (BCM or
equal). Objective ``"cmaes"`` (thesis) weights every cell by 1; ``"adaptive"`` by
``max(floor, Phi((threshold - mean) / std))``, the chance that the cell is stiffer than the
majority terrain, so the budget goes where anomalies may be (tmplanner's interest threshold;
thesis 8.2). The penalty is smooth and is 1 up to B (pycma stops on flat fitness); nodes are
clipped into the arena's body margin, and ``e`` (the summed squared distance they were moved
by) keeps the fitness graded where clipping would make it flat.

The trace is computed directly (:class:`LocalTrace`): for leg l with footholds Z and current
posterior Sigma, ``dv(c) = s_c^T (Sigma(Z,Z) + sigma_n^2 I)^-1 s_c`` with ``s_c = Sigma(Z, c)``;
Sigma(Z, c) = k(Z, c) - beta(Z) k(X, c) with the kriging weights ``beta = k(Z, X) K^-1``. Only
cells within the kernel cut-off radius of a foothold and observations with non-negligible
weight enter; everything that depends only on the map (K^-1, k(X, cells) of the local region,
the current layers) is made once per replan. :func:`naive_trace` is the reference that refits
scikit-learn per leg.
"""

import dataclasses
import math

import numpy as np
from scipy.linalg import cho_solve
from scipy.special import ndtr

from tercap_drake import daisy as d
from tercap_drake.gait import Follower, GaitConfig, TripodGait, next_step
from tercap_drake.gp_map import GpMapConfig, cutoff_radius, make_kernel
from tercap_drake.messages import Path, StiffnessMap

OBJECTIVES = ("cmaes", "adaptive")


@dataclasses.dataclass
class PlannerConfig:
    """CMA-ES planner (thesis 7.3 defaults: B 1.5 m, h 0.8 m, n 100, p 10)."""
    objective: str = "cmaes"         # "cmaes" (eq. 12 trace) | "adaptive" (weighted trace)
    budget: float = 1.5              # B: local path budget [m]
    horizon: float = 0.8             # h: local end this far along P_g [m]
    iterations: int = 100            # n: CMA-ES iterations per replan
    population: int = 10             # p: candidates per iteration
    seed: int = 1                    # pycma seed (0 would mean time-based: refused)
    nodes: int = 3                   # intermediate nodes optimised per local path
    sigma0: float = 0.3              # initial CMA-ES step, in units of B/2
    penalty_weight: float = 20.0     # w_p of the budget penalty
    lane_spacing: float = 0.0        # P_g lane spacing [m]; 0: 2 (stance radius + max detour)
    coverage_spacing: float = 0.5    # lane spacing of the thesis' predetermined lawnmower [m]
    body_margin: float = 0.6         # nodes stay this far inside the arena (feet inside) [m]
    distance_budget: float = 0.0     # total distance to walk [m]; 0: until P_g ends
    adaptive_threshold: float = 0.5  # rho below this counts as stiffer than the majority
    adaptive_floor: float = 0.05     # smallest cell weight of the adaptive objective
    cell_tol: float = 1e-2           # cells where the prior kernel is below this are skipped
    obs_tol: float = 1e-4            # observations with kriging weight below this are skipped

    def validate(self) -> "PlannerConfig":
        if self.objective not in OBJECTIVES:
            raise ValueError(f"objective must be one of {OBJECTIVES}, got {self.objective!r}")
        if self.seed <= 0:
            raise ValueError("seed must be a positive integer (pycma treats 0 as time-based)")
        if min(self.budget, self.horizon, self.iterations, self.population, self.nodes) <= 0:
            raise ValueError("budget, horizon, iterations, population and nodes must be positive")
        return self

    def lanes(self, stance_radius: float = d.NOMINAL_STANCE_RADIUS) -> float:
        """P_g lane spacing: explicit, or two swath half-widths (feet + largest local detour)."""
        if self.lane_spacing > 0:
            return self.lane_spacing
        detour = math.sqrt(max((self.budget / 2) ** 2 - (self.horizon / 2) ** 2, 0.0))
        return 2.0 * (stance_radius + detour)


# ------------------------------------------------------------------------- kinematic gait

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
        out = []
        for a, b in zip(bounds[:-1], bounds[1:]):
            pz = np.vstack([[x0, y0, yaw0], poses[a:b]])
            t = state.time + self.half_cycle_s * np.arange(b - a) + self.swing_s
            fh = Footholds(fh_all.xy[3 * a:3 * b], fh_all.legs[3 * a:3 * b], np.repeat(t, 3), pz)
            feet = state.feet_B if b == a else None  # (fast mode does not track the feet)
            out.append((fh, WalkState(tuple(pz[-1]), int(swings[b - 1]) if b > a else state.swing_tripod,
                                      feet, state.time + (b - a) * self.half_cycle_s)))
        return out

    def _footholds(self, poses, td, swings, t0) -> Footholds:
        """Touch-down points in M from the end pose of each half cycle and the targets in B."""
        h = len(swings)
        legs = np.array([d.TRIPODS[s] for s in swings], int).reshape(h, 3)
        c, s = np.cos(poses[1:, 2])[:, None], np.sin(poses[1:, 2])[:, None]
        px = np.take_along_axis(td[:, :, 0], legs, 1)
        py = np.take_along_axis(td[:, :, 1], legs, 1)
        xy = np.stack([poses[1:, :1] + c * px - s * py, poses[1:, 1:2] + s * px + c * py], -1)
        t = t0 + self.half_cycle_s * np.arange(h) + self.swing_s
        return Footholds(xy.reshape(-1, 2), legs.ravel(), np.repeat(t, 3), poses)


# ------------------------------------------------------------------------- the objective

def _matern(r: np.ndarray, nu: float) -> np.ndarray:
    """Unit-variance Matern of the scaled distance r = d / length_scale (in place-friendly)."""
    if nu == 0.5:
        return np.exp(-r)
    if nu == 1.5:
        a = r * math.sqrt(3.0)
        return (1.0 + a) * np.exp(-a)
    if nu == 2.5:
        a = r * math.sqrt(5.0)
        return (1.0 + a + a * a / 3.0) * np.exp(-a)
    raise ValueError(f"LocalTrace supports Matern nu 0.5, 1.5, 2.5, got {nu}")


def _kern(A: np.ndarray, B: np.ndarray, ls: float, nu: float) -> np.ndarray:
    d2 = (A[:, None, 0] - B[None, :, 0]) ** 2 + (A[:, None, 1] - B[None, :, 1]) ** 2
    return _matern(np.sqrt(d2) / ls, nu)


def cell_weights(smap: StiffnessMap, cfg: PlannerConfig) -> np.ndarray | None:
    """Per-cell weights of the objective: None (all 1) for "cmaes"; for "adaptive" the chance
    that the cell's rho is below the threshold, floored so unexplored cells still count."""
    if cfg.objective != "adaptive":
        return None
    std = np.maximum(np.asarray(smap.std, float), 1e-9)
    return np.maximum(ndtr((cfg.adaptive_threshold - np.asarray(smap.mean, float)) / std),
                      cfg.adaptive_floor)


def combine_var(var: np.ndarray, v0, gp: GpMapConfig) -> np.ndarray:
    """Combined latent variance of per-layer variances ``var`` (L, ...), as ``StiffnessGpMap``."""
    if not gp.per_leg:
        return var[0]
    if gp.combine == "equal":
        return var.mean(axis=0)
    floor = 1e-12 * v0
    prec = np.sum(1.0 / np.maximum(var, floor), axis=0) - (len(var) - 1) / v0
    return 1.0 / np.maximum(prec, 1.0 / v0)


def map_layers_var(smap: StiffnessMap, gp: GpMapConfig) -> np.ndarray:
    """Per-layer latent variances (L, ny, nx) of a snapshot (one layer for a single GP)."""
    std = np.asarray(smap.leg_std if gp.per_leg else smap.std, float)
    var = std ** 2 - (gp.noise if gp.std_includes_noise else 0.0)
    return np.maximum(var.reshape((-1,) + np.shape(smap.mean)), 0.0)


class LocalTrace:
    """Weighted trace of the combined map after fantasy footholds, exact up to the kernel
    cut-offs ``cell_tol`` (cells farther than where the prior kernel falls below it) and
    ``obs_tol`` (observations whose whitened kriging weight is below it). Built once per replan
    from a snapshot whose ``model`` is the live GP map (valid for its first ``leg_n_obs``
    observations per leg; ``model=None`` means no observations). Only observations within the
    cut-off of ``box`` (x0, x1, y0, y1; default the whole map) are prepared: footholds must lie
    in it. Cell arrays are the map grid padded by one window, where weights are zero."""

    def __init__(self, smap: StiffnessMap, gp: GpMapConfig | None = None, box=None,
                 weights=None, cell_tol: float = 1e-2, obs_tol: float = 3e-3):
        model = smap.model
        gp = gp or (model.cfg if model is not None else GpMapConfig())
        self.gp, self.ls, self.nu, self.obs_tol = gp, float(gp.length_scale), float(gp.nu), obs_tol
        self.sn2 = gp.noise + (model.fields[0].alpha if model is not None else 1e-10)
        gx, gy = np.asarray(smap.x, float), np.asarray(smap.y, float)
        self.res = res = float(gx[1] - gx[0])
        self.rc = cutoff_radius(make_kernel(gp), cell_tol)
        self.hw = hw = int(math.ceil((self.rc + res / math.sqrt(2)) / res))
        self.x0, self.y0 = gx[0] - hw * res, gy[0] - hw * res  # padded grid origin
        var = map_layers_var(smap, gp)
        self.v0 = v0 = 1.0  # unit-variance Matern
        w = np.ones(var.shape[1:]) if weights is None else np.asarray(weights, float)
        vcomb = combine_var(var, v0, gp)
        self.trace0 = float(np.sum(w * (vcomb + (gp.noise if gp.std_includes_noise else 0.0))))
        pad = ((hw, hw), (hw, hw))
        self.var = np.stack([np.pad(v, pad, constant_values=v0) for v in var])
        self.w, self.vcomb = np.pad(w, pad), np.pad(vcomb, pad, constant_values=v0)
        self.floor = 1e-12 * v0
        self.inv = 1.0 / np.maximum(self.var, self.floor)
        self.prec = np.sum(self.inv, 0) - (len(var) - 1) / v0
        self.box = box if box is not None else (gx[0], gx[-1], gy[0], gy[-1])
        obs = []
        for i in range(len(var)):
            n0 = smap.leg_n_obs[i] if model is not None else 0
            X = np.array(model.fields[i].X[:n0]) if n0 else np.zeros((0, 2))
            Kinv = cho_solve((np.array(model.fields[i].L[:n0, :n0]), True), np.eye(n0)) if n0 else np.zeros((0, 0))
            obs.append((X, Kinv))
        self._set_obs(obs)

    def _set_obs(self, obs) -> None:
        """Observations per layer, those near the box first, padded to a common count with far
        dummies (zero rows of K^-1); k(x, cells) of the near ones on the padded grid."""
        bx0, bx1, by0, by1 = self.box
        L, lim = len(obs), 2 * self.rc + 2 * self.res
        prepared = []
        for X, Kinv in obs:
            dx = np.maximum(0.0, np.maximum(bx0 - X[:, 0], X[:, 0] - bx1))
            dy = np.maximum(0.0, np.maximum(by0 - X[:, 1], X[:, 1] - by1))
            far = np.hypot(dx, dy) > lim
            order = np.argsort(far, kind="stable")
            prepared.append((X[order], Kinv[np.ix_(order, order)], int(np.sum(~far))))
        self.n = n = max([len(o[0]) for o in prepared] + [1])
        self.m = m = max([o[2] for o in prepared] + [1])
        self.X = np.full((L, n, 2), 1e5) + 10.0 * np.arange(n)[None, :, None]
        self.Kinv = np.zeros((L, n, n))
        self.KXR = np.zeros((L, m) + self.var.shape[1:], np.float32)
        self.n_near = [o[2] for o in prepared]
        for i, (X, Kinv, nn) in enumerate(prepared):
            self.X[i, :len(X)], self.Kinv[i, :len(X), :len(X)] = X, Kinv
            if nn:
                bw, r, c = self._windows(X[:nn])
                w = bw.shape[1]
                for j in range(nn):
                    self.KXR[i, j, r[j]:r[j] + w, c[j]:c[j] + w] = bw[j]

    def _windows(self, Z: np.ndarray):
        """Kernel windows (F, w, w) float32 around points Z, and their origins (rows, cols)."""
        hw, res, ls = self.hw, self.res, self.ls
        w = 2 * hw + 1  # (a point off the map gets the nearest window on the padded grid)
        r = np.clip(np.rint((Z[:, 1] - self.y0) / res).astype(int) - hw, 0, self.var.shape[1] - w)
        c = np.clip(np.rint((Z[:, 0] - self.x0) / res).astype(int) - hw, 0, self.var.shape[2] - w)
        off = np.arange(2 * hw + 1)
        dy = ((self.y0 + res * (r[:, None] + off)) - Z[:, 1:2]).astype(np.float32) / np.float32(ls)
        dx = ((self.x0 + res * (c[:, None] + off)) - Z[:, 0:1]).astype(np.float32) / np.float32(ls)
        a = np.square(dy)[:, :, None] + np.square(dx)[:, None, :]
        np.sqrt(a, out=a)
        if self.nu != 1.5:
            return _matern(a, self.nu), r, c
        a *= np.float32(math.sqrt(3.0))
        e = np.exp(-a)
        a += 1.0
        a *= e
        return a, r, c

    def __call__(self, xy, legs) -> float:
        """Tr_w after adding footholds ``xy`` (F, 2) made by ``legs`` (F,)."""
        return float(self.batch([(xy, legs)])[0])

    def batch(self, cands) -> np.ndarray:
        """Tr_w for each candidate ``(xy, legs)`` of a list (one CMA-ES generation at a time:
        the dense algebra of all layers and candidates runs batched)."""
        return np.array([self.trace0 + self._combine(p) for p in self._parts(cands)])

    def _parts(self, cands) -> list:
        """Per candidate, the variance reductions of its layers: [(layer, (row0, col0, dv))]."""
        L, P = len(self.var), len(cands)
        groups = []
        for xy, lg in cands:
            xy = np.asarray(xy, float).reshape(-1, 2)
            lg = np.asarray(lg, int) if self.gp.per_leg else np.zeros(len(xy), int)
            groups.append([xy[lg == i] for i in range(L)])
        K = max([len(Z) for g in groups for Z in g] + [1])
        Zp = np.full((L, P, K, 2), 2e5) + 10.0 * np.arange(K)[:, None]
        for c, g in enumerate(groups):
            for i, Z in enumerate(g):
                Zp[i, c, :len(Z)] = Z
        ls, nu = self.ls, self.nu
        A = _matern(np.sqrt((Zp[..., :, None, 0] - Zp[..., None, :, 0]) ** 2
                            + (Zp[..., :, None, 1] - Zp[..., None, :, 1]) ** 2) / ls, nu)
        Zf = Zp.reshape(L, P * K, 2)
        Kzx = _matern(np.sqrt((Zf[:, :, None, 0] - self.X[:, None, :, 0]) ** 2
                              + (Zf[:, :, None, 1] - self.X[:, None, :, 1]) ** 2) / ls, nu)
        Bt = Kzx @ self.Kinv                                   # (L, P K, n) kriging weights
        A -= np.einsum("lpkn,lpjn->lpkj", Bt.reshape(L, P, K, -1), Kzx.reshape(L, P, K, -1))
        A[..., np.arange(K), np.arange(K)] += self.sn2
        Li = np.linalg.inv(np.linalg.cholesky(A))              # (L, P, K, K)
        M = np.concatenate([Li, -(Li @ Bt.reshape(L, P, K, -1)[..., :self.m])], axis=3).astype(np.float32)
        keep = np.abs(M[..., K:]).max(axis=2) > self.obs_tol    # (L, P, m)
        real = [(i, c) for c in range(P) for i in range(L) if len(groups[c][i])]
        parts = [[] for _ in range(P)]
        if not real:
            return parts
        Kw, R, Cc = self._windows(np.concatenate([groups[c][i] for i, c in real]))
        w = Kw.shape[1]
        ks = np.array([len(groups[c][i]) for i, c in real])
        st = np.concatenate([[0], np.cumsum(ks)[:-1]])
        bounds = np.column_stack([np.minimum.reduceat(R, st), np.minimum.reduceat(Cc, st),
                                  np.maximum.reduceat(R, st) + w, np.maximum.reduceat(Cc, st) + w]).tolist()
        near = [np.nonzero(keep[i, c, :self.n_near[i]])[0] for i, c in real]
        for b, ((i, c), (r0, c0, r1, c1), p) in enumerate(zip(real, bounds, near)):
            k, pos = int(ks[b]), int(st[b])
            S = np.zeros((k, r1 - r0, c1 - c0), np.float32)
            for j, (rr, cc) in enumerate(zip(R[pos:pos + k] - r0, Cc[pos:pos + k] - c0)):
                S[j, rr:rr + w, cc:cc + w] = Kw[pos + j]
            T = M[i, c, :k, :k] @ S.reshape(k, -1)
            if len(p):
                T += M[i, c][:k, K + p] @ self.KXR[i][p, r0:r1, c0:c1].reshape(len(p), -1)
            parts[c].append((i, (r0, c0, np.einsum("ij,ij->j", T, T).reshape(r1 - r0, c1 - c0))))
        return parts

    def _combine(self, parts) -> float:
        """Change of Tr_w from per-layer variance reductions (layer, (row0, col0, dv))."""
        if not parts:
            return 0.0
        if not self.gp.per_leg or self.gp.combine == "equal":
            dtr = 0.0
            for i, (r0, c0, dv) in parts:
                sl = (slice(r0, r0 + dv.shape[0]), slice(c0, c0 + dv.shape[1]))
                old = self.var[(i,) + sl]
                dtr += float(np.sum(self.w[sl] * (np.maximum(old - dv, 0.0) - old)))
            return dtr / len(self.var)
        R0, C0 = min(p[1][0] for p in parts), min(p[1][1] for p in parts)
        R1 = max(p[1][0] + p[1][2].shape[0] for p in parts)
        C1 = max(p[1][1] + p[1][2].shape[1] for p in parts)
        prec = self.prec[R0:R1, C0:C1].copy()
        for i, (r0, c0, dv) in parts:
            h, wd = dv.shape
            sl = (i, slice(r0, r0 + h), slice(c0, c0 + wd))
            d = np.subtract(self.var[sl], dv)
            np.maximum(d, self.floor, out=d)
            np.reciprocal(d, out=d)
            d -= self.inv[sl]
            prec[r0 - R0:r0 - R0 + h, c0 - C0:c0 - C0 + wd] += d
        np.maximum(prec, 1.0 / self.v0, out=prec)
        np.reciprocal(prec, out=prec)
        prec -= self.vcomb[R0:R1, C0:C1]
        return float(np.vdot(self.w[R0:R1, C0:C1], prec))


def naive_trace(smap: StiffnessMap, xy, legs, gp: GpMapConfig | None = None, weights=None) -> float:
    """Reference for :class:`LocalTrace`: refit scikit-learn's GaussianProcessRegressor
    (optimizer=None, the map's kernel + WhiteKernel) per leg with the fantasy footholds added,
    predict the std over the grid, combine the legs like the map and sum (weighted) std^2."""
    from sklearn.gaussian_process import GaussianProcessRegressor
    from tercap_drake.gp_map import sklearn_kernel
    model = smap.model
    gp = gp or (model.cfg if model is not None else GpMapConfig())
    G = np.stack(np.meshgrid(smap.x, smap.y), -1).reshape(-1, 2)
    shape = np.shape(smap.mean)
    xy = np.asarray(xy, float).reshape(-1, 2)
    legs = np.asarray(legs, int) if gp.per_leg else np.zeros(len(xy), int)
    var = []
    for i in range(gp.num_legs if gp.per_leg else 1):
        n0 = smap.leg_n_obs[i] if model is not None else 0
        X = np.vstack([np.asarray(model.fields[i].X[:n0]) if n0 else np.zeros((0, 2)), xy[legs == i]])
        if len(X) == 0:
            var.append(np.ones(shape))
            continue
        reg = GaussianProcessRegressor(sklearn_kernel(gp), optimizer=None).fit(X, np.zeros(len(X)))
        std = reg.predict(G, return_std=True)[1]
        var.append(np.maximum(std ** 2 - gp.noise, 0.0).reshape(shape))
    v = combine_var(np.array(var), 1.0, gp)
    w = np.ones(shape) if weights is None else np.asarray(weights, float)
    return float(np.sum(w * (v + (gp.noise if gp.std_includes_noise else 0.0))))


# ------------------------------------------------------------------------- paths and penalty

def budget_penalty(length, budget: float, weight: float):
    """1 up to the budget, then 1 + weight ((length - budget) / budget)^2: smooth (C1), no
    plateau. ``length`` may be an array."""
    over = np.maximum(np.asarray(length, float) - budget, 0.0) / budget
    return 1.0 + weight * over * over


def polyline_length(nodes) -> float:
    a = np.asarray(nodes, float)
    return float(np.sum(np.hypot(*np.diff(a[:, :2], axis=0).T))) if len(a) > 1 else 0.0


def cut_at(nodes, length: float) -> np.ndarray:
    """The polyline's first ``length`` metres (a new end node where the cut falls)."""
    a = np.asarray(nodes, float)
    seg = np.hypot(*np.diff(a[:, :2], axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    if length >= cum[-1]:
        return a.copy()
    i = int(np.searchsorted(cum, length, "right")) - 1
    f = (length - cum[i]) / seg[i] if seg[i] > 0 else 0.0
    return np.vstack([a[:i + 1], [a[i, 0] + f * (a[i + 1, 0] - a[i, 0]), a[i, 1] + f * (a[i + 1, 1] - a[i, 1]), a[i + 1, 2]]])


def point_at(nodes, s: float) -> np.ndarray:
    """(x, y, yaw) at arc length s along the polyline (yaw of the segment's end node)."""
    return cut_at(nodes, s)[-1]


def lawnmower_lanes(size, start, spacing: float, margin: float, centred: bool) -> np.ndarray:
    """Boustrophedon over the arena from the start pose, heading kept. ``centred``: lanes in the
    middle of strips ``~spacing`` wide (P_g); else lanes from ``margin`` to the far side about
    ``spacing`` apart (the thesis' predetermined coverage path). Lanes run along x."""
    from tercap_drake.paths import lawnmower
    W, H = (float(v) for v in size)
    sx, sy, yaw = (float(v) for v in start)
    lo, hi = margin, H - margin
    if centred:
        n = max(1, int(round(H / spacing)))
        ys = np.clip((np.arange(n) + 0.5) * H / n, lo, hi)
    else:
        n = max(1, int(round((hi - lo) / spacing)) + 1)
        ys = np.linspace(lo, hi, n)
    gap = (ys[-1] - ys[0]) / (len(ys) - 1) if len(ys) > 1 else 1.0
    corner = (0 if sx < W / 2 else 1, 0 if sy < H / 2 else 1)
    nodes = np.vstack([[sx, sy, yaw], lawnmower(margin, W - margin, ys[0], ys[-1] + 1e-12, gap,
                                                 start_corner=corner, heading=yaw)])
    keep = np.concatenate([[True], np.hypot(*np.diff(nodes[:, :2], axis=0).T) > 1e-9])
    return nodes[keep]


# ------------------------------------------------------------------------- CMA-ES core

@dataclasses.dataclass
class LocalPlan:
    """Result of one replan: the path nodes, its predicted footholds and the CMA-ES record."""
    nodes: np.ndarray
    objective: float
    trace: float
    evaluations: int
    iterations: int


class LocalPlanner:
    """CMA-ES over the intermediate nodes of one local path from ``start`` to ``end``.

    A candidate x (2 * nodes numbers in [-1, 1]) places node i at the point (i+1)/(nodes+1)
    of the way from start to end, moved by (B/2) (x_along, x_lateral); nodes are kept inside
    the arena's body margin (with a smooth penalty on how far they had to be moved, see
    :meth:`fitness`). Every node has the end's heading."""

    def __init__(self, cfg: PlannerConfig, walker: KinematicGait, arena_size, gp: GpMapConfig | None = None):
        self.cfg, self.walker, self.gp = cfg.validate(), walker, gp
        self.lo = np.array([cfg.body_margin, cfg.body_margin])
        self.hi = np.asarray(arena_size, float) - cfg.body_margin

    def nodes(self, x, start, end, budget: float, excess: bool = False):
        """Path nodes (N, 3) of candidate x; ``x`` (P, 2 nodes) gives (P, N, 3). With
        ``excess`` also the sum of squared distances [m^2] by which the nodes had to be pulled
        into the arena (the objective grows with it: clipping alone would make plateaus)."""
        s, e = np.asarray(start, float)[:2], np.asarray(end, float)
        dv = e[:2] - s
        L = math.hypot(*dv)
        u = dv / L if L > 1e-9 else np.array([math.cos(e[2]), math.sin(e[2])])
        v = np.array([-u[1], u[0]])
        m = self.cfg.nodes
        X = np.asarray(x, float)
        x3 = X.reshape(-1, m, 2)
        f = (np.arange(m) + 1.0) / (m + 1)
        free = s + f[:, None] * dv + 0.5 * budget * (x3[..., :1] * u + x3[..., 1:] * v)
        mid = np.clip(free, self.lo, self.hi)
        P = len(x3)
        xy = np.concatenate([np.broadcast_to(s, (P, 1, 2)), mid, np.broadcast_to(e[:2], (P, 1, 2))], axis=1)
        out = np.concatenate([xy, np.full((P, m + 2, 1), e[2])], axis=2)
        out = out if X.ndim > 1 else out[0]
        return (out, np.sum((free - mid) ** 2, axis=(1, 2))) if excess else out

    def fitness(self, obj: "LocalTrace", X, state: WalkState, end, budget: float):
        """(f, Tr_w) of candidates X (P, 2 nodes): the trace after their footholds times the
        budget penalty times the arena penalty (1 + w_p e / B^2)."""
        N, out = self.nodes(X, state.pose, end, budget, excess=True)
        walks = self.walker.walk_many(N, state)
        tr = obj.batch([(fh.xy, fh.legs) for fh, _ in walks])
        length = np.hypot(*np.moveaxis(np.diff(N[..., :2], axis=1), -1, 0)).sum(axis=1)
        w = self.cfg.penalty_weight
        return tr * budget_penalty(length, budget, w) * (1.0 + w * out / (budget * budget)), tr

    def plan(self, smap: StiffnessMap, state: WalkState, end, budget: float | None = None,
             seed: int | None = None, history: list | None = None) -> LocalPlan:
        """Optimise the local path. ``history``, if given, receives one (iteration, candidate
        node arrays (P, N, 3), fitness (P,)) per CMA-ES generation (for figures like Fig 32)."""
        import cma
        from threadpoolctl import threadpool_limits
        cfg = self.cfg
        B = cfg.budget if budget is None else budget
        start = np.asarray(state.pose, float)
        reach = 0.75 * B + d.NOMINAL_STANCE_RADIUS + self.walker.config.max_step
        box = (min(start[0], end[0]) - reach, max(start[0], end[0]) + reach,
               min(start[1], end[1]) - reach, max(start[1], end[1]) + reach)
        with threadpool_limits(1):
            obj = LocalTrace(smap, self.gp, box, cell_weights(smap, cfg), cfg.cell_tol, cfg.obs_tol)

            def evaluate(X):
                return self.fitness(obj, np.asarray(X), state, end, B)

            x0 = np.zeros(2 * cfg.nodes)
            f0, t0 = evaluate(x0[None])
            opts = {"popsize": cfg.population, "maxiter": cfg.iterations, "bounds": [-1.0, 1.0],
                    "seed": cfg.seed if seed is None else seed, "verbose": -9, "verb_log": 0, "verb_disp": 0}
            es = cma.CMAEvolutionStrategy(x0, cfg.sigma0, opts)
            best = (float(f0[0]), x0, float(t0[0]))
            n_eval = 1
            while not es.stop():
                X = es.ask()
                f, tr = evaluate(X)
                es.tell(X, f.tolist())
                if history is not None:
                    history.append((es.countiter, self.nodes(np.asarray(X), start, end, B), np.asarray(f)))
                n_eval += len(X)
                i = int(np.argmin(f))
                if f[i] < best[0]:
                    best = (float(f[i]), np.array(X[i]), float(tr[i]))
        return LocalPlan(self.nodes(best[1], start, end, B), best[0], best[2], n_eval, es.countiter)


# ------------------------------------------------------------------------- planners

MIN_PATH = 0.05  # [m] budget left below which no further path is planned


class CmaesPlanner:
    """The informative planner (thesis 7.3): P_g in pieces of ``horizon``, each local path
    planned by CMA-ES from the robot's pose; finished when P_g ends or when the distance budget
    is spent (the last path is cut at the budget and marked final). Objective ``"cmaes"`` or
    ``"adaptive"`` per ``cfg.objective``. Replan k uses CMA-ES seed ``cfg.seed + k``."""

    def __init__(self, cfg: PlannerConfig, arena_size, start_pose, gait: GaitConfig | None = None,
                 gp: GpMapConfig | None = None):
        self.cfg = cfg.validate()
        self.walker = KinematicGait(gait)
        self.local = LocalPlanner(cfg, self.walker, arena_size, gp)
        self.global_path = lawnmower_lanes(arena_size, start_pose, cfg.lanes(self.walker.config.stance_radius),
                                           cfg.body_margin, centred=True)
        self.total = polyline_length(self.global_path)
        self.progress, self.replans, self.swing_tripod = 0.0, 0, 1
        self.last: LocalPlan | None = None

    def next_path(self, smap: StiffnessMap, pose, walked: float):
        """(nodes (N, 3), final) for the next local path, or None when nothing is left."""
        cfg = self.cfg
        left = math.inf if cfg.distance_budget <= 0 else cfg.distance_budget - walked
        if self.progress >= self.total - 1e-6 or left <= MIN_PATH:
            return None
        B = min(cfg.budget, left)
        adv = min(cfg.horizon, B, self.total - self.progress)
        end = point_at(self.global_path, self.progress + adv)
        state = WalkState(tuple(float(v) for v in pose), self.swing_tripod)
        self.last = self.local.plan(smap, state, end, B, seed=cfg.seed + self.replans)
        nodes = cut_at(self.last.nodes, left)
        self.progress += adv
        self.replans += 1
        final = self.progress >= self.total - 1e-6 or left - polyline_length(nodes) <= MIN_PATH
        (_, end_state), = self.walker.walk_many([nodes], state, final=final)
        self.swing_tripod = end_state.swing_tripod
        return nodes, final


class LawnmowerPlanner:
    """The thesis' predetermined coverage path (6.3, Figs 27 and 29): a fine lawnmower over the
    arena from the start pose, emitted once and cut at the distance budget."""

    def __init__(self, cfg: PlannerConfig, arena_size, start_pose):
        self.cfg = cfg
        self.nodes = lawnmower_lanes(arena_size, start_pose, cfg.coverage_spacing, cfg.body_margin, centred=False)
        self.done = False

    def next_path(self, smap, pose, walked: float):
        if self.done:
            return None
        self.done = True
        budget = self.cfg.distance_budget
        return (cut_at(self.nodes, budget - walked) if budget > 0 else self.nodes), True


class WaypointPlanner:
    """Fixed waypoints (x, y, yaw) in M, emitted once from the robot's pose, cut at the budget."""

    def __init__(self, cfg: PlannerConfig, waypoints):
        self.cfg, self.waypoints, self.done = cfg, np.asarray(waypoints, float).reshape(-1, 3), False

    def next_path(self, smap, pose, walked: float):
        if self.done:
            return None
        self.done = True
        nodes = np.vstack([np.asarray(pose, float)[:3], self.waypoints])
        budget = self.cfg.distance_budget
        return (cut_at(nodes, budget - walked) if budget > 0 else nodes), True


PLANNERS = ("cmaes", "adaptive", "lawnmower", "waypoints")


def make_planner(kind: str, cfg: PlannerConfig, arena_size, start_pose, gait: GaitConfig | None = None,
                 gp: GpMapConfig | None = None, waypoints=None):
    """A planner core by name: cmaes | adaptive (CMA-ES with that objective) | lawnmower | waypoints."""
    if kind in ("cmaes", "adaptive"):
        return CmaesPlanner(dataclasses.replace(cfg, objective=kind), arena_size, start_pose, gait, gp)
    if kind == "lawnmower":
        return LawnmowerPlanner(cfg, arena_size, start_pose)
    if kind == "waypoints":
        if waypoints is None:
            raise ValueError("the waypoint planner needs waypoints")
        return WaypointPlanner(cfg, waypoints)
    raise ValueError(f"planner must be one of {PLANNERS}, got {kind!r}")
