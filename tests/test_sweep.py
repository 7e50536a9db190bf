"""``tercap sweep`` beyond the measurement-model basics of tests/test_measurement_model.py: the
map metrics, --config / --set reaching the jobs, Ray, and a tiny physics sweep."""

import csv
import json
import math
import sys

import numpy as np
import pytest
from scipy import stats

from tercap_drake.cli import main
from tercap_drake.mapping import map_metrics
from tercap_drake.mapping.map_scoring import arena_mask
from tercap_drake.robot import scenario_catalog
from tercap_drake.robot import scenario as scn
from tercap_drake.robot.random_arena import random_scenario
from tercap_drake.runs import sweep

TINY = ["--scenarios", "1", "--budget-frac", "0.06", "--iterations", "2", "--population", "4",
        "--checkpoints", "2", "--planners", "cmaes,lawnmower", "--workers", "1"]


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_map_metrics_match_a_direct_computation():
    """Weighted RMSE (stiff truth cells weigh STIFF_WEIGHT), mean log loss (scipy's Gaussian
    log density, divided by the variance) and covariance trace (sum of variances), over the
    arena without its margin."""
    truth = scn.ground_truth(random_scenario(3))
    rng = np.random.default_rng(1)
    mean = np.clip(truth.rho + rng.normal(0, 0.2, truth.rho.shape), 0, 1.2)
    std = rng.uniform(0.05, 0.9, truth.rho.shape)
    got = map_metrics.map_metrics(mean, std, truth)
    m = arena_mask(truth.grid)
    assert truth.stiff[m].any() and (~truth.stiff[m]).any()
    w = np.where(truth.stiff, map_metrics.STIFF_WEIGHT, 1.0)[m]
    assert got["weighted_rmse"] == pytest.approx(np.sqrt(np.average((mean - truth.rho)[m] ** 2, weights=w)))
    assert got["mean_log_loss"] == pytest.approx(-np.mean(stats.norm.logpdf(truth.rho[m], mean[m], std[m])))
    assert got["covariance_trace"] == pytest.approx(np.sum(std[m] ** 2))
    # weight 1: the plain RMSE of score_map over the same cells
    assert map_metrics.weighted_rmse(mean, truth.rho, truth.stiff, m, 1.0) == pytest.approx(
        np.sqrt(np.mean((mean - truth.rho)[m] ** 2)))
    # a sharper map with the same errors scores a larger loss where it is wrong
    big = np.abs(mean - truth.rho) > 0.3
    assert map_metrics.mean_log_loss(mean, std * 0.1, truth.rho, big & m) > map_metrics.mean_log_loss(
        mean, std, truth.rho, big & m)
    with pytest.raises(ValueError):
        map_metrics.map_metrics(mean[:-1], std[:-1], truth)


