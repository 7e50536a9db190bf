"""Terrain the pipeline was not calibrated on (issue 20): the random physics arenas, the online
stiffness scale, the relative rigid checks and the distance budget that fits the arena."""

import dataclasses

import numpy as np
import pytest

from tercap_drake.config import ConfigError
from tercap_drake.perception.stiffness import (
    THESIS_T_K,
    StiffnessExtractorConfig,
    TerrainReference,
    extract,
    online_t_k,
)
from tercap_drake.planning.measurement_model import full_lawnmower_length
from tercap_drake.robot import random_arena
from tercap_drake.robot import scenario as scn
from tercap_drake.robot import scenario_catalog
from tercap_drake.run_config import RunConfig, load_run_config
from tercap_drake.runs.exploration import distance_budget, with_budget
from test_stiffness import T15, spring_sequence

CFG = StiffnessExtractorConfig(scale_file="")


# --------------------------------------------------------------------------- arenas

@pytest.mark.parametrize("seed", random_arena.DEVELOPMENT_SEEDS + random_arena.HELD_OUT_SEEDS)
def test_physics_arenas_are_seeded_and_in_range(seed):
    sc = random_arena.random_physics_scenario(seed)
    assert sc == random_arena.random_physics_scenario(seed)          # same seed, same arena
    assert 3.0 <= min(sc.arena.size) and max(sc.arena.size) <= 4.6
    assert 0.1 <= sc.layer_thickness <= 0.3 and sc.default_material in ("mattress", "foam")
    planks = [p for p in sc.patches if p.material == "plank"]
    assert len(planks) <= 2 and 1 <= len(sc.buried) <= 3
    assert all(0.01 <= b.depth <= 0.03 and b.material == "plate" for b in sc.buried)
    for b in sc.buried:                     # every plate lies under soft ground
        assert scn.material_at(sc, *b.center) in ("mattress", "foam")
    assert scn.truth_at(sc, *sc.start.xy) == (sc.default_material, False)   # starts on the majority


def test_development_and_held_out_seeds_differ_and_arenas_vary():
    assert not set(random_arena.DEVELOPMENT_SEEDS) & set(random_arena.HELD_OUT_SEEDS)
    arenas = [random_arena.random_physics_scenario(s) for s in random_arena.HELD_OUT_SEEDS]
    assert len({a.default_material for a in arenas}) == 2
    assert np.ptp([a.layer_thickness for a in arenas]) > 0.1


def test_generated_scenarios_load_by_name_and_round_trip_as_yaml(tmp_path):
    sc = scenario_catalog.load_scenario("physics_101")
    assert sc == random_arena.random_physics_scenario(101)
    assert scenario_catalog.load_scenario("random_3") == random_arena.random_scenario(3)
    assert scenario_catalog.load_scenario("mattress") == scn.load_scenario("mattress")
    path = tmp_path / "arena.yaml"
    path.write_text(scn.scenario_yaml(sc))
    assert scenario_catalog.load_scenario(path) == sc == scn.load_scenario(path)
    with pytest.raises(ConfigError, match="physics_SEED"):
        scenario_catalog.load_scenario("physics_x")
    with pytest.raises(ConfigError, match="physics_SEED"):    # the file loader knows files only
        scn.load_scenario("physics_101")


# --------------------------------------------------------------------------- online scale

def _walk(K_of, n, config=CFG, prior=THESIS_T_K):
    """Score n footfalls (legs in turn) with the StiffnessExtractor's online scale update."""
    ref, out = TerrainReference(), []
    for k in range(n):
        leg = k % 6
        m = extract(spring_sequence(K_of(k, leg), leg=leg, seed=k, id=k + 1), config, timing=T15,
                    t_k=online_t_k(prior, ref, config), reference=ref)
        ref = ref.add(m, prior[leg], config.scale_window)
        out.append(m)
    return out, ref


