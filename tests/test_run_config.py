"""The run configuration (tercap_drake.run_config): values out of range are refused up front with
one line naming the key, and the CLI reports them as a usage error."""

import subprocess
import sys

import pytest

from tercap_drake.config import ConfigError
from tercap_drake.run_config import VALUE_RULES, RunConfig, _get, load_run_config


def test_defaults_pass():
    RunConfig().validate()


@pytest.mark.parametrize("yaml_text, needle", [
    ("mapping:\n  noise: -1\n", "mapping.noise: must be positive, got -1.0"),
    ("mapping:\n  length_scale: 0\n", "mapping.length_scale: must be positive"),
    ("gait:\n  period: 0\n", "gait.period: must be positive"),
    ("perception:\n  extractor:\n    max_rse: .nan\n", "perception.extractor.max_rse: is NaN"),
    ("sim:\n  kp: [1000, -1, 1000]\n", "sim.kp[1]: must be non-negative"),
    ("perception:\n  extractor:\n    buried_fraction: 1.0\n", "perception.extractor.buried_fraction: must be in (0, 1)"),
    ("mapping:\n  prior_mean: 1.5\n", "mapping.prior_mean: must be in [0, 1]"),
    ("mapping:\n  threads: 0\n", "mapping.threads: must be at least 1"),
    ("mapping:\n  combine: mean\n", "mapping.combine: expected bcm or equal"),
    ("mapping:\n  nu: 3.0\n", "mapping.nu: the CMA-ES planner's objective supports"),
    ("planner:\n  kind: rrt\n", "planner.kind: expected one of"),
    ("planner:\n  planner:\n    seed: 0\n", "planner.planner: seed must be a positive integer"),
    ("perception:\n  contact:\n    f_on: 2.0\n    f_off: 5.0\n", "perception.contact: ContactConfig: f_off"),
    ("perception:\n  efsm:\n    initial_phase: AIR\n", "perception.efsm.initial_phase: expected one of"),
    ("perception:\n  extractor:\n    t_k: [2000, 2000]\n", "perception.extractor.t_k: expected 6 values"),
    ("hardware:\n  on_fault: panic\n", "hardware.on_fault: expected one of"),
    ("sim:\n  contact:\n    soft_foot_faces: 12\n", "sim.contact.soft_foot_faces: 12 is not one of 8, 20"),
    ("sim:\n  contact:\n    shank_sides: 2\n", "sim.contact.shank_sides: a prism needs an integer of at least 3"),
])
def test_bad_values_name_the_key_and_the_file(tmp_path, yaml_text, needle):
    path = tmp_path / "run.yaml"
    path.write_text(yaml_text)
    with pytest.raises(ConfigError) as e:
        load_run_config(path)
    msg = str(e.value)
    assert needle in msg and msg.startswith(str(path)) and "\n" not in msg


def test_allowed_edge_values(tmp_path):
    # inf switches a gate off; nu other than the planner's closed forms is fine for the
    # lawnmower (the map itself uses scikit-learn's Matern); latency 0 is a valid heap delay.
    path = tmp_path / "run.yaml"
    path.write_text("perception:\n  extractor:\n    max_rse: .inf\nmapping:\n  nu: 3.0\n  latency: 0.0\n"
                    "planner:\n  kind: lawnmower\n")
    cfg = load_run_config(path)
    assert cfg.perception.extractor.max_rse == float("inf") and cfg.mapping.nu == 3.0


def test_every_rule_names_a_real_key_and_the_defaults_satisfy_it():
    cfg = RunConfig()
    for keys in VALUE_RULES.values():
        for key in keys:
            _get(cfg, key)  # AttributeError if a key was renamed
    # and a rule fails when broken: set each positive scalar to 0
    for key in VALUE_RULES["positive"]:
        c = RunConfig()
        *parents, leaf = key.split(".")
        holder = _get(c, ".".join(parents)) if parents else c
        value = getattr(holder, leaf)
        setattr(holder, leaf, [0.0] * len(value) if isinstance(value, list) else 0.0)
        with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
            c.validate()


