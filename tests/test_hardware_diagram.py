"""The hardware diagram on hebi-py's imitation group: the same pipeline as in simulation with the
HEBI system as the robot block (issue: hardware, items 3 and 5)."""

import json

import numpy as np

from tercap_drake.diagrams import pipeline as wiring
from tercap_drake.hardware_interface.dry_run import make_imitation_group
from tercap_drake.hardware_interface.run_log import read_run_log
from tercap_drake.robot import scenario as scn
from tercap_drake.cli import main as tercap
from tercap_drake.messages import Path
from tercap_drake.run_config import RunConfig


def test_hardware_diagram_has_the_simulation_pipeline():
    cfg = RunConfig()
    cfg.hardware.require_module_info = False
    cfg.perception.localisation = "odometry"
    sc = scn.load_scenario("mattress")
    hd = wiring.Pipeline(wiring.DiagramBuilder())
    wiring.AddRobot(hd, wiring.RobotSpec("hardware", scenario=sc, group=make_imitation_group(), hardware=cfg.hardware))
    wiring.AddObserver(hd, cfg.perception.observer)
    wiring.AddLocalisation(hd, cfg.perception)
    wiring.AddPerception(hd, cfg.perception)
    wiring.AddGait(hd, cfg.gait)
    wiring.AddFixedPath(hd, Path.from_array([[0.8, 2.3, 0.0], [1.3, 2.3, 0.0]], id=1))
    wiring.AddMapping(hd, cfg.mapping, scn.map_grid(sc))
    names = {s.get_name() for s in hd.builder.GetSystems()}
    assert {"robot", "observer", "leg_odometry", "contact_estimator", "efsm", "stiffness_extractor",
            "gp_mapper", "gait"} <= names
    diagram, simulator = hd.Build(realtime_rate=1.0)  # the robot's loop runs on the wall clock
    simulator.Initialize()
    simulator.ResetStatistics()  # pace from here
    simulator.AdvanceTo(0.2)
    # The imitation group echoes commands: measured joints follow the gait's set points.
    ctx = hd.robot.GetMyContextFromRoot(simulator.get_context())
    q = hd.robot.GetOutputPort("q").Eval(ctx)
    q_d = hd.gait.GetOutputPort("desired_state").Eval(hd.gait.GetMyContextFromRoot(simulator.get_context()))[:18]
    np.testing.assert_allclose(q, q_d, atol=0.05)
    s = hd.robot.status(ctx)  # every tick sent a command, or held it back to avoid a burst (no timing)
    assert s["commands_sent"] >= 1 and s["commands_sent"] + s["catch_up_ticks_skipped"] == s["ticks"], s


def test_tercap_hardware_imitation_runs_logs_and_reports_its_rate(tmp_path, capsys):
    out = tmp_path / "hw"
    assert tercap(["hardware", "--imitation", "--duration", "1.5", "--out", str(out)]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["imitation"] and not m["faulted"] and m["commands_sent"] > 0
    assert "effective command rate" in capsys.readouterr().out
    log = read_run_log(out / "run_log.jsonl")
    assert log.header["source"] == "hardware" and len(log) > 100 and log.X_MB is not None
    assert tercap(["replay", str(out / "run_log.jsonl"), "--out", str(tmp_path / "rep")]) == 0


def test_tercap_hardware_without_a_robot_or_with_a_refusing_one_is_a_clear_error(tmp_path, capsys, monkeypatch):
    """No robot on the network, or one the hardware system refuses (here: no module info): one
    error line naming the problem, exit 1, nothing sent, and no traceback."""
    import tercap_drake.hardware_interface.hebi_system as hs
    from tercap_drake.hardware_interface.safety import HardwareStartupError

    def no_robot(cfg):
        raise HardwareStartupError("cannot connect to the Daisy: 18 of 18 modules of family 'Daisy' not found")
    monkeypatch.setattr(hs, "connect_daisy", no_robot)
    assert tercap(["hardware", "--duration", "1", "--out", str(tmp_path / "a")]) == 1
    err = capsys.readouterr().err
    assert "tercap hardware: error: cannot connect to the Daisy: 18 of 18" in err and "--dry-run" in err
    monkeypatch.setattr(hs, "connect_daisy", lambda cfg: make_imitation_group())  # answers no info request
    assert tercap(["hardware", "--duration", "1", "--out", str(tmp_path / "b")]) == 1
    assert "tercap hardware: error: " in capsys.readouterr().err
    log = read_run_log(tmp_path / "b" / "run_log.jsonl")
    assert [e["kind"] for e in log.events][-1] == "startup_refused" and len(log) == 0
