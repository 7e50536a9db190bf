"""Scoring a stiffness map against a scenario's ground truth.

Stage: evaluation (thesis 6.3 judges Figs 28 and 30 by eye: "the planks and the hidden plates
were successfully located"; here the same judgement is made with numbers, for the map
experiments and the planner study of 7.3). Pure numpy/scipy.

* stiff cells: mean rho below ``threshold`` (0.5: halfway between rigid 0 and mattress 1),
  optionally only where the std is below ``max_std`` (unknown cells are not called stiff);
* the scored area ``mask``: by default the walked area, cells within ``walked_radius`` (0.3 m)
  of any footfall (the whole grid when no footfalls are given), inside the arena: the map grid
  is the arena plus a symmetric margin of floor (``scenario.map_grid``), which is not terrain to
  find objects in, so margin cells are left out unless ``include_margin``;
* ``iou_stiff``: |stiff & truth| / |stiff | truth| inside the mask (1.0 when both are empty);
* blobs: 8-connected components of the stiff cells inside the mask (``scipy.ndimage.label``);
  a buried object is *found* when a blob overlaps one of its cells; ``false_positive_blobs``
  counts blobs that neither overlap nor touch (8-neighbour) a stiff truth cell: a buried
  object, a rigid surface, or the rigid floor around the arena (a blob at the arena's edge made
  by feet that stood on the floor border reads stiff ground that is there, so it is not a false
  object; it was counted as one before issue 20, ``false_positive_blobs_strict`` keeps that count);
* ``rmse`` of the mean against the truth rho (0 stiff, 1 soft) inside the mask.

:func:`lawnmower_observations` is the synthetic measurement model used to test the map and
scoring (and to benchmark the map): tripod footfalls of a body walking a lawnmower, scored
0 / 1 from the ground truth plus Gaussian noise. It is not physics.
"""

import numpy as np
from scipy import ndimage

EIGHT = np.ones((3, 3), bool)


def lawnmower_observations(scenario, lane: float = 0.2, step: float = 0.07, noise: float = 0.1,
                           seed: int = 0, edge: float = 0.65, stance_radius: float = 0.55) -> list:
    """Observations (time-ordered) of tripod footfalls along a lawnmower: body lanes ``lane``
    apart from ``edge`` to W - ``edge``, a half cycle every ``step`` metres (0.75 s), feet at
    ``stance_radius`` around the body at the Daisy mount angles, rho = 0 on stiff truth and 1
    elsewhere, plus N(0, noise^2), clipped into [0, 1]."""
    from tercap_drake.mapping.gp_map import Observation
    from tercap_drake.robot.daisy import MOUNT_ANGLES, TRIPODS
    from tercap_drake.robot.scenario import resolve_materials, truth_at
    rng = np.random.default_rng(seed)
    table = resolve_materials(scenario)
    W, H = scenario.arena.size
    feet = stance_radius * np.column_stack([np.cos(MOUNT_ANGLES), np.sin(MOUNT_ANGLES)])
    obs, k = [], 0
    for j, yl in enumerate(np.arange(edge, H - edge + 1e-9, lane)):
        xs = np.arange(edge, W - edge + 1e-9, step)
        for x in (xs if j % 2 == 0 else xs[::-1]):
            for leg in TRIPODS[k % 2]:
                p = np.array([x, yl]) + feet[leg] + rng.normal(0, 0.02, 2)
                rho = 0.0 if truth_at(scenario, p[0], p[1], table)[1] else 1.0
                obs.append(Observation(0.75 * k, leg, float(p[0]), float(p[1]),
                                       float(np.clip(rho + rng.normal(0, noise), 0, 1)), id=len(obs) + 1))
            k += 1
    return obs


def stiff_cells(mean, threshold: float = 0.5, std=None, max_std: float | None = None) -> np.ndarray:
    """Cells called stiff: mean below threshold (and std below max_std when given)."""
    s = np.asarray(mean) < threshold
    if max_std is not None and std is not None:
        s &= np.asarray(std) < max_std
    return s