def test_online_scale_follows_a_stiffer_soft_layer():
    # Ground twice as stiff as the calibration (a thinner layer): the calibrated scale reads it
    # rho 0.5 everywhere, the online one as soft as the reference after a footfall or two.
    stiffer = lambda k, leg: 2.0 * THESIS_T_K[leg]
    online, ref = _walk(stiffer, 24)
    calibrated, _ = _walk(stiffer, 24, dataclasses.replace(CFG, scale="calibrated"))
    assert all(m.accepted for m in online)
    assert np.median([m.rho for m in calibrated]) == pytest.approx(0.5, abs=0.03)
    assert min(m.rho for m in online[2:]) > 0.95
    assert ref.factor() == pytest.approx(2.0, rel=0.05)
    assert online[-1].t_k == pytest.approx(2.0 * THESIS_T_K[online[-1].leg], rel=0.05)


def test_a_stiff_minority_does_not_move_the_scale():
    # One footfall in five on a plate (3 x stiffer): the median ignores them, and they read stiff.
    plate = lambda k, leg: THESIS_T_K[leg] * (3.0 if k % 5 == 4 else 1.0)
    out, ref = _walk(plate, 40)
    assert ref.factor() == pytest.approx(1.0, rel=0.05)
    on_plate = [m.rho for k, m in enumerate(out) if k % 5 == 4]
    assert max(on_plate) < 0.4


def test_prior_weight_and_window():
    ref = TerrainReference()
    assert ref.factor(1) == 1.0 and ref.factor(0) == 1.0
    ratios = TerrainReference(ratios=(2.0, 2.0, 2.0))
    assert ratios.factor(1) == 2.0 and ratios.factor(5) == 1.0
    m = extract(spring_sequence(4000.0, leg=0), CFG, timing=T15)
    for _ in range(10):
        ref = ref.add(m, THESIS_T_K[0], window=4)
    assert len(ref.ratios) == 4


def test_rigid_threshold_shrinks_with_a_stiffer_terrain_and_never_grows():
    seq = spring_sequence(15000.0, peak_force=70.0)      # sinks ~4.7 mm: not rigid at 4 mm
    ext = extract(seq, CFG, timing=T15).extension
    assert not extract(seq, CFG, timing=T15).rigid
    loose = dataclasses.replace(CFG, rigid_extension=ext + 0.001)
    assert extract(seq, loose, timing=T15).rigid            # the absolute threshold calls it rigid
    # ... but on ground whose soft footfalls sink only 8 mm, 30 % of that is 2.4 mm: not rigid.
    stiff_soft = TerrainReference(ratios=(1.0,), extensions=(0.008,), loaded=(0.005,))
    assert not extract(seq, loose, timing=T15, reference=stiff_soft).rigid
    # A soft terrain sinking 50 mm does not raise the threshold above the absolute one.
    soft = TerrainReference(ratios=(1.0,), extensions=(0.05,), loaded=(0.03,))
    assert not extract(seq, CFG, timing=T15, reference=soft).rigid


def test_scale_is_a_checked_key():
    assert RunConfig().perception.extractor.scale == "online"
    with pytest.raises(ConfigError, match="perception.extractor.scale"):
        load_run_config(overrides=[("perception.extractor.scale", "sometimes")])


# --------------------------------------------------------------------------- budget

def test_default_budget_is_most_of_the_arenas_lawnmower():
    cfg = RunConfig()
    for name in ("majority_mattress", "physics_101", "physics_4"):
        sc = scenario_catalog.load_scenario(name)
        full = full_lawnmower_length(sc)
        assert distance_budget(cfg, sc) == pytest.approx(0.9 * full)
        assert with_budget(cfg, sc).planner.planner.distance_budget == pytest.approx(0.9 * full)
    assert cfg.planner.planner.distance_budget == 0.0            # with_budget copies
    sc = scn.load_scenario("majority_mattress")
    assert distance_budget(load_run_config(overrides=[("planner.planner.distance_budget", 7.0)]), sc) == 7.0
    assert distance_budget(load_run_config(overrides=[("planner.budget_fraction", 0.25)]), sc) == \
        pytest.approx(0.25 * full_lawnmower_length(sc))
    with pytest.raises(ConfigError, match="budget_fraction"):
        distance_budget(load_run_config(overrides=[("planner.budget_fraction", 0.0)]), sc)


