"""The ``tercap`` command line.

Each sub-command lives in ``tercap_drake/commands/<name>.py`` and provides ``HELP`` (one line),
``add_arguments(parser)`` and ``run(args) -> int``. Modules are imported only when their command
runs, so ``tercap --help`` is fast and one broken stage cannot take the others down.
Documentation for each command: ``docs/commands/<name>.md``.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from tercap_drake.cli import console

from tercap_drake.config import ConfigError
from tercap_drake.robot.daisy import UnreachableTargetError

# command name -> module under tercap_drake.cli
COMMANDS = {
    "stand": "stand",
    "walk": "walk",
    "calibrate": "calibrate",
    "explore": "explore",
    "sweep": "sweep",
    "fit-kernel": "fit_kernel",
    "replay": "replay",
    "hardware": "hardware",
    "scenarios": "scenarios",
}

HELP = {
    "stand": "static contact experiment: observer GRFs vs Drake contact forces (thesis 5.3.3)",
    "walk": "walk a path with the tripod gait and measure the footfalls",
    "calibrate": "rebuild the per-leg stiffness scale t_k on the reference material (thesis 5.4.4)",
    "explore": "the main job: closed-loop exploration with the GP map and the CMA-ES planner",
    "sweep": "planner study over many random arenas (measurement model, or physics with --physics)",
    "fit-kernel": "fit GP length scale and noise on a recorded footfalls.csv",
    "replay": "feed a recorded log through the perception and mapping stages offline",
    "hardware": "run the pipeline on a HEBI Daisy (or hebi-py's imitation group)",
    "scenarios": "list the built-in terrain scenarios",
}


class _DefaultsFormatter(argparse.HelpFormatter):
    """Every option's default in its help (unless the help already says it, or there is none)."""

    def _get_help_string(self, action):
        text = action.help or ""
        d = action.default
        if "default" in text or d in (None, False, [], argparse.SUPPRESS) or action.option_strings == []:
            return text
        return f"{text} (default: {d})"


def _load(name: str):
    return importlib.import_module(f"tercap_drake.cli.{COMMANDS[name]}")


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    import tercap_drake
    parser = argparse.ArgumentParser(
        prog="tercap",
        description="TerCAP on Drake: find stiff objects buried in soft ground by walking on it.")
    parser.add_argument("--version", action="version", version=f"tercap-drake {tercap_drake.__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    chosen = argv[0] if argv and argv[0] in COMMANDS else None
    for name in COMMANDS:
        p = sub.add_parser(name, help=HELP[name], description=HELP[name],
                           formatter_class=_DefaultsFormatter)
        console.add_verbosity_args(p)
        if name == chosen:
            _load(name).add_arguments(p)
    args = parser.parse_args(argv)
    from tercap_drake.runs import run as runs
    runs.INVOCATION = ["tercap", *argv]
    if not args.command:
        parser.print_help()
        return 2
    from tercap_drake.runs.records import unlock_all
    from tercap_drake.runs.run import Terminated, on_sigterm
    import signal
    import threading
    previous = signal.signal(signal.SIGTERM, on_sigterm) if threading.current_thread() is threading.main_thread() else None
    console.configure_logging(args.verbose, args.quiet)
    try:
        return int(_load(args.command).run(args) or 0)
    except (ConfigError, UnreachableTargetError) as e:  # bad input, or a posture the legs cannot take
        print(f"tercap {args.command}: error: {e}", file=sys.stderr)
        return 2
    except OSError as e:  # an output that cannot be written (disk full, folder gone read-only)
        where = f"{e.filename}: " if e.filename else ""
        print(f"tercap {args.command}: error: cannot write the outputs: {where}{e.strerror or e}"
              " (everything written before is kept)", file=sys.stderr)
        return 2
    except KeyboardInterrupt as e:  # outside a run's loop (a run ends by itself with 130 / 143)
        name = "SIGTERM" if isinstance(e, Terminated) else "SIGINT"
        print(f"tercap {args.command}: interrupted ({name}); data written so far is kept", file=sys.stderr)
        return 143 if isinstance(e, Terminated) else 130
    finally:
        unlock_all()
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