def test_sweep_rows_and_summary_carry_the_new_metrics(tmp_path):
    """Every row has the metric columns (the first version's columns first, unchanged);
    summary.json has them per planner; measurement-model rows leave the physics-only columns
    empty; a sweep.csv of the first version's columns still summarises."""
    assert main(["sweep", *TINY, "--out", str(tmp_path / "a")]) == 0
    rows = _rows(tmp_path / "a" / "sweep.csv")
    assert list(rows[0])[:14] == sweep.OLD_COLUMNS and list(rows[0]) == sweep.COLUMNS
    for r in rows:
        assert float(r["weighted_rmse"]) > 0 and math.isfinite(float(r["mean_log_loss"]))
        assert float(r["covariance_trace"]) > 0 and 0 < int(r["accepted"]) <= int(r["footholds"])
        assert r["classification_accuracy"] == r["efsm_complete_fraction"] == r["realtime_factor"] == ""
    for p in ("cmaes", "lawnmower"):
        cp = sorted((r for r in rows if r["planner"] == p), key=lambda r: float(r["checkpoint_m"]))
        assert float(cp[1]["covariance_trace"]) < float(cp[0]["covariance_trace"])  # walking shrinks it
    s = json.loads((tmp_path / "a" / "summary.json").read_text())
    for p in ("cmaes", "lawnmower"):
        e = s["planners"][p]
        assert {"recall", "rmse", "distance_to_full_recall_m", "weighted_rmse", "mean_log_loss",
                "covariance_trace", "accepted"} <= set(e)
        assert "classification_accuracy" not in e and "realtime_factor" not in e
    assert s["physics"] is False and s["set"] == [] and s["config"] is None
    assert {"weighted_rmse", "mean_log_loss", "covariance_trace"} <= set(s["runs"][0])
    # a shard written before the new columns: read with them empty, summarised as before
    old = tmp_path / "old"
    old.mkdir()
    with open(old / "sweep.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, sweep.OLD_COLUMNS, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    assert main(["sweep", "--summarise", str(old), "--out", str(tmp_path / "m")]) == 0
    m = json.loads((tmp_path / "m" / "summary.json").read_text())
    assert m["planners"]["cmaes"]["recall"] == s["planners"]["cmaes"]["recall"]
    assert "weighted_rmse" not in m["planners"]["cmaes"]
    assert main(["sweep", *TINY, "--resume", "--out", str(old)]) == 2  # refused: would mix the formats


def test_config_and_set_reach_every_job(tmp_path, capsys):
    """--set and --config change what the jobs do (a noisier GP map: other rows; another lawnmower
    spacing: another budget), and summary.json says so; a --set of a key the sweep sets per job,
    or a bad key, is a usage error before anything runs."""
    assert main(["sweep", *TINY, "--out", str(tmp_path / "base")]) == 0
    assert main(["sweep", *TINY, "--set", "mapping.noise=0.3", "--out", str(tmp_path / "noise")]) == 0
    cfg = tmp_path / "spacing.yaml"
    cfg.write_text("planner:\n  planner:\n    coverage_spacing: 1.0\n")
    assert main(["sweep", *TINY, "--config", str(cfg), "--out", str(tmp_path / "spacing")]) == 0
    base, noise, spacing = (_rows(tmp_path / d / "sweep.csv") for d in ("base", "noise", "spacing"))
    key = lambda r: (r["planner"], r["checkpoint_m"])  # noqa: E731
    base_by, noise_by = {key(r): r for r in base}, {key(r): r for r in noise}
    assert base_by.keys() == noise_by.keys()
    assert all(base_by[k]["budget_m"] == noise_by[k]["budget_m"] for k in base_by)
    assert any(base_by[k]["rmse"] != noise_by[k]["rmse"] for k in base_by)
    assert all(float(r["budget_m"]) < float(base[0]["budget_m"]) for r in spacing)  # half the lanes
    s = json.loads((tmp_path / "noise" / "summary.json").read_text())
    assert s["set"] == ["mapping.noise=0.3"]
    assert json.loads((tmp_path / "spacing" / "summary.json").read_text())["config"] == str(cfg)
    capsys.readouterr()
    assert main(["sweep", *TINY, "--set", "planner.kind=lawnmower", "--out", str(tmp_path / "x")]) == 2
    assert "planner.kind is set per job by tercap sweep" in capsys.readouterr().err
    assert main(["sweep", *TINY, "--set", "mapping.bogus=1", "--out", str(tmp_path / "y")]) == 2
    assert not (tmp_path / "x").exists() and not (tmp_path / "y").exists()


def test_physics_sweeps_run_the_planner_inline_unless_told(tmp_path):
    """A physics job's planner runs in the job's own process (planner.worker inline) unless the
    configuration names planner.worker; measurement-model studies keep the configuration as it is."""
    assert sweep.study_config(physics=True).planner.worker == "inline"
    assert sweep.study_config(physics=False).planner.worker == "process"
    assert sweep.study_config(sets=["planner.worker=thread"], physics=True).planner.worker == "thread"
    f = tmp_path / "c.yaml"
    f.write_text("planner:\n  worker: process\n")
    assert sweep.study_config(f, physics=True).planner.worker == "process"


def test_ray_backend_missing_is_a_usage_error_naming_the_extra(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray: ImportError
    assert main(["sweep", *TINY, "--backend", "ray", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "--backend ray needs ray" in err and "pip install 'tercap-drake[ray]'" in err


def test_sweep_on_ray_gives_the_rows_of_one_process(tmp_path):
    """joblib's Ray backend on a local Ray of 2 CPUs writes the rows of --workers 1."""
    pytest.importorskip("ray", reason="the ray extra is not installed (pip install 'tercap-drake[ray]')")
    assert main(["sweep", *TINY, "--backend", "ray", "--workers", "2", "--out", str(tmp_path / "ray")]) == 0
    assert main(["sweep", *TINY, "--out", str(tmp_path / "one")]) == 0
    strip = lambda rows: sorted(({k: v for k, v in r.items() if k != "wall_s"} for r in rows), key=str)  # noqa: E731
    got, want = strip(_rows(tmp_path / "ray" / "sweep.csv")), strip(_rows(tmp_path / "one" / "sweep.csv"))
    assert len(got) == 4 and got == want


@pytest.mark.slow
def test_physics_sweep_writes_physics_rows(tmp_path, full_length):
    """The issue's command, `tercap sweep --physics --scenarios 1 --planners cmaes --budget-frac
    0.1` (short form: 3 checkpoints; full length with TERCAP_FULL=1: the default 10), through the
    loky path: rows per checkpoint with the map metrics and the perception figures, the run's
    own outputs under runs/, the summary with the physics figures."""
    checkpoints = [] if full_length else ["--checkpoints", "3"]
    out = tmp_path / "P"
    assert main(["sweep", "--physics", "--scenarios", "1", "--planners", "cmaes", "--budget-frac", "0.1",
                 *checkpoints, "--out", str(out)]) == 0
    rows = _rows(out / "sweep.csv")
    k = 10 if full_length else 3
    assert len(rows) == k and list(rows[0]) == sweep.COLUMNS
    sc = scenario_catalog.load_scenario("physics_0")
    budget = float(rows[0]["budget_m"])
    assert budget == pytest.approx(0.1 * __import__(
        "tercap_drake.planning.measurement_model", fromlist=["x"]).full_lawnmower_length(sc))
    rows.sort(key=lambda r: float(r["checkpoint_m"]))
    assert [float(r["checkpoint_m"]) for r in rows] == pytest.approx([budget * (i + 1) / k for i in range(k)])
    d = [float(r["distance_m"]) for r in rows]
    assert d == sorted(d) and d[-1] > 0.5 * budget
    assert int(rows[-1]["objects"]) == len(sc.buried)
    for r in rows:
        assert 0 <= float(r["recall"]) <= 1 and float(r["rmse"]) > 0 and float(r["covariance_trace"]) > 0
        assert float(r["realtime_factor"]) > 0 and int(r["accepted"]) <= int(r["footholds"])
        if int(r["accepted"]):  # (empty before the first accepted footfall)
            assert 0 <= float(r["classification_accuracy"]) <= 1
    assert int(rows[-1]["accepted"]) > 0 and 0 < float(rows[-1]["efsm_complete_fraction"]) <= 1
    m = json.loads(next((out / "runs").glob("arena0_cmaes_seed1/metrics.json")).read_text())
    assert m["accepted"] == int(rows[-1]["accepted"])
    assert m["classification_accuracy"] == pytest.approx(float(rows[-1]["classification_accuracy"]))
    s = json.loads((out / "summary.json").read_text())
    assert s["physics"] is True
    assert {"classification_accuracy", "efsm_complete_fraction", "realtime_factor", "accepted",
            "distance_to_full_recall_m", "rmse", "mean_log_loss"} <= set(s["planners"]["cmaes"])


def test_physics_jobs_get_the_study_config_and_report_a_failed_run(tmp_path, monkeypatch, caplog):
    """A physics job hands run_explore the study's configuration (--set included) with the
    job's planner, seed and budget, the planner inline, no replay, its own output folder; a run
    that fell keeps its rows (every checkpoint, the final map) and is named in a warning.
    (run_explore replaced by a stand-in: in this process with --workers 1.)"""
    import types

    from tercap_drake.mapping.gp_map import GpMapConfig, StiffnessGpMap
    from tercap_drake.runs import exploration
    seen = []

    def fake_run_explore(sc, config, *, out_dir=None, replay="replay.html", progress=None, **kw):
        seen.append((sc.name, config, out_dir, replay))
        smap = StiffnessGpMap(GpMapConfig(), scn.ground_truth(sc).grid).snapshot()
        rows = [{"accepted": 1, "rho": 0.9, "truth_rigid": False}, {"accepted": 1, "rho": 0.1, "truth_rigid": False},
                {"accepted": 0, "rho": math.nan, "truth_rigid": False}]
        m = {"distance_walked_m": 0.4, "paths_planned": 1, "wall_time_s": 2.0, "realtime_factor": 0.5,
             "efsm_complete_fraction": 0.75, "fell": True, "sim_time_s": 9.0, "error": None, "interrupted": False}
        return types.SimpleNamespace(metrics=m, stiffness_map=smap, footfalls=rows)
    monkeypatch.setattr(exploration, "run_explore", fake_run_explore)
    out = tmp_path / "P"
    with caplog.at_level("WARNING", logger="tercap.sweep"):
        assert main(["sweep", "--physics", "--scenario-files", "physics_5", "--planners", "greedy", "--seeds", "2",
                     "--budget-frac", "0.2", "--checkpoints", "2", "--workers", "1", "--set", "mapping.noise=0.3",
                     "--out", str(out)]) == 0
    # greedy draws nothing at random: its one physics run (seed 1) stands for both seeds
    assert [s[0] for s in seen] == ["physics_5"]
    for (_, config, out_dir, replay), seed in zip(seen, (1,)):
        assert config.mapping.noise == 0.3 and config.planner.kind == "greedy" and config.planner.planner.seed == seed
        assert config.planner.worker == "inline" and replay is None
        assert out_dir == (out / "runs" / f"arena0_greedy_seed{seed}").resolve()
        assert config.planner.planner.distance_budget == pytest.approx(
            0.2 * __import__("tercap_drake.planning.measurement_model", fromlist=["x"]).full_lawnmower_length(
                scenario_catalog.load_scenario("physics_5")))
    rows = _rows(out / "sweep.csv")
    assert len(rows) == 4 and {r["distance_m"] for r in rows} == {"0.4"}
    assert [r["seed"] for r in rows] == ["1", "1", "2", "2"]
    assert [dict(r, seed="") for r in rows[:2]] == [dict(r, seed="") for r in rows[2:]]
    assert {(r["accepted"], r["classification_accuracy"], r["efsm_complete_fraction"], r["realtime_factor"])
            for r in rows} == {("2", "0.5", "0.75", "0.5")}
    assert "arena 0, greedy, seed 1: the robot fell at t = 9.0 s" in caplog.text
    s = json.loads((out / "summary.json").read_text())
    assert s["scenario_files"] == ["physics_5"] and s["physics"] is True and s["set"] == ["mapping.noise=0.3"]
    # --resume: both runs complete, nothing runs again, nothing is duplicated
    assert main(["sweep", "--physics", "--scenario-files", "physics_5", "--planners", "greedy", "--seeds", "2",
                 "--budget-frac", "0.2", "--checkpoints", "2", "--workers", "1", "--set", "mapping.noise=0.3",
                 "--resume", "--out", str(out)]) == 0
    assert len(seen) == 1 and _rows(out / "sweep.csv") == rows
    # --summarise of a shard without its summary.json still titles the figure as physics
    flags = []
    (out / "summary.json").unlink()
    with monkeypatch.context() as m:
        m.setattr(sweep, "plot", lambda rows, path, physics=False: flags.append(physics))
        assert main(["sweep", "--summarise", str(out), "--out", str(tmp_path / "merged")]) == 0
    assert flags == [True]
    # a file holding only seed 1's rows (cut right after them): --resume writes the copies, runs nothing
    (out / "sweep.csv").write_text("\n".join((out / "sweep.csv").read_text().splitlines()[:3]) + "\n")
    assert main(["sweep", "--physics", "--scenario-files", "physics_5", "--planners", "greedy", "--seeds", "2",
                 "--budget-frac", "0.2", "--checkpoints", "2", "--workers", "1", "--set", "mapping.noise=0.3",
                 "--resume", "--out", str(out)]) == 0
    assert len(seen) == 1 and _rows(out / "sweep.csv") == rows


def test_physics_with_the_process_planner_worker_is_a_usage_error(tmp_path, capsys):
    assert main(["sweep", "--physics", "--scenarios", "1", "--set", "planner.worker=process",
                 "--out", str(tmp_path / "o")]) == 2
    assert "planner.worker process" in capsys.readouterr().err and not (tmp_path / "o").exists()
    assert main(["sweep", "--scenario-files", "physics_1", "--scenarios", "1", "--out", str(tmp_path / "o")]) == 2
    assert "--scenarios: not with --scenario-files" in capsys.readouterr().err


def test_scenario_files_are_the_arenas(tmp_path, monkeypatch):
    """--scenario-files: arena i is the i-th scenario (a name or a YAML file, a relative path
    resolved before the jobs run), in a measurement-model sweep too; the summary lists them."""
    import shutil
    shutil.copy(scn.scenario_path("mixed_terrain"), tmp_path / "mine.yaml")
    monkeypatch.chdir(tmp_path)
    assert main(["sweep", "--scenario-files", "majority_mattress", "mine.yaml", "--planners", "lawnmower",
                 "--budget-frac", "0.05", "--checkpoints", "1", "--workers", "1", "--out", "o"]) == 0
    rows = {int(r["arena"]): r for r in _rows(tmp_path / "o" / "sweep.csv")}
    assert sorted(rows) == [0, 1]
    for i, name in enumerate(("majority_mattress", "mixed_terrain")):
        sc = scn.load_scenario(name)
        assert int(rows[i]["objects"]) == len(sc.buried)
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert s["scenario_files"] == ["majority_mattress", "mine.yaml"] and s["physics"] is False
