"""Map metrics of the informative-path-planning literature (CAtNIPP and others), beside the
scores of ``map_scoring``: weighted RMSE, mean log loss and covariance trace of a GP map against
the ground truth. Used by ``tercap sweep`` (docs/commands/sweep.md) at every checkpoint.

Stage: mapping (pure numpy). Every metric is over the arena's cells without the edge margin
(``map_scoring.arena_mask``), the cells ``map_scoring.score_map`` scores with ``mask`` all true.
"""

import numpy as np

#: weight of a stiff truth cell (rho 0: a plank or a buried plate) in the weighted RMSE; a soft
#: cell weighs 1. Stiff cells are 2-7 % of a random arena (median 5 %), so at 10 they carry
#: about a third of the weighted mean (the plain RMSE: a twentieth): the score of finding and
#: outlining the objects, where the plain RMSE is mostly the mattress.
STIFF_WEIGHT = 10.0

#: smallest predictive variance the log loss divides by (a guard against a degenerate map; a
#: GP map's variance stays well above it)
MIN_VARIANCE = 1e-12


def weighted_rmse(mean, truth_rho, stiff, mask=None, stiff_weight: float = STIFF_WEIGHT) -> float:
    """sqrt(sum w (mean - rho)^2 / sum w) over the ``mask`` cells, w = ``stiff_weight`` on
    ``stiff`` truth cells and 1 elsewhere; nan with no cells."""
    mean, rho = np.asarray(mean, float), np.asarray(truth_rho, float)
    mask = np.ones(mean.shape, bool) if mask is None else np.asarray(mask, bool)
    w = np.where(np.asarray(stiff, bool), float(stiff_weight), 1.0)[mask]
    if w.size == 0:
        return float("nan")
    return float(np.sqrt(np.sum(w * (mean - rho)[mask] ** 2) / np.sum(w)))


def mean_log_loss(mean, std, truth_rho, mask=None) -> float:
    """Mean Gaussian negative log predictive density of the truth under the map, per cell:
    0.5 log(2 pi var) + (rho - mean)^2 / (2 var), var = std^2 (at least :data:`MIN_VARIANCE`);
    lower is better. nan with no cells."""
    mean, rho = np.asarray(mean, float), np.asarray(truth_rho, float)
    mask = np.ones(mean.shape, bool) if mask is None else np.asarray(mask, bool)
    var = np.maximum(np.asarray(std, float) ** 2, MIN_VARIANCE)[mask]
    if var.size == 0:
        return float("nan")
    return float(np.mean(0.5 * np.log(2 * np.pi * var) + (rho - mean)[mask] ** 2 / (2 * var)))


def covariance_trace(std, mask=None) -> float:
    """Trace of the map's predictive covariance over the ``mask`` cells: the sum of std^2 (the
    thesis planner's objective, eq. 12, over the whole arena); lower is better."""
    std = np.asarray(std, float)
    mask = np.ones(std.shape, bool) if mask is None else np.asarray(mask, bool)
    return float(np.sum(std[mask] ** 2))


def map_metrics(mean, std, truth) -> dict:
    """``weighted_rmse``, ``mean_log_loss`` and ``covariance_trace`` of a map (mean, std on the
    truth's grid) against a :class:`~tercap_drake.robot.scenario.GroundTruth`, over the arena
    without its margin."""
    from tercap_drake.mapping.map_scoring import arena_mask
    mean, std = np.asarray(mean, float), np.asarray(std, float)
    if mean.shape != truth.stiff.shape or std.shape != truth.stiff.shape:
        raise ValueError(f"map shape {mean.shape} / {std.shape} differs from the truth grid {truth.stiff.shape}")
    mask = arena_mask(truth.grid)
    return {"weighted_rmse": weighted_rmse(mean, truth.rho, truth.stiff, mask),
            "mean_log_loss": mean_log_loss(mean, std, truth.rho, mask),
            "covariance_trace": covariance_trace(std, mask)}
