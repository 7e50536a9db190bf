"""Fast measurement mode: footholds from the gait geometry, rho from the ground truth plus noise.

Stage: perception stand-in for planner studies (thesis 7.3 studies the planner "in simulation"
on a ground truth environment, Figs 32-33). The physics (contact, EFSM, stiffness extractor,
thesis 5.3-5.4) is skipped: the robot walks the planned path kinematically
(:class:`tercap_drake.planner.KinematicGait` in exact mode: the controller's own follower,
step clamping and reachability shrink, perfect execution), each touch-down is a foothold
measurement drawn from the scenario's ground truth, and the GP map
(:class:`tercap_drake.gp_map.StiffnessGpMap`) and the planner run in closed loop on it.

Noise model (:class:`MeasurementModelConfig`; the defaults are placeholders, to be replaced by
values measured in the physics runs): a footfall is rejected (no measurement, as the
extractor's checks do) with ``reject_prob``; otherwise rho = mix of the soft and stiff score
distributions by ``f``, the fraction of the foot disk (radius 0.025 m) over stiff truth
(rigid surface or buried object), ``rho = (1 - f) N(soft_mean, soft_std) + f N(stiff_mean,
stiff_std)``, clipped at 0: a foot that straddles a boundary gives an intermediate rho (the pink
footholds of thesis Fig. 28).

:func:`run_measurement_model` is the closed loop (planner -> footholds -> map -> planner)
until the planner stops (distance budget or end of its path), scoring the map
(``tercap_drake.map_scoring.score_map`` over the whole arena) at distance checkpoints.
"""

import dataclasses
import math
import time

import numpy as np

from tercap_drake import scenario as scn
from tercap_drake.gait import GaitConfig
from tercap_drake.gp_map import GpMapConfig, Observation, StiffnessGpMap
from tercap_drake.map_scoring import score_map
from tercap_drake.messages import Path
from tercap_drake.planner import KinematicGait, PlannerConfig, WalkState, make_planner, polyline_length


@dataclasses.dataclass
class MeasurementModelConfig:
    """Foothold noise model, measured on the physics runs (tercap explore on majority_mattress,
    after the first gait cycle): 25-30% of footfalls rejected (more over buried plates, whose
    landings are abrupt), soft footfalls rho 0.94 +- 0.15 after clipping at 1 with about 2%
    reading stiffer than 0.5, rigid ground and plates rho = 0."""
    reject_prob: float = 0.25   # soft footfalls the extractor rejects (no measurement)
    stiff_reject_prob: float = 0.35  # the same over rigid ground or a buried object
    soft_mean: float = 1.0      # rho on the majority soft terrain (1 = reference mattress), before clipping
    soft_std: float = 0.15      # its spread
    false_stiff_prob: float = 0.02  # soft footfalls that read uniformly in [0, 0.5)
    stiff_mean: float = 0.0     # rho on rigid ground or over a buried object
    stiff_std: float = 0.05
    foot_radius: float = 0.025  # [m] disk whose stiff fraction mixes the two
    disk_points: int = 3        # rings of the disk sampling (1 + 3 k (k + 1) points)


def _disk_offsets(radius: float, n: int) -> np.ndarray:
    """Points covering a disk evenly (rings of equal area), for the stiff fraction."""
    pts = [(0.0, 0.0)]
    for k in range(1, n + 1):
        r = radius * math.sqrt((k - 0.5) / n)
        m = 6 * k
        a = 2 * math.pi * (np.arange(m) + 0.5 * (k % 2)) / m
        pts += list(zip(r * np.cos(a), r * np.sin(a)))
    return np.array(pts)


def stiff_at(sc: scn.Scenario, xy, table=None) -> np.ndarray:
    """Ground-truth stiffness (rigid surface or buried object) at points (N, 2), vectorised
    like ``scenario.truth_at``: later patches win; outside the arena is the rigid floor."""
    table = table or scn.resolve_materials(sc)
    xy = np.asarray(xy, float).reshape(-1, 2)
    x, y = xy[:, 0], xy[:, 1]
    W, H = sc.arena.size
    rigid = np.full(len(xy), table[sc.default_material].rigid)
    for p in sc.patches:
        inside = (np.abs(x - p.center[0]) <= p.size[0] / 2) & (np.abs(y - p.center[1]) <= p.size[1] / 2)
        rigid[inside] = table[p.material].rigid
    for b in sc.buried:
        rigid |= (np.abs(x - b.center[0]) <= b.size[0] / 2) & (np.abs(y - b.center[1]) <= b.size[1] / 2)
    rigid |= ~((x >= 0) & (x <= W) & (y >= 0) & (y <= H))
    return rigid


