"""CMA-ES planner core and planner LeafSystems (tercap_drake.planning.planner, tercap_drake.planning.planner_system)."""

import dataclasses
import math

import numpy as np
import pytest
from pydrake.math import RigidTransform

from tercap_drake.robot import scenario as scn
from tercap_drake.locomotion.gait import GaitConfig, next_step, Follower
from tercap_drake.mapping.gp_map import GpMapConfig, Observation, StiffnessGpMap
from tercap_drake.messages import Path
from tercap_drake.planning.planner import (KinematicGait, LocalPlanner, LocalTrace, PlannerConfig, WalkState,
                                  budget_penalty, cell_weights, cut_at, follow_fast, lawnmower_lanes,
                                  naive_trace, polyline_length)
from tercap_drake.planning.planner_system import PlannerSystemConfig, make_planner_system

SMALL = """
arena: {size: [2.0, 2.0], resolution: 0.05}
default_material: mattress
start: {xy: [0.5, 0.5], yaw: 0.0}
"""


def small_map(gp: GpMapConfig, n_obs: int, seed: int):
    """A GP map on a 2 m arena (44 x 44 cells) with random observations of random legs."""
    sc = scn.parse_scenario(SMALL)
    m = StiffnessGpMap(gp, scn.map_grid(sc))
    rng = np.random.default_rng(seed)
    for i in range(n_obs):
        x, y = rng.uniform(0.0, 2.0, 2)
        m.push(Observation(float(i), int(rng.integers(0, 6)), x, y, float(rng.uniform(0, 1))))
    m.process()
    return sc, m.snapshot()


def random_footholds(rng, k):
    return rng.uniform(0.3, 1.7, (k, 2)), rng.integers(0, 6, k)


@pytest.mark.parametrize("combine,per_leg,adaptive", [("bcm", True, False), ("equal", True, False),
                                                       ("bcm", True, True), ("bcm", False, False)])
def test_trace_matches_naive_sklearn_refit(combine, per_leg, adaptive):
    gp = GpMapConfig(combine=combine, per_leg=per_leg)
    rng = np.random.default_rng(7)
    for seed in (1, 2):
        _, snap = small_map(gp, 90, seed)
        w = cell_weights(snap, PlannerConfig(objective="adaptive")) if adaptive else None
        lt = LocalTrace(snap, gp, weights=w)
        cands = [random_footholds(rng, int(rng.integers(5, 30))) for _ in range(3)]
        ours = lt.batch(cands)
        for (xy, legs), v in zip(cands, ours):
            ref = naive_trace(snap, xy, legs, gp, weights=w)
            assert abs(v - ref) <= 1e-4 * ref
        assert lt([], []) == pytest.approx(naive_trace(snap, np.zeros((0, 2)), [], gp, weights=w), rel=1e-9)


@pytest.mark.parametrize("adaptive", [False, True])
def test_trace_with_the_planners_cutoffs_stays_within_1e4(adaptive):
    # The planner runs LocalTrace with its own (looser) cut-offs: the issue allows 1e-4 relative.
    gp, pc = GpMapConfig(), PlannerConfig(objective="adaptive" if adaptive else "cmaes")
    rng = np.random.default_rng(11)
    for seed in (3, 4):
        _, snap = small_map(gp, 120, seed)
        w = cell_weights(snap, pc)
        lt = LocalTrace(snap, gp, weights=w, cell_tol=pc.cell_tol, obs_tol=pc.obs_tol)
        cands = [random_footholds(rng, int(rng.integers(10, 30))) for _ in range(3)]
        for (xy, legs), v in zip(cands, lt.batch(cands)):
            ref = naive_trace(snap, xy, legs, gp, weights=w)
            assert abs(v - ref) <= 1e-4 * ref


def test_trace_without_observations_and_batch_consistency():
    gp = GpMapConfig()
    sc = scn.parse_scenario(SMALL)
    from tercap_drake.mapping.mapper import prior_map
    snap = prior_map(gp, scn.map_grid(sc))
    lt = LocalTrace(snap, gp)
    rng = np.random.default_rng(3)
    cands = [random_footholds(rng, 12) for _ in range(4)]
    batch = lt.batch(cands)
    for c, v in zip(cands, batch):
        assert lt(*c) == pytest.approx(v, rel=1e-12)
        assert v == pytest.approx(naive_trace(snap, *c, gp), rel=1e-4)
    assert lt.trace0 == pytest.approx(44 * 44)


