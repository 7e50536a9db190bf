"""benchmarks/walking.py (issue 18's speed benchmark) in a short form: the JSON keys the issue
names, and figures that agree with each other. No timing is asserted (shared machines)."""

import json

import pytest


@pytest.mark.slow
def test_walking_benchmark_prints_the_issue_keys(capsys, load_benchmark):
    walking = load_benchmark("walking")
    assert walking.main(["--seconds", "3", "--no-replay", "--set", "sim.contact.shank_sides=5"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("closed_loop_rtf", "plant_only_rtf", "reference_plant_rtf", "speedup_vs_reference", "python_share"):
        assert out[key] > 0, key
    assert out["speedup_vs_reference"] == pytest.approx(out["closed_loop_rtf"] / out["reference_plant_rtf"])
    assert 0 < out["python_share"] < 1 and out["replay_recording"] is False
    assert out["shank_sides"] == 5  # --set reaches the closed loop and the plant alone
    assert out["closed_loop"]["footfalls"] > 0
