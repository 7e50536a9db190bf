"""Map-resolution benchmark (issue 20, item 5): what limits the stiff-cell IoU of the map over
the walked part of an arena, measured on the footfalls of finished explorations.

Each run directory (from ``tercap explore --out DIR``, or the unseen-terrain benchmark's
``runs/unseen/physics_SEED``) holds the run's ``footfalls.csv``, ``metrics.json`` (the scenario)
and ``config.yaml`` (its mapping config). The run's accepted footfalls are mapped again, offline,
in several ways, and each map's ``iou_stiff_walked`` is computed as ``tercap explore`` does
(stiff = mean below 0.5, over the cells whose std fell below 0.8 of the prior's, inside the
arena). The mask is always the run's own map's, so every variant is scored on the same cells.

* ``run``: the run's own mapping config (the map the run made, rebuilt).
* ``length_scale`` / ``pooled``: the thesis' per-leg map with other Matern length scales and
  noise levels, and one GP over all legs (``mapping.per_leg: false``).
* ``nearest_footfall``: each cell takes the call (rho < 0.5) of its nearest accepted footfall:
  a map with the sharpest possible boundary the footfalls allow, and no smoothing.
* ``oracle_contact_patch``: the best a contact-patch observation model could do. A reading
  comes from the foot's contact disk (radius 2.5 cm, the foot's), not its centre; this variant
  is *told* where the disk met the ground it reports: every rigid reading whose centre lies off
  the stiff truth but within a disk radius plus one cell of it is moved onto the nearest stiff
  cell, every soft reading likewise onto the nearest soft cell. No model without the truth
  can place readings better, so its IoU bounds what the observation model alone can give.

The figures are of the footfalls the runs made (the paths followed the run's own map); a
variant's closed-loop IoU could differ. Prints one JSON object: per run and per variant
``iou_stiff_walked``, ``recall`` and ``false_positive_blobs``, the number of accepted footfalls
and of those on stiff ground; then medians per variant.

    python benchmarks/map_resolution.py runs/unseen/physics_* > benchmarks/results/map_resolution.json
"""

import argparse
import json
import pathlib
import statistics
import sys

import numpy as np

FOOT_DISK_M = 0.025     # the Daisy's foot radius (tercap_drake.robot.daisy.FOOT_RADIUS)
LENGTH_SCALES = (0.16, 0.12, 0.10, 0.08)
NOISES = (0.18, 0.05)


def _map(sc, ff, acc, cfg):
    from tercap_drake.mapping.gp_map import Observation, StiffnessGpMap
    from tercap_drake.robot import scenario as scn
    m = StiffnessGpMap(cfg, scn.map_grid(sc))
    for i in np.nonzero(acc)[0]:
        m.push(Observation(float(i), int(ff["leg"][i]), float(ff["x"][i]), float(ff["y"][i]), float(ff["rho"][i]), int(i) + 1))
    m.process()
    mean, std, _, _ = m.layers()
    return np.asarray(mean), np.asarray(std)


def _score(pred_stiff, truth, mask, xy) -> dict:
    """IoU over ``mask``; recall and false-positive blobs as tercap explore counts them."""
    from tercap_drake.mapping import map_scoring
    p, t = pred_stiff & mask, truth.stiff & mask
    union = int(np.sum(p | t))
    s = map_scoring.score_map(np.where(pred_stiff, 0.0, 1.0), truth, footfall_xy=xy)
    return {"iou_stiff_walked": float(np.sum(p & t) / union) if union else 1.0, "recall": s["recall"],
            "false_positive_blobs": s["false_positive_blobs"]}


def _nearest_calls(grid, xy, rigid) -> np.ndarray:
    from scipy.spatial import cKDTree
    X, Y = np.meshgrid(grid.x, grid.y)
    _, i = cKDTree(xy).query(np.column_stack([X.ravel(), Y.ravel()]))
    return rigid[i].reshape(X.shape)


