"""Map scoring (tercap_drake.mapping.map_scoring) and a synthetic map + scoring test on a scenario."""

import numpy as np
import pytest

from tercap_drake.mapping.gp_map import GpMapConfig, StiffnessGpMap
from tercap_drake.mapping.map_scoring import (arena_mask, blobs, lawnmower_observations, score_map, stiff_cells,
                                      walked_mask)
from tercap_drake.robot.scenario import ground_truth, load_scenario


@pytest.fixture(scope="module")
def scenario():
    return load_scenario("majority_mattress")


@pytest.fixture(scope="module")
def truth(scenario):
    return ground_truth(scenario)


def test_synthetic_lawnmower_map_finds_every_plate(scenario, truth):
    obs = lawnmower_observations(scenario)
    mp = StiffnessGpMap(GpMapConfig(), truth.grid)  # thesis defaults: per-leg GPs, combined
    for o in obs:
        mp.push(o)
    mp.process()
    mean, std, _, _ = mp.layers()
    xy = np.array([[o.x, o.y] for o in obs])
    s = score_map(mean, truth, xy, std=std)
    assert [o["found"] for o in s["objects"]] == [True, True]
    assert s["recall"] == 1.0
    assert s["iou_stiff"] >= 0.8, s
    assert s["false_positive_blobs"] == 0
    assert s["rmse"] < 0.15
    centers = [o["center"] for o in s["objects"]]
    np.testing.assert_allclose(centers, [b.center for b in scenario.buried], atol=0.03)


def test_perfect_and_blank_maps(truth):
    s = score_map(truth.rho, truth)
    assert s["iou_stiff"] == 1.0 and s["recall"] == 1.0 and s["false_positive_blobs"] == 0
    assert s["rmse"] == 0.0
    assert s["mask_cells"] == int(arena_mask(truth.grid).sum()) == 92 * 92
    blank = score_map(np.ones(truth.grid.shape), truth)
    assert blank["recall"] == 0.0 and blank["iou_stiff"] == 0.0 and blank["blobs"] == 0
    assert not any(o["found"] for o in blank["objects"])
    assert set(s) >= {"objects", "recall", "false_positive_blobs", "iou_stiff", "rmse"}
    assert set(s["objects"][0]) == {"id", "center", "found"}


def test_false_positive_blob_and_std_mask(truth):
    mean = truth.rho.copy()
    r, c = truth.grid.index_of((2.3, 2.3))  # mattress in the middle of the arena
    mean[r - 2:r + 2, c - 2:c + 2] = 0.1
    s = score_map(mean, truth)
    assert s["false_positive_blobs"] == 1 and s["iou_stiff"] < 1.0
    assert score_map(mean, truth, min_blob_cells=17)["false_positive_blobs"] == 0
    std = np.full(mean.shape, 0.1)
    std[r - 2:r + 2, c - 2:c + 2] = 0.9  # the spurious blob is unknown terrain
    masked = score_map(mean, truth, std=std, max_std=0.5)
    assert masked["false_positive_blobs"] == 0 and masked["iou_stiff"] == 1.0
    assert stiff_cells([0.2, 0.6, 0.2], 0.5, std=[0.1, 0.1, 0.9], max_std=0.5).tolist() == [True, False, False]


def test_walked_mask_limits_scoring(truth):
    g = truth.grid
    m = walked_mask(g, [[1.4, 1.5]], radius=0.3)
    X, Y = np.meshgrid(g.x, g.y)
    np.testing.assert_array_equal(m, np.hypot(X - 1.4, Y - 1.5) <= 0.3)
    assert not walked_mask(g, np.zeros((0, 2))).any()
    # walking only around plate 1 at (1.4, 1.5): plate 0 cannot be found, plate 1 is
    s = score_map(truth.rho, truth, footfall_xy=[[1.4, 1.5]])
    assert [o["found"] for o in s["objects"]] == [False, True] and s["recall"] == 0.5
    assert s["mask_cells"] == int(m.sum())
    labels, n = blobs(truth.stiff & arena_mask(g))
    assert n == 4  # two planks, two plates
    with pytest.raises(ValueError):
        score_map(np.ones((3, 3)), truth)


def test_a_blob_on_the_floor_border_is_not_a_false_object():
    """Feet that stood on the rigid floor around the arena make a stiff blob at its edge: stiff
    ground that is there, not a false object (it counts in false_positive_blobs_strict)."""
    from tercap_drake.mapping.map_scoring import score_map
    from tercap_drake.robot import scenario as scn
    sc = scn.load_scenario("majority_mattress")
    truth = scn.ground_truth(sc)
    inside = np.flatnonzero(np.abs(truth.grid.x - 2.3) < 0.1)   # mid-way along the x axis
    edge = np.flatnonzero(truth.grid.y > 0)[:3]                  # the first rows inside the arena
    mean = np.ones(truth.stiff.shape)
    mean[np.ix_(edge, inside)] = 0.0
    s = score_map(mean, truth)
    assert (s["false_positive_blobs"], s["false_positive_blobs_strict"]) == (0, 1)
    mid = np.flatnonzero(np.abs(truth.grid.y - 2.3) < 0.1)      # the arena's middle: mattress only
    mean[np.ix_(mid, inside)] = 0.0
    s = score_map(mean, truth)
    assert (s["false_positive_blobs"], s["false_positive_blobs_strict"]) == (1, 2)
