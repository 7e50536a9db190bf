"""Run logs and offline replay: a recorded simulated walk replayed with `tercap replay` yields
identical footfalls and an identical map (issue: hardware, item 4)."""

import csv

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
