"""Fast measurement model, random arenas and the ``tercap sweep`` command."""

import argparse
import json

import numpy as np
import pytest

from tercap_drake import scenario as scn
from tercap_drake.commands import sweep
from tercap_drake.measurement_model import (MeasurementModel, MeasurementModelConfig, full_lawnmower_length,
                                            run_measurement_model, stiff_at)
from tercap_drake.planner import PlannerConfig
from tercap_drake.random_arena import random_scenario


def test_rho_drawn_from_ground_truth():
    sc = scn.load_scenario("majority_mattress")
    plate, plank = sc.buried[0], sc.patches[0]
    model = MeasurementModel(sc, MeasurementModelConfig(reject_prob=0.0, stiff_reject_prob=0.0), seed=3)
    n = 400
    soft = np.tile([[2.4, 0.8]], (n, 1))
    on_plate = np.tile([plate.center], (n, 1))
    on_plank = np.tile([plank.center], (n, 1))
    edge = np.tile([[plank.center[0] - plank.size[0] / 2, plank.center[1]]], (n, 1))  # foot half on it
    rho = {k: model.measure(xy)[1] for k, xy in
           (("soft", soft), ("plate", on_plate), ("plank", on_plank), ("edge", edge))}
    # N(1, 0.15) clipped at 1 (eq. 9), 2% false stiff readings: as measured in the physics runs
    assert rho["soft"].mean() == pytest.approx(0.93, abs=0.03) and (rho["soft"] <= 1.0).all()
    assert 0.0 < np.mean(rho["soft"] < 0.5) < 0.06
    assert rho["plate"].mean() < 0.06 and rho["plank"].mean() < 0.06 and (rho["plate"] >= 0).all()
    assert 0.3 < rho["edge"].mean() < 0.7  # the foot disk straddles the plank's edge
    assert model.stiff_fraction([plank.center, [2.4, 0.8]]).tolist() == [1.0, 0.0]
    assert stiff_at(sc, [[-0.1, 1.0], [2.4, 0.8]]).tolist() == [True, False]  # floor outside
    acc, r = MeasurementModel(sc, MeasurementModelConfig(reject_prob=0.3), seed=1).measure(soft)
    assert 0.2 < 1 - acc.mean() < 0.4 and np.isnan(r[~acc]).all()
    acc, _ = MeasurementModel(sc, MeasurementModelConfig(stiff_reject_prob=0.6), seed=1).measure(on_plate)
    assert 0.5 < 1 - acc.mean() < 0.7


def test_random_arenas_valid_and_reproducible():
    for seed in range(12):
        sc = random_scenario(seed)
        scn.validate_scenario(sc)
        assert 2 <= len(sc.buried) <= 4 and 1 <= len(sc.patches) <= 3
        assert sc.default_material == "mattress" and sc.arena.size == [4.6, 4.6]
        truth = scn.ground_truth(sc)
        assert not truth.stiff[scn.map_grid(sc).index_of(sc.start.xy)]
        for b in sc.buried:  # a plate lies under mattress, not under a plank
            assert scn.material_at(sc, *b.center) == "mattress"
    a, b = random_scenario(5), random_scenario(5)
    assert [p.center for p in a.buried] == [p.center for p in b.buried]
    assert [p.center for p in a.buried] != [p.center for p in random_scenario(6).buried]


def test_closed_loop_records_checkpoints():
    sc = random_scenario(2)
    budget = 0.1 * full_lawnmower_length(sc)
    cfg = PlannerConfig(iterations=3)
    runs = {k: run_measurement_model(sc, k, 1, budget, planner_cfg=cfg, checkpoints=4) for k in ("lawnmower", "cmaes")}
    for k, r in runs.items():
        rows = r["rows"]
        assert [row["checkpoint_m"] for row in rows] == pytest.approx([budget * (i + 1) / 4 for i in range(4)])
        d = [row["distance_m"] for row in rows]
        assert d == sorted(d) and d[-1] >= budget - 1e-6 and d[-1] <= budget + 0.16
        assert all(0 <= row["recall"] <= 1 and row["rmse"] >= 0 for row in rows)
        assert r["footholds"] > 0 and r["map"].n_obs > 0
    assert runs["lawnmower"]["replans"] == 1 and runs["cmaes"]["replans"] >= 2


def test_tiny_sweep_end_to_end(tmp_path):
    parser = argparse.ArgumentParser()
    sweep.add_arguments(parser)
    args = parser.parse_args(["--scenarios", "2", "--seeds", "1", "--budget-frac", "0.06", "--iterations", "2",
                              "--population", "4", "--checkpoints", "3", "--workers", "1", "--out", str(tmp_path)])
    assert sweep.run(args) == 0
    rows = (tmp_path / "sweep.csv").read_text().strip().splitlines()
    assert rows[0].split(",") == sweep.COLUMNS and len(rows) == 1 + 2 * 3 * 3
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert set(summary["planners"]) == {"cmaes", "adaptive", "lawnmower"} and summary["arenas"] == 2
    assert summary["planners"]["cmaes"]["runs"] == 2 and "cmaes_vs_lawnmower" in summary["paired"]
    assert (tmp_path / "recall_vs_distance.png").stat().st_size > 10_000