def test_cli_reports_a_bad_value_as_a_usage_error(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("mapping:\n  noise: -1\n")
    r = subprocess.run([sys.executable, "-m", "tercap_drake.cli", "explore", "--config", str(path),
                        "--out", str(tmp_path / "out")], capture_output=True, text=True, timeout=300)
    assert r.returncode == 2
    assert "mapping.noise: must be positive" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


@pytest.mark.parametrize("argv, needle", [
    (["explore", "--budget-m", "-5"], "argument --budget-m: must be a positive number, got -5"),
    (["explore", "--seed", "0"], "argument --seed: must be a positive integer, got 0"),
    (["walk", "--path", "lawnmower", "--spacing", "0"], "argument --spacing: must be a positive number"),
    (["walk", "--duration", "-3"], "argument --duration: must be a positive number"),
    (["walk", "--angle", "inf"], "argument --angle: must be a finite number"),
    (["sweep", "--workers", "0"], "argument --workers: must be a positive integer"),
    (["sweep", "--scenarios", "abc"], "argument --scenarios: expected an integer, got 'abc'"),
    (["fit-kernel", "footfalls.csv", "--nu", "nan"], "argument --nu: must be a positive number"),
    (["calibrate", "--footfalls", "0"], "argument --footfalls: must be a positive integer"),
    (["hardware", "--duration", "0"], "argument --duration: must be a positive number"),
])
def test_cli_refuses_bad_numbers_as_usage_errors(tmp_path, capsys, argv, needle):
    from tercap_drake.cli import main
    with pytest.raises(SystemExit) as e:
        main(argv + ["--out", str(tmp_path / "out")] if argv[0] != "fit-kernel" else argv)
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()


def test_progress_prints_plain_lines_in_a_log_and_a_bar_on_a_terminal():
    """Sent to a file, a long run still reports how far it is: one line per tenth of the total
    (with the status text), none on a terminal, where the tqdm bar is shown instead."""
    import io

    from tercap_drake.cli.common import SimProgress

    log = io.StringIO()
    p = SimProgress(20.0, "explore cmaes", status=lambda: "walked 1.0 / 15.3 m", stream=log)
    for k in range(1, 201):
        p(0.1 * k)
    p.close()
    lines = log.getvalue().splitlines()
    assert len(lines) == 10 and p.done == 20.0
    assert lines[0].startswith("explore cmaes: 2.0 / 20.0 sim s (10 %)") and lines[-1].endswith("walked 1.0 / 15.3 m")

    class Terminal(io.StringIO):
        def isatty(self):
            return True
    term = Terminal()
    p = SimProgress(5, "sweep", stream=term, unit="runs")
    for k in range(1, 6):
        p(k)
    p.close()
    assert "/5 runs [" in term.getvalue() and "%)" not in term.getvalue()  # the bar, no lines


def test_a_plant_step_longer_than_the_loops_that_read_it_is_refused(tmp_path, capsys):
    """sim.time_step above the gait's or perception's period: refused before anything runs
    (the hardware, which has no plant, does not check it)."""
    from tercap_drake.cli import main
    cfg = RunConfig().validate()
    cfg.check_sim_step()  # defaults: 0.004 s against 1/250 s and 1/240 s
    cfg.sim.time_step = 0.05
    with pytest.raises(ConfigError, match=r"sim.time_step: 0.05 s is longer than 1 / perception.observer.rate_hz = 0.004 s"):
        cfg.check_sim_step()
    cfg.sim.time_step, cfg.gait.dt = 0.004, 0.002
    with pytest.raises(ConfigError, match=r"longer than gait.dt = 0.002 s"):
        cfg.check_sim_step()
    path = tmp_path / "step.yaml"
    path.write_text("sim:\n  time_step: 0.05\n")
    load_run_config(path)  # valid as a file: the hardware ignores sim
    assert main(["walk", "--config", str(path), "--out", str(tmp_path / "out")]) == 2
    assert "sim.time_step: 0.05 s is longer than" in capsys.readouterr().err


def test_an_unreachable_posture_is_a_usage_error(tmp_path, capsys):
    """`tercap stand --lift 7`: the raised feet cannot go 7 m up; one line names the leg and the
    target (exit 2) before anything runs."""
    from tercap_drake.cli import main
    assert main(["stand", "--lift", "7", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "tercap stand: error: leg 0: foot target" in err and "beyond the 0.650 m reach" in err


@pytest.mark.parametrize("argv", [["explore", "--measurement-model", "--budget-m", "1"],
                                  ["sweep", "--scenarios", "1", "--planners", "lawnmower", "--workers", "1"],
                                  ["walk"], ["stand"]])
def test_an_output_folder_that_cannot_be_made_is_a_usage_error(tmp_path, capsys, argv):
    """--out naming a file (or a folder under one): one line, exit 2, and the file untouched."""
    from tercap_drake.cli import main
    blocker = tmp_path / "afile"
    blocker.write_text("not a folder")
    assert main(argv + ["--out", str(blocker)]) == 2
    assert f"--out {blocker}: exists and is not a folder" in capsys.readouterr().err
    assert main(argv + ["--out", str(blocker / "sub")]) == 2
    assert "cannot create the folder (Not a directory)" in capsys.readouterr().err
    assert blocker.read_text() == "not a folder"


def test_a_file_that_is_not_a_mapping_says_so_once(tmp_path):
    path = tmp_path / "run.yaml"
    path.write_text("hello\n")
    with pytest.raises(ConfigError) as e:
        load_run_config(path)
    assert str(e.value) == f"{path}: expected a mapping of keys for RunConfig, got 'hello'"
    path.write_text("sim: 3\n")
    with pytest.raises(ConfigError, match=r"run.yaml: sim: expected a mapping of keys for SimConfig, got 3$"):
        load_run_config(path)


# --------------------------------------------------------------------------- issue 22
@pytest.mark.parametrize("setting, needle", [
    ("gait.period=.inf", "gait.period: must be finite, got inf"),
    ("gait.period=1e308", "gait.period: must be at most 60"),
    ("mapping.noise=.inf", "mapping.noise: must be finite"),
    ("mapping.length_scale=1e300", "mapping.length_scale: must be at most 100"),
    ("perception.efsm.rate_hz=1e308", "perception.efsm.rate_hz: must be at most 10000"),
    ("planner.planner.seed=4294967296", "planner.planner.seed: must be at most 4294967295"),
    ("gait.double_support=1e305", "gait.double_support: must be at most 60"),
    ("mapping.threads=1099511627776", "mapping.threads: must be at most 256"),
])
def test_values_that_crashed_later_are_refused_first(setting, needle, tmp_path, capsys, monkeypatch):
    """Before: each passed validation and crashed in the run with a traceback (exit 1)."""
    from tercap_drake.cli import main
    import tercap_drake.planning.measurement_model as mm
    monkeypatch.setattr(mm, "run_measurement_model", lambda *a, **k: pytest.fail("ran with a bad value"))
    assert main(["explore", "--measurement-model", "--set", setting, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and "\n" not in err


def test_inf_still_switches_a_gate_off_but_nowhere_else():
    cfg = RunConfig()
    cfg.perception.extractor.max_mse = float("inf")
    cfg.validate()
    cfg.perception.extractor.t_k = [float("inf")] * 6
    with pytest.raises(ConfigError, match=r"perception\.extractor\.t_k\[0\]: must be finite"):
        cfg.validate()


@pytest.mark.parametrize("argv, needle", [
    (["explore", "--seed", "4294967296"], "argument --seed: must be at most 4294967295"),
    (["sweep", "--scenarios", "300000000"], "argument --scenarios: must be at most 100000"),
    (["calibrate", "--footfalls", "3"], "--footfalls: must be at least 6"),
])
def test_oversized_flags_are_usage_errors(argv, needle, tmp_path, capsys):
    from tercap_drake.cli import main
    try:
        status = main([*argv, "--out", str(tmp_path / "o")])
    except SystemExit as e:  # argparse's own usage errors
        status = e.code
    assert status == 2 and needle in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("data", [b"gait:\x00 period: 1", "gait: {period: 1.5}  # \xe9\n".encode("latin-1")])
def test_binary_or_non_utf8_config_and_waypoint_files_are_one_line(tmp_path, capsys, data):
    from tercap_drake.cli import main
    from tercap_drake.locomotion.paths import load_waypoints
    bad = tmp_path / "bad.yaml"
    bad.write_bytes(data)
    assert main(["walk", "--config", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert str(bad) in err and "\n" not in err
    for name in ("w.yaml", "w.csv"):
        (tmp_path / name).write_bytes(data)
        with pytest.raises(ConfigError, match=str(tmp_path / name)):
            load_waypoints(tmp_path / name)
