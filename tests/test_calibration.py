"""Stiffness-scale calibration (tercap_drake.runs.calibration, `tercap calibrate`): a walk that cannot
give a scale never replaces the one the pipeline loads."""

import json

from tercap_drake.runs.calibration import MIN_PER_LEG, format_table, scale_problem
from tercap_drake.cli import main


def _result(counts, fell=False, error=None):
    per_leg = [{"leg": i, "mean": 2000.0, "sd": 200.0, "min": 1.0, "max": 2.0, "range": 1.0, "count": c,
                "sd_over_mean": 0.1} for i, c in enumerate(counts)]
    return {"scenario": "mattress", "per_leg": per_leg, "t_k": None if error else [2000.0] * 6,
            "footfalls": sum(counts), "acceptance_rate": 1.0, "rejected_by": {}, "fell": fell, "error": error}


def test_scale_problem_names_why_a_scale_is_not_used():
    assert scale_problem(_result([MIN_PER_LEG] * 6)) is None
    assert "legs [2] have fewer than 5" in scale_problem(_result([9, 9, MIN_PER_LEG - 1, 9, 9, 9]))
    assert scale_problem(_result([9] * 6, fell=True)) == "the robot fell during the calibration walk"
    assert scale_problem(_result([0] * 6, error="no accepted deformable footfall")) == "no accepted deformable footfall"
    assert "t_k: none" in format_table(_result([0] * 6, error="x"))


def test_calibrating_on_a_rigid_floor_is_refused_and_keeps_the_scale(tmp_path, capsys):
    """On flat_floor every footfall reads rigid: no scale, exit 1 with the reason, the scale file
    untouched (here: not created), and the walk's own outputs written."""
    scale = tmp_path / "scale.yaml"
    out = tmp_path / "cal"
    assert main(["calibrate", "--scenario", "flat_floor", "--footfalls", "6", "--out", str(out),
                 "--scale-out", str(scale)]) == 1
    err = capsys.readouterr().err
    assert "no accepted deformable footfall for legs [0, 1, 2, 3, 4, 5] on 'flat_floor'" in err
    assert "left unchanged" in err and not scale.exists()
    m = json.loads((out / "metrics.json").read_text())
    assert m["t_k"] is None and m["rigid"] == m["footfalls"] == 6 and m["error"]
    assert (out / "footfalls.csv").exists() and (out / "stiffness_scale.png").exists()
