"""The hardware diagram without hardware: a stalled process, the LCM pose source, and software in
the loop (the simulated Daisy standing in for the modules on the wall clock)."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from tercap_drake.cli import main as tercap

FULL = os.environ.get("TERCAP_FULL", "") == "1"


def test_a_stopped_process_is_a_fault_not_a_burst(tmp_path):
    """SIGSTOP for 0.3 s, then SIGCONT: the loop measures the stall on the wall clock, holds,
    stops and exits 1; it never sends the missed commands in a burst."""
    out = tmp_path / "hw"
    p = subprocess.Popen([sys.executable, "-m", "tercap_drake.cli", "hardware", "--imitation", "--duration", "8",
                          "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not (out / "run_log.jsonl").exists() or (out / "run_log.jsonl").stat().st_size < 200_000:
        assert p.poll() is None and time.monotonic() < deadline, "the run did not get going"
        time.sleep(0.1)
    p.send_signal(signal.SIGSTOP)
    time.sleep(0.3)
    p.send_signal(signal.SIGCONT)
    stdout, stderr = p.communicate(timeout=60)
    assert p.returncode == 1, stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m["faulted"] and m["fault_reason"].startswith("loop_stall: the control loop stalled")
    assert m["stopped_by"] == "fault" and m["command_gaps_over_lifetime"] >= 1
    assert m["burst_max_commands_per_100ms"] <= 1.5 * m["control_rate_hz"] * 0.1
    events = [json.loads(line) for line in (out / "run_log.jsonl").read_text().splitlines() if '"event"' in line]
    assert any(e.get("kind") == "safe_stop" for e in events)


def test_an_lcm_pose_reaches_the_frame_chain():
    """A tracker's message (lcmt_viewer_draw on memq://) becomes X_OP and, through eq. 1, X_MB."""
    from pydrake.lcm import DrakeLcm
    from pydrake.math import RigidTransform, RollPitchYaw

    from tercap_drake.diagrams import pipeline as wiring
    from tercap_drake.perception.localisation import pose_message
    from tercap_drake.run_config import RunConfig
    cfg = RunConfig().validate()
    cfg.perception.frames.X_PB.translation = [0.0, 0.0, -0.05]   # the camera 5 cm above the body origin
    pipe = wiring.Pipeline(wiring.DiagramBuilder())
    lcm = DrakeLcm("memq://")
    X_MB = wiring.AddLcmPose(pipe, cfg.perception, lcm=lcm)
    _, sim = pipe.Build()
    sim.Initialize()
    X_OP = RigidTransform(RollPitchYaw(0.1, -0.05, 0.7), [1.2, 0.6, 0.25])
    lcm.Publish("TERCAP_POSE", pose_message(X_OP, 1).encode())
    sim.AdvanceTo(0.02)
    expected = X_OP @ cfg.perception.frames.X_PB.to_rigid_transform()
    np.testing.assert_allclose(pipe.eval_port(X_MB).GetAsMatrix4(), expected.GetAsMatrix4(), atol=1e-6)
    ctx = pipe.pose_decoder.GetMyContextFromRoot(sim.get_context())
    assert pipe.pose_decoder.poses_received(ctx) == 1


def test_odometry_only_says_it_cannot_see_sinkage(tmp_path, capsys):
    assert tercap(["hardware", "--imitation", "--duration", "0.5", "--out", str(tmp_path / "o")]) == 0
    assert "cannot see sinkage" in capsys.readouterr().err
    assert json.loads((tmp_path / "o" / "metrics.json").read_text())["pose_source"] == "odometry"


@pytest.mark.slow
def test_software_in_the_loop_explores_with_replans(tmp_path):
    """tercap hardware --sil --path explore: the hardware diagram, unchanged, walks the simulated
    Daisy on the wall clock with the planner handing paths over as they are ready."""
    budget = "3" if FULL else "2"  # more than one local path (B = 1.5 m): at least one replan
    out = tmp_path / "sil"
    assert tercap(["hardware", "--sil", "--path", "explore", "--budget-m", budget, "--scenario", "majority_mattress",
                   "--out", str(out)]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["pose_source"] == "lcm" and m["sil"] and not m["faulted"] and not m["sil_fell"]
    assert m["paths_planned"] >= 2 and m["accepted"] > 0 and m["distance_walked_m"] > 0.8 * float(budget)
    assert m["command_gaps_over_lifetime"] == 0 and m["sil_limp_ticks"] == 0
    assert 0.0 < m["sil_realtime_factor"] <= 1.05
