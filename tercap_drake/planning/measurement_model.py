"""Fast measurement mode: footholds from the gait geometry, rho from the ground truth plus noise.

Stage: perception stand-in for planner studies (thesis 7.3 studies the planner "in simulation"
on a ground truth environment, Figs 32-33). The physics (contact, EFSM, stiffness extractor,
thesis 5.3-5.4) is skipped: the robot walks the planned path kinematically
(:class:`tercap_drake.planning.planner.KinematicGait` in exact mode: the controller's own follower,
step clamping and reachability shrink, perfect execution), each touch-down is a foothold
measurement drawn from the scenario's ground truth, and the GP map
(:class:`tercap_drake.mapping.gp_map.StiffnessGpMap`) and the planner run in closed loop on it.

Noise model (:class:`MeasurementModelConfig`), fitted by :func:`fit_noise` to the footfalls of
the physics runs in ``notebooks/data`` (``mixed_terrain`` and ``majority_mattress`` lawnmowers,
thesis 6.3 experiments 1 and 2; each leg's first two footfalls, the start-up, left out): let
``f`` be the fraction of the foot disk (radius 0.025 m) over stiff truth (rigid surface or buried
object). A footfall is rejected (no measurement, as the extractor's checks 1-4 of thesis 5.4.1
do) with ``reject_prob`` when ``f = 0``, ``stiff_reject_prob`` when ``f = 1`` and
``edge_reject_prob`` in between. An accepted foot reads stiff with probability
``min(1, f / edge_full)`` (in the physics a foot that rests on a plank's edge at all is carried
by it: the stiffest support dominates, it does not average); a stiff reading is
N(stiff_mean, stiff_std) on a rigid surface (0: the extractor scales K far beyond the reference
to rho = 0) and N(buried_mean, buried_std) over a buried plate (the mattress above it stays in
the load path); a soft reading is N(soft_mean, soft_std), except with ``false_stiff_prob`` a
uniform value in [0, 0.5); rho is clipped into [0, 1] like eq. 9's scores.

:func:`run_measurement_model` is the closed loop (planner -> footholds -> map -> planner)
until the planner stops (distance budget or end of its path), scoring the map
(``tercap_drake.mapping.map_scoring.score_map`` over the whole arena) at distance checkpoints.
"""

import dataclasses
import math
import time

import numpy as np

from tercap_drake.locomotion.gait import GaitConfig
from tercap_drake.mapping.gp_map import GpMapConfig, Observation, StiffnessGpMap
from tercap_drake.mapping.map_scoring import score_map
from tercap_drake.messages import Path
from tercap_drake.planning.planner import (
    KinematicGait,
    PlannerConfig,
    WalkState,
    make_planner,
)
from tercap_drake.resources import notebook_data_dir
from tercap_drake.robot import scenario as scn


@dataclasses.dataclass
class MeasurementModelConfig:
    """Foothold noise model. Defaults: :func:`fit_noise` on ``notebooks/data`` (the two physics
    lawnmowers with the current gait, contact meshes and extractor, 1136 footfalls after the
    start-up; tests/test_measurement_model.py checks they still agree)."""
    reject_prob: float = 0.1         # footfalls on soft ground the extractor rejects (1015)
    stiff_reject_prob: float = 0.0   # the same with the whole foot disk on stiff truth (87)
    edge_reject_prob: float = 0.18   # the same straddling a stiff edge (34)
    soft_mean: float = 1.0           # rho on the majority mattress, before clipping at 1
    soft_std: float = 0.15           # (censored-normal fit: 48% of the readings clip at 1)
    false_stiff_prob: float = 0.002  # soft readings below 0.5 away from stiff ground (2 of 914)
    stiff_mean: float = 0.0          # rho on a rigid surface (76 readings on planks: 75 are 0, one 0.10)
    stiff_std: float = 0.01
    buried_mean: float = 0.0         # rho over a buried plate (all 11 readings: 0)
    buried_std: float = 0.0
    edge_full: float = 0.32          # stiff disk fraction from which the foot always reads stiff
    foot_radius: float = 0.025       # [m] disk whose stiff fraction is f
    disk_points: int = 3             # rings of the disk sampling (1 + 3 k (k + 1) points)


