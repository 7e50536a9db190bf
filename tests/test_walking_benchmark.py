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
    waits = out["closed_loop"]["planner_waits_s"]
    assert sum(waits) == pytest.approx(out["closed_loop"]["planner_wait_s"], abs=1e-2)
    assert out["closed_loop_rtf_without_planner_wait"] >= out["closed_loop_rtf"]


def test_walking_benchmark_refuses_a_closed_loop_that_ended_early(load_benchmark, monkeypatch):
    """A run that stopped before its duration (a dead planner worker, a fall) is an error, not
    a realtime factor: walking.py once reported RTF 16 for a robot that never walked."""
    from tercap_drake.runs import run as runs
    walking = load_benchmark("walking")

    def advance(self, *a, **k):
        return {"wall_time_s": 0.1, "sim_time_s": 0.5, "fell": False, "interrupted": False,
                "error": "the simulation failed at t = 0.500 s: worker died", "signal": None}
    monkeypatch.setattr(runs.Run, "advance", advance)
    with pytest.raises(RuntimeError, match="stopped at t = 0.50 s of 3 s: the simulation failed"):
        walking.closed_loop("flat_floor", 3.0, replay=False)


@pytest.mark.slow
def test_plant_only_replays_the_closed_loop_exactly(load_benchmark, monkeypatch):
    """The commands are logged at the plant's steps, so the open-loop replay feeds every step
    the command it had in the closed loop: the chassis ends where it ended, to the last bit
    (plant_only measures the same physics, not a similar walk)."""
    import numpy as np

    from tercap_drake.runs import run as runs
    walking = load_benchmark("walking")
    end = {}
    close = runs.Run.close

    def keep_pose(self):
        end["X"] = self.eval(self.pipe.robot, "X_WB").GetAsMatrix4()
        end["t"] = self.simulator.get_context().get_time()
        return close(self)
    monkeypatch.setattr(runs.Run, "close", keep_pose)
    _, _, times, values, cfg, info = walking.closed_loop("majority_mattress", 3.0, replay=False)
    pipe, simulator = walking.replay_plant("majority_mattress", times, values, cfg.sim)
    dt = times[1] - times[0]
    simulator.AdvanceTo(end["t"])
    X = pipe.robot.GetOutputPort("X_WB").Eval(pipe.robot.GetMyContextFromRoot(simulator.get_context()))
    assert dt == pytest.approx(cfg.sim.time_step)
    assert np.abs(X.GetAsMatrix4() - end["X"]).max() == 0.0
    assert info["footfalls"] > 0  # (the robot stepped: 3 s include the start delay and a swing)