def test_adaptive_weights_level_set_stiff_and_ramp():
    """The adaptive objective's cell weights: the ambiguity 2 min(P, 1 - P) of "stiffer than the
    majority" (level set), P itself ("stiff"), the floor, and the explore-first ramp."""
    from scipy.stats import norm
    from tercap_drake.messages import StiffnessMap
    mean = np.array([[1.0, 0.5, 0.98, 0.02, 0.7]])   # unexplored, coin toss, sure soft, sure stiff, candidate
    std = np.array([[1.0, 0.3, 0.05, 0.05, 0.4]])
    snap = StiffnessMap(x=np.arange(5.0), y=np.zeros(1), mean=mean, std=std, leg_mean=np.tile(mean, (6, 1, 1)),
                        leg_std=np.tile(std, (6, 1, 1)), n_obs=0)
    P = norm.cdf((0.5 - mean) / std)[0]
    assert cell_weights(snap, PlannerConfig()) is None  # the thesis' objective: all cells 1
    lvl = cell_weights(snap, PlannerConfig(objective="adaptive"))[0]
    assert lvl == pytest.approx(np.maximum(2 * np.minimum(P, 1 - P), 0.05))
    assert lvl[1] == pytest.approx(1.0) and lvl[0] == pytest.approx(2 * norm.cdf(-0.5))
    assert lvl[2] == lvl[3] == 0.05 and lvl[2] < lvl[4] < lvl[1]  # sure either way: the floor
    stiff = cell_weights(snap, PlannerConfig(objective="adaptive", adaptive_weight="stiff", adaptive_floor=0.1))[0]
    assert stiff == pytest.approx(np.maximum(P, 0.1)) and stiff[3] == pytest.approx(1.0) and stiff[2] == 0.1
    ramp = PlannerConfig(objective="adaptive", adaptive_explore=0.5)
    assert np.all(cell_weights(snap, ramp, progress=0.0) == 1.0)
    assert cell_weights(snap, ramp, progress=0.25) == pytest.approx(0.5 + 0.5 * lvl[None])
    assert cell_weights(snap, ramp, progress=0.8) == pytest.approx(lvl[None])
    with pytest.raises(ValueError):
        PlannerConfig(objective="adaptive", adaptive_weight="nope").validate()


def test_budget_penalty_is_smooth_and_only_beyond_budget():
    B, w = 1.5, 20.0
    L = np.linspace(0.0, 3.0, 3001)
    p = np.array([budget_penalty(x, B, w) for x in L])
    assert np.all(p[L <= B] == 1.0) and np.all(p[L > B] > 1.0)
    assert np.all(np.diff(p[L >= B]) > 0)  # grows beyond B: no plateau
    h = 1e-6  # C1 at B: the slopes on both sides agree (both 0)
    assert (budget_penalty(B + h, B, w) - 1.0) / h == pytest.approx(0.0, abs=1e-4)


def test_fast_follower_matches_next_step():
    cfg = GaitConfig()
    rng = np.random.default_rng(11)
    for _ in range(25):
        n = int(rng.integers(2, 6))
        nodes = np.column_stack([rng.uniform(0, 2, n), rng.uniform(0, 2, n), np.full(n, rng.uniform(-0.4, 0.4))])
        pose = (nodes[0, 0] + rng.normal(0, 0.05), nodes[0, 1], rng.normal(0, 0.1))
        fast = follow_fast(nodes, pose, cfg, settle=False)
        f, x, y, yaw, ref = Follower(Path.from_array(nodes), 0, False), *pose, []
        for _ in range(len(fast) + 1):
            s, t = next_step(f, (x, y, yaw), cfg)
            if math.hypot(*s) <= 1e-4 and abs(t) <= 1e-4:
                break
            nrm = math.hypot(*s)
            s = s * min(1.0, cfg.max_step / nrm)
            t = float(np.clip(t, -cfg.max_turn, cfg.max_turn))
            ref.append((s[0], s[1], t))
            c, si = math.cos(yaw), math.sin(yaw)
            x, y, yaw = x + c * s[0] - si * s[1], y + si * s[0] + c * s[1], yaw + t
        np.testing.assert_allclose(np.array(fast).reshape(-1, 3), np.array(ref).reshape(-1, 3), atol=1e-12)


