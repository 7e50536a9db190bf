"""Benchmark of the CMA-ES planner (thesis 7.3): replan time and the objective against a naive one.

Map: the 96 x 96 grid of the majority-mattress scenario with 500 observations, the robot's own
footholds from walking the predetermined lawnmower (rho from the fast measurement model), so
the local region holds as many nearby observations as in a real run. The robot stands at its
500th foothold's pose; the local end is 0.8 m further along x.

* ``replan_s``: median wall time of full replans (p = 10, n = 100: 1001 objective
  evaluations, CMA-ES overhead and the foothold simulation included);
* ``ours_eval_ms``: the objective (:class:`tercap_drake.planning.planner.LocalTrace`) per candidate,
  evaluated a generation (10 candidates) at a time as the planner does, footholds given;
* ``naive_eval_ms``: :func:`tercap_drake.planning.planner.naive_trace` per candidate (scikit-learn refit
  per leg with the footholds added, std over the grid, legs combined like the map);
* ``max_rel_diff``: largest |ours - naive| / naive over the same candidates;
* ``replan_eval_ms``, ``replan_objective_share``: the objective per candidate as the replans
  call it (later generations are closer together than first draws), and its share of
  ``replan_s``'s wall time;
* extras: ``footholds_ms`` (the kinematic gait per candidate), ``speedup``, ``candidates``,
  ``loadavg_start_end`` (the machine is shared).

Run: ``python benchmarks/planner.py [--replans 5] [--naive 10]``; prints one JSON object.
"""

import argparse
import json
import os
import sys
import tempfile
import time

import numpy as np


def build(seed: int = 0):
    from tercap_drake.robot import scenario as scn
    from tercap_drake.mapping.gp_map import GpMapConfig, Observation, StiffnessGpMap
    from tercap_drake.planning.measurement_model import MeasurementModel, MeasurementModelConfig
    from tercap_drake.messages import Path
    from tercap_drake.planning.planner import KinematicGait, PlannerConfig, WalkState, lawnmower_lanes
    sc = scn.load_scenario("majority_mattress")
    cfg = PlannerConfig()
    nodes = lawnmower_lanes(sc.arena.size, (0.6, 0.6, 0.0), cfg.coverage_spacing, cfg.body_margin, False)
    fh, _ = KinematicGait(exact=True).walk(Path.from_array(nodes), WalkState((0.6, 0.6, 0.0)))
    # Keep every foothold: the benchmark needs 500 observations from one lawnmower pass.
    keep_all = MeasurementModelConfig(reject_prob=0.0, stiff_reject_prob=0.0, edge_reject_prob=0.0)
    accepted, rho = MeasurementModel(sc, keep_all, seed=seed).measure(fh.xy)
    gmap = StiffnessGpMap(GpMapConfig(), scn.map_grid(sc))
    used = i = 0
    while used < 500:
        if accepted[i]:
            gmap.push(Observation(float(fh.time[i]), int(fh.legs[i]), *map(float, fh.xy[i]), float(rho[i])))
            used += 1
        i += 1
    gmap.process()
    pose = fh.poses[i // 3]
    ahead = 0.8 if pose[0] + 0.8 <= sc.arena.size[0] - cfg.body_margin else -0.8  # along the lane
    return sc, gmap.snapshot(), WalkState((float(pose[0]), float(pose[1]), 0.0)), np.array([pose[0] + ahead, pose[1], 0.0])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--replans", type=int, default=5, help="full replans to time (median)")
    ap.add_argument("--naive", type=int, default=10, help="candidates for the naive objective")
    args = ap.parse_args()
    from threadpoolctl import threadpool_limits
    from tercap_drake.planning.planner import (KinematicGait, LocalPlanner, LocalTrace, PlannerConfig, cell_weights,
                                      naive_trace)
    load0 = os.getloadavg()[0]
    sc, snap, state, end = build()
    cfg = PlannerConfig()
    walker = KinematicGait()
    lp = LocalPlanner(cfg, walker, sc.arena.size)
    os.chdir(tempfile.mkdtemp())  # pycma must write nothing; checked below
    import tercap_drake.planning.planner as planner_module
    spent = {"s": 0.0, "candidates": 0}

    class Timed(LocalTrace):  # the planner's objective, timed inside the replans
        def batch_flat(self, xy, legs, counts):
            t = time.perf_counter()
            out = super().batch_flat(xy, legs, counts)
            spent["s"] += time.perf_counter() - t
            spent["candidates"] += len(counts)
            return out

    planner_module.LocalTrace = Timed
    replan = []
    for k in range(args.replans):
        t = time.perf_counter()
        lp.plan(snap, state, end, seed=cfg.seed + k)
        replan.append(time.perf_counter() - t)
    planner_module.LocalTrace = LocalTrace
    assert not os.listdir("."), "pycma wrote files"
    # Candidates as CMA-ES draws them in its first generations.
    rng = np.random.default_rng(1)
    X = np.clip(rng.normal(0.0, cfg.sigma0, (10 * max(1, args.naive // 10 + 1), 2 * cfg.nodes)), -1, 1)
    nodes = [lp.nodes(x, state.pose, end, cfg.budget) for x in X]
    t = time.perf_counter()
    walks = walker.walk_many(nodes, state)
    footholds_ms = 1e3 * (time.perf_counter() - t) / len(nodes)
    cands = [(fh.xy, fh.legs) for fh, _ in walks]
    reach = 0.75 * cfg.budget + 0.55 + 0.15
    box = (min(state.pose[0], end[0]) - reach, max(state.pose[0], end[0]) + reach,
           min(state.pose[1], end[1]) - reach, max(state.pose[1], end[1]) + reach)
    with threadpool_limits(1):
        obj = LocalTrace(snap, None, box, cell_weights(snap, cfg), cfg.cell_tol, cfg.obs_tol)
        ours, reps = [], 20
        for _ in range(reps):
            t = time.perf_counter()
            vals = np.concatenate([obj.batch(cands[i:i + 10]) for i in range(0, len(cands), 10)])
            ours.append((time.perf_counter() - t) / len(cands))
    naive, ref = [], []
    for c in cands[:args.naive]:
        t = time.perf_counter()
        ref.append(naive_trace(snap, *c))
        naive.append(time.perf_counter() - t)
    diff = np.abs(vals[:len(ref)] - np.array(ref)) / np.array(ref)
    out = {"replan_s": float(np.median(replan)), "ours_eval_ms": 1e3 * float(np.median(ours)),
           "naive_eval_ms": 1e3 * float(np.median(naive)), "max_rel_diff": float(diff.max()),
           "speedup": float(np.median(naive) / np.median(ours)), "footholds_ms": footholds_ms,
           "replan_all_s": [round(v, 3) for v in replan], "candidates": len(ref),
           "replan_eval_ms": 1e3 * spent["s"] / spent["candidates"],
           "replan_objective_share": spent["s"] / sum(replan),
           "loadavg_start_end": [round(load0, 2), round(os.getloadavg()[0], 2)],
           "footholds_per_candidate": float(np.mean([len(c[0]) for c in cands])), "observations": snap.n_obs}
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
