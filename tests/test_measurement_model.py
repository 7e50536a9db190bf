"""Fast measurement model, random arenas and the ``tercap sweep`` command."""

import argparse
import json
import math

import numpy as np
import pytest
from scipy import stats

from tercap_drake.robot import scenario as scn
from tercap_drake.cli import sweep
from tercap_drake.planning.measurement_model import (MeasurementModel, MeasurementModelConfig, fit_noise,
                                            full_lawnmower_length, run_measurement_model, stiff_at)
from tercap_drake.planning.planner import PlannerConfig
from tercap_drake.robot.random_arena import random_scenario


def test_rho_drawn_from_ground_truth():
    sc = scn.load_scenario("majority_mattress")
    plate, plank = sc.buried[0], sc.patches[0]
    keep = MeasurementModelConfig(reject_prob=0.0, stiff_reject_prob=0.0, edge_reject_prob=0.0)
    model = MeasurementModel(sc, keep, seed=3)
    n = 2000
    soft = np.tile([[2.4, 0.8]], (n, 1))
    on_plate = np.tile([plate.center], (n, 1))
    on_plank = np.tile([plank.center], (n, 1))
    x_edge = plank.center[0] - plank.size[0] / 2
    edge = np.tile([[x_edge, plank.center[1]]], (n, 1))  # foot half on it
    rim = np.tile([[x_edge - 0.02, plank.center[1]]], (n, 1))  # a sliver of the disk on it
    rho = {k: model.measure(xy)[1] for k, xy in
           (("soft", soft), ("plate", on_plate), ("plank", on_plank), ("edge", edge), ("rim", rim))}
    # the fitted normals, clipped into [0, 1] like eq. 9's scores: moments from scipy, not the model
    c = MeasurementModelConfig()
    def clipped(mu, sd):
        if sd == 0:
            return min(max(mu, 0.0), 1.0), 0.0
        m1 = stats.norm.expect(lambda x: np.clip(x, 0, 1), loc=mu, scale=sd)
        m2 = stats.norm.expect(lambda x: np.clip(x, 0, 1) ** 2, loc=mu, scale=sd)
        return m1, math.sqrt(max(m2 - m1 * m1, 0.0))
    assert rho["soft"].mean() == pytest.approx(clipped(c.soft_mean, c.soft_std)[0], abs=0.01)
    assert (rho["soft"] <= 1.0).all()
    assert np.mean(rho["soft"] >= 1.0) == pytest.approx(stats.norm.sf(1.0, c.soft_mean, c.soft_std), abs=0.04)
    assert np.mean(rho["soft"] < 0.5) < 0.01 + c.false_stiff_prob
    # a plate under the mattress reads the buried normal, a plank the rigid one (both clipped
    # at 0 like the extractor's scores: the fitted means are 0)
    for where, (mu, sd) in (("plate", (c.buried_mean, c.buried_std)), ("plank", (c.stiff_mean, c.stiff_std))):
        pm, ps = clipped(mu, sd)
        assert rho[where].mean() == pytest.approx(pm, abs=0.01) and rho[where].std() == pytest.approx(ps, abs=0.01)
        assert rho[where].max() < 0.5 and rho[where].min() >= 0.0
    if c.stiff_mean <= 0.0:  # a clipped normal at 0: at least half the plank readings are exactly 0
        assert np.mean(rho["plank"] == 0.0) >= 0.45
    # a foot on an edge is carried by the stiff side: it reads stiff, not an average
    assert c.edge_full <= 0.5 and np.mean(rho["edge"] < 0.5) == 1.0
    assert rho["edge"].mean() == pytest.approx(clipped(c.stiff_mean, c.stiff_std)[0], abs=0.01)
    f_rim = model.stiff_fraction(rim[:1])[0]
    assert 0 < f_rim < c.edge_full
    assert np.mean(rho["rim"] < 0.5) == pytest.approx(f_rim / c.edge_full, abs=0.04)
    assert model.stiff_fraction([plank.center, [2.4, 0.8]]).tolist() == [1.0, 0.0]
    assert stiff_at(sc, [[-0.1, 1.0], [2.4, 0.8], plate.center]).tolist() == [True, False, True]  # floor outside
    acc, r = MeasurementModel(sc, MeasurementModelConfig(reject_prob=0.3), seed=1).measure(soft)
    assert 0.27 < 1 - acc.mean() < 0.33 and np.isnan(r[~acc]).all()
    acc, _ = MeasurementModel(sc, MeasurementModelConfig(stiff_reject_prob=0.6), seed=1).measure(on_plate)
    assert 0.57 < 1 - acc.mean() < 0.63
    acc, _ = MeasurementModel(sc, MeasurementModelConfig(edge_reject_prob=0.9), seed=1).measure(edge)
    assert 0.87 < 1 - acc.mean() < 0.93


