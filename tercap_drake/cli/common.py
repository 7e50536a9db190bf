"""Shared pieces of the ``tercap`` sub-commands: common flags, output folders."""

import argparse
import logging
import math
import pathlib

from tercap_drake.config import MAX_SEED, ConfigError
from tercap_drake.robot import scenario_catalog
from tercap_drake.run_config import load_run_config

log = logging.getLogger("tercap")


def _number(kind, test, what):
    def parse(text: str):
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {'an integer' if kind is int else 'a number'}, got {text!r}")
        if not test(v):
            raise argparse.ArgumentTypeError(f"must be {what}, got {text}")
        return v
    parse.__name__ = kind.__name__  # argparse names the type in its messages
    return parse


# argparse types: a bad value is a usage error naming the flag (exit 2), not a traceback later
positive_float = _number(float, lambda v: v > 0 and math.isfinite(v), "a positive number")
finite_float = _number(float, math.isfinite, "a finite number")
unit_float = _number(float, lambda v: 0 <= v <= 1, "in [0, 1]")
positive_int = _number(int, lambda v: v >= 1, "a positive integer")
nonneg_int = _number(int, lambda v: v >= 0, "a non-negative integer")


def int_up_to(top: int, what: str, low=positive_int):
    """argparse type: ``low``'s integers up to ``top`` (a seed, or a count that sizes memory or time)."""
    high = _number(int, lambda v: v <= top, f"at most {top} ({what})")

    def parse(text: str):
        low(text)
        return high(text)
    parse.__name__ = "int"
    return parse


seed_int = int_up_to(MAX_SEED, "a 32-bit seed")
seed0_int = int_up_to(MAX_SEED, "a 32-bit seed", low=nonneg_int)


def add_scenario_arg(parser, default: str) -> None:
    parser.add_argument("--scenario", default=default,
                        help=f"built-in scenario name or path to a scenario YAML (default: {default};"
                             " `tercap scenarios` lists them)")  # (its own default text)


def add_config_args(parser) -> None:
    parser.add_argument("--config", default=None, help="run configuration YAML (see docs/configuration.md)")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="set one configuration key, after --config (repeatable), e.g. --set mapping.noise=0.1")


def add_output_args(parser, default_out: str, meshcat: bool = True, replay: bool = True) -> None:
    parser.add_argument("--out", default=default_out, help="output folder")
    add_config_args(parser)
    if meshcat:
        parser.add_argument("--meshcat", action="store_true",
                            help="show the run live in Meshcat (prints the URL; localhost only)")
    if replay:
        parser.add_argument("--replay", default=None, metavar="FILE.html",
                            help="write a standalone Meshcat HTML replay of the run")


def run_config(args, flags=()):
    """The run configuration: --config, then each --set, then the command's own ``flags``
    (pairs of dotted key and value, named by their flag), validated once at the end."""
    from tercap_drake.config import parse_assignment
    overrides = [(*parse_assignment(text), "--set") for text in getattr(args, "overrides", [])]
    overrides += [(key, value, label) for key, value, label in flags]
    return load_run_config(getattr(args, "config", None), overrides)


def setup(args, flags=()):
    """Scenario, run config and output folder from the common flags; ``flags``: the command's
    own overrides as (key, value, flag name), applied before validation."""
    scenario = scenario_catalog.load_scenario(args.scenario)
    config = run_config(args, flags)
    out = make_out_dir(args.out)
    replay = getattr(args, "replay", None)
    if replay and pathlib.Path(replay).parent != pathlib.Path("."):  # (a bare name goes into --out)
        check_writable_file(replay, "--replay")  # now, not after the whole run
    return scenario, config, out


def make_out_dir(path, flag: str = "--out") -> pathlib.Path:
    """The output folder, created if needed and locked for this run (``FOLDER/.lock`` holds the
    PID; released when the command ends). ConfigError (a usage error) if it cannot be created or
    written, or another run holds it: all before any work starts."""
    from tercap_drake.runs.records import OutDirInUse, lock_out_dir
    out = pathlib.Path(path)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise ConfigError(f"{flag} {out}: exists and is not a folder") from None
    except OSError as e:
        raise ConfigError(f"{flag} {out}: cannot create the folder ({e.strerror})") from None
    try:
        lock_out_dir(out)
    except OutDirInUse as e:
        raise ConfigError(f"{flag} {out}: {e}") from None
    except OSError as e:  # read-only folder or file system: the lock file is the first write
        raise ConfigError(f"{flag} {out}: cannot write in the folder ({e.strerror})") from None
    return out


def check_writable_file(path, flag: str = "--out") -> pathlib.Path:
    """An output file that can be written (its folder exists or can be made, and takes files;
    the path is not a folder), checked before the work: ConfigError otherwise."""
    import tempfile
    p = pathlib.Path(path)
    if p.is_dir():
        raise ConfigError(f"{flag} {p}: is a folder (give a file name, e.g. {p / 'fit.json'})")
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=p.parent).close()
    except FileExistsError:
        raise ConfigError(f"{flag} {p}: {p.parent} exists and is not a folder") from None
    except OSError as e:
        raise ConfigError(f"{flag} {p}: cannot write in {p.parent} ({e.strerror})") from None
    return p


def run_status(result) -> int:
    """Exit status of a run (a RunResult): 1 if the robot fell or the simulation failed (the
    error is logged; everything measured until then was written), 130 after Ctrl-C, else 0."""
    m = result.metrics
    if m.get("error"):
        log.error("%s (everything measured until then is written above)", m["error"])
    if m.get("fell"):
        log.error("the robot fell at t = %.2f s (everything measured until then is written above)", m.get("sim_time_s", float("nan")))
    if m.get("interrupted"):
        log.warning("interrupted: everything measured until then is written above")
    return result.status


def meshcat_if_asked(args):
    """The live Meshcat with --meshcat (its URL logged), else None: a run that only records a
    --replay makes its own scene (a Meshcat given to a run is one a viewer watches)."""
    if getattr(args, "meshcat", False):
        from tercap_drake.diagrams.simulation import make_meshcat
        m = make_meshcat(announce=False)  # (we say where it is ourselves, once)
        log.info("Meshcat: %s (open it in a browser to watch the run)", m.web_url())
        return m
    return None


from tercap_drake.runs.progress import SimProgress  # noqa: E402,F401  (the commands' progress bars)
