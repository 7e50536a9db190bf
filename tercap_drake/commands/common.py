"""Shared pieces of the ``tercap`` sub-commands: common flags, output folders, progress bars."""

import argparse
import math
import pathlib
import sys
import time

from tercap_drake import scenario as scn
from tercap_drake.config import ConfigError
from tercap_drake.run_config import load_run_config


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
                             " `tercap scenarios` lists them)")


def add_output_args(parser, default_out: str, meshcat: bool = True, replay: bool = True) -> None:
    parser.add_argument("--out", default=default_out, help=f"output folder (default: {default_out})")
    parser.add_argument("--config", default=None, help="run configuration YAML (see docs/configuration.md)")
    if meshcat:
        parser.add_argument("--meshcat", action="store_true",
                            help="show the run live in Meshcat (prints the URL; localhost only)")
    if replay:
        parser.add_argument("--replay", default=None, metavar="FILE.html",
                            help="write a standalone Meshcat HTML replay of the run")


def setup(args):
    """Scenario, run config and output folder from the common flags."""
    scenario = scn.load_scenario(args.scenario)
    config = load_run_config(getattr(args, "config", None))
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


def run_status(metrics: dict) -> int:
    """Exit status of a simulated run: 1 if the robot fell or the simulation failed (the error
    is printed on stderr; everything measured until then was written), else 0."""
    if metrics.get("error"):
        print(f"error: {metrics['error']} (everything measured until then is written above)", file=sys.stderr)
    return 1 if metrics["fell"] or metrics.get("error") else 0


def meshcat_if_asked(args):
    if getattr(args, "meshcat", False) or getattr(args, "replay", None):
        from diagrams.simulation import make_meshcat
        m = make_meshcat()
        if getattr(args, "meshcat", False):
            print(f"Meshcat: {m.web_url()}", flush=True)
        return m
    return None


class SimProgress:
    """Progress over simulated time (or over any count, ``unit``): a tqdm bar on a terminal;
    in a log (stderr not a terminal) one plain line at every tenth of ``total_s``, so a run sent
    to a file still says how far it is. ``status``, if given, returns a short text (e.g. the
    distance walked) shown beside the bar (refreshed at most once a second) and in each line."""

    def __init__(self, total_s: float, desc: str, status=None, stream=None, unit: str = "sim s"):
        from tqdm import tqdm
        self._stream = stream or sys.stderr
        self._tty = bool(getattr(self._stream, "isatty", lambda: False)())
        f = ".0f" if unit == "runs" else ".1f"
        self._bar = tqdm(total=round(total_s, 2), desc=desc, unit=unit, leave=False, file=self._stream,
                         disable=not self._tty, bar_format="{l_bar}{bar}| {n:%s}/{total:%s} %s [{elapsed}<{remaining}]{postfix}" % (f, f, unit))
        self.desc, self.total, self.status, self._fmt, self.unit = desc, float(total_s), status, f, unit
        self._step = 0.1 * float(total_s) if total_s > 0 else math.inf  # one line per tenth
        self._last, self._next_line, self._next_status = 0.0, self._step, 0.0
        self.t0 = time.time()

    def __call__(self, t: float, total: float | None = None) -> None:
        t = round(t, 2)
        if t <= self._last:
            return
        self._bar.update(t - self._last)
        self._last = t
        now = time.time()
        if self._tty and self.status is not None and now >= self._next_status:
            self._bar.set_postfix_str(self.status(), refresh=False)
            self._next_status = now + 1.0
        if not self._tty and t >= self._next_line:
            while self._next_line <= t:
                self._next_line += self._step
            extra = f", {self.status()}" if self.status is not None else ""
            print(f"{self.desc}: {t:{self._fmt}} / {self.total:{self._fmt}} {self.unit} ({100 * t / max(self.total, 1e-9):.0f} %), "
                  f"{now - self.t0:.0f} s wall{extra}", file=self._stream, flush=True)

    @property
    def done(self) -> float:
        """How far it is (sim s, or the count)."""
        return self._last

    def close(self) -> None:
        self._bar.close()