def walked_mask(grid, footfall_xy, radius: float = 0.3) -> np.ndarray:
    """(ny, nx) cells whose centre lies within ``radius`` of any footfall."""
    from scipy.spatial import cKDTree
    pts = np.asarray(footfall_xy, float).reshape(-1, 2)
    pts = pts[np.isfinite(pts).all(axis=1)]
    if len(pts) == 0:
        return np.zeros(grid.shape, bool)
    d, _ = cKDTree(pts).query(grid.points(), k=1, distance_upper_bound=radius + 1e-12)
    return (d <= radius).reshape(grid.shape)


def known_mask(std, prior_std: float, fraction: float = 0.8) -> np.ndarray:
    """The walked part of a map: cells whose std is below ``fraction`` of its prior value (the
    map has learned something there), whatever path the data came from."""
    return np.asarray(std, float) < fraction * float(prior_std)


def blobs(stiff: np.ndarray) -> tuple[np.ndarray, int]:
    """8-connected labels of a boolean image and their count."""
    labels, n = ndimage.label(stiff, structure=EIGHT)
    return labels, int(n)


def arena_mask(grid) -> np.ndarray:
    """Cells whose centre lies in the arena [0, W] x [0, H]; the grid is the arena plus a
    symmetric margin, so W = x[0] + x[-1] and H = y[0] + y[-1]."""
    x, y = np.asarray(grid.x), np.asarray(grid.y)
    W, H = x[0] + x[-1], y[0] + y[-1]
    inx = (x >= -1e-9) & (x <= W + 1e-9)
    iny = (y >= -1e-9) & (y <= H + 1e-9)
    return iny[:, None] & inx[None, :]


def object_centers(truth) -> dict[int, tuple[float, float]]:
    """Centroid (x, y) of each buried object's cells, by id."""
    X, Y = np.meshgrid(truth.grid.x, truth.grid.y)
    return {int(i): (float(X[truth.buried_id == i].mean()), float(Y[truth.buried_id == i].mean()))
            for i in np.unique(truth.buried_id) if i >= 0}


def score_map(mean, truth, footfall_xy=None, std=None, threshold: float = 0.5,
              max_std: float | None = None, walked_radius: float = 0.3, mask=None,
              min_blob_cells: int = 1, include_margin: bool = False) -> dict:
    """Score a mean map (ny, nx) against a :class:`~tercap_drake.robot.scenario.GroundTruth`.

    Returns ``{"objects": [{"id", "center", "found"}], "recall", "false_positive_blobs",
    "iou_stiff", "rmse"}`` plus ``"blobs"`` (blob count) and ``"mask_cells"``."""
    mean = np.asarray(mean, float)
    if mean.shape != truth.stiff.shape:
        raise ValueError(f"map shape {mean.shape} differs from the truth grid {truth.stiff.shape}")
    if mask is None:
        mask = (walked_mask(truth.grid, footfall_xy, walked_radius) if footfall_xy is not None
                else np.ones(mean.shape, bool))
    mask = np.asarray(mask, bool)
    if not include_margin:
        mask = mask & arena_mask(truth.grid)
    pred = stiff_cells(mean, threshold, std, max_std) & mask
    true = truth.stiff & mask
    union = int(np.sum(pred | true))
    iou = float(np.sum(pred & true) / union) if union else 1.0
    labels, n = blobs(pred)
    sizes = np.bincount(labels.ravel(), minlength=n + 1)
    keep = [b for b in range(1, n + 1) if sizes[b] >= min_blob_cells]
    stiff_blob = np.isin(labels, keep)
    objects = []
    for oid, c in sorted(object_centers(truth).items()):
        found = bool(np.any(stiff_blob & (truth.buried_id == oid)))
        objects.append({"id": oid, "center": [c[0], c[1]], "found": found})
    strict = sum(1 for b in keep if not np.any(truth.stiff[labels == b]))
    fp = sum(1 for b in keep
             if not np.any(truth.stiff[ndimage.binary_dilation(labels == b, structure=EIGHT)]))
    recall = float(np.mean([o["found"] for o in objects])) if objects else 1.0
    err = (mean - truth.rho)[mask]
    rmse = float(np.sqrt(np.mean(err ** 2))) if err.size else float("nan")
    return {"objects": objects, "recall": recall, "false_positive_blobs": int(fp), "iou_stiff": iou,
            "rmse": rmse, "blobs": len(keep), "mask_cells": int(mask.sum()),
            "false_positive_blobs_strict": int(strict)}
