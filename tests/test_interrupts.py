"""Interrupts (issue 22 item 3): SIGINT and SIGTERM end a run by writing every output from what
was measured (metrics.json with "interrupted": true, map.npz, map.png), then exit 130 / 143; a
second signal during the final writes does not cut them short. The signals are sent once the
run has measured something (its trajectory.csv has rows), not after a fixed time."""

import json
import os
import pathlib
import signal
import subprocess
import sys
import time

import pytest


@pytest.fixture(autouse=True)
def sigint_as_a_terminal_sends_it():
    """A shell that starts pytest in the background (``cmd &``) ignores SIGINT in it, and the
    ignore is inherited by every child: these tests would then test nothing. They restore
    Python's default SIGINT handler in this process (and in the runs they start) while they run."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


def _default_sigint() -> None:   # in the child, before exec
    signal.signal(signal.SIGINT, signal.SIG_DFL)

ROOT = pathlib.Path(__file__).resolve().parents[1]


def rows(path) -> int:
    try:
        return max(len(path.read_text().splitlines()) - 1, 0)
    except OSError:
        return 0


def interrupt_when_measured(argv, out, sig, min_rows=60, limit_s=300):
    """Start ``tercap argv``, send ``sig`` once out/trajectory.csv holds ``min_rows`` samples,
    return (exit status, stderr)."""
    p = subprocess.Popen([sys.executable, "-m", "tercap_drake.cli", *argv], cwd=ROOT, preexec_fn=_default_sigint,
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + limit_s  # a guard against a hang, not an assertion on speed
    while rows(out / "trajectory.csv") < min_rows and p.poll() is None and time.monotonic() < deadline:
        time.sleep(0.2)
    assert p.poll() is None, "the run ended before it could be interrupted"
    p.send_signal(sig)
    _, err = p.communicate(timeout=limit_s)
    return p.returncode, err


@pytest.mark.parametrize("sig, status, name", [(signal.SIGTERM, 143, "SIGTERM"), (signal.SIGINT, 130, "SIGINT")])
def test_an_interrupted_walk_writes_every_output_from_what_it_measured(tmp_path, sig, status, name):
    out = tmp_path / "walk"
    code, err = interrupt_when_measured(["walk", "--path", "straight", "--length", "1.0", "--scenario", "mattress",
                                         "--out", str(out)], out, sig)
    assert code == status, err
    assert "interrupted" in err and "Traceback" not in err
    m = json.loads((out / "metrics.json").read_text())
    assert m["interrupted"] is True and m["signal"] == name and m["sim_time_s"] > 1.0
    for f in ("map.npz", "map.png", "footfalls.csv", "trajectory.csv", "config.yaml"):
        assert (out / f).stat().st_size > 0, f
    assert not [f for f in os.listdir(out) if f.endswith(".tmp")]


def test_a_second_signal_during_the_final_writes_does_not_cut_them_short(tmp_path, monkeypatch, capsys):
    """In process, so the second signal lands exactly inside the writes: the first SIGINT comes
    at the 10th sample, the second while map.npz is being written."""
    from test_properties import tiny_log_lines

    import tercap_drake.runs.trajectory as trajectory
    from tercap_drake.cli.replay import config_from_log
    from tercap_drake.hardware_interface.run_log import read_run_log
    from tercap_drake.runs.replay import run_replay
    path = tmp_path / "run.jsonl"
    path.write_text("\n".join(tiny_log_lines(tmp_path, n=1000)) + "\n")
    log = read_run_log(path)
    write_maps = trajectory.write_map_outputs

    def second_signal_inside(*a, **k):
        os.kill(os.getpid(), signal.SIGINT)
        return write_maps(*a, **k)
    monkeypatch.setattr(trajectory, "write_map_outputs", second_signal_inside)
    calls = []

    def first_signal(run):
        calls.append(run.time)
        if len(calls) == 10:
            os.kill(os.getpid(), signal.SIGINT)
    before = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    res = run_replay(log, config_from_log(log.header), out_dir=tmp_path / "o", progress=first_signal)
    assert res.metrics["interrupted"] and res.status == 130 and 10 <= len(calls) < 20
    for f in ("metrics.json", "map.npz", "map.png", "footfalls.csv"):
        assert f in res.files and (tmp_path / "o" / f).stat().st_size > 0, f
    assert json.loads((tmp_path / "o" / "metrics.json").read_text())["interrupted"] is True
    assert "finishing them first" in capsys.readouterr().err
    assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == before  # handlers restored


def test_sigterm_outside_a_run_loop_is_143_and_one_line(tmp_path, monkeypatch, capsys):
    """The measurement model computes outside a Run: SIGTERM there was the default action (the
    process died without a word); now it is handled like Ctrl-C, exit 143."""
    import tercap_drake.planning.measurement_model as mm
    from tercap_drake.cli import main

    def terminated(*a, **k):
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(1)  # the handler raises before this returns
        pytest.fail("SIGTERM was not handled")
    monkeypatch.setattr(mm, "run_measurement_model", terminated)
    before = signal.getsignal(signal.SIGTERM)
    assert main(["explore", "--measurement-model", "--out", str(tmp_path / "o")]) == 143
    err = capsys.readouterr().err.strip()
    assert "interrupted (SIGTERM)" in err and "\n" not in err
    assert signal.getsignal(signal.SIGTERM) is before


def test_sigterm_during_the_measurement_model_keeps_the_map(tmp_path, monkeypatch):
    """A signal in the middle of `tercap explore --measurement-model` ends the walk there and
    writes the map measured so far (it used to keep nothing), exit 143."""
    import tercap_drake.planning.measurement_model as mm
    from tercap_drake.cli import main
    measure, calls = mm.MeasurementModel.measure, []

    def measure_then_sigterm(self, xy):
        calls.append(1)
        if len(calls) == 3:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(1)  # the handler raises before this returns
            pytest.fail("SIGTERM was not handled")
        return measure(self, xy)
    monkeypatch.setattr(mm.MeasurementModel, "measure", measure_then_sigterm)
    out = tmp_path / "o"
    assert main(["explore", "--measurement-model", "--out", str(out)]) == 143
    m = json.loads((out / "metrics.json").read_text())
    assert m["interrupted"] is True and m["signal"] == "SIGTERM" and not m["planner_finished"]
    assert 0 < m["distance_walked_m"] < 12.0 and m["map_observations"] > 0
    for f in ("map.npz", "map.png", "footfalls.csv", "footfalls.png"):
        assert (out / f).stat().st_size > 0, f


def test_sigterm_on_explore_keeps_the_map_and_the_replay(tmp_path):
    """Issue 22: SIGTERM on `tercap explore` left only the CSVs (no map.npz, map.png,
    metrics.json, replay.html: without --log the map could not be rebuilt)."""
    out = tmp_path / "explore"
    code, err = interrupt_when_measured(["explore", "--out", str(out)], out, signal.SIGTERM)
    assert code == 143, err
    m = json.loads((out / "metrics.json").read_text())
    assert m["interrupted"] is True and m["signal"] == "SIGTERM"
    for f in ("map.npz", "map.png", "replay.html", "footfalls.csv", "trajectory.csv"):
        assert (out / f).stat().st_size > 0, f