def _disk_offsets(radius: float, n: int) -> np.ndarray:
    """Points covering a disk evenly (rings of equal area), for the stiff fraction."""
    pts = [(0.0, 0.0)]
    for k in range(1, n + 1):
        r = radius * math.sqrt((k - 0.5) / n)
        m = 6 * k
        a = 2 * math.pi * (np.arange(m) + 0.5 * (k % 2)) / m
        pts += list(zip(r * np.cos(a), r * np.sin(a)))
    return np.array(pts)


SOFT, RIGID, BURIED = 0, 1, 2


def truth_kind(sc: scn.Scenario, xy, table=None) -> np.ndarray:
    """Ground truth at points (N, 2), vectorised like ``scenario.truth_at``: ``RIGID`` (a rigid
    surface; later patches win; outside the arena is the rigid floor), else ``BURIED`` (an object
    under the surface), else ``SOFT``."""
    table = table or scn.resolve_materials(sc)
    xy = np.asarray(xy, float).reshape(-1, 2)
    x, y = xy[:, 0], xy[:, 1]
    W, H = sc.arena.size
    rigid = np.full(len(xy), table[sc.default_material].rigid)
    for p in sc.patches:
        inside = (np.abs(x - p.center[0]) <= p.size[0] / 2) & (np.abs(y - p.center[1]) <= p.size[1] / 2)
        rigid[inside] = table[p.material].rigid
    rigid |= ~((x >= 0) & (x <= W) & (y >= 0) & (y <= H))
    buried = np.zeros(len(xy), bool)
    for b in sc.buried:
        buried |= (np.abs(x - b.center[0]) <= b.size[0] / 2) & (np.abs(y - b.center[1]) <= b.size[1] / 2)
    return np.where(rigid, RIGID, np.where(buried, BURIED, SOFT))


def stiff_at(sc: scn.Scenario, xy, table=None) -> np.ndarray:
    """Ground-truth stiffness (rigid surface or buried object) at points (N, 2)."""
    return truth_kind(sc, xy, table) != SOFT


class MeasurementModel:
    """Draws foothold measurements (accepted, rho) for touch-down points of one scenario."""

    def __init__(self, sc: scn.Scenario, cfg: MeasurementModelConfig | None = None, seed: int = 0):
        self.sc, self.cfg = sc, cfg or MeasurementModelConfig()
        self.table = scn.resolve_materials(sc)
        self.rng = np.random.default_rng(seed)
        self.disk = _disk_offsets(self.cfg.foot_radius, self.cfg.disk_points)

    def fractions(self, xy) -> tuple[np.ndarray, np.ndarray]:
        """(rigid, buried) fractions (N,) of the foot disks at xy (N, 2)."""
        xy = np.asarray(xy, float).reshape(-1, 2)
        pts = (xy[:, None, :] + self.disk[None]).reshape(-1, 2)
        kind = truth_kind(self.sc, pts, self.table).reshape(len(xy), -1)
        return (kind == RIGID).mean(axis=1), (kind == BURIED).mean(axis=1)

    def stiff_fraction(self, xy) -> np.ndarray:
        """f (N,): the fraction of each foot disk over stiff truth."""
        fr, fb = self.fractions(xy)
        return fr + fb

    def measure(self, xy) -> tuple[np.ndarray, np.ndarray]:
        """(accepted (N,) bool, rho (N,), nan where rejected) for touch-downs at xy (N, 2)."""
        c, n = self.cfg, len(np.asarray(xy).reshape(-1, 2))
        fr, fb = self.fractions(xy)
        f = fr + fb
        soft = self.rng.normal(c.soft_mean, c.soft_std, n)
        false = self.rng.random(n) < c.false_stiff_prob
        soft = np.where(false, 0.5 * self.rng.random(n), soft)
        stiff = np.where(fr > 0, self.rng.normal(c.stiff_mean, c.stiff_std, n),
                         self.rng.normal(c.buried_mean, c.buried_std, n))
        reads_stiff = self.rng.random(n) < np.minimum(1.0, f / c.edge_full)
        reject = np.where(f <= 0, c.reject_prob, np.where(f >= 1, c.stiff_reject_prob, c.edge_reject_prob))
        accepted = self.rng.random(n) >= reject
        rho = np.clip(np.where(reads_stiff, stiff, soft), 0.0, 1.0)  # eq. 9 scores lie in [0, 1]
        return accepted, np.where(accepted, rho, np.nan)