def test_noise_defaults_are_the_fit_to_the_physics_footfalls():
    cfg, counts = fit_noise()
    assert cfg == MeasurementModelConfig(), "refit: paste fit_noise()'s values into MeasurementModelConfig"
    assert counts["soft"] > 1000 and counts["full"] > 80 and counts["buried_accepted"] >= 8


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
    assert set(summary["planners"]) == {"cmaes", "cmaes_value_weighted", "lawnmower"} and summary["arenas"] == 2
    assert summary["planners"]["cmaes"]["runs"] == 2 and "cmaes_vs_lawnmower" in summary["paired"]
    for e in summary["planners"].values():
        assert {"rmse", "distance_to_full_recall_m"} <= set(e)
    for v in summary["paired"].values():
        assert set(v["p_value"]) == {"recall", "rmse", "distance_to_full_recall_m"}
    assert len(summary["runs"]) == 2 * 3
    assert (tmp_path / "recall_vs_distance.png").stat().st_size > 10_000


def test_sweep_runs_the_baselines_and_names_the_alias_by_what_it_does(tmp_path):
    """--planners adaptive,greedy,random,lawnmower: rows of the value-weighted planner under its
    name (the alias given twice runs once), greedy and random walk the budget like CMA-ES (their
    last path cut at it), and the value-weighted rows are those of its own name."""
    from tercap_drake.cli import main
    tiny = TINY[:-2]  # TINY without its --planners
    assert main(["sweep", *tiny, "--planners", "adaptive,greedy,random,lawnmower,cmaes_value_weighted",
                 "--workers", "1", "--out", str(tmp_path / "a")]) == 0
    rows = _sweep_rows(tmp_path / "a" / "sweep.csv")
    assert {r["planner"] for r in rows} == {"cmaes_value_weighted", "greedy", "random", "lawnmower"}
    assert len(rows) == 2 * 4 * 2
    for r in rows:
        if r["planner"] in ("greedy", "random") and float(r["checkpoint_m"]) == float(r["budget_m"]):
            assert float(r["budget_m"]) - 1e-6 <= float(r["distance_m"]) <= float(r["budget_m"]) + 0.16
    assert main(["sweep", *tiny, "--planners", "cmaes_value_weighted", "--workers", "1", "--out", str(tmp_path / "b")]) == 0
    assert _sweep_rows(tmp_path / "b" / "sweep.csv") == [r for r in rows if r["planner"] == "cmaes_value_weighted"]


def _rows(planner, arena, recalls, rmse):
    """A run's rows at checkpoints 1, 2, 3 m (distance walked 0.05 m past each)."""
    return [{"planner": planner, "arena": arena, "seed": 1, "budget_m": 3.0, "checkpoint_m": float(c),
             "distance_m": c + 0.05, "recall": r, "rmse": rmse, "iou_stiff": 0.5, "false_positive_blobs": 0,
             "footholds": 10 * c} for c, r in zip((1, 2, 3), recalls)]


