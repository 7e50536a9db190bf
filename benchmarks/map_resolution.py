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


def _layers(sc, obs, cfg):
    from tercap_drake.runs import notebooks as nb
    mean, std, _, _ = nb.build_map(sc, obs, cfg).layers()
    return np.asarray(mean), np.asarray(std)


def _score(pred_stiff, truth, mask, xy) -> dict:
    """IoU over ``mask``; recall and false-positive blobs as tercap explore counts them."""
    from tercap_drake.mapping import map_scoring
    p, t = pred_stiff & mask, truth.stiff & mask
    union = int(np.sum(p | t))
    s = map_scoring.score_map(np.where(pred_stiff, 0.0, 1.0), truth, footfall_xy=xy)
    return {"iou_stiff_walked": float(np.sum(p & t) / union) if union else 1.0, "recall": s["recall"],
            "false_positive_blobs": s["false_positive_blobs"]}


def _cells(grid, xy) -> tuple[np.ndarray, np.ndarray]:
    """(row, column) of the cell nearest each point of ``xy`` (n x 2)."""
    return (np.abs(grid.y[None, :] - xy[:, 1:]).argmin(axis=1), np.abs(grid.x[None, :] - xy[:, :1]).argmin(axis=1))


def _nearest_calls(grid, xy, rigid) -> np.ndarray:
    from scipy.spatial import cKDTree
    X, Y = np.meshgrid(grid.x, grid.y)
    _, i = cKDTree(xy).query(np.column_stack([X.ravel(), Y.ravel()]))
    return rigid[i].reshape(X.shape)


def _oracle_patch(truth, obs) -> tuple[list, int]:
    """The observations with each reading moved to where its contact disk met what it reported."""
    from scipy import ndimage
    g = truth.grid
    cell = float(g.x[1] - g.x[0])
    d_stiff, i_stiff = ndimage.distance_transform_edt(~truth.stiff, sampling=cell, return_indices=True)
    d_soft, i_soft = ndimage.distance_transform_edt(truth.stiff, sampling=cell, return_indices=True)
    rows, cols = _cells(g, np.array([[o.x, o.y] for o in obs]))
    out, moved = [], 0
    for o, iy, ix in zip(obs, rows, cols):
        d, idx = (d_stiff, i_stiff) if o.rho < 0.5 else (d_soft, i_soft)
        if 0 < d[iy, ix] <= FOOT_DISK_M + cell:
            o = o._replace(x=float(g.x[idx[1][iy, ix]]), y=float(g.y[idx[0][iy, ix]]))
            moved += 1
        out.append(o)
    return out, moved


def measure(run_dir: pathlib.Path) -> dict:
    import dataclasses

    from tercap_drake.mapping import map_scoring
    from tercap_drake.robot import scenario as scn
    from tercap_drake.robot.scenario_catalog import load_scenario
    from tercap_drake.run_config import load_run_config
    from tercap_drake.runs import notebooks as nb
    from tercap_drake.runs.exploration import prior_std

    name = json.loads((run_dir / "metrics.json").read_text())["scenario"]
    sc = load_scenario(name)
    cfg = load_run_config(run_dir / "config.yaml").mapping
    obs = nb.observations(nb.read_footfall_rows(run_dir / "footfalls.csv"))  # accepted, finite rho
    truth = scn.ground_truth(sc)
    xy = np.array([[o.x, o.y] for o in obs]).reshape(-1, 2)
    mean, std = _layers(sc, obs, cfg)
    mask = map_scoring.known_mask(std, prior_std(cfg)) & map_scoring.arena_mask(truth.grid)
    variants = {"run": _score(mean < 0.5, truth, mask, xy)}
    for per_leg in (True, False):
        for ls in LENGTH_SCALES:
            for noise in NOISES:
                c = dataclasses.replace(cfg, per_leg=per_leg, length_scale=ls, noise=noise)
                key = f"{'per_leg' if per_leg else 'pooled'}_ls{ls:.2f}_noise{noise:.2f}"
                variants[key] = _score(_layers(sc, obs, c)[0] < 0.5, truth, mask, xy)
    rigid = np.array([o.rho < 0.5 for o in obs])
    variants["nearest_footfall"] = _score(_nearest_calls(truth.grid, xy, rigid), truth, mask, xy)
    moved_obs, moved = _oracle_patch(truth, obs)
    variants["oracle_contact_patch"] = dict(_score(_layers(sc, moved_obs, cfg)[0] < 0.5, truth, mask, xy),
                                            readings_moved=moved)
    return {"run": str(run_dir), "scenario": name, "accepted_footfalls": len(obs),
            "footfalls_on_stiff_ground": int(truth.stiff[_cells(truth.grid, xy)].sum()),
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
