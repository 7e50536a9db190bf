"""Run logs and offline replay: a recorded simulated walk replayed with `tercap replay` yields
identical footfalls and an identical map (issue: hardware, item 4)."""

import csv
import math

import numpy as np
import pytest

from tercap_drake.hardware_interface.run_log import read_run_log
from tercap_drake.cli import main as tercap


@pytest.mark.slow
def test_replay_of_a_simulated_walk_reproduces_footfalls_and_map(tmp_path):
    live, rep = tmp_path / "live", tmp_path / "replay"
    log = live / "run.jsonl"
    assert tercap(["walk", "--path", "straight", "--length", "0.45", "--scenario", "majority_mattress",
                   "--out", str(live), "--log", str(log)]) == 0
    recorded = read_run_log(log)
    assert recorded.header["source"] == "sim" and recorded.X_MB is not None and not recorded.truncated
    assert any(e["kind"] == "foothold_measurements" for e in recorded.events)
    assert tercap(["replay", str(log), "--out", str(rep)]) == 0
    a = list(csv.DictReader(open(live / "footfalls.csv")))
    b = list(csv.DictReader(open(rep / "footfalls.csv")))
    assert len(a) >= 12 and sum(r["accepted"] == "1" for r in a) >= 6
    cols = ["time", "leg", "sequence", "x", "y", "K", "rse", "mse", "rho", "accepted", "reject_reason"]
    assert [[r[c] for c in cols] for r in a] == [[r[c] for c in cols] for r in b]  # bit for bit
    ma, mb = np.load(live / "map.npz"), np.load(rep / "map.npz")
    for k in ma.files:
        assert np.array_equal(ma[k], mb[k]), k


