"""One road for every run: configuration flags, overrides, provenance and packaging (the layout
of issue 17), checked as a user meets them."""

import json
import pathlib
import subprocess
import sys
import zipfile

import pytest
import yaml

from tercap_drake.cli import main as tercap
from tercap_drake.run_config import RunConfig, load_run_config

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_version(capsys):
    import tercap_drake
    with pytest.raises(SystemExit) as e:
        tercap(["--version"])
    assert e.value.code == 0 and capsys.readouterr().out.strip() == f"tercap-drake {tercap_drake.__version__}"


def test_a_config_files_planner_is_the_one_that_runs(tmp_path):
    """planner.kind in --config is not overridden by a flag's default (it used to be)."""
    cfg = tmp_path / "run.yaml"
    cfg.write_text("planner:\n  kind: lawnmower\n  planner: {distance_budget: 3.0}\n")
    out = tmp_path / "out"
    assert tercap(["explore", "--measurement-model", "--config", str(cfg), "--out", str(out)]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["planner"] == "lawnmower" and m["distance_budget_m"] == 3.0
    # a flag given on the command line wins over the file
    assert tercap(["explore", "--measurement-model", "--config", str(cfg), "--planner", "cmaes",
                   "--set", "planner.planner.iterations=3", "--out", str(out)]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["planner"] == "cmaes"
    written = yaml.safe_load((out / "config.yaml").read_text())
    assert written["planner"]["kind"] == "cmaes" and written["planner"]["planner"]["iterations"] == 3


def test_set_overrides_are_validated_like_a_file(tmp_path, capsys):
    assert load_run_config(None, [("mapping.noise", 0.1)]).mapping.noise == 0.1
    for text, needle in [("mapping.noise=-1", "mapping.noise: must be positive, got -1.0"),
                         ("mapping.nois=1", "--set mapping.nois: unknown key"),
                         ("gait.period=fast", "--set gait.period: expected a number, got 'fast'"),
                         ("noequals", "expected KEY=VALUE")]:
        assert tercap(["explore", "--measurement-model", "--set", text, "--out", str(tmp_path / "o")]) == 2
        assert needle in capsys.readouterr().err


def test_every_run_folder_records_how_it_was_made(tmp_path):
    out = tmp_path / "walk"
    assert tercap(["walk", "--path", "straight", "--length", "0.2", "--duration", "3", "--out", str(out)]) == 0
    m = json.loads((out / "metrics.json").read_text())
    p = m["provenance"]
    assert {"version", "command", "started_at", "scenario", "git_commit"} <= set(p)
    assert p["scenario"] == "flat_floor" and p["command"][-2:] == ["--out", str(out)]
    assert p["git_commit"] is None or len(p["git_commit"].split("-")[0]) == 40
    # config.yaml is the effective configuration, and reads back as one
    from tercap_drake.config import load_typed
    again = load_typed(RunConfig, path=out / "config.yaml").validate()
    assert again == RunConfig().validate()


def test_calibrate_writes_into_its_folder_and_installs_only_when_asked(tmp_path, monkeypatch):
    """The scale goes to --out; --install adopts it (the extractor's 'auto' then loads it)."""
    from tercap_drake.perception import stiffness
    from tercap_drake.runs import calibration
    monkeypatch.setenv("TERCAP_DATA_DIR", str(tmp_path / "data"))
    fake = {"scenario": "mattress", "footfalls": 12, "acceptance_rate": 1.0, "rigid": 0, "rejected_by": {},
            "t_k": [3000.0 + 10 * i for i in range(6)], "fell": False, "error": None,
            "per_leg": [{"leg": i, "mean": 3000.0 + 10 * i, "sd": 1.0, "min": 1.0, "max": 1.0, "range": 0.0,
                         "count": 6, "sd_over_mean": 0.1} for i in range(6)],
            "_stats": [stiffness.LegScaleStats(3000.0 + 10 * i, 1.0, 1.0, 1.0, 6) for i in range(6)],
            "_measurements": []}
    monkeypatch.setattr(calibration, "calibrate", lambda *a, **k: fake)
    out = tmp_path / "cal"
    assert tercap(["calibrate", "--out", str(out)]) == 0
    assert (out / "stiffness_scale.yaml").is_file() and not stiffness.installed_scale_file().exists()
    before = stiffness.resolve_stiffness_scale(stiffness.StiffnessExtractorConfig())
    assert before[1] == str(stiffness.DEFAULT_SCALE_FILE)
    assert tercap(["calibrate", "--out", str(out), "--install"]) == 0
    t_k, source = stiffness.resolve_stiffness_scale(stiffness.StiffnessExtractorConfig())
    assert source == str(stiffness.installed_scale_file()) and t_k == fake["t_k"]


def test_the_wheel_holds_the_package_data_and_no_top_level_names(tmp_path):
    """A non-editable install gets the models, scenarios and notebook data as package data, and
    diagrams/ and hardware_interface/ only under tercap_drake."""
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q",
                        "-w", str(tmp_path), str(ROOT)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    wheel = next(tmp_path.glob("tercap_drake-*.whl"))
    names = zipfile.ZipFile(wheel).namelist()
    tops = {n.split("/")[0] for n in names if not n.split("/")[0].endswith(".dist-info")}
    assert tops == {"tercap_drake"}
    for needed in ("tercap_drake/models/daisy/daisy.sdf", "tercap_drake/models/materials.yaml",
                   "tercap_drake/models/stiffness_scale.yaml", "tercap_drake/models/scenarios/majority_mattress.yaml",
                   "tercap_drake/notebook_data/mixed_terrain_footfalls.csv",
                   "tercap_drake/diagrams/pipeline.py", "tercap_drake/hardware_interface/hebi_system.py",
                   "tercap_drake/cli/__main__.py"):
        assert needed in names, needed
