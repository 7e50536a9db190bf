"""Run records written as they are made: CSV tables and JSON files; atomic whole-file writes;
the output-folder lock.

Stage: shared infrastructure (I/O only). Every row is flushed when written so a crash or Ctrl-C
loses nothing already measured (DESIGN: data written as it is made). Files written whole
(metrics.json, map.npz, config.yaml, figures, replay.html) go through :func:`atomic_file`: a
temporary file with a unique name in the same folder, then ``os.replace``, so a reader never
sees half a file and two writers never share a temporary name. A run holds
:func:`lock_out_dir` on its output folder: a second run on the same folder is refused at once.
"""

from __future__ import annotations

import contextlib
import csv
import errno
import fcntl
import json
import math
import os
import pathlib
import tempfile
from typing import Any, Iterable

import numpy as np

FOOTFALL_COLUMNS = ["time", "leg", "sequence", "x", "y", "K", "rse", "mse", "rho", "accepted",
                    "reject_reason", "truth_material", "truth_rigid", "fit", "truth_border",
                    "extension", "loaded_extension", "peak_force", "t_k"]


class CsvRecorder:
    """Writes rows to a CSV file, flushing each one. ``append``: add to the file's rows (the
    header is written only if the file is new or empty)."""

    def __init__(self, path: str | pathlib.Path, columns: list[str], append: bool = False):
        self.path = pathlib.Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.columns = list(columns)
        fresh = not append or not self.path.exists() or self.path.stat().st_size == 0
        self._f = open(self.path, "w" if not append else "a", newline="")
        self._w = csv.writer(self._f)
        if fresh:
            self._w.writerow(self.columns)
        self._f.flush()
        self.rows = 0

    def write(self, row: dict[str, Any] | Iterable) -> None:
        if isinstance(row, dict):
            values = [row.get(c, "") for c in self.columns]
        else:
            values = list(row)
        self._w.writerow([csv_value(v) for v in values])
        self._f.flush()
        self.rows += 1

    def close(self) -> None:
        if not self._f.closed:
            self._f.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def csv_value(v):
    """A value as :class:`CsvRecorder` writes it (bools 0/1, floats by repr, nan empty)."""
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


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


_UMASK = _umask()  # read once, at import: os.umask cannot be read without setting it


@contextlib.contextmanager
def atomic_file(path: str | pathlib.Path, mode: str = "wb", **kwargs):
    """Write ``path`` whole or not at all: yields a file object on a temporary file with a
    unique name beside it (``.NAME.XXXX.tmp``), renamed onto ``path`` when the block ends; on
    an error (a full disk, Ctrl-C) the temporary file is removed and ``path`` is untouched."""
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    f = tempfile.NamedTemporaryFile(mode, dir=path.parent, prefix=f".{path.name}.", suffix=".tmp",
                                    delete=False, **kwargs)
    try:
        with f:
            yield f
        os.chmod(f.name, 0o666 & ~_UMASK)  # what open() would have given (mkstemp makes 0600)
        os.replace(f.name, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(f.name)
        raise


def write_json(path: str | pathlib.Path, data: dict) -> pathlib.Path:
    path = pathlib.Path(path)
    with atomic_file(path, "w", encoding="utf-8") as f:
        f.write(json.dumps(_jsonable(data), indent=2) + "\n")
    return path


def write_text(path: str | pathlib.Path, text: str) -> pathlib.Path:
    path = pathlib.Path(path)
    with atomic_file(path, "w", encoding="utf-8") as f:
        f.write(text)
    return path


# --------------------------------------------------------------------------- output-folder lock

class OutDirInUse(OSError):
    """Another process holds the output folder's lock (the message names its PID)."""


LOCK_NAME = ".lock"
_held: dict[pathlib.Path, list] = {}  # folder -> [open lock file, holders in this process]


def lock_out_dir(folder: str | pathlib.Path) -> pathlib.Path:
    """Take the lock of an output folder: ``fcntl.flock`` on ``FOLDER/.lock``, which holds this
    process's PID. Re-entrant within a process (counted; :func:`unlock_out_dir` releases);
    the kernel drops it when the process ends, however it ends. Raises :class:`OutDirInUse`
    naming the holder's PID when another process has it, OSError when the folder cannot be
    written (which this also checks, before any work)."""
    key = pathlib.Path(folder).resolve()
    if key in _held:
        _held[key][1] += 1
        return key / LOCK_NAME
    f = open(key / LOCK_NAME, "a+", encoding="utf-8")
    try:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as e:
        if e.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
            f.close()
            raise
        f.seek(0)
        pid = f.read().strip() or "unknown"
        f.close()
        raise OutDirInUse(f"in use by another tercap run (PID {pid}); wait for it or choose another --out") from None
    f.seek(0)
    f.truncate()
    f.write(f"{os.getpid()}\n")
    f.flush()
    _held[key] = [f, 1]
    return key / LOCK_NAME


def unlock_out_dir(folder: str | pathlib.Path) -> None:
    key = pathlib.Path(folder).resolve()
    entry = _held.get(key)
    if entry is None:
        return
    entry[1] -= 1
    if entry[1] <= 0:
        del _held[key]
        entry[0].close()  # closing the file releases the flock


def unlock_all() -> None:
    for key in list(_held):
        _held[key][1] = 0
        unlock_out_dir(key)