# --------------------------------------------------------------------------- physics

@pytest.mark.slow
def test_a_plate_3cm_under_a_mattress_is_felt_while_walking(tmp_path):
    """Issue 20: plates 3 cm under the surface of a 0.2 m mattress must be found. The robot walks
    across a plate strip (all the arena's width) buried 3 cm deep: the footfalls over it read
    stiff (rho < 0.5), those on the mattress around it soft, with the default (online) scale."""
    import os

    from tercap_drake.locomotion import paths
    from tercap_drake.runs.walking import run_walk
    full = os.environ.get("TERCAP_FULL") == "1"
    sc = scn.Scenario(name="plate_strip", arena=scn.Arena(size=[2.6, 1.2]), layer_thickness=0.2,
                      default_material="mattress", start=scn.Start(xy=[0.5, 0.6]),
                      buried=[scn.Buried(material="plate", center=[1.45, 0.6], size=[0.5, 1.2], depth=0.03)])
    scn.validate_scenario(sc)
    path = paths.make_path("straight", sc, length=1.8 if full else 1.4)
    run_walk(sc, RunConfig().validate(), path, path_name="straight", out_dir=tmp_path)
    from tercap_drake.runs.records import read_footfalls
    ff = read_footfalls(tmp_path / "footfalls.csv")
    acc = ff["accepted"] > 0.5
    inner = acc & (ff["truth_rigid"] > 0.5) & (ff["truth_border"] < 0.5)
    soft = acc & (ff["truth_rigid"] < 0.5) & (ff["truth_border"] < 0.5) & (ff["x"] > 0.7)
    assert inner.sum() >= 3 and soft.sum() >= 6
    assert np.median(ff["rho"][inner]) < 0.5
    assert np.median(ff["rho"][soft]) > 0.8
    assert np.median(ff["K"][inner]) > 2.0 * np.median(ff["K"][soft])


def test_a_jump_in_a_stiff_ramp_is_read_and_in_a_soft_one_rejected():
    from test_stiffness import modified
    for K, expect in ((2300.0, "discontinuity"), (9000.0, "kinked")):
        seq = spring_sequence(K, leg=2, noise=0.5)
        fz = np.array(seq.fz)
        fz[120:] += 45.0          # a 45 N step, above max_force_jump (40 N)
        m = extract(modified(seq, fz=fz), CFG, timing=T15)
        assert (m.fit if m.accepted else m.reject_reason) == expect
        if m.accepted:
            assert m.rho < 0.5 and not m.rigid
    gap = spring_sequence(9000.0)
    t = np.array(gap.t)
    t[150:] += 0.1                # missing samples: nothing to read, whatever the stiffness
    assert extract(modified(gap, t=t), CFG, timing=T15).reject_reason == "discontinuity"