def test_fast_walk_matches_exact_walk_on_smooth_paths():
    """Same footholds as the controller's own plan() unless a corner is sharper than ~110 deg
    or the heading must change by more than ~0.15 rad in one step (then plan() shrinks it)."""
    fast, exact = KinematicGait(), KinematicGait(exact=True)
    rng = np.random.default_rng(5)
    for trial in range(6):
        ang = np.cumsum(rng.uniform(-1.2, 1.2, 4))  # corners below 70 degrees
        xy = np.cumsum(np.column_stack([np.cos(ang), np.sin(ang)]) * rng.uniform(0.3, 0.8, (4, 1)), axis=0)
        nodes = np.column_stack([np.vstack([[0, 0], xy]) + 2.0, np.full(5, 0.1 * (trial % 2))])
        state = WalkState((2.0, 2.0, 0.0), swing_tripod=trial % 2)
        path = Path.from_array(nodes, final=bool(trial % 3))
        a, sa = fast.walk(path, state)
        b, sb = exact.walk(path, state)
        assert a.xy.shape == b.xy.shape and (a.legs == b.legs).all()
        np.testing.assert_allclose(a.xy, b.xy, atol=1e-9)
        np.testing.assert_allclose(sa.pose, sb.pose, atol=1e-9)
        assert sa.swing_tripod == sb.swing_tripod and a.time[-1] == pytest.approx(b.time[-1])


def test_walk_many_equals_single_walks():
    walker, rng = KinematicGait(), np.random.default_rng(0)
    paths = [np.array([[1, 1, 0], [1 + rng.uniform(0, 1), 1 + rng.uniform(-1, 1), 0], [2, 1, 0]]) for _ in range(6)]
    paths.insert(2, np.array([[1.0, 1.0, 0.0]]))  # already there: no half cycle at all
    for nodes, (fh, st) in zip(paths, walker.walk_many(paths, WalkState((1.0, 1.0, 0.0)))):
        (one, st1), = walker.walk_many([nodes], WalkState((1.0, 1.0, 0.0)))
        np.testing.assert_allclose(fh.xy, one.xy, atol=1e-12)
        np.testing.assert_allclose(fh.poses, one.poses, atol=1e-12)
        assert st.swing_tripod == st1.swing_tripod and fh.distance == pytest.approx(one.distance)


@pytest.mark.parametrize("exact", [False, True])
def test_touchdowns_many_are_walk_manys_footholds_and_score_alike(exact):
    """The planner's lean path (flat touch-downs, ``batch_flat``) gives the same footholds as
    ``walk_many`` and the same objective values as ``batch`` on them, bit for bit."""
    walker, rng = KinematicGait(exact=exact), np.random.default_rng(3)
    paths = [np.array([[0.7, 0.8, 0], [0.7 + rng.uniform(0, 0.8), 0.8 + rng.uniform(-0.5, 0.5), 0], [1.5, 1.0, 0]])
             for _ in range(5)]
    paths.insert(1, np.array([[0.7, 0.8, 0.0]]))  # no half cycle: no footholds
    state = WalkState((0.7, 0.8, 0.0))
    walks = walker.walk_many(paths, state)
    xy, legs, counts = walker.touchdowns_many(paths, state)
    assert counts.tolist() == [len(fh.legs) for fh, _ in walks] and counts[1] == 0
    np.testing.assert_array_equal(xy, np.concatenate([fh.xy for fh, _ in walks]))
    np.testing.assert_array_equal(legs, np.concatenate([fh.legs for fh, _ in walks]))
    sc, snap = small_map(GpMapConfig(), 40, 2)
    lt = LocalTrace(snap)
    a = lt.batch([(fh.xy, fh.legs) for fh, _ in walks])
    np.testing.assert_array_equal(a, lt.batch_flat(xy, legs, counts))
    assert a[1] == lt.trace0 and np.all(np.delete(a, 1) < lt.trace0)