def _oracle_patch(truth, ff, acc) -> tuple[dict, int]:
    """Footfalls with each reading moved to where its contact disk met what it reported."""
    from scipy import ndimage
    g = truth.grid
    cell = float(g.x[1] - g.x[0])
    d_stiff, i_stiff = ndimage.distance_transform_edt(~truth.stiff, sampling=cell, return_indices=True)
    d_soft, i_soft = ndimage.distance_transform_edt(truth.stiff, sampling=cell, return_indices=True)
    x, y = ff["x"].copy(), ff["y"].copy()
    moved = 0
    for k in np.nonzero(acc)[0]:
        ix, iy = int(np.argmin(abs(g.x - x[k]))), int(np.argmin(abs(g.y - y[k])))
        d, idx = (d_stiff, i_stiff) if ff["rho"][k] < 0.5 else (d_soft, i_soft)
        if 0 < d[iy, ix] <= FOOT_DISK_M + cell:
            x[k], y[k] = g.x[idx[1][iy, ix]], g.y[idx[0][iy, ix]]
            moved += 1
    return dict(ff, x=x, y=y), moved


def measure(run_dir: pathlib.Path) -> dict:
    import dataclasses

    from tercap_drake.mapping import map_scoring
    from tercap_drake.robot import scenario as scn
    from tercap_drake.robot.scenario_catalog import load_scenario
    from tercap_drake.run_config import load_run_config
    from tercap_drake.runs.exploration import prior_std
    from tercap_drake.runs.records import read_footfalls

    name = json.loads((run_dir / "metrics.json").read_text())["scenario"]
    sc = load_scenario(name)
    cfg = load_run_config(run_dir / "config.yaml").mapping
    ff = read_footfalls(run_dir / "footfalls.csv")
    acc = (ff["accepted"] > 0.5) & np.isfinite(ff["rho"])
    truth = scn.ground_truth(sc)
    xy = np.column_stack([ff["x"][acc], ff["y"][acc]])
    mean, std = _map(sc, ff, acc, cfg)
    mask = map_scoring.known_mask(std, prior_std(cfg)) & map_scoring.arena_mask(truth.grid)
    variants = {"run": _score(mean < 0.5, truth, mask, xy)}
    for per_leg in (True, False):
        for ls in LENGTH_SCALES:
            for noise in NOISES:
                c = dataclasses.replace(cfg, per_leg=per_leg, length_scale=ls, noise=noise)
                key = f"{'per_leg' if per_leg else 'pooled'}_ls{ls:.2f}_noise{noise:.2f}"
                variants[key] = _score(_map(sc, ff, acc, c)[0] < 0.5, truth, mask, xy)
    variants["nearest_footfall"] = _score(_nearest_calls(truth.grid, xy, ff["rho"][acc] < 0.5), truth, mask, xy)
    ff_oracle, moved = _oracle_patch(truth, ff, acc)
    variants["oracle_contact_patch"] = dict(_score(_map(sc, ff_oracle, acc, cfg)[0] < 0.5, truth, mask, xy),
                                            readings_moved=moved)
    ix = np.abs(truth.grid.x[None, :] - xy[:, :1]).argmin(axis=1)   # each footfall's nearest cell
    iy = np.abs(truth.grid.y[None, :] - xy[:, 1:]).argmin(axis=1)
    return {"run": str(run_dir), "scenario": name, "accepted_footfalls": int(acc.sum()),
            "footfalls_on_stiff_ground": int(truth.stiff[iy, ix].sum()),
            "stiff_cells_walked": int(np.sum(truth.stiff & mask)), "variants": variants}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("runs", nargs="+", type=pathlib.Path, help="run directories (footfalls.csv, metrics.json, config.yaml)")
    args = p.parse_args(argv)
    missing = [str(r) for r in args.runs if not (r / "footfalls.csv").is_file() or not (r / "metrics.json").is_file()]
    if missing:
        print(f"error: not a run directory (needs footfalls.csv and metrics.json): {', '.join(missing)}", file=sys.stderr)
        return 2
    rows = []
    for i, r in enumerate(args.runs, 1):
        print(f"[{i}/{len(args.runs)}] {r}", file=sys.stderr, flush=True)
        rows.append(measure(r))
    keys = list(rows[0]["variants"])
    medians = {k: statistics.median(r["variants"][k]["iou_stiff_walked"] for r in rows) for k in keys}
    best = max((k for k in keys if k not in ("nearest_footfall", "oracle_contact_patch")), key=medians.get)
    print(json.dumps({"runs": rows, "median_iou_stiff_walked": medians, "best_gp_variant": best,
                      "min_recall": {k: min(r["variants"][k]["recall"] for r in rows) for k in keys}}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
