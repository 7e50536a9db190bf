"""Shared pieces of the ``tercap`` sub-commands: common flags, output folders."""

import argparse
import logging
import math
import pathlib

from tercap_drake.config import ConfigError
from tercap_drake.robot import scenario as scn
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
    scenario = scn.load_scenario(args.scenario)
    config = run_config(args, flags)
    return scenario, config, make_out_dir(args.out)


def make_out_dir(path) -> pathlib.Path:
    """The output folder, created if needed; ConfigError (a usage error) if it cannot be."""
    out = pathlib.Path(path)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise ConfigError(f"--out {out}: exists and is not a folder") from None
    except OSError as e:
        raise ConfigError(f"--out {out}: cannot create the folder ({e.strerror})") from None
    return out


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
