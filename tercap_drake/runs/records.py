"""Run records written as they are made: CSV tables and JSON files.

Stage: shared infrastructure (I/O only). Every row is flushed when written so a crash or Ctrl-C
loses nothing already measured (DESIGN: data written as it is made).
"""

from __future__ import annotations

import csv
import json
import math
import pathlib
from typing import Any, Iterable

import numpy as np

FOOTFALL_COLUMNS = ["time", "leg", "sequence", "x", "y", "K", "rse", "mse", "rho", "accepted",
                    "reject_reason", "truth_material", "truth_rigid", "fit", "truth_border"]


class CsvRecorder:
    """Appends rows to a CSV file, flushing each one."""

    def __init__(self, path: str | pathlib.Path, columns: list[str]):
        self.path = pathlib.Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.columns = list(columns)
        self._f = open(self.path, "w", newline="")
        self._w = csv.writer(self._f)
        self._w.writerow(self.columns)
        self._f.flush()
        self.rows = 0

    def write(self, row: dict[str, Any] | Iterable) -> None:
        if isinstance(row, dict):
            values = [row.get(c, "") for c in self.columns]
        else:
            values = list(row)
        self._w.writerow([_fmt(v) for v in values])
        self._f.flush()
        self.rows += 1

    def close(self) -> None:
        if not self._f.closed:
            self._f.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _fmt(v):
    if isinstance(v, (bool, np.bool_)):
        return int(bool(v))
    if isinstance(v, (float, np.floating)):
        return "" if math.isnan(v) else repr(float(v))
    return v


def read_csv(path: str | pathlib.Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def read_footfalls(path: str | pathlib.Path, required=("x", "y", "rho", "accepted")) -> dict[str, np.ndarray]:
    """Columns of a footfalls.csv as arrays (numbers as float, nan where empty). A file
    without one of the ``required`` columns is not a footfalls.csv: ValueError naming them
    (other columns missing, e.g. in older logs, read as empty)."""
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        missing = [c for c in required if c not in (reader.fieldnames or ())]
        if missing:
            raise ValueError(f"not a footfalls.csv: no column {', '.join(missing)} "
                             f"(columns: {', '.join(reader.fieldnames or ()) or 'none'})")
        rows = list(reader)
    out: dict[str, np.ndarray] = {}
    for c in FOOTFALL_COLUMNS:
        vals = [r.get(c, "") for r in rows]
        if c in ("reject_reason", "truth_material", "fit"):
            out[c] = np.array(vals, dtype=object)
        else:
            out[c] = np.array([float(v) if v not in ("", None) else np.nan for v in vals], float)
    return out


def _jsonable(o):
    if isinstance(o, dict):
        return {k: _jsonable(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_jsonable(v) for v in o]
    if isinstance(o, np.ndarray):
        return _jsonable(o.tolist())
    if isinstance(o, (np.bool_,)):
        return bool(o)
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (float, np.floating)):
        f = float(o)
        return None if math.isnan(f) or math.isinf(f) else f
    return o


def write_json(path: str | pathlib.Path, data: dict) -> pathlib.Path:
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(_jsonable(data), indent=2) + "\n")
    tmp.replace(path)
    return path
