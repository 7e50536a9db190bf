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
    where a sample had none; None if no sample had one)."""
    header: dict
    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    tau: np.ndarray
    body_orientation: np.ndarray
    X_MB: np.ndarray | None
    events: list[dict]
    truncated: bool

    def __len__(self) -> int:
        return len(self.t)


def read_run_log(path) -> RunLog:
    """Read a run log; a last line cut short (crash, Ctrl-C) is dropped and flagged."""
    path = pathlib.Path(path)
    lines = path.read_text(encoding="utf-8").split("\n")
    if lines[-1] == "":
        lines.pop()
    records, truncated = [], False
    for i, line in enumerate(lines):
        last = i == len(lines) - 1
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            if last and i > 0:
                truncated = True
                break
            raise ValueError(f"{path}:{i + 1}: not a JSON line of a run log") from None
        records.append(rec)
    if not records or records[0].get("type") != "header" or records[0].get("format") != FORMAT:
        raise ValueError(f"{path}: not a {FORMAT} file (no header line)")
    header = records[0]
    samples = [r for r in records[1:] if r.get("type") == "sample"]
    events = [r for r in records[1:] if r.get("type") == "event"]
    arrays = {name: np.array([r[name] for r in samples], float).reshape(len(samples), size)
              for name, size in FIELDS.items()}
    X_MB = None
    if any("X_MB" in r for r in samples):
        X_MB = np.array([X_MB_from_list(r["X_MB"]) if "X_MB" in r else np.full((4, 4), np.nan)
                         for r in samples])
    return RunLog(header=header, t=np.array([r["t"] for r in samples], float), X_MB=X_MB,
                  events=events, truncated=truncated, **arrays)