def test_summary_distance_to_full_recall_and_wilcoxon_p_values():
    """Six arenas: A finds everything at the 1 m checkpoint on all but one (never there), B at 2
    m on three and never on the others; A's RMSE is lower on each arena by 0.01 k. The per-run
    distances, the per-planner quartiles (a never counts as longest), and each p-value equal
    scipy.stats.wilcoxon on the paired differences; equal runs give p = 1."""
    from scipy import stats
    rows, rmse_d = [], []
    for k in range(6):
        a_full = k != 5
        rows += _rows("A", k, [1.0, 1.0, 1.0] if a_full else [0.5, 0.5, 0.5], 0.2 - 0.01 * (k + 1))
        rows += _rows("B", k, [0.5, 1.0, 1.0] if k < 3 else [0.0, 0.5, 0.5], 0.2)
        rows += _rows("C", k, [0.5, 1.0, 1.0] if k < 3 else [0.0, 0.5, 0.5], 0.2)  # B's twin
        rmse_d.append(-0.01 * (k + 1))
    s = sweep.summarise(rows)
    runs = {(r["planner"], r["arena"]): r["distance_to_full_recall_m"] for r in s["runs"]}
    assert runs[("A", 0)] == pytest.approx(1.05) and runs[("A", 5)] is None
    assert runs[("B", 2)] == pytest.approx(2.05) and runs[("B", 3)] is None and len(runs) == 18
    fa, fb = s["planners"]["A"]["distance_to_full_recall_m"], s["planners"]["B"]["distance_to_full_recall_m"]
    assert fa["reached"] == 5 and fa["median"] == pytest.approx(1.05) and fa["q75"] == pytest.approx(1.05)
    assert fa["mean_of_reached"] == pytest.approx(1.05)
    assert fb["reached"] == 3 and fb["q25"] == pytest.approx(2.05) and fb["median"] is None and fb["q75"] is None
    assert s["planners"]["A"]["rmse"]["mean"] == pytest.approx(0.2 - 0.035)
    ab = s["paired"]["A_vs_B"]
    recall_d = [0.0, 0.0, 0.0, 0.5, 0.5, 0.0]  # at the budget (zeros dropped by the test)
    assert ab["recall"]["p_value"] == pytest.approx(stats.wilcoxon(recall_d).pvalue)
    assert ab["p_value"]["rmse"] == pytest.approx(stats.wilcoxon(rmse_d).pvalue) and ab["rmse"]["p_value"] < 0.05
    assert ab["rmse"]["median_difference"] == pytest.approx(-0.035)
    dist = ab["distance_to_full_recall_m"]
    assert dist["pairs"] == 3 and dist["median_difference"] == pytest.approx(-1.0)
    assert dist["first_only_reached"] == 2 and dist["second_only_reached"] == 0
    assert dist["p_value"] == pytest.approx(stats.wilcoxon([-1.0, -1.0, -1.0]).pvalue)
    bc = s["paired"]["B_vs_C"]  # every difference 0: nothing to tell apart
    assert bc["p_value"] == {"recall": 1.0, "rmse": 1.0, "distance_to_full_recall_m": 1.0}
    assert sweep.wilcoxon_p([]) is None
    assert sweep.full_recall_share(rows, "B") == ([2.05, 2.05, 2.05], [1 / 6, 2 / 6, 3 / 6])
    d, share = sweep.full_recall_share(rows, "A")
    assert d == pytest.approx([1.05] * 5) and share[-1] == pytest.approx(5 / 6)


def _sweep_rows(path):
    """sweep.csv's rows without the wall time, in a fixed order."""
    import csv
    with open(path, newline="") as fh:
        rows = [{k: v for k, v in r.items() if k != "wall_s"} for r in csv.DictReader(fh)]
    return sorted(rows, key=lambda r: (r["arena"], r["planner"], r["seed"], float(r["checkpoint_m"])))


TINY = ["--scenarios", "2", "--budget-frac", "0.06", "--iterations", "2", "--population", "4",
        "--checkpoints", "2", "--planners", "cmaes,lawnmower"]


def test_sweep_on_a_local_dask_cluster_gives_the_rows_of_one_process(tmp_path):
    """`tercap sweep --backend dask` (a real distributed.LocalCluster of 2 worker processes)
    writes the very rows `--workers 1` (loky, in this process) writes: the jobs are pure."""
    from tercap_drake.cli import main
    assert main(["sweep", *TINY, "--backend", "dask", "--workers", "2", "--out", str(tmp_path / "dask")]) == 0
    assert main(["sweep", *TINY, "--workers", "1", "--out", str(tmp_path / "one")]) == 0
    dask_rows = _sweep_rows(tmp_path / "dask" / "sweep.csv")
    assert len(dask_rows) == 2 * 2 * 2 and dask_rows == _sweep_rows(tmp_path / "one" / "sweep.csv")
    summary = json.loads((tmp_path / "dask" / "summary.json").read_text())
    assert set(summary["planners"]) == {"cmaes", "lawnmower"} and summary["arenas"] == 2


