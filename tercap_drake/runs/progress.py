"""Progress of a run for people: a tqdm bar on a terminal, plain lines in a log.

Stage: runs (no pipeline logic). The commands hand it to a run as its progress callback.
"""

import logging
import math
import sys
import time

log = logging.getLogger("tercap.progress")


class SimProgress:
    """Progress over simulated time (or over any count, ``unit``): a tqdm bar on a terminal;
    in a log (stderr not a terminal) one plain line at every tenth of ``total_s``, so a run sent
    to a file still says how far it is: an INFO record of the ``tercap.progress`` logger (the
    command's log format and ``-q``), or a line written to ``stream`` when one is given. ``status``, if given, returns a short text (e.g. the
    distance walked) shown beside the bar (refreshed at most once a second) and in each line."""

    def __init__(self, total_s: float, desc: str, status=None, stream=None, unit: str = "sim s"):
        from tqdm import tqdm
        self._lines_to = stream  # None: the log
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
            line = (f"{self.desc}: {t:{self._fmt}} / {self.total:{self._fmt}} {self.unit} "
                    f"({100 * t / max(self.total, 1e-9):.0f} %), {now - self.t0:.0f} s wall{extra}")
            if self._lines_to is None:
                log.info("%s", line)
            else:
                print(line, file=self._lines_to, flush=True)

    @property
    def done(self) -> float:
        """How far it is (sim s, or the count)."""
        return self._last

    def close(self) -> None:
        self._bar.close()