def test_unseen_terrain_benchmark_summary_and_table(load_benchmark):
    bench = load_benchmark("unseen_terrain")
    row = dict(seed=101, scenario="physics_101", size_m=[3.9, 3.2], layer_m=0.158, majority="foam", planks=2,
               plate_depths_m=[0.012, 0.023], plates_under=["foam", "mattress"], recall=1.0, objects_found=2,
               objects=2, false_positive_blobs=0, false_positive_blobs_strict=1, iou_stiff=0.5, iou_stiff_walked=0.6,
               distance_walked_m=14.0)
    miss = dict(row, seed=102, scenario="physics_102", recall=0.5, objects_found=1, false_positive_blobs=2,
                iou_stiff_walked=0.9)
    s = bench.summary([row, miss, {"seed": 103, "scenario": "physics_103", "error": "boom"}])
    assert (s["arenas"], s["errors"], s["arenas_all_found"], s["objects_found"], s["objects"]) == (3, 1, 1, 3, 4)
    assert s["false_positive_blobs_max"] == 2 and s["iou_stiff_walked_median"] == pytest.approx(0.75)
    assert s["targets"] == {"recall_1_on_every_arena": False, "at_most_1_false_positive_each": False,
                            "iou_median_at_least_0.8": False}
    table = bench.table([row, {"seed": 103, "scenario": "physics_103", "error": "boom"}])
    assert "| physics_101 | 3.90 x 3.20 | foam 15.8 cm | 2 | 1.2 cm foam, 2.3 cm mattress | 2 of 2 | 0 (1) | 0.60 | 14.0 |" in table
    assert "physics_103 | error: boom" in table


def _synthetic_run(tmp_path, scenario, readings):
    """A run directory as tercap explore writes it, with the given (leg, x, y, rho) readings."""
    import csv
    import json

    from tercap_drake.run_config import default_config_yaml
    from tercap_drake.runs.records import FOOTFALL_COLUMNS
    tmp_path.mkdir(parents=True, exist_ok=True)
    (tmp_path / "metrics.json").write_text(json.dumps({"scenario": scenario}))
    (tmp_path / "config.yaml").write_text(default_config_yaml())
    with open(tmp_path / "footfalls.csv", "w", newline="") as f:
        w = csv.DictWriter(f, FOOTFALL_COLUMNS)
        w.writeheader()
        for i, (leg, x, y, rho) in enumerate(readings):
            w.writerow({"time": i, "leg": leg, "sequence": i + 1, "x": x, "y": y, "rho": rho, "accepted": 1})
    return tmp_path


def test_map_resolution_benchmark_scores_variants_and_the_contact_patch_oracle(tmp_path, load_benchmark):
    """benchmarks/map_resolution.py on footfalls read from the ground truth of a built-in arena:
    every variant finds every object; readings called rigid just off a plate's edge (a foot
    straddling it) are the ones the oracle moves, and moving them can only sharpen the map."""
    bench = load_benchmark("map_resolution")
    sc = scn.load_scenario("majority_mattress")
    truth = scn.ground_truth(sc)
    W, H = sc.arena.size
    xs, ys = np.arange(0.1, W, 0.12), np.arange(0.1, H, 0.12)
    readings = []
    for k, (x, y) in enumerate((x, y) for x in xs for y in ys):
        ix, iy = np.argmin(abs(truth.grid.x - x)), np.argmin(abs(truth.grid.y - y))
        readings.append((k % 6, x, y, 0.1 if truth.stiff[iy, ix] else 1.0))
    clean = bench.measure(_synthetic_run(tmp_path / "clean", "majority_mattress", readings))
    assert clean["variants"]["oracle_contact_patch"]["readings_moved"] == 0
    assert all(v["recall"] == 1.0 for v in clean["variants"].values())
    assert 0.5 < clean["variants"]["run"]["iou_stiff_walked"] <= 1.0
    # rigid calls 2 cm outside the right edge of every stiff region, on soft ground
    stiff = truth.stiff
    edge = np.argwhere(stiff[:, :-1] & ~stiff[:, 1:])[::3]
    extra = [(0, truth.grid.x[j] + 0.025 + 0.02, truth.grid.y[i], 0.1) for i, j in edge]
    assert extra
    straddled = bench.measure(_synthetic_run(tmp_path / "straddle", "majority_mattress", readings + extra))
    v = straddled["variants"]
    assert v["oracle_contact_patch"]["readings_moved"] == len(extra)
    assert v["oracle_contact_patch"]["iou_stiff_walked"] > v["run"]["iou_stiff_walked"]
    assert straddled["footfalls_on_stiff_ground"] == clean["footfalls_on_stiff_ground"]
