"""GP stiffness map benchmark: update time against a scikit-learn refit.

For n = 100, 300, 1000, 2000 observations on the 96 x 96 grid of ``majority_mattress``
(synthetic lawnmower tripod footfalls, ``map_scoring.lawnmower_observations``), the median time
of one update: 3 new footholds (the next tripod), mean and std everywhere, with

* ``ours``: one incremental :class:`GpField` over all observations (``add`` + ``mean_grid`` +
  ``std_grid``; each repetition is undone with ``checkpoint``/``rollback`` so n stays fixed);
* ``dense``: the same, with ``cutoff_tol = 0`` (no tile or row of V left out: the full product
  ``L21 V``), in a second pass interleaved with ``ours`` (``ours_ms_vs_dense``, ``dense_ms``,
  ``speedup_vs_dense``); ``v_read_share`` is the median share of V that an update of ``ours``
  read;
* ``sklearn``: ``GaussianProcessRegressor(Matern + WhiteKernel, optimizer=None)`` refitted on
  the same n + 3 points, ``predict(grid, return_std=True)``, in the same run;

and the largest differences between the two (mean; std, sklearn's predictive std including the
WhiteKernel against ``std_grid(include_noise=True)``). ``map_results`` times the thesis map
itself (``StiffnessGpMap``: per-leg GPs, 3 footholds on 3 legs, plus the combination).

    python benchmarks/gp_map.py [--reps 25] [--threads 2] [--sklearn-blas-threads N] > gp_map.json

Prints JSON: {"results": [{"n_obs", "ours_ms", "sklearn_ms", "speedup", "max_abs_diff_mean",
"max_abs_diff_std", "ours_ms_vs_dense", "dense_ms", "speedup_vs_dense", "v_read_share",
"max_abs_diff_vs_dense"}],
"map_results": [...], "peak_memory_mb", "ours_memory_mb", ...}.
The machine's speed drifts (shared cores): the load average is reported with the numbers.
"""

import argparse
import json
import os
import resource
import sys
import time

import numpy as np


def median_ms(ts) -> float:
    return float(np.median(ts) * 1e3)


def field_bytes(f) -> int:
    return sum(a.nbytes for a in (f._V, f._T, f._L, f._X, f._r, f._beta, f._G, f._mean, f._var))


def bench_ours(cfg, grid, X, y, n, reps, dense=False):
    """Median update time of one pooled GpField at n observations, its fields after the first
    update (for the comparison with scikit-learn), its memory, and the median share of the
    (row, tile) pieces of V that an update read. With ``dense``, interleaved with the same
    updates of a dense field (``cutoff_tol = 0``: every row of V on every tile), timed alike."""
    import dataclasses

    from tercap_drake.mapping.gp_map import GpField
    fields = {}
    cfgs = [("ours", cfg)] + [("dense", dataclasses.replace(cfg, cutoff_tol=0.0))] * dense
    for name, c in cfgs:
        f = fields[name] = GpField.from_config(c, grid, capacity=n + 3)
        for i in range(0, n, 250):
            f.add(X[i:min(i + 250, n)], y[i:min(i + 250, n)])
    ts, read, out = {name: [] for name in fields}, [], {}
    for r in range(reps):
        new = slice(n + 3 * r, n + 3 * r + 3)
        for name, f in fields.items():
            tok = f.checkpoint()
            t = time.perf_counter()
            f.add(X[new], y[new])
            mean, std = f.mean_grid(), f.std_grid(include_noise=True)
            ts[name].append(time.perf_counter() - t)
            if r == 0:
                out[name] = (mean.ravel().copy(), std.ravel().copy())
            f.rollback(tok)
        u = fields["ours"].last_update
        read.append(u["row_tiles"] / (u["n"] * fields["ours"]._nt))
    if not dense:
        return {"ms": median_ms(ts["ours"]), "fields": out["ours"], "bytes": field_bytes(fields["ours"])}
    dense_diff = max(float(np.max(np.abs(a - b))) for a, b in zip(out["ours"], out["dense"]))
    return {"ms": median_ms(ts["ours"]), "dense_ms": median_ms(ts["dense"]), "fields": out["ours"],
            "bytes": field_bytes(fields["ours"]), "v_read": float(np.median(read)),
            "dense_diff": dense_diff}


def bench_sklearn(cfg, grid, X, y, n, reps, blas_threads=None):
    from sklearn.gaussian_process import GaussianProcessRegressor
    from threadpoolctl import threadpool_limits

    from tercap_drake.mapping.gp_map import sklearn_kernel
    pts = grid.points()
    ts = []
    with threadpool_limits(blas_threads):
        for _ in range(reps):
            t = time.perf_counter()
            gp = GaussianProcessRegressor(sklearn_kernel(cfg), optimizer=None, normalize_y=False)
            gp.fit(X[:n + 3], y[:n + 3] - cfg.prior_mean)
            m, s = gp.predict(pts, return_std=True)
            ts.append(time.perf_counter() - t)
            del gp
    return median_ms(ts), m + cfg.prior_mean, s


