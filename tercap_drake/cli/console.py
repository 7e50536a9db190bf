"""What the ``tercap`` commands say on the console: ``-v`` / ``-q`` and Python ``logging``.

Results (the tables and file lists a command ends with) go to stdout with ``print``; everything
else, the pipeline's own messages (logger ``tercap`` and its children, e.g. ``tercap.run``,
``tercap.hardware``) and Drake's (logger ``drake``, which pydrake feeds from its C++ spdlog),
goes through ``logging`` to stderr, one timestamped line each, so ``2> run.log`` keeps a field
log. Progress bars stay tqdm on a terminal (log lines are written around them); sent to a file,
the progress becomes ``tercap.progress`` log lines.

=========  ==========================  ========================
flag       tercap messages             Drake's messages
=========  ==========================  ========================
``-q``     warnings and errors         warnings and errors
(none)     info and above              warnings and errors
``-v``     debug and above             info and above
``-vv``    debug and above             debug and above
=========  ==========================  ========================

This module only configures logging when a command starts (the CLI is the application); the
library never adds handlers or sets levels.
"""

from __future__ import annotations

import logging
import sys

LOG_FORMAT = "%(asctime)s %(levelname)s %(name)s: %(message)s"
_HANDLER_NAME = "tercap-console"


def add_verbosity_args(parser) -> None:
    """``-v`` (repeatable) and ``-q`` on a command."""
    group = parser.add_mutually_exclusive_group()
    group.add_argument("-v", "--verbose", action="count", default=0,
                       help="say more on stderr: -v the pipeline's debug messages and Drake's info, -vv Drake's debug too")
    group.add_argument("-q", "--quiet", action="store_true",
                       help="only warnings and errors on stderr (the results still go to stdout)")


class ConsoleHandler(logging.Handler):
    """Writes each record to the *current* ``sys.stderr`` (so redirection and test capture see
    it), through ``tqdm.write`` on a terminal so a progress bar is not torn."""

    def emit(self, record: logging.LogRecord) -> None:
        try:
            msg = self.format(record)
            stream = sys.stderr
            if getattr(stream, "isatty", lambda: False)():
                from tqdm import tqdm
                tqdm.write(msg, file=stream)
            else:
                stream.write(msg + "\n")
                stream.flush()
        except Exception:  # noqa: BLE001 - logging's own contract: never raise from emit
            self.handleError(record)


def levels(verbose: int = 0, quiet: bool = False) -> tuple[int, int]:
    """(tercap level, drake level) for the flags (module docstring table)."""
    if quiet:
        return logging.WARNING, logging.WARNING
    if verbose >= 2:
        return logging.DEBUG, logging.DEBUG
    if verbose == 1:
        return logging.DEBUG, logging.INFO
    return logging.INFO, logging.WARNING


def configure_logging(verbose: int = 0, quiet: bool = False) -> logging.Handler:
    """Send the ``tercap`` and ``drake`` loggers to stderr at the flags' levels (module
    docstring). Called again (a second command in one process), it replaces its own handler."""
    root = logging.getLogger()
    for h in list(root.handlers):
        if h.get_name() == _HANDLER_NAME:
            root.removeHandler(h)
    handler = ConsoleHandler()
    handler.set_name(_HANDLER_NAME)
    handler.setFormatter(logging.Formatter(LOG_FORMAT))
    root.addHandler(handler)
    ours, drakes = levels(verbose, quiet)
    logging.getLogger("tercap").setLevel(ours)
    logging.getLogger("drake").setLevel(drakes)  # pydrake passes the level on to its C++ logger
    # (other libraries' loggers: the root's level, WARNING unless someone changed it)
    return handler