def test_sweep_resume_runs_only_what_is_missing_and_duplicates_nothing(tmp_path, capsys):
    """A sweep.csv cut by a crash (two runs complete, a third with one of its two checkpoint
    rows, then half a line) resumed with --resume: the complete runs are kept as they were
    (their wall_s too: not re-run), the others run, and the file ends up with the rows of an
    uninterrupted sweep, each once. A file from another budget is refused."""
    import shutil

    from tercap_drake.cli import main
    assert main(["sweep", *TINY, "--workers", "1", "--out", str(tmp_path / "full")]) == 0
    lines = (tmp_path / "full" / "sweep.csv").read_text().splitlines(keepends=True)
    header, body = lines[0], sorted(lines[1:])  # sorted: each run's two rows together
    cut = tmp_path / "cut"
    cut.mkdir()
    (cut / "sweep.csv").write_text(header + "".join(body[:5]) + body[5][:30])
    capsys.readouterr()
    assert main(["sweep", *TINY, "--workers", "1", "--resume", "--out", str(cut)]) == 0
    assert "resume: 2 runs already complete" in capsys.readouterr().out
    got, want = _sweep_rows(cut / "sweep.csv"), _sweep_rows(tmp_path / "full" / "sweep.csv")
    assert got == want and len(want) == 8
    keys = [(r["arena"], r["planner"], r["seed"], r["checkpoint_m"]) for r in got]
    assert len(set(keys)) == len(keys)
    kept = [ln for ln in (cut / "sweep.csv").read_text().splitlines(keepends=True) if ln in body[:4]]
    assert len(kept) == 4  # the complete runs' lines, byte for byte (wall_s included)
    summary = json.loads((cut / "summary.json").read_text())
    assert summary["planners"]["cmaes"]["runs"] == 2 and summary["paired"]["cmaes_vs_lawnmower"]["pairs"] == 2
    # resuming a finished study runs nothing and changes no row
    before = (cut / "sweep.csv").read_text()
    assert main(["sweep", *TINY, "--workers", "1", "--resume", "--out", str(cut)]) == 0
    assert (cut / "sweep.csv").read_text() == before
    # another study's file: a usage error, the file untouched
    shutil.copy(tmp_path / "full" / "sweep.csv", tmp_path / "full" / "keep.csv")
    assert main(["sweep", *TINY, "--budget-frac", "0.07", "--resume", "--out", str(tmp_path / "full")]) == 2
    assert "not --budget-frac 0.07 of its lawnmower" in capsys.readouterr().err
    assert main(["sweep", *TINY, "--checkpoints", "3", "--resume", "--out", str(tmp_path / "full")]) == 2
    assert "not one of --checkpoints 3: another study's file" in capsys.readouterr().err
    assert (tmp_path / "full" / "sweep.csv").read_text() == (tmp_path / "full" / "keep.csv").read_text()
    assert (tmp_path / "full" / "sweep.csv").read_text() == (tmp_path / "full" / "keep.csv").read_text()


