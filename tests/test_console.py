"""What the commands say on the console (issue 23): logging, -v / -q, no Meshcat line unless
asked, and a library that leaves matplotlib's backend alone."""

import logging
import os
import subprocess
import sys

import pytest

from tercap_drake.cli import console
from tercap_drake.cli import main as tercap


def _walk(tmp_path, *flags):
    return tercap(["walk", "--path", "straight", "--length", "0.2", "--duration", "1.0",
                   "--out", str(tmp_path / "walk"), *flags])


def test_a_replay_recording_starts_meshcat_silently_and_the_run_logs_through_logging(tmp_path, capsys):
    """--replay needs a Meshcat scene but no viewer: Drake's "Meshcat listening" line stays out;
    the run's own messages are timestamped tercap log lines on stderr, the results on stdout."""
    assert _walk(tmp_path, "--replay", "replay.html") == 0
    out, err = capsys.readouterr()
    assert "Meshcat listening" not in err and "Meshcat listening" not in out
    assert "INFO tercap.run: walk: sim robot on flat_floor" in err
    assert "INFO tercap.run: walk: ended at t = 1.00 s" in err and "the duration was reached" in err
    assert "INFO tercap.run: replay: " in err and "MB)" in err
    assert "INFO tercap.run: walk: path 1 at t = 0.0 s: 2 nodes, 0.20 m (the last)" in err
    assert " DEBUG " not in err
    assert "metrics: " in out and "tercap.run" not in out  # results stay on stdout, logs do not go there
    assert (tmp_path / "walk" / "replay.html").stat().st_size > 100_000


def test_quiet_keeps_only_results_and_meshcat_gives_one_url_line(tmp_path, capsys):
    assert _walk(tmp_path, "-q") == 0
    out, err = capsys.readouterr()
    assert " INFO " not in err and "metrics: " in out
    assert _walk(tmp_path, "--meshcat") == 0
    err = capsys.readouterr().err
    urls = [line for line in err.splitlines() if "http://localhost:" in line]
    assert len(urls) == 1 and "INFO tercap: Meshcat: http://localhost:" in urls[0], urls


def test_verbose_adds_a_debug_line_per_footfall(tmp_path, capsys):
    assert tercap(["walk", "--path", "straight", "--length", "0.2", "--duration", "3.0", "-v",
                   "--out", str(tmp_path / "walk")]) == 0
    err = capsys.readouterr().err
    rows = (tmp_path / "walk" / "footfalls.csv").read_text().splitlines()[1:]
    lines = [line for line in err.splitlines() if "DEBUG tercap.run: footfall " in line]
    assert rows and len(lines) == len(rows), (len(lines), len(rows))


def test_verbosity_levels_and_handler_replacement():
    assert console.levels(0, False) == (logging.INFO, logging.WARNING)
    assert console.levels(1, False) == (logging.DEBUG, logging.INFO)
    assert console.levels(2, False) == (logging.DEBUG, logging.DEBUG)
    assert console.levels(0, True) == (logging.WARNING, logging.WARNING)
    root = logging.getLogger()
    before = len(root.handlers)
    h1 = console.configure_logging(1, False)
    h2 = console.configure_logging(0, True)  # a second command in one process: one handler
    try:
        assert h1 not in root.handlers and h2 in root.handlers and len(root.handlers) <= before + 1
        assert logging.getLogger("tercap").level == logging.WARNING
        assert logging.getLogger("drake").level == logging.WARNING
    finally:
        root.removeHandler(h2)


def test_every_command_takes_verbose_and_quiet():
    from tercap_drake.cli import COMMANDS
    for name in COMMANDS:
        with pytest.raises(SystemExit) as e:
            tercap([name, "-q", "-v"])  # one or the other, not both: a usage error naming them
        assert e.value.code == 2


def test_make_meshcat_holds_back_drakes_listening_line_and_restores_the_level(caplog):
    from tercap_drake.diagrams.simulation import make_meshcat
    drake = logging.getLogger("drake")
    caplog.set_level(logging.INFO, logger="drake")
    make_meshcat()
    assert not [r for r in caplog.records if "Meshcat listening" in r.getMessage()]
    assert drake.level == logging.INFO
    make_meshcat(announce=True)
    assert [r for r in caplog.records if "Meshcat listening" in r.getMessage()]


def test_importing_the_figures_leaves_the_matplotlib_backend_alone(tmp_path):
    """A notebook's backend (here svg, as MPLBACKEND would set an inline one) survives importing
    the package's figure modules and drawing a figure with them."""
    code = ("import matplotlib; import tercap_drake.runs.plots as p, tercap_drake.mapping.map_io, "
            "tercap_drake.runs.walking, tercap_drake.runs.exploration, tercap_drake.cli.sweep\n"
            "fig = p.new_figure((2, 2)); fig.subplots().plot([0, 1]); p.save(fig, 'f.png')\n"
            "print(matplotlib.get_backend())")
    r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=120,
                       env={**os.environ, "MPLBACKEND": "svg"})
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().lower() == "svg" and (tmp_path / "f.png").read_bytes()[:4] == b"\x89PNG"
