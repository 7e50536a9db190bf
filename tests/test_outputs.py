"""Output folders and files (issue 22 items 4 and 6): atomic writers with unique temporary
names, the output-folder lock, unwritable folders and full disks as one line and exit 2."""

import errno
import json
import os
import pathlib
import subprocess
import sys

import numpy as np
import pytest

from tercap_drake.cli import main as tercap
from tercap_drake.runs import records
from tercap_drake.runs.records import atomic_file, lock_out_dir, unlock_out_dir, write_json

ROOT = pathlib.Path(__file__).resolve().parents[1]

WRITER = """
import sys
from tercap_drake.runs.records import write_json
for k in range(300):
    write_json(sys.argv[1], {"writer": sys.argv[2], "k": k, "pad": "x" * 2000})
"""


def test_two_writers_of_one_json_file_never_collide(tmp_path):
    """Before: both used metrics.json.tmp, and each raised FileNotFoundError when the other
    renamed it first. Now each temporary file has its own name."""
    target = tmp_path / "metrics.json"
    procs = [subprocess.Popen([sys.executable, "-c", WRITER, str(target), name], cwd=ROOT,
                              stderr=subprocess.PIPE, text=True) for name in ("a", "b")]
    bad_reads = 0
    while any(p.poll() is None for p in procs):  # a reader beside them never sees half a file
        try:
            json.loads(target.read_text())
        except FileNotFoundError:
            pass  # before the first rename
        except ValueError:
            bad_reads += 1
    for p in procs:
        _, err = p.communicate(timeout=120)
        assert p.returncode == 0, err
    assert bad_reads == 0
    assert json.loads(target.read_text())["k"] == 299
    assert sorted(f.name for f in tmp_path.iterdir()) == ["metrics.json"]  # no temporary left


def test_atomic_file_keeps_the_old_file_on_an_error_and_leaves_no_temporary(tmp_path):
    target = write_json(tmp_path / "m.json", {"a": 1})
    with pytest.raises(OSError):
        with atomic_file(target, "w") as f:
            f.write("{half")
            raise OSError(errno.ENOSPC, "No space left on device")
    assert json.loads(target.read_text()) == {"a": 1} and os.listdir(tmp_path) == ["m.json"]
    assert (target.stat().st_mode & 0o777) == 0o666 & ~records._UMASK  # not mkstemp's 0600


def test_fit_kernel_out_a_folder_is_refused_without_a_stray_tmp(tmp_path, capsys):
    """Before: `fit-kernel --out /tmp` left /tmp.tmp and ended in a traceback."""
    from test_gp_map import write_footfalls
    rng = np.random.default_rng(0)
    X = rng.uniform(0, 2, (30, 2))
    write_footfalls(tmp_path / "ff.csv", X, rng.uniform(0, 1, 30), [True] * 30)
    folder = tmp_path / "dir"
    folder.mkdir()
    assert tercap(["fit-kernel", str(tmp_path / "ff.csv"), "--out", str(folder)]) == 2
    assert "is a folder" in capsys.readouterr().err
    assert not (tmp_path / "dir.tmp").exists() and list(folder.iterdir()) == []


def test_fit_kernel_on_huge_values_is_an_error_not_a_nan_fit(tmp_path, capsys):
    from test_gp_map import write_footfalls
    X = np.column_stack([np.linspace(0, 1, 20), np.linspace(0, 1, 20) ** 2])
    write_footfalls(tmp_path / "ff.csv", X, np.full(20, 1e308), [True] * 20)
    assert tercap(["fit-kernel", str(tmp_path / "ff.csv")]) == 2
    err = capsys.readouterr().err.strip()
    assert "the fit failed" in err and "\n" not in err


def test_a_second_run_on_a_locked_folder_is_refused_naming_the_holder(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    lock_out_dir(out)
    try:
        p = subprocess.run([sys.executable, "-m", "tercap_drake.cli", "walk", "--path", "straight",
                            "--out", str(out)], cwd=ROOT, capture_output=True, text=True, timeout=120)
    finally:
        unlock_out_dir(out)
    assert p.returncode == 2, p.stderr
    assert p.stderr.strip().count("\n") == 0 and f"PID {os.getpid()}" in p.stderr
    assert sorted(f.name for f in out.iterdir()) == [".lock"]  # nothing of the refused run


def test_the_lock_is_reentrant_in_a_process_and_released(tmp_path):
    lock_out_dir(tmp_path)
    lock_out_dir(tmp_path)
    unlock_out_dir(tmp_path)
    assert records._held  # still held once
    unlock_out_dir(tmp_path)
    assert pathlib.Path(tmp_path).resolve() not in records._held
    assert (tmp_path / ".lock").read_text().strip() == str(os.getpid())


def _read_only(folder) -> bool:
    try:
        open(os.path.join(folder, ".lock"), "a").close()
    except OSError:
        return os.path.isdir(folder)
    return False


@pytest.mark.skipif(not _read_only("/sys/kernel"), reason="needs a folder no one can write (sysfs)")
def test_an_unwritable_replay_file_is_refused_before_the_walk(tmp_path, capsys, monkeypatch):
    import tercap_drake.runs.walking as walking
    monkeypatch.setattr(walking, "run_walk", lambda *a, **k: pytest.fail("walked before checking --replay"))
    assert tercap(["walk", "--replay", "/sys/kernel/r.html", "--out", str(tmp_path / "o")]) == 2
    assert "--replay /sys/kernel/r.html: cannot write in /sys/kernel" in capsys.readouterr().err


@pytest.mark.skipif(not _read_only("/sys/kernel"), reason="needs a folder no one can write (sysfs)")
def test_an_unwritable_out_stops_the_measurement_model_before_it_computes(capsys, monkeypatch):
    """Before: a read-only --out computed the whole run, then failed with a traceback."""
    import tercap_drake.planning.measurement_model as mm
    monkeypatch.setattr(mm, "run_measurement_model", lambda *a, **k: pytest.fail("computed before checking --out"))
    assert tercap(["explore", "--measurement-model", "--out", "/sys/kernel"]) == 2
    err = capsys.readouterr().err.strip()
    assert "--out /sys/kernel: cannot write in the folder" in err and "\n" not in err


def test_a_full_disk_under_the_run_log_mid_walk_is_one_line(tmp_path, capsys, monkeypatch):
    """The run log is written inside Drake's publish events: the OSError still comes out as one
    line and exit 2, and the other outputs are written (before: two chained tracebacks, no metrics)."""
    from tercap_drake.hardware_interface import run_log
    line = run_log.RunLogWriter._line
    written = []

    def full_after_100_lines(self, obj):
        if len(written) >= 100:
            raise OSError(errno.ENOSPC, "No space left on device", str(self.path))
        written.append(1)
        line(self, obj)
    monkeypatch.setattr(run_log.RunLogWriter, "_line", full_after_100_lines)
    out = tmp_path / "walk"
    assert tercap(["walk", "--path", "straight", "--length", "0.1", "--duration", "1.0", "--scenario", "mattress",
                   "--out", str(out), "--log", str(out / "run.jsonl")]) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith("tercap walk: error: cannot write the outputs:") and "run.jsonl" in err
    assert len((out / "run.jsonl").read_text().splitlines()) == 100
    m = json.loads((out / "metrics.json").read_text())
    assert "No space left on device" in m["error"] and (out / "map.png").exists()