def _planner(sc, snap, **kw):
    cfg = PlannerConfig(iterations=8, **kw)
    return LocalPlanner(cfg, KinematicGait(), sc.arena.size), WalkState((0.6, 1.0, 0.0)), np.array([1.4, 1.0, 0.0])


def test_fixed_seed_reproducible_and_no_pycma_files(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    gp = GpMapConfig()
    sc, snap = small_map(gp, 60, 4)
    lp, state, end = _planner(sc, snap)
    a = lp.plan(snap, state, end)
    b = lp.plan(snap, state, end)
    c = lp.plan(snap, state, end, seed=2)
    np.testing.assert_array_equal(a.nodes, b.nodes)
    assert a.objective == b.objective and not np.array_equal(a.nodes, c.nodes)
    assert a.evaluations == 1 + 8 * 10 and a.nodes[0, 0] == 0.6 and tuple(a.nodes[-1]) == (1.4, 1.0, 0.0)
    assert a.objective <= a.trace * budget_penalty(polyline_length(a.nodes), 1.5, 20.0) + 1e-9
    assert list(tmp_path.iterdir()) == []


def test_no_fitness_plateau_where_nodes_are_clipped():
    """Candidates pulled onto the same nodes at the arena edge still get different fitness."""
    gp = GpMapConfig()
    sc, snap = small_map(gp, 40, 5)
    lp = LocalPlanner(PlannerConfig(), KinematicGait(), sc.arena.size)
    state, end = WalkState((1.3, 1.4, 0.0)), np.array([0.5, 1.4, 0.0])  # on the body margin
    X = np.array([[0.0, -0.5] * 3, [0.0, -0.9] * 3, [0.0, 0.0] * 3])  # lateral -: outward
    np.testing.assert_array_equal(lp.nodes(X[0], state.pose, end, 1.5), lp.nodes(X[1], state.pose, end, 1.5))
    f, tr = lp.fitness(LocalTrace(snap, gp), X, state, end, 1.5)
    assert tr[0] == tr[1] and f[1] > f[0] > tr[0] and f[2] == tr[2]


def test_lanes_and_cut():
    # P_g: lanes two stance radii (1.1 m) apart at most, spread evenly over the body margin.
    coarse = lawnmower_lanes((4.6, 4.6), (0.6, 0.6, 0.0), PlannerConfig().lanes(), 0.6, centred=True)
    np.testing.assert_allclose(np.unique(coarse[:, 1]), [0.6, 1.7333333, 2.8666667, 4.0], atol=1e-6)
    wide = lawnmower_lanes((4.6, 4.6), (0.6, 0.6, 0.0), 2.37, 0.6, centred=True)
    assert wide[1:, 1].min() == pytest.approx(1.15) and wide[:, 1].max() == pytest.approx(3.45)
    fine = lawnmower_lanes((4.6, 4.6), (0.6, 0.6, 0.0), 0.5, 0.6, centred=False)
    assert len(np.unique(fine[:, 1])) == 8 and polyline_length(fine) == pytest.approx(30.6)
    cut = cut_at(fine, 5.0)
    assert polyline_length(cut) == pytest.approx(5.0)


def test_cmaes_planner_tells_the_local_planner_how_much_budget_is_walked():
    from tercap_drake.mapping.mapper import prior_map
    from tercap_drake.planning.planner import CmaesPlanner, LocalPlan
    sc = scn.load_scenario("majority_mattress")
    seen = []
    planner = CmaesPlanner(PlannerConfig(objective="adaptive", distance_budget=10.0), sc.arena.size, (0.6, 0.6, 0.0))

    def plan(smap, state, end, budget=None, seed=None, history=None, progress=1.0):
        seen.append(progress)
        nodes = np.array([state.pose, end])
        return LocalPlan(nodes, 0.0, 0.0, 1, 1)
    planner.local.plan = plan
    snap = prior_map(GpMapConfig(), scn.map_grid(sc))
    planner.next_path(snap, (0.6, 0.6, 0.0), 0.0)
    planner.next_path(snap, (1.4, 0.6, 0.0), 2.5)
    assert seen == [0.0, 0.25]


def _system(kind, latency_s=0.0, worker="inline", **planner):
    sc = scn.load_scenario("majority_mattress")
    cfg = PlannerSystemConfig(kind=kind, planner=PlannerConfig(iterations=3, **planner),
                              waypoints=[[1.0, 1.0, 0.0], [2.0, 1.0, 0.0]], latency_s=latency_s, worker=worker)
    system = make_planner_system(sc, cfg)
    ctx = system.CreateDefaultContext()
    system.GetInputPort("X_MB").FixValue(ctx, RigidTransform([0.6, 0.6, 0.2]))
    system.GetInputPort("path_progress").FixValue(ctx, [-1.0, 0.0, 1.0])
    return system, ctx


def _at_end(system, ctx, path, done=1.0):
    end = path.nodes[-1]
    system.GetInputPort("X_MB").FixValue(ctx, RigidTransform([end.x, end.y, 0.2]))
    system.GetInputPort("path_progress").FixValue(ctx, [path.id, len(path.nodes) - 1, done])
    system.ExecuteForcedEvents(ctx)
    return system.GetOutputPort("path").Eval(ctx)


def test_planner_system_replans_on_done_and_stops_at_budget():
    system, ctx = _system("cmaes", distance_budget=2.5)
    system.ExecuteForcedEvents(ctx)
    p1 = system.GetOutputPort("path").Eval(ctx)
    assert p1.id == 1 and not p1.final and len(p1.nodes) == 5
    system.ExecuteForcedEvents(ctx)  # not consumed yet: no new path
    assert system.GetOutputPort("path").Eval(ctx).id == 1
    p2 = _at_end(system, ctx, p1)                # done flag for the current id
    assert p2.id == 2
    p3 = _at_end(system, ctx, p2, done=0.0)      # reached without a done flag (non-final path)
    assert p3.id == 3
    paths = [p1, p2, p3]
    while not paths[-1].final:
        paths.append(_at_end(system, ctx, paths[-1]))
        assert paths[-1].id == paths[-2].id + 1
    walked, pid, finished = system.GetOutputPort("planner_status").Eval(ctx)
    assert finished == 1.0 and pid == paths[-1].id
    assert walked + paths[-1].length() == pytest.approx(2.5, abs=1e-6)
    assert _at_end(system, ctx, paths[-1]).id == paths[-1].id  # nothing after the final path


def test_lawnmower_and_waypoint_systems_emit_once():
    system, ctx = _system("lawnmower", distance_budget=6.0)
    system.ExecuteForcedEvents(ctx)
    p = system.GetOutputPort("path").Eval(ctx)
    assert p.final and p.id == 1 and p.length() == pytest.approx(6.0)
    assert _at_end(system, ctx, p).id == 1
    system, ctx = _system("waypoints")
    system.ExecuteForcedEvents(ctx)
    p = system.GetOutputPort("path").Eval(ctx)
    np.testing.assert_allclose(p.as_array(), [[0.6, 0.6, 0.0], [1.0, 1.0, 0.0], [2.0, 1.0, 0.0]])
    assert p.final


def test_config_validation():
    with pytest.raises(ValueError):
        PlannerConfig(objective="greedy").validate()
    with pytest.raises(ValueError):
        PlannerConfig(seed=0).validate()
    assert dataclasses.replace(PlannerConfig(), lane_spacing=1.2).lanes() == 1.2


def _paths_until_final(system, ctx, step_s=0.0):
    """Consume every path as soon as it is out; with ``step_s`` the clock advances that much
    per forced update. Returns the paths and, per path, the time it was handed over."""
    paths, times = [], []
    while True:
        ctx.SetTime(ctx.get_time() + step_s)
        if paths:
            last = paths[-1]
            system.GetInputPort("X_MB").FixValue(ctx, RigidTransform([last.nodes[-1].x, last.nodes[-1].y, 0.2]))
            system.GetInputPort("path_progress").FixValue(ctx, [last.id, len(last.nodes) - 1, 1.0])
        system.ExecuteForcedEvents(ctx)
        p = system.GetOutputPort("path").Eval(ctx)
        if p.id > (paths[-1].id if paths else 0):
            paths.append(p)
            times.append(ctx.get_time())
            if p.final:
                return paths, times


def test_latency_hands_the_same_paths_over_later_in_every_worker():
    """A replan handed over after latency_s of simulated time gives the paths a planner inside
    the loop gives (the core sees the same requests), in a thread or a worker process alike."""
    reference, _ = _paths_until_final(*_system("cmaes", distance_budget=2.5), step_s=0.1)
    for worker in ("inline", "thread", "process"):
        system, ctx = _system("cmaes", latency_s=0.35, worker=worker, distance_budget=2.5)
        paths, times = _paths_until_final(system, ctx, step_s=0.1)
        assert [p.id for p in paths] == [p.id for p in reference]
        for a, b in zip(paths, reference):
            np.testing.assert_array_equal(a.as_array(), b.as_array())
        # requested at an update, handed over at the first update 0.35 s later (0.4 s: 4 ticks)
        assert np.diff(times) == pytest.approx(np.full(len(times) - 1, 0.5), abs=1e-9)
        assert times[0] == pytest.approx(0.5)
        assert len(system.replan_times(ctx)) == len(paths)


def test_a_slow_replan_on_the_wall_clock_never_holds_the_update():
    """On the robot (clock 'wall') the update returns at once while the worker plans; the new
    path is handed over by the first update after it is ready."""
    import threading
    import time as _time

    from tercap_drake.planning.planner_system import PlannerSystem
    from tercap_drake.planning.planner_worker import CoreSpec
    release = threading.Event()

    class SlowCore:
        def next_path(self, smap, start, walked):
            release.wait(5.0)
            return np.array([start, [start[0] + 1.0, start[1], 0.0]]), True

    spec = CoreSpec("custom", None, (4.6, 4.6), (0.6, 0.6, 0.0), factory=SlowCore)
    system = PlannerSystem(spec, PlannerSystemConfig(worker="thread", latency_s=0.0), clock="wall")
    ctx = system.CreateDefaultContext()
    system.GetInputPort("X_MB").FixValue(ctx, RigidTransform([0.6, 0.6, 0.2]))
    system.GetInputPort("path_progress").FixValue(ctx, [-1.0, 0.0, 0.0])
    t0 = _time.perf_counter()
    for _ in range(5):
        system.ExecuteForcedEvents(ctx)
    assert _time.perf_counter() - t0 < 1.0
    assert system.GetOutputPort("path").Eval(ctx).id == 0  # still nothing to follow
    release.set()
    deadline = _time.perf_counter() + 5.0
    while system.GetOutputPort("path").Eval(ctx).id == 0 and _time.perf_counter() < deadline:
        _time.sleep(0.01)
        system.ExecuteForcedEvents(ctx)
    p = system.GetOutputPort("path").Eval(ctx)
    assert p.id == 1 and p.final and len(p.nodes) == 2


def test_planner_wait_is_the_wall_time_a_simulated_hand_over_held_the_loop():
    """clock 'sim': a hand-over due before the worker is done waits for it, and wait_times says
    how long (the slow core sleeps 0.3 s; a ready one costs nothing)."""
    import time as _time

    from tercap_drake.planning.planner_system import PlannerSystem
    from tercap_drake.planning.planner_worker import CoreSpec

    class SleepyCore:
        def __init__(self, sleep_s):
            self.sleep_s = sleep_s

        def next_path(self, smap, start, walked):
            _time.sleep(self.sleep_s)
            return np.array([start, [start[0] + 1.0, start[1], 0.0]]), True

    waits = {}
    for sleep_s in (0.3, 0.0):
        spec = CoreSpec("custom", None, (4.6, 4.6), (0.6, 0.6, 0.0), factory=lambda s=sleep_s: SleepyCore(s))
        system = PlannerSystem(spec, PlannerSystemConfig(worker="thread", latency_s=0.0), clock="sim")
        ctx = system.CreateDefaultContext()
        system.GetInputPort("X_MB").FixValue(ctx, RigidTransform([0.6, 0.6, 0.2]))
        system.GetInputPort("path_progress").FixValue(ctx, [-1.0, 0.0, 0.0])
        system.ExecuteForcedEvents(ctx)
        assert system.GetOutputPort("path").Eval(ctx).id == 1   # handed over in the same update
        waits[sleep_s] = system.wait_times(ctx)
        assert len(waits[sleep_s]) == len(system.replan_times(ctx)) == 1
    assert waits[0.3][0] >= 0.25 and waits[0.0][0] < 0.2


def test_a_replanner_started_ahead_is_the_first_contexts_planner():
    """start_replanner starts the worker of make_planner_system before the diagram exists: the
    system's first context plans with it; one made for another planner is refused."""
    from tercap_drake.planning.planner_system import core_spec, start_replanner
    from tercap_drake.planning.planner_worker import Replanner
    sc = scn.load_scenario("majority_mattress")
    cfg = PlannerSystemConfig(kind="lawnmower", planner=PlannerConfig(distance_budget=3.0), worker="thread",
                              latency_s=0.0)
    gp = GpMapConfig()
    assert start_replanner(sc, cfg, None, gp) is None            # nothing to start without a process
    ahead = Replanner(core_spec(sc, cfg, None, gp), "thread")
    system = make_planner_system(sc, cfg, None, gp, replanner=ahead)
    ctx = system.CreateDefaultContext()
    system.GetInputPort("X_MB").FixValue(ctx, RigidTransform([0.6, 0.6, 0.2]))
    system.GetInputPort("path_progress").FixValue(ctx, [-1.0, 0.0, 0.0])
    system.ExecuteForcedEvents(ctx)
    assert system.core(ctx) is ahead.core and system.GetOutputPort("path").Eval(ctx).id == 1
    other = Replanner(core_spec(sc, PlannerSystemConfig(kind="lawnmower", planner=PlannerConfig(distance_budget=4.0),
                                                        worker="thread"), None, gp), "thread")
    with pytest.raises(ValueError, match="not for this planner"):
        make_planner_system(sc, cfg, None, gp, replanner=other)
    proc = start_replanner(sc, dataclasses.replace(cfg, worker="process"), None, gp)
    try:
        assert proc.worker == "process" and proc.spec == make_planner_system(
            sc, dataclasses.replace(cfg, worker="process"), None, gp, replanner=proc)._spec
    finally:
        proc.close()


def _observed_along(sc, xs, y, gp):
    """A map of the scenario with every leg's readings along the line y from xs[0] to xs[1]."""
    m = StiffnessGpMap(gp, scn.map_grid(sc))
    for i, x in enumerate(np.linspace(*xs, 40)):
        for leg in range(6):
            for dy in (-0.3, 0.0, 0.3):
                m.push(Observation(float(i), leg, float(x), y + dy, 1.0))
    m.process()
    return m.snapshot()


def test_greedy_planner_takes_the_best_fixed_local_path_by_the_objective():
    """With the map sure along the straight way ahead, the greedy planner's local path is the
    candidate of least fitness among greedy_candidates (checked against all of them), it leaves
    the measured line, and its trace is below the straight path's."""
    from tercap_drake.planning.planner import GreedyPlanner, greedy_candidates, make_planner
    sc = scn.load_scenario("majority_mattress")
    gp = GpMapConfig()
    start = (0.6, 0.6, 0.0)
    planner = make_planner("greedy", PlannerConfig(distance_budget=10.0), sc.arena.size, start, gp=gp)
    assert isinstance(planner, GreedyPlanner) and planner.cfg.objective == "cmaes"
    X = greedy_candidates(planner.cfg.nodes)
    assert X.shape == (17, 6) and len(np.unique(X, axis=0)) == 17
    snap = _observed_along(sc, (0.6, 2.2), 0.6, gp)
    state = WalkState(start, planner.swing_tripod)
    B = planner.cfg.budget
    end = cut_at(planner.global_path, planner.cfg.horizon)[-1]
    f, tr = planner.local.fitness(planner.local.objective(snap, state, end, B, 0.0), X, state, end, B)
    nodes, final = planner.next_path(snap, start, 0.0)
    assert not final and planner.last.evaluations == 17
    i = int(np.argmin(f))
    assert planner.last.objective == pytest.approx(f[i]) and f[i] < f[0]
    assert np.allclose(nodes, planner.local.nodes(X[i], start, end, B))
    assert tr[i] < tr[0] and np.abs(nodes[:, 1] - 0.6).max() > 0.1


def test_random_planner_is_seeded_reachable_and_blind_to_the_map():
    """The random baseline: the same seed gives the same paths, another seed others; the map
    plays no part; every local path keeps to the budget B and to the arena's body margin."""
    from tercap_drake.mapping.mapper import prior_map
    from tercap_drake.planning.planner import make_planner
    sc = scn.load_scenario("majority_mattress")
    gp = GpMapConfig()
    start = (0.6, 0.6, 0.0)

    def walk(seed, snap, n=5):
        p = make_planner("random", PlannerConfig(seed=seed, distance_budget=10.0), sc.arena.size, start, gp=gp)
        out, pose = [], start
        for k in range(n):
            nodes, _ = p.next_path(snap, pose, 0.8 * k)
            out.append(nodes)
            pose = tuple(nodes[-1])
        return out, p
    prior = prior_map(gp, scn.map_grid(sc))
    a, p = walk(3, prior)
    b, _ = walk(3, _observed_along(sc, (0.6, 2.2), 0.6, gp))
    c, _ = walk(4, prior)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not any(np.allclose(x, y) for x, y in zip(a, c))
    m = p.cfg.body_margin
    for nodes in a + c:
        assert polyline_length(nodes) <= p.cfg.budget + 1e-9
        assert (nodes[1:-1, :2] >= m - 1e-9).all() and (nodes[1:-1, :2] <= np.array(sc.arena.size) - m + 1e-9).all()


def test_adaptive_is_an_alias_of_the_value_weighted_planner():
    from tercap_drake.mapping.mapper import prior_map
    from tercap_drake.planning.planner import PLANNERS, CmaesPlanner, make_planner
    sc = scn.load_scenario("majority_mattress")
    assert {"adaptive", "cmaes_value_weighted", "greedy", "random"} <= set(PLANNERS)
    cfg = PlannerConfig(iterations=3, distance_budget=10.0)
    snap = _observed_along(sc, (0.6, 2.2), 0.6, GpMapConfig())
    paths = []
    for kind in ("adaptive", "cmaes_value_weighted"):
        p = make_planner(kind, cfg, sc.arena.size, (0.6, 0.6, 0.0))
        assert isinstance(p, CmaesPlanner) and p.cfg.objective == "cmaes_value_weighted"
        paths.append(p.next_path(snap, (0.6, 0.6, 0.0), 0.0)[0])
    assert np.array_equal(*paths)
    assert np.array_equal(cell_weights(snap, PlannerConfig(objective="adaptive")),
                          cell_weights(snap, PlannerConfig(objective="cmaes_value_weighted")))
    assert cell_weights(prior_map(GpMapConfig(), scn.map_grid(sc)), PlannerConfig(objective="cmaes")) is None
    PlannerConfig(objective="adaptive").validate()
    assert PlannerSystemConfig().kind == "cmaes"  # the main job's default since issue 20 (the thesis' objective)


def test_p_g_lanes_follow_the_budget():
    """Lanes as close as the budget lets the local paths cover the arena: two stance radii for
    the default budget (0.9 of the coverage lawnmower), wider for less, the old 2.37 m at most."""
    from tercap_drake.planning.measurement_model import full_lawnmower_length
    sc = scn.load_scenario("majority_mattress")
    start = (*sc.start.xy, 0.0)
    L = full_lawnmower_length(sc)
    lanes = [PlannerConfig(distance_budget=b * L).lanes(0.55, sc.arena.size, start) for b in (0.1, 0.5, 0.9, 2.0)]
    assert lanes[0] == pytest.approx(2.368857754, rel=1e-6) and lanes[2] == lanes[3] == pytest.approx(1.1)
    assert lanes[0] > lanes[1] > lanes[2]
    assert PlannerConfig(lane_spacing=0.7, distance_budget=L).lanes(0.55, sc.arena.size, start) == 0.7
    assert PlannerConfig().lanes(0.55, sc.arena.size, start) == pytest.approx(1.1)   # no budget: closest