def fit_noise(runs=None, startup: int = 2) -> tuple[MeasurementModelConfig, dict]:
    """Fit :class:`MeasurementModelConfig` to physics footfalls: ``runs`` is a list of
    (scenario name, footfalls.csv) as ``tercap explore``/``walk`` write them (columns ``sequence,
    x, y, rho, accepted``), by default the two lawnmowers of ``notebooks/data``. Each leg's first
    ``startup`` footfalls are left out. Returns the fitted config (rounded as the defaults are)
    and the counts it rests on.

    Per footfall f (the stiff disk fraction at its touch-down x, y) splits the rejection rates
    (f = 0, 0 < f < 1, f = 1). Soft readings (f = 0, accepted): the share below 0.5 is
    ``false_stiff_prob``, the rest a normal censored at 1 (maximum likelihood). Stiff readings
    (f = 1): mean and std over rigid surfaces and over buried objects. ``edge_full``: maximum
    likelihood of "reads stiff (rho < 0.5) with probability min(1, f / edge_full)" on the
    accepted edge footfalls (grid of 0.01)."""
    import csv

    from scipy import optimize, stats
    root = notebook_data_dir()
    runs = runs or [("mixed_terrain", root / "mixed_terrain_footfalls.csv"),
                    ("majority_mattress", root / "majority_mattress_footfalls.csv")]
    F, FR, ACC, RHO = [], [], [], []
    for name, path in runs:
        model = MeasurementModel(scn.load_scenario(name))
        with open(path, newline="") as fh:
            rows = [r for r in csv.DictReader(fh) if int(r["sequence"]) > startup]
        fr, fb = model.fractions([[float(r["x"]), float(r["y"])] for r in rows])
        F.append(fr + fb)
        FR.append(fr)
        ACC.append([r["accepted"] in ("1", "True", "true") for r in rows])
        RHO.append([float(r["rho"]) if r["rho"] not in ("", "nan") else np.nan for r in rows])
    f, fr, acc, rho = (np.concatenate(v) for v in (F, FR, ACC, RHO))
    acc = acc.astype(bool)
    soft, full, edge = f <= 0, f >= 1, (f > 0) & (f < 1)
    s = rho[soft & acc]
    false = s < 0.5
    s = s[~false]
    cens = s >= 1.0 - 1e-9

    def nll(p):
        mu, sd = p[0], math.exp(p[1])
        return -(stats.norm.logpdf(s[~cens], mu, sd).sum() + cens.sum() * stats.norm.logsf(1.0, mu, sd))
    mu, lsd = optimize.minimize(nll, [1.0, math.log(0.15)], method="Nelder-Mead").x
    rig, bur = rho[full & acc & (fr > 0)], rho[full & acc & (fr <= 0)]
    fe, se = f[edge & acc], rho[edge & acc] < 0.5
    grid = np.arange(0.01, 1.0001, 0.01)
    ll = [np.sum(np.where(se, np.log(np.clip(fe / e, 1e-12, 1)), np.log(np.clip(1 - fe / e, 1e-12, 1))))
          for e in grid]
    rnd = lambda v, k=2: float(round(float(v), k))  # noqa: E731
    cfg = MeasurementModelConfig(
        reject_prob=rnd(1 - acc[soft].mean()), stiff_reject_prob=rnd(1 - acc[full].mean()),
        edge_reject_prob=rnd(1 - acc[edge].mean()), soft_mean=rnd(mu), soft_std=rnd(math.exp(lsd)),
        false_stiff_prob=rnd(false.mean(), 3), stiff_mean=rnd(rig.mean()), stiff_std=rnd(rig.std(ddof=1)),
        buried_mean=rnd(bur.mean()), buried_std=rnd(bur.std(ddof=1)), edge_full=rnd(grid[int(np.argmax(ll))]))
    counts = {"soft": int(soft.sum()), "full": int(full.sum()), "edge": int(edge.sum()),
              "soft_accepted": int((soft & acc).sum()), "false_stiff": int(false.sum()),
              "rigid_accepted": len(rig), "buried_accepted": len(bur), "edge_accepted": int(len(fe))}
    return cfg, counts


