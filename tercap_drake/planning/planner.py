"""Informative path planner: CMA-ES over local paths that shrink the GP map's covariance trace.

Stage: planning (thesis 7.1-7.4; objective eq. 12 on the GP of 6.2, eq. 10-11). Pure numpy,
scipy and pycma: no Drake system or context here (``tercap_drake.planning.planner_system`` holds the
LeafSystems; the follower comes from ``tercap_drake.locomotion.gait``, whose module also imports pydrake).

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
equal). Objective ``"cmaes"`` (thesis) weights every cell by 1; ``"cmaes_value_weighted"``
(first called ``"adaptive"``, still accepted; tmplanner's
interest threshold; thesis 8.2) by how ambiguous the cell's call "stiffer than the majority
terrain" still is, ``max(floor, 2 min(P, 1 - P))`` with ``P = Phi((threshold - mean) / std)``
(or by P itself, ``adaptive_weight: stiff``; :func:`planner_objective.cell_weights`), so the
budget goes where anomalies may be and where the map of what was found is still unsure (on 40
development arenas, not those of the study, the level-set weight beat P: docs/commands/sweep.md).
The weights are made once per replan from the snapshot; the objective's cost does not change.
The penalty is smooth and is 1 up to B (pycma stops on flat fitness); nodes are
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

from tercap_drake.config import MAX_SEED, field
from tercap_drake.locomotion.gait import GaitConfig
from tercap_drake.mapping.gp_map import GpMapConfig
from tercap_drake.messages import StiffnessMap

# The kinematic walk and the objective live in their own modules; re-exported here.
from tercap_drake.planning.planner_objective import (  # noqa: F401
    ADAPTIVE_WEIGHTS,
    PLANNER_ALIASES,
    VALUE_WEIGHTED,
    LocalTrace,
    canonical_planner,
    cell_weights,
    combine_var,
    map_layers_var,
    naive_trace,
)
from tercap_drake.planning.planner_walk import (  # noqa: F401
    Footholds,
    KinematicGait,
    WalkState,
    follow_fast,
)
from tercap_drake.robot import daisy as d

OBJECTIVES = ("cmaes", VALUE_WEIGHTED, *PLANNER_ALIASES)


@dataclasses.dataclass
class PlannerConfig:
    """CMA-ES planner (thesis 7.3 defaults: B 1.5 m, h 0.8 m, n 100, p 10)."""
    objective: str = "cmaes"         # "cmaes" (eq. 12 trace) | "cmaes_value_weighted" (alias "adaptive": weighted trace)
    budget: float = field(1.5, max=1000.0)     # B: local path budget [m]
    horizon: float = field(0.8, max=1000.0)    # h: local end this far along P_g [m]
    iterations: int = field(100, max=100_000)  # n: CMA-ES iterations per replan
    population: int = field(10, max=10_000)    # p: candidates per iteration
    seed: int = field(1, max=MAX_SEED)  # pycma seed (0 would mean time-based: refused)
    nodes: int = field(3, max=100)             # intermediate nodes optimised per local path
    sigma0: float = field(0.3, rule="positive")              # initial CMA-ES step, in units of B/2
    penalty_weight: float = field(20.0, rule="non-negative")     # w_p of the budget penalty
    lane_spacing: float = field(0.0, rule="non-negative")        # P_g lane spacing [m]; 0: from the budget (lanes())
    coverage_spacing: float = field(0.5, rule="positive")    # lane spacing of the thesis' predetermined lawnmower [m]
    body_margin: float = field(0.6, rule="non-negative")         # nodes stay this far inside the arena (feet inside) [m]
    # Total distance to walk [m]. 0: a run sets it from planner.budget_fraction of the arena's
    # full lawnmower (tercap_drake.runs.exploration.distance_budget); the core then walks until
    # P_g ends.
    distance_budget: float = field(0.0, rule="non-negative", max=1e5)
    adaptive_threshold: float = field(0.5, rule="in [0, 1]")  # rho below this counts as stiffer than the majority
    adaptive_floor: float = field(0.05, rule="in [0, 1]")     # smallest cell weight of the adaptive objective
    adaptive_weight: str = "level_set"  # "level_set": 2 min(P, 1 - P) | "stiff": P (cell_weights)
    adaptive_explore: float = field(0.0, rule="in [0, 1]")    # share of the distance budget over which the weights ramp in
    cell_tol: float = field(3e-2, rule="in (0, 1)")           # cells where the prior kernel is below this are skipped
    obs_tol: float = field(1e-3, rule="non-negative")            # observations with kriging weight below this are skipped

    def validate(self) -> "PlannerConfig":
        if self.objective not in OBJECTIVES:
            raise ValueError(f"objective must be one of {OBJECTIVES}, got {self.objective!r}")
        if self.adaptive_weight not in ADAPTIVE_WEIGHTS:
            raise ValueError(f"adaptive_weight must be one of {ADAPTIVE_WEIGHTS}, got {self.adaptive_weight!r}")
        if self.seed <= 0:
            raise ValueError("seed must be a positive integer (pycma treats 0 as time-based)")
        if min(self.budget, self.horizon, self.iterations, self.population, self.nodes) <= 0:
            raise ValueError("budget, horizon, iterations, population and nodes must be positive")
        return self

    def coverage_length(self, arena_size, start) -> float:
        """Length of the thesis' predetermined lawnmower (lanes ``coverage_spacing`` apart) over
        the arena from ``start``: what the distance budget and P_g's lanes are measured against."""
        return polyline_length(lawnmower_lanes(arena_size, start, self.coverage_spacing, self.body_margin, False))

    def lanes(self, stance_radius: float = d.NOMINAL_STANCE_RADIUS, arena_size=None, start=None) -> float:
        """P_g lane spacing: explicit (``lane_spacing``), else as close as the distance budget
        lets the local paths cover the arena, between two stance radii (the feet of neighbouring
        lanes meet even where the local paths do not detour) and two swath half-widths (feet plus
        the largest local detour, 2.37 m: the spacing before issue 20).

        A local path walks about B / h metres per metre of P_g, and P_g with lanes s apart is
        about ``coverage_spacing / s`` of the coverage lawnmower's length L, so the budget D is
        spent over the whole arena at s = (B / h) coverage_spacing L / D. Without an arena or a
        budget: two stance radii. Measured (measurement model, 8 random physics arenas, docs/
        unseen-terrain.md): with 2.37 m lanes the planners ended P_g at 0.5-0.8 of L and found
        every plate on 6 of 8 whatever the budget; at 1.1 m (the spacing for the default budget,
        0.9 L) on 8 of 8 by 0.875 L."""
        if self.lane_spacing > 0:
            return self.lane_spacing
        closest = 2.0 * stance_radius
        detour = math.sqrt(max((self.budget / 2) ** 2 - (self.horizon / 2) ** 2, 0.0))
        widest = 2.0 * (stance_radius + detour)
        if arena_size is None or start is None or self.distance_budget <= 0:
            return closest
        full = self.coverage_length(arena_size, start)
        s = (self.budget / self.horizon) * self.coverage_spacing * full / self.distance_budget
        return float(min(max(s, closest), max(widest, closest)))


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
    from tercap_drake.locomotion.paths import lawnmower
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
        tr = obj.batch_flat(*self.walker.touchdowns_many(N, state))
        length = np.hypot(*np.moveaxis(np.diff(N[..., :2], axis=1), -1, 0)).sum(axis=1)
        w = self.cfg.penalty_weight
        return tr * budget_penalty(length, budget, w) * (1.0 + w * out / (budget * budget)), tr

    def objective(self, smap: StiffnessMap, state: WalkState, end, budget: float, progress: float = 1.0) -> "LocalTrace":
        """The replan's trace objective over the region the local path can reach."""
        start = np.asarray(state.pose, float)
        reach = 0.75 * budget + d.NOMINAL_STANCE_RADIUS + self.walker.config.max_step
        box = (min(start[0], end[0]) - reach, max(start[0], end[0]) + reach,
               min(start[1], end[1]) - reach, max(start[1], end[1]) + reach)
        cfg = self.cfg
        return LocalTrace(smap, self.gp, box, cell_weights(smap, cfg, progress), cfg.cell_tol, cfg.obs_tol)

    def best_of(self, smap: StiffnessMap, state: WalkState, end, budget: float, X, progress: float = 1.0) -> LocalPlan:
        """The best of the fixed candidates X (K, 2 nodes) by the CMA-ES fitness (one batch, no search)."""
        from threadpoolctl import threadpool_limits
        X = np.asarray(X, float)
        with threadpool_limits(1):
            f, tr = self.fitness(self.objective(smap, state, end, budget, progress), X, state, end, budget)
        i = int(np.argmin(f))
        return LocalPlan(self.nodes(X[i], state.pose, end, budget), float(f[i]), float(tr[i]), len(X), 0)

    def plan(self, smap: StiffnessMap, state: WalkState, end, budget: float | None = None,
             seed: int | None = None, history: list | None = None, progress: float = 1.0) -> LocalPlan:
        """Optimise the local path. ``history``, if given, receives one (iteration, candidate
        node arrays (P, N, 3), fitness (P,)) per CMA-ES generation (for figures like Fig 32).
        ``progress`` (share of the distance budget walked) feeds the adaptive weights' ramp."""
        import cma
        from threadpoolctl import threadpool_limits
        cfg = self.cfg
        B = cfg.budget if budget is None else budget
        start = np.asarray(state.pose, float)
        with threadpool_limits(1):
            obj = self.objective(smap, state, end, B, progress)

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
        self.global_path = lawnmower_lanes(arena_size, start_pose,
                                           cfg.lanes(self.walker.config.stance_radius, arena_size, start_pose),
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
        progress = walked / cfg.distance_budget if cfg.distance_budget > 0 else self.progress / self.total
        self.last = self.local_plan(smap, state, end, B, progress)
        nodes = cut_at(self.last.nodes, left)
        self.progress += adv
        self.replans += 1
        final = self.progress >= self.total - 1e-6 or left - polyline_length(nodes) <= MIN_PATH
        (_, end_state), = self.walker.walk_many([nodes], state, final=final)
        self.swing_tripod = end_state.swing_tripod
        return nodes, final


    def local_plan(self, smap, state: WalkState, end, budget: float, progress: float) -> LocalPlan:
        """This replan's local path: CMA-ES (seed ``cfg.seed + replans``)."""
        return self.local.plan(smap, state, end, budget, seed=self.cfg.seed + self.replans, progress=progress)


def greedy_candidates(nodes: int, offsets: int = 9) -> np.ndarray:
    """The greedy planner's fixed local paths (K, 2 nodes), in the units of a CMA-ES candidate:
    the straight path, and ``offsets`` lateral offsets in [-1, 1] (x B/2) applied either to all
    intermediate nodes (a parallel detour) or along a half sine (a bulge), 2 (offsets - 1) + 1."""
    a = np.linspace(-1.0, 1.0, offsets)
    a = a[np.abs(a) > 1e-12]
    f = np.sin(math.pi * (np.arange(nodes) + 1.0) / (nodes + 1))
    out = [np.zeros(2 * nodes)]
    for shape in (np.ones(nodes), f):
        for v in a:
            x = np.zeros((nodes, 2))
            x[:, 1] = v * shape
            out.append(x.ravel())
    return np.array(out)


class GreedyPlanner(CmaesPlanner):
    """Baseline: P_g in pieces like :class:`CmaesPlanner`, each local path the best, by the
    same objective (``cfg.objective``'s trace x penalties), of the fixed candidates of
    :func:`greedy_candidates`: one step ahead, no search (17 evaluations instead of n p)."""

    def __init__(self, *a, **k):
        super().__init__(*a, **k)
        self.candidates = greedy_candidates(self.cfg.nodes)

    def local_plan(self, smap, state: WalkState, end, budget: float, progress: float) -> LocalPlan:
        return self.local.best_of(smap, state, end, budget, self.candidates, progress)


class RandomPlanner(CmaesPlanner):
    """Baseline: P_g in pieces like :class:`CmaesPlanner`, each local path's intermediate nodes
    drawn uniformly (a CMA-ES candidate in [-1, 1]^(2 nodes), nodes kept inside the arena's body
    margin: reachable); a draw longer than the local budget B is shrunk towards the straight
    path until it fits (bisection on the scale).
    Replan k draws from ``numpy.random.default_rng((cfg.seed, k))``: the map plays no part."""

    def local_plan(self, smap, state: WalkState, end, budget: float, progress: float) -> LocalPlan:
        rng = np.random.default_rng((self.cfg.seed, self.replans))
        x = rng.uniform(-1.0, 1.0, 2 * self.cfg.nodes)
        length = lambda s: polyline_length(self.local.nodes(s * x, state.pose, end, budget))  # noqa: E731
        lo, hi = 0.0, 1.0
        if length(1.0) > budget:  # too long: the largest shrink of the draw towards the straight path that fits
            for _ in range(30):
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if length(mid) <= budget else (lo, mid)
        else:
            lo = 1.0
        return LocalPlan(self.local.nodes(lo * x, state.pose, end, budget), math.nan, math.nan, 0, 0)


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


#: planners that follow P_g in local paths (their last path is cut at the distance budget)
LOCAL_PLANNERS = ("cmaes", VALUE_WEIGHTED, "greedy", "random")
PLANNERS = (*LOCAL_PLANNERS, "lawnmower", "waypoints", *PLANNER_ALIASES)


def make_planner(kind: str, cfg: PlannerConfig, arena_size, start_pose, gait: GaitConfig | None = None,
                 gp: GpMapConfig | None = None, waypoints=None):
    """A planner core by name: cmaes | cmaes_value_weighted (alias adaptive; CMA-ES with that
    objective) | greedy | random (the baselines, on the thesis objective) | lawnmower | waypoints."""
    kind = canonical_planner(kind)
    if kind in ("cmaes", VALUE_WEIGHTED):
        return CmaesPlanner(dataclasses.replace(cfg, objective=kind), arena_size, start_pose, gait, gp)
    if kind in ("greedy", "random"):
        cls = GreedyPlanner if kind == "greedy" else RandomPlanner
        return cls(dataclasses.replace(cfg, objective="cmaes"), arena_size, start_pose, gait, gp)
    if kind == "lawnmower":
        return LawnmowerPlanner(cfg, arena_size, start_pose)
    if kind == "waypoints":
        if waypoints is None:
            raise ValueError("the waypoint planner needs waypoints")
        return WaypointPlanner(cfg, waypoints)
    raise ValueError(f"planner must be one of {PLANNERS}, got {kind!r}")