def test_sweep_summarise_merges_shards_into_the_summary_of_one_sweep(tmp_path, capsys):
    """Arenas 0 and 1 run as two shards and merged with --summarise give the summary.json of
    one sweep over both (the figure too); a shard overlapping another merges its equal rows once;
    shards that disagree on a run, or a folder without sweep.csv, are usage errors."""
    from tercap_drake.cli import main
    one = TINY[2:]  # TINY without its "--scenarios 2"
    assert main(["sweep", *TINY, "--workers", "1", "--out", str(tmp_path / "both")]) == 0
    assert main(["sweep", *one, "--scenarios", "1", "--workers", "1", "--out", str(tmp_path / "s0")]) == 0
    assert main(["sweep", *one, "--scenarios", "1", "--first-scenario", "1", "--workers", "1",
                 "--out", str(tmp_path / "s1")]) == 0
    want = json.loads((tmp_path / "both" / "summary.json").read_text())
    for shards in (["s0", "s1"], ["s0", "both", "s1"]):
        out = tmp_path / "merged"
        assert main(["sweep", "--summarise", *[str(tmp_path / d) for d in shards], "--out", str(out)]) == 0
        got = json.loads((out / "summary.json").read_text())
        assert got.pop("shards") == [str(tmp_path / d) for d in shards]
        assert got == want and (out / "recall_vs_distance.png").stat().st_size > 10_000
    assert want["arenas"] == 2 and want["planners"]["cmaes"]["runs"] == 2
    csv1 = tmp_path / "s1" / "sweep.csv"
    lines = csv1.read_text().splitlines(keepends=True)
    f = lines[1].split(",")
    f[0] = "0"  # arena 1's first row now claims to be arena 0's, with other numbers
    csv1.write_text(lines[0] + ",".join(f) + "".join(lines[2:]))
    capsys.readouterr()
    assert main(["sweep", "--summarise", str(tmp_path / "s0"), str(tmp_path / "s1"), "--out", str(tmp_path / "m2")]) == 2
    err = capsys.readouterr().err
    assert f"--summarise {tmp_path / 's1'}: arena 0, " in err and "differs" in err
    assert main(["sweep", "--summarise", str(tmp_path / "nothing"), "--out", str(tmp_path / "m3")]) == 2
    assert f"--summarise {tmp_path / 'nothing'}: no sweep.csv there" in capsys.readouterr().err


@pytest.mark.parametrize("argv, message", [
    (["--scheduler", "tcp://127.0.0.1:1"], "--scheduler tcp://127.0.0.1:1: only with --backend dask or ray"),
    (["--backend", "spark"], "argument --backend: invalid choice: 'spark'"),
])
def test_sweep_backend_flags_are_usage_errors(tmp_path, capsys, argv, message):
    """Exit 2 with one error line (argparse's own errors come after its usage line), nothing run."""
    from tercap_drake.cli import main
    try:
        code = main(["sweep", *TINY, *argv, "--out", str(tmp_path / "o")])
    except SystemExit as e:  # argparse
        code = e.code
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and message in err[-1] and "Traceback" not in "".join(err)
    assert not (tmp_path / "o").exists()


def test_explore_measurement_model_end_to_end(tmp_path, capsys):
    """`tercap explore --measurement-model`: the issue's metrics keys, the footfalls it wrote are
    the ones the map holds and read the ground truth under them, and nothing simulated is
    written. Flags that need the physics are refused."""
    from tercap_drake.cli import main
    from tercap_drake.runs.records import read_footfalls
    out = tmp_path / "mm"
    cfg = tmp_path / "run.yaml"
    cfg.write_text("planner:\n  planner:\n    iterations: 5\n")  # a short CMA-ES keeps the test fast
    assert main(["explore", "--measurement-model", "--scenario", "mixed_terrain", "--budget-m", "4",
                 "--planner", "cmaes", "--config", str(cfg), "--out", str(out)]) == 0
    m = json.loads((out / "metrics.json").read_text())
    for k in ("scenario", "planner", "seed", "distance_walked_m", "sim_time_s", "wall_time_s", "realtime_factor",
              "footfalls", "accepted", "objects", "recall", "false_positive_blobs", "iou_stiff"):
        assert k in m, k
    assert m["mode"] == "measurement_model" and m["planner"] == "cmaes" and 3.5 <= m["distance_walked_m"] <= 4.2  # corners cut
    ff = read_footfalls(out / "footfalls.csv")
    assert len(ff["x"]) == m["footfalls"] and int(ff["accepted"].sum()) == m["accepted"] == m["map_observations"]
    sc = scn.load_scenario("mixed_terrain")
    acc = ff["accepted"] == 1
    stiff = stiff_at(sc, np.column_stack([ff["x"], ff["y"]])[acc])  # truth under the foot centre
    rho = ff["rho"][acc]
    assert stiff.sum() >= 5 and np.mean(rho[stiff] < 0.5) > 0.9 and np.mean(rho[~stiff] > 0.5) > 0.95
    assert (out / "map.npz").exists() and (out / "map.png").exists() and (out / "footfalls.png").exists()
    assert not (out / "replay.html").exists() and not (out / "trajectory.csv").exists()
    assert main(["explore", "--measurement-model", "--log", "x.jsonl", "--out", str(out)]) == 2
    assert "--log: not with --measurement-model" in capsys.readouterr().err