class MeasurementModel:
    """Draws foothold measurements (accepted, rho) for touch-down points of one scenario."""

    def __init__(self, sc: scn.Scenario, cfg: MeasurementModelConfig | None = None, seed: int = 0):
        self.sc, self.cfg = sc, cfg or MeasurementModelConfig()
        self.table = scn.resolve_materials(sc)
        self.rng = np.random.default_rng(seed)
        self.disk = _disk_offsets(self.cfg.foot_radius, self.cfg.disk_points)

    def stiff_fraction(self, xy) -> np.ndarray:
        xy = np.asarray(xy, float).reshape(-1, 2)
        pts = (xy[:, None, :] + self.disk[None]).reshape(-1, 2)
        return stiff_at(self.sc, pts, self.table).reshape(len(xy), -1).mean(axis=1)

    def measure(self, xy) -> tuple[np.ndarray, np.ndarray]:
        """(accepted (N,) bool, rho (N,), nan where rejected) for touch-downs at xy (N, 2)."""
        c, n = self.cfg, len(np.asarray(xy).reshape(-1, 2))
        f = self.stiff_fraction(xy)
        soft = self.rng.normal(c.soft_mean, c.soft_std, n)
        false = self.rng.random(n) < c.false_stiff_prob
        soft = np.where(false, 0.5 * self.rng.random(n), soft)
        stiff = self.rng.normal(c.stiff_mean, c.stiff_std, n)
        reject = np.where(f > 0.5, c.stiff_reject_prob, c.reject_prob)
        accepted = self.rng.random(n) >= reject
        rho = np.clip((1.0 - f) * soft + f * stiff, 0.0, 1.0)  # eq. 9 scores lie in [0, 1]
        return accepted, np.where(accepted, rho, np.nan)


def full_lawnmower_length(sc: scn.Scenario, cfg: PlannerConfig | None = None) -> float:
    """Length of the thesis' predetermined lawnmower over the arena from the start pose."""
    from tercap_drake.planner import lawnmower_lanes
    cfg = cfg or PlannerConfig()
    start = (*sc.start.xy, sc.start.yaw)
    return polyline_length(lawnmower_lanes(sc.arena.size, start, cfg.coverage_spacing, cfg.body_margin, False))


def run_measurement_model(sc: scn.Scenario, planner_kind: str, seed: int, budget_m: float,
                          planner_cfg: PlannerConfig | None = None,
                          mm_cfg: MeasurementModelConfig | None = None,
                          gp_cfg: GpMapConfig | None = None, gait: GaitConfig | None = None,
                          checkpoints: int = 10, waypoints=None) -> dict:
    """Closed loop planner -> footholds -> GP map -> planner until the planner stops.

    ``seed`` seeds both the measurement noise and CMA-ES (replan k uses seed + k), so every
    planner sees the same noise stream on the same arena. The map is scored (whole arena) each
    time the distance walked crosses ``k budget_m / checkpoints`` and at the end. Returns
    ``{"rows": [...], "walked_m", "footholds", "replans", "wall_s", "map": StiffnessMap}``;
    each row has ``checkpoint_m, distance_m, recall, rmse, iou_stiff, false_positive_blobs``."""
    t0 = time.perf_counter()
    # Every run stops at budget_m walked; single-path planners get their path with 1 m to
    # spare (a path's walk is a little shorter than its length: the follower cuts corners).
    slack = 0.0 if planner_kind in ("cmaes", "adaptive") else 1.0
    cfg = dataclasses.replace(planner_cfg or PlannerConfig(), seed=int(seed), distance_budget=float(budget_m) + slack)
    gp_cfg = gp_cfg or GpMapConfig()
    truth = scn.ground_truth(sc)
    grid = truth.grid
    gmap = StiffnessGpMap(gp_cfg, grid)
    start = (float(sc.start.xy[0]), float(sc.start.xy[1]), float(sc.start.yaw))
    planner = make_planner(planner_kind, cfg, sc.arena.size, start, gait, gp_cfg, waypoints)
    walker = KinematicGait(gait, exact=True)
    model = MeasurementModel(sc, mm_cfg, seed=seed)
    state, walked, n_fh, replans = WalkState(start), 0.0, 0, 0
    marks = [budget_m * (k + 1) / checkpoints for k in range(checkpoints)]
    rows, all_xy = [], []

    def record(mark, dist):
        gmap.process()
        mean, std = gmap.layers()[:2]
        s = score_map(mean, truth, mask=np.ones(mean.shape, bool))
        rows.append({"checkpoint_m": mark, "distance_m": dist, "recall": s["recall"], "rmse": s["rmse"],
                     "iou_stiff": s["iou_stiff"], "false_positive_blobs": s["false_positive_blobs"],
                     "footholds": n_fh})

    snap = gmap.snapshot()
    while marks:
        out = planner.next_path(snap, state.pose, walked)
        if out is None:
            break
        nodes, final = out
        replans += 1
        fh, state = walker.walk(Path.from_array(nodes, final=final), state)
        step = np.hypot(*np.diff(fh.poses[:, :2], axis=0).T)
        accepted, rho = model.measure(fh.xy)
        for j, d in enumerate(step):
            if not marks:  # budget walked: the run ends here
                break
            for i in range(3 * j, 3 * j + 3):
                if accepted[i]:
                    gmap.push(Observation(float(fh.time[i]), int(fh.legs[i]), float(fh.xy[i, 0]),
                                          float(fh.xy[i, 1]), float(rho[i]), n_fh))
                n_fh += 1
            walked += float(d)
            while marks and walked >= marks[0] - 1e-9:
                record(marks.pop(0), walked)
        all_xy.append(fh.xy)
        gmap.process()
        snap = gmap.snapshot()
        if final:
            break
    for m in marks:  # the planner stopped early: the map stays as it is
        record(m, walked)
    return {"rows": rows, "walked_m": walked, "footholds": n_fh, "replans": replans,
            "wall_s": time.perf_counter() - t0, "map": gmap.snapshot(),
            "foothold_xy": np.concatenate(all_xy) if all_xy else np.zeros((0, 2))}
