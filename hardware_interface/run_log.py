"""Run logs: the robot block's outputs recorded as they happen, and read back as arrays.

Stage: recording (I/O only). ``RunLogWriter`` is the pure writer; ``RunLogger`` is a thin
``LeafSystem`` that samples the robot block's output ports with a periodic publish event and
hands them to a writer; ``read_run_log`` returns numpy arrays for ``tercap replay``.

Format: JSON lines, UTF-8, one object a line, each line flushed when written (a crash or
Ctrl-C loses at most the line being written; the reader drops a truncated last line).

* line 1, the header: ``{"type": "header", "format": "tercap-run-log", "version": 1,
  "source": "sim" | "hardware", "scenario": ..., "rate_hz": ..., "joint_names": [18 names],
  "fields": {"q": 18, "v": 18, "tau": 18, "body_orientation": 4, "X_MB": 12}, "units": ...,
  "X_MB_layout": ..., "sample_timing": ..., "config": {...}, "started": ISO time}``;
* samples: ``{"type": "sample", "t": s, "q": [...], "v": [...], "tau": [...],
  "body_orientation": [w, x, y, z], "X_MB": [R row-major (9), p (3)]}`` (``X_MB`` only when
  that input is connected);
* events: ``{"type": "event", "t": s, "kind": name, "data": {...}}`` (faults, notices,
  pipeline messages).

Numbers are written with Python's ``repr`` (shortest round-trip form, what ``json`` does), so
every float64 reads back bit for bit; NaN and infinities are written as ``NaN``/``Infinity``
(Python's json extension). Timing: a sample at ``t`` holds the port values as every update
event at ``t`` sees them (Drake runs a publish at t before the updates at t), i.e. exactly
what the EFSM and the other stages read at that tick. A replay that outputs sample k for
``t_k <= t < t_{k+1}`` (a function of time, not a state updated at ``t_k``) feeds them the
same numbers at the same ticks.
"""

import dataclasses
import datetime
import json
import math
import pathlib
from typing import Any

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem

from tercap_drake.robot import daisy
from tercap_drake.messages import newer_than

FORMAT = "tercap-run-log"
VERSION = 1
FIELDS = {"q": daisy.NUM_JOINTS, "v": daisy.NUM_JOINTS, "tau": daisy.NUM_JOINTS,
          "body_orientation": 4}
X_MB_SIZE = 12