def full_lawnmower_length(sc: scn.Scenario, cfg: PlannerConfig | None = None) -> float:
    """Length of the thesis' predetermined lawnmower over the arena from the start pose
    (:meth:`PlannerConfig.coverage_length`)."""
    return (cfg or PlannerConfig()).coverage_length(sc.arena.size, (*sc.start.xy, sc.start.yaw))


def run_measurement_model(sc: scn.Scenario, planner_kind: str, seed: int, budget_m: float,
                          planner_cfg: PlannerConfig | None = None,
                          mm_cfg: MeasurementModelConfig | None = None,
                          gp_cfg: GpMapConfig | None = None, gait: GaitConfig | None = None,
                          checkpoints: int = 10, waypoints=None, scores=None) -> dict:
    """Closed loop planner -> footholds -> GP map -> planner until the planner stops.

    ``seed`` seeds both the measurement noise and CMA-ES (replan k uses seed + k), so every
    planner sees the same noise stream on the same arena. The map is scored (whole arena) each
    time the distance walked crosses ``k budget_m / checkpoints`` and at the end. Returns
    ``{"rows": [...], "walked_m", "footholds", "replans", "wall_s", "map": StiffnessMap}``;
    each row has ``checkpoint_m, distance_m, recall, rmse, iou_stiff, false_positive_blobs``
    (and what ``scores(mean, std, truth) -> dict`` adds, when given: ``tercap sweep``'s metrics).
    Also ``footfalls`` (one dict per foothold measured: time, leg, sequence, x, y, rho (nan if
    rejected), accepted), ``poses`` (the base poses walked, (N, 3)) and ``time_s`` (the
    kinematic walk's clock at the last foothold) and ``interrupted`` (None, or ``SIGINT`` /
    ``SIGTERM`` when a signal ended the walk early: everything up to it is in the result)."""
    t0 = time.perf_counter()
    # Every run stops at budget_m walked; single-path planners get their path with 1 m to
    # spare (a path's walk is a little shorter than its length: the follower cuts corners).
    from tercap_drake.planning.planner import LOCAL_PLANNERS, canonical_planner
    slack = 0.0 if canonical_planner(planner_kind) in LOCAL_PLANNERS else 1.0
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
    rows, all_xy, footfalls, poses = [], [], [], [np.array([start])]

    def record(mark, dist):
        gmap.process()
        mean, std = gmap.layers()[:2]
        s = score_map(mean, truth, mask=np.ones(mean.shape, bool))
        rows.append({"checkpoint_m": mark, "distance_m": dist, "recall": s["recall"], "rmse": s["rmse"],
                     "iou_stiff": s["iou_stiff"], "false_positive_blobs": s["false_positive_blobs"],
                     "footholds": n_fh})
        if scores is not None:
            rows[-1].update(scores(mean, std, truth))

    snap = gmap.snapshot()
    interrupted = None
    try:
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
                    footfalls.append({"time": float(fh.time[i]), "leg": int(fh.legs[i]), "sequence": n_fh,
                                      "x": float(fh.xy[i, 0]), "y": float(fh.xy[i, 1]),
                                      "rho": float(rho[i]) if accepted[i] else math.nan, "accepted": int(accepted[i])})
                    n_fh += 1
                poses.append(fh.poses[j + 1:j + 2])
                walked += float(d)
                while marks and walked >= marks[0] - 1e-9:
                    record(marks.pop(0), walked)
            all_xy.append(fh.xy)
            gmap.process()
            snap = gmap.snapshot()
            if final:
                break
    except KeyboardInterrupt as e:  # Ctrl-C or SIGTERM: the map measured so far is the result
        interrupted = "SIGTERM" if type(e).__name__ == "Terminated" else "SIGINT"
        marks = []
    for m in marks:  # the planner stopped early: the map stays as it is
        record(m, walked)
    return {"rows": rows, "walked_m": walked, "footholds": n_fh, "replans": replans,
            "wall_s": time.perf_counter() - t0, "map": gmap.snapshot(),
            "foothold_xy": np.concatenate(all_xy) if all_xy else np.zeros((0, 2)),
            "footfalls": footfalls, "poses": np.concatenate(poses),
            "time_s": footfalls[-1]["time"] if footfalls else 0.0, "interrupted": interrupted}