def test_replay_refuses_a_bad_log(tmp_path):
    bad = tmp_path / "bad.jsonl"
    bad.write_text('{"type": "sample"}\n')
    assert tercap(["replay", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert tercap(["replay", str(tmp_path / "missing.jsonl")]) == 2


# --------------------------------------------------------------------------- issue 22: bad logs
import errno  # noqa: E402
import json  # noqa: E402
import os  # noqa: E402

from tercap_drake.cli.replay import config_from_log  # noqa: E402
from tercap_drake.runs.replay import run_replay  # noqa: E402

BURST = (1.50, 1.58)  # [s] 80 ms inside the first accepted stances (leg 0, 3, 4 touch down ~1.2 s)


@pytest.fixture(scope="module")
def walk_log(tmp_path_factory):
    """A short recorded walk on the mattress (about 13 s on the CI machine): 12 accepted footfalls."""
    d = tmp_path_factory.mktemp("walk")
    assert tercap(["walk", "--path", "straight", "--length", "0.15", "--scenario", "mattress",
                   "--out", str(d), "--log", str(d / "run.jsonl")]) == 0
    return d / "run.jsonl"


def log_lines(path):
    return path.read_text().rstrip("\n").split("\n")


def write_lines(path, lines):
    path.write_text("\n".join(lines) + "\n")
    return path


def with_nan_burst(lines, t0, t1, fields=("q", "tau")):
    out = []
    for line in lines:
        r = json.loads(line)
        if r.get("type") == "sample" and t0 <= r["t"] < t1:
            for f in fields:
                r[f] = [float("nan")] * len(r[f])
            line = json.dumps(r)
        out.append(line)
    return out


def accepted_spanning(result, t0, t1, after=0.02):
    """Accepted footfalls recorded across [t0, t1], or starting within ``after`` of its end (a
    stance resumed after the burst is not a landing: before the fix it read rigid)."""
    seqs = {s.id: s for s in result.sequences}
    return [m for m in result.measurements if m.accepted
            and len(seqs[m.id].t) and seqs[m.id].t[0] <= t1 + after and seqs[m.id].t[-1] >= t0]


def readings(result):
    """Accepted readings as (leg, sequence, what was read): the regressed K, or the kind of
    call for a rigid one. K, not rho: with the online stiffness scale, rho also depends on the
    soft readings before it (a run missing a few footfalls scores the rest a little differently)."""
    return {(m.leg, m.sequence, m.K if math.isfinite(m.K) else m.fit) for m in result.measurements if m.accepted}


def test_an_out_of_order_log_is_refused_naming_the_line_and_repair_skips(walk_log, tmp_path, capsys):
    lines = log_lines(walk_log)
    lines[400], lines[401] = lines[401], lines[400]   # two samples swapped
    lines.insert(600, lines[599])                      # one duplicated
    bad = write_lines(tmp_path / "bad.jsonl", lines)
    assert tercap(["replay", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and f"{bad}:402:" in err and "not after" in err
    assert not (tmp_path / "o" / "metrics.json").exists()
    assert tercap(["replay", str(bad), "--repair", "--out", str(tmp_path / "r")]) == 0
    assert "left out 2 bad samples" in capsys.readouterr().out
    m = json.loads((tmp_path / "r" / "metrics.json").read_text())
    assert m["skipped_samples"] == 2 and m["skipped_by"] == {"out_of_order": 2}


def test_a_reversed_log_is_refused_and_repair_leaves_almost_nothing(walk_log, tmp_path):
    lines = log_lines(walk_log)
    head, body = lines[:1], [ln for ln in lines[1:] if json.loads(ln)["type"] == "sample"]
    rev = write_lines(tmp_path / "rev.jsonl", head + body[::-1])
    assert tercap(["replay", str(rev), "--out", str(tmp_path / "o")]) == 2
    assert tercap(["replay", str(rev), "--repair", "--out", str(tmp_path / "r")]) == 0
    m = json.loads((tmp_path / "r" / "metrics.json").read_text())
    assert m["samples"] + m["skipped_samples"] == len(body) and m["samples"] <= 2 and m["accepted"] == 0


@pytest.mark.parametrize("line, reason", [
    ("12", "not_an_object"), ("[1, 2]", "not_an_object"), ('{"type": "sample", "q": []}', "missing_field"),
    ("NUL", "not_json"), ('{"type": "sample", "t": 1e9, "q": Q, "v": Q, "tau": Q, "body_orientation": [1,0,0,0]}',
                          "time_jump")])
def test_bad_lines_are_refused_and_repaired(walk_log, tmp_path, capsys, line, reason):
    lines = log_lines(walk_log)
    q = json.dumps([0.0] * 18)
    lines.insert(300, "\0" * 50 if line == "NUL" else line.replace("Q", q))
    bad = write_lines(tmp_path / "bad.jsonl", lines)
    assert tercap(["replay", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert f"{bad}:301:" in capsys.readouterr().err
    assert tercap(["replay", str(bad), "--repair", "--out", str(tmp_path / "r")]) == 0
    m = json.loads((tmp_path / "r" / "metrics.json").read_text())
    assert m["skipped_by"] == {reason: 1} and m["replayed_s"] < 10  # a 1e9 timestamp does not hang


def test_a_final_1e9_timestamp_is_refused_without_hanging(walk_log, tmp_path):
    lines = log_lines(walk_log)
    r = json.loads(lines[-1])
    r["t"] = 1e9
    lines.append(json.dumps(r))
    bad = write_lines(tmp_path / "late.jsonl", lines)
    assert tercap(["replay", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert tercap(["replay", str(bad), "--repair", "--out", str(tmp_path / "r")]) == 0


def test_replay_refuses_an_unknown_scenario(walk_log, tmp_path, capsys):
    assert tercap(["replay", str(walk_log), "--scenario", "nosuch", "--out", str(tmp_path / "o")]) == 2
    assert "nosuch: no such scenario" in capsys.readouterr().err


def test_a_nan_burst_never_yields_an_accepted_footfall_across_it(walk_log, tmp_path):
    """Issue 22: 80 ms of NaN joint data read as rigid footfalls. Kept in the log (perception
    sees the NaN) and left out by --repair (perception sees a gap): no accepted footfall spans it."""
    lines = log_lines(walk_log)
    clean = run_replay(read_run_log(walk_log), config_from_log(read_run_log(walk_log).header))
    assert len(accepted_spanning(clean, *BURST)) == 3  # the burst falls in three accepted stances
    burst = write_lines(tmp_path / "nan.jsonl", with_nan_burst(lines, *BURST))
    log = read_run_log(burst, allow_nonfinite=True)
    res = run_replay(log, config_from_log(log.header))
    assert accepted_spanning(res, *BURST) == []
    assert {(leg, rho) for leg, _, rho in readings(res)} <= {(leg, rho) for leg, _, rho in readings(clean)}
    assert res.metrics["nonfinite_feedback_samples"] == 20
    assert res.metrics["accepted"] >= clean.metrics["accepted"] - 6  # the rest of the walk still counts
    assert tercap(["replay", str(burst), "--out", str(tmp_path / "o")]) == 2  # refused by default
    log = read_run_log(burst, repair=True)
    assert log.skipped_by == {"non_finite": 20}
    res = run_replay(log, config_from_log(log.header), out_dir=tmp_path / "r")
    assert accepted_spanning(res, *BURST) == []
    assert {(leg, rho) for leg, _, rho in readings(res)} <= {(leg, rho) for leg, _, rho in readings(clean)}
    assert json.loads((tmp_path / "r" / "metrics.json").read_text())["nonfinite_feedback_samples"] >= 19


def test_a_full_disk_mid_run_is_one_line_and_keeps_what_was_written(walk_log, tmp_path, capsys, monkeypatch):
    """Before: two chained tracebacks and no metrics. Now the run stops, writes every other
    output it can (metrics.json with the error) and says so in one line, exit 2."""
    from tercap_drake.runs.records import CsvRecorder
    write = CsvRecorder.write

    def full_after_40_rows(self, row):
        if self.rows >= 40:
            raise OSError(errno.ENOSPC, "No space left on device", str(self.path))
        write(self, row)
    monkeypatch.setattr(CsvRecorder, "write", full_after_40_rows)
    out = tmp_path / "o"
    assert tercap(["replay", str(walk_log), "--out", str(out)]) == 2
    # one error line (the rest of stderr is the run's log records, each stamped with its time)
    err = [line for line in capsys.readouterr().err.strip().splitlines() if line.startswith("tercap ")]
    assert len(err) == 1 and "No space left on device" in err[0] and "trajectory.csv" in err[0]
    assert len((out / "trajectory.csv").read_text().splitlines()) == 41  # header + the rows written
    m = json.loads((out / "metrics.json").read_text())
    assert "No space left on device" in m["error"] and (out / "map.npz").exists()
    assert not [f for f in os.listdir(out) if f.endswith(".tmp")]


def test_a_log_header_with_a_bad_config_is_one_line_naming_the_file(walk_log, tmp_path, capsys):
    lines = log_lines(walk_log)
    for config, needle in (([1, 2], "config: expected a mapping"), ({"gait": {"period": 1e308}}, "gait.period"),
                           ({"perception": 3}, "perception")):
        h = json.loads(lines[0])
        h["config"] = config
        bad = write_lines(tmp_path / "h.jsonl", [json.dumps(h), *lines[1:]])
        assert tercap(["replay", str(bad), "--out", str(tmp_path / "o")]) == 2
        err = capsys.readouterr().err.strip()
        assert f"{bad}:1 (header)" in err and needle in err and "\n" not in err