def to_json(o: Any) -> Any:
    """Plain JSON types for numpy values, dataclasses, tuples; floats kept exact (NaN too)."""
    if dataclasses.is_dataclass(o) and not isinstance(o, type):
        return {f.name: to_json(getattr(o, f.name)) for f in dataclasses.fields(o)}
    if isinstance(o, dict):
        return {str(k): to_json(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [to_json(v) for v in o]
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    return o


def X_MB_to_list(X: RigidTransform) -> list[float]:
    return X.rotation().matrix().ravel().tolist() + X.translation().tolist()


def X_MB_from_list(a) -> np.ndarray:
    """4x4 homogeneous matrix from the 12 logged numbers (``RigidTransform(matrix)`` takes it)."""
    a = np.asarray(a, float)
    H = np.eye(4)
    H[:3, :3] = a[:9].reshape(3, 3)
    H[:3, 3] = a[9:12]
    return H


class RunLogWriter:
    """Appends header, samples and events to a JSON-lines run log, flushing every line."""

    def __init__(self, path, *, source: str, rate_hz: float, scenario: str = "",
                 config: Any = None, joint_names: list[str] | None = None):
        if source not in ("sim", "hardware"):
            raise ValueError(f"source: expected 'sim' or 'hardware', got {source!r}")
        self.path = pathlib.Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f = open(self.path, "w", encoding="utf-8")
        self.samples = 0
        self._line({
            "type": "header", "format": FORMAT, "version": VERSION, "source": source,
            "scenario": scenario, "rate_hz": float(rate_hz),
            "joint_names": list(joint_names or daisy.joint_names()),
            "fields": {**FIELDS, "X_MB": X_MB_SIZE},
            "units": {"t": "s", "q": "rad", "v": "rad/s", "tau": "N m",
                      "body_orientation": "quaternion w x y z of B in a gravity-aligned frame",
                      "X_MB": "m"},
            "X_MB_layout": "rotation matrix R_MB row-major (9 numbers), then p_MB (3)",
            "sample_timing": "values as the update events at t see them (publish before updates)",
            "config": to_json(config) if config is not None else {},
            "started": datetime.datetime.now(datetime.timezone.utc).isoformat(),
        })

    def _line(self, obj: dict) -> None:
        self._f.write(json.dumps(obj, allow_nan=True, separators=(",", ":")) + "\n")
        self._f.flush()

    def write_sample(self, t: float, q, v, tau, body_orientation, X_MB=None) -> None:
        rec = {"type": "sample", "t": float(t)}
        for name, x in (("q", q), ("v", v), ("tau", tau), ("body_orientation", body_orientation)):
            a = np.asarray(x, float).ravel()
            if a.size != FIELDS[name]:
                raise ValueError(f"{name}: expected {FIELDS[name]} numbers, got {a.size}")
            rec[name] = a.tolist()
        if X_MB is not None:
            rec["X_MB"] = X_MB_to_list(X_MB) if isinstance(X_MB, RigidTransform) \
                else np.asarray(X_MB, float).ravel()[:X_MB_SIZE].tolist()
        self._line(rec)
        self.samples += 1

    def write_event(self, t: float, kind: str, data: Any = None) -> None:
        self._line({"type": "event", "t": float(t), "kind": str(kind), "data": to_json(data)})

    def close(self) -> None:
        if not self._f.closed:
            self._f.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class RunLogger(LeafSystem):
    """Records the robot block's outputs every ``1 / rate_hz`` s (default: every robot tick).

    Inputs ``q``, ``v``, ``tau`` (18), ``body_orientation`` (4), ``X_MB`` (RigidTransform,
    recorded only if connected) and one abstract input per name in ``event_ports``: an outbox
    (tuple of messages with increasing ``id``) whose new messages are written as events of
    that kind.
    """

    def __init__(self, writer: RunLogWriter, rate_hz: float = 250.0, *,
                 event_ports: tuple[str, ...] = ()):
        super().__init__()
        self._writer = writer
        self._vec = {name: self.DeclareVectorInputPort(name, size) for name, size in FIELDS.items()}
        self._X_MB = self.DeclareAbstractInputPort("X_MB", AbstractValue.Make(RigidTransform()))
        self._events = {name: self.DeclareAbstractInputPort(name, AbstractValue.Make(()))
                        for name in event_ports}
        self._last_id = {name: -(2 ** 62) for name in event_ports}  # I/O bookkeeping only
        self.DeclarePeriodicPublishEvent(1.0 / rate_hz, 0.0, self._record)

    def _record(self, context) -> None:
        t = context.get_time()
        X = self._X_MB.Eval(context) if self._X_MB.HasValue(context) else None
        self._writer.write_sample(t, *(p.Eval(context) for p in self._vec.values()), X_MB=X)
        for name, port in self._events.items():
            if not port.HasValue(context):
                continue
            for msg in newer_than(port.Eval(context), self._last_id[name]):
                self._writer.write_event(t, name, msg)
                self._last_id[name] = msg.id


@dataclasses.dataclass
class RunLog:
    """A run log read back: arrays with one row per sample (``X_MB``: N x 4 x 4, NaN rows
    where a sample had none; None if no sample had one). ``skipped``: bad lines left out by
    ``read_run_log(..., repair=True)``, by reason (``skipped_by``)."""
    header: dict
    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    tau: np.ndarray
    body_orientation: np.ndarray
    X_MB: np.ndarray | None
    events: list[dict]
    truncated: bool
    skipped: int = 0
    skipped_by: dict = dataclasses.field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.t)


#: [s] the longest step between two samples' ``t`` (and from 0 to the first): a longer jump is a
#: corrupted timestamp (a 1e9 would make a replay run for 30 years), not a pause of the robot.
MAX_TIME_STEP = 1.0


class BadRunLog(ValueError):
    """A run log that cannot be replayed as it is: the message names the file and line."""


def _numbers(x, size):
    """``x`` as a float array of ``size`` numbers, or the reason it is not."""
    if not isinstance(x, list) or any(isinstance(e, bool) or not isinstance(e, (int, float)) for e in x):
        return "not a list of numbers"
    if len(x) != size:
        return f"{len(x)} numbers, expected {size}"
    try:
        return np.array([float(e) for e in x], float)
    except OverflowError:  # an integer beyond float64 (JSON allows any number of digits)
        return "a number beyond float64"


def check_sample(rec: dict, t_prev: float | None, *, allow_nonfinite: bool = False):
    """``(reason, detail)`` if the sample record ``rec`` cannot be replayed after a sample at
    ``t_prev`` (None: it is the first), else ``(None, arrays)``. Reasons: ``missing_field``,
    ``bad_shape``, ``bad_time``, ``out_of_order`` (t not after the previous sample's: also a
    duplicate), ``time_jump`` (more than MAX_TIME_STEP after it), ``non_finite``."""
    t = rec.get("t")
    missing = [k for k in ("t", *FIELDS) if k not in rec]
    if missing:
        return "missing_field", f"no {', '.join(missing)}"
    try:
        ok = not isinstance(t, bool) and isinstance(t, (int, float)) and math.isfinite(float(t)) and t >= 0
    except OverflowError:
        ok = False
    if not ok:
        return "bad_time", f"t = {t if not isinstance(t, int) or abs(t) < 10 ** 20 else 'a huge integer'} is not a finite time >= 0"
    if t_prev is not None and not t > t_prev:
        return "out_of_order", f"t = {t!r} is not after the previous sample's {t_prev!r}"
    if t - (0.0 if t_prev is None else t_prev) > MAX_TIME_STEP:
        return "time_jump", (f"t = {t!r} jumps more than {MAX_TIME_STEP:g} s after "
                             f"{'the start' if t_prev is None else repr(t_prev)}")
    arrays = {}
    for name, size in {**FIELDS, **({"X_MB": X_MB_SIZE} if "X_MB" in rec else {})}.items():
        a = _numbers(rec[name], size)
        if isinstance(a, str):
            return "bad_shape", f"{name}: {a}"
        if not allow_nonfinite and not np.all(np.isfinite(a)):
            return "non_finite", f"{name} holds NaN or infinity"
        arrays[name] = a
    return None, arrays


def read_run_log(path, *, repair: bool = False, allow_nonfinite: bool = False) -> RunLog:
    """Read a run log; a last line cut short (crash, Ctrl-C) is dropped and flagged.

    Every sample is checked (:func:`check_sample`): the fields and their sizes, a finite ``t``
    after the previous sample's (strictly increasing, at most MAX_TIME_STEP later) and, unless
    ``allow_nonfinite``, finite values. A bad line raises :class:`BadRunLog` naming the file
    and line; with ``repair`` bad lines (samples, and lines that are not JSON objects) are
    left out and counted in ``skipped`` / ``skipped_by``. The header must be good either way."""
    path = pathlib.Path(path)
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as e:
        if not repair:
            raise BadRunLog(f"{path}: not UTF-8 text (byte {e.start})") from None
        text = path.read_bytes().decode("utf-8", errors="replace")  # the damaged lines fail below
    lines = text.split("\n")
    if lines[-1] == "":
        lines.pop()
    header, truncated = None, False
    samples, events, t_prev = [], [], None
    skipped_by: dict[str, int] = {}

    def bad(i, reason, detail):
        if header is None or not repair:
            hint = " (tercap replay --repair leaves bad samples out)" if header is not None else ""
            raise BadRunLog(f"{path}:{i + 1}: {detail}{hint}")
        skipped_by[reason] = skipped_by.get(reason, 0) + 1

    for i, line in enumerate(lines):
        try:
            rec = json.loads(line)
        except (json.JSONDecodeError, RecursionError):
            if i == len(lines) - 1 and i > 0:
                truncated = True
                break
            if header is None:
                break
            bad(i, "not_json", "not a JSON line of a run log")
            continue
        if header is None:
            if not isinstance(rec, dict) or rec.get("type") != "header" or rec.get("format") != FORMAT:
                break
            header = rec
            continue
        if not isinstance(rec, dict):
            bad(i, "not_an_object", f"a JSON {type(rec).__name__}, not a record")
            continue
        kind = rec.get("type")
        if kind == "sample":
            reason, detail = check_sample(rec, t_prev, allow_nonfinite=allow_nonfinite)
            if reason:
                bad(i, reason, detail)
                continue
            t_prev = float(rec["t"])  # (checked: a finite float64)
            samples.append({**detail, "t": t_prev})
        elif kind == "event":
            events.append(rec)
        else:
            bad(i, "unknown_type", f"type {kind!r} is neither sample nor event")
    if header is None:
        raise BadRunLog(f"{path}: not a {FORMAT} file (no header line)")
    arrays = {name: np.array([s[name] for s in samples], float).reshape(len(samples), size)
              for name, size in FIELDS.items()}
    X_MB = None
    if any("X_MB" in s for s in samples):
        X_MB = np.array([X_MB_from_list(s["X_MB"]) if "X_MB" in s else np.full((4, 4), np.nan)
                         for s in samples])
    return RunLog(header=header, t=np.array([s["t"] for s in samples], float), X_MB=X_MB, events=events, truncated=truncated,
                  skipped=sum(skipped_by.values()), skipped_by=skipped_by, **arrays)