def bench_map(cfg, grid, obs, n, reps):
    from tercap_drake.mapping.gp_map import StiffnessGpMap
    mp = StiffnessGpMap(cfg, grid, capacity=n // 3 + 8)
    for o in obs[:n]:
        mp.push(o)
    mp.process()
    mp.layers()
    ts = []
    for r in range(reps):
        tokens = [f.checkpoint() for f in mp.fields]
        t = time.perf_counter()
        for o in obs[n + 3 * r:n + 3 * r + 3]:
            mp.push(o)
        mp.process()
        mp.layers()
        ts.append(time.perf_counter() - t)
        for f, tok in zip(mp.fields, tokens):
            f.rollback(tok)
    return {"n_obs": n, "map_ms": round(median_ms(ts), 3)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=25, help="updates timed per n (median)")
    ap.add_argument("--threads", type=int, default=2, help="GpMapConfig.threads")
    ap.add_argument("--sizes", type=int, nargs="+", default=[100, 300, 1000, 2000])
    ap.add_argument("--sklearn-blas-threads", type=int, default=None,
                    help="BLAS threads for scikit-learn (default: the library's own choice)")
    args = ap.parse_args(argv)
    from tercap_drake.mapping.gp_map import GpMapConfig
    from tercap_drake.mapping.map_scoring import lawnmower_observations
    from tercap_drake.robot.scenario import load_scenario, map_grid

    sc = load_scenario("majority_mattress")
    grid = map_grid(sc)
    obs = lawnmower_observations(sc, lane=0.2, step=0.07)
    need = max(args.sizes) + 3 * args.reps
    if len(obs) < need:
        obs += lawnmower_observations(sc, lane=0.2, step=0.07, seed=1)[:need - len(obs)]
    X = np.array([[o.x, o.y] for o in obs])
    y = np.array([o.rho for o in obs])
    cfg = GpMapConfig(threads=args.threads)
    load0 = os.getloadavg()
    ours, map_results, ours_bytes = {}, [], 0
    for n in args.sizes:  # ours first, so the peak memory below is the maps' alone
        ours[n] = bench_ours(cfg, grid, X, y, n, args.reps)
        ours_bytes = max(ours_bytes, ours[n]["bytes"])
        map_results.append(bench_map(cfg, grid, obs, n, args.reps))
        print(f"n={n}: ours {ours[n]['ms']:.2f} ms, map {map_results[-1]['map_ms']:.2f} ms", file=sys.stderr)
    peak_ours = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    vs_dense = {}
    for n in args.sizes:  # a second pass, ours and dense interleaved
        vs_dense[n] = bench_ours(cfg, grid, X, y, n, args.reps, dense=True)
        print(f"n={n}: ours {vs_dense[n]['ms']:.2f} ms, dense {vs_dense[n]['dense_ms']:.2f} ms", file=sys.stderr)
    results = []
    for n in args.sizes:
        sk_ms, m, s = bench_sklearn(cfg, grid, X, y, n, 3 if n <= 1000 else 2, args.sklearn_blas_threads)
        (mean, std), ms = ours[n]["fields"], ours[n]["ms"]
        o = vs_dense[n]
        results.append({"n_obs": n, "ours_ms": round(ms, 3), "sklearn_ms": round(sk_ms, 1),
                        "speedup": round(sk_ms / ms, 1),
                        "max_abs_diff_mean": float(np.max(np.abs(mean - m))),
                        "max_abs_diff_std": float(np.max(np.abs(std - s))),
                        "ours_ms_vs_dense": round(o["ms"], 3), "dense_ms": round(o["dense_ms"], 3),
                        "speedup_vs_dense": round(o["dense_ms"] / o["ms"], 2),
                        "v_read_share": round(o["v_read"], 3),
                        "max_abs_diff_vs_dense": o["dense_diff"]})
        print(f"n={n}: {results[-1]}", file=sys.stderr)
    by_n = {r["n_obs"]: r for r in results}
    out = {
        "results": results,
        "map_results": map_results,
        "peak_memory_mb": round(peak_ours, 1),
        "peak_memory_mb_with_sklearn": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, 1),
        "ours_memory_mb": round(ours_bytes / 2 ** 20, 1),
        "grid_cells": int(grid.x.size * grid.y.size),
        "threads": args.threads,
        "sklearn_blas_threads": args.sklearn_blas_threads,
        "reps": args.reps,
        "loadavg_start_end": [round(load0[0], 2), round(os.getloadavg()[0], 2)],
        "targets": {
            "n1000_update_le_4ms": by_n.get(1000, {}).get("ours_ms", np.inf) <= 4.0,
            "speedup_ge_300x_at_n1000": by_n.get(1000, {}).get("speedup", 0) >= 300,
            "memory_lt_1gb": peak_ours < 1024,
            "max_diff_le_1e-6": all(max(r["max_abs_diff_mean"], r["max_abs_diff_std"]) <= 1e-6
                                    for r in results),
        },
    }
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
