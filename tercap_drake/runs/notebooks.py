"""What the five experiment notebooks share: the short-mode switch, where their data, runs and
figures are, the figure saver and the analysis helpers.

Stage: runs (notebook support: reads recorded runs, starts the runs' recipes, draws and scores;
no pipeline logic). The notebooks are ``notebooks/0*.py`` (jupytext ``py:percent`` scripts,
paired with the executed ``.ipynb``); each starts with ``from tercap_drake.runs import notebooks
as nb`` and ``nb.start()``.

Modes and places, all from the environment, so a test can redirect them:

* ``TERCAP_NOTEBOOK_SHORT=1``: short mode (the tests): recorded runs from ``notebooks/data``
  (:func:`data_dir`, package data ``tercap_drake.notebook_data``) stand in for the long physics
  runs, so a notebook takes a minute or two; otherwise full mode runs the physics.
* ``TERCAP_FIGURE_DIR``: where :func:`show` writes figures (default ``figures/`` in the working
  folder, i.e. beside the notebook when Jupyter runs it).
* ``TERCAP_NOTEBOOK_RUNS``: where full-mode runs write their outputs (default ``runs/``).

Nothing here chooses a matplotlib backend: a notebook keeps its kernel's (inline in Jupyter,
``MPLBACKEND=Agg`` in the tests). Figures are written to PNG files and displayed from them, so
the committed notebook and ``notebooks/figures/`` hold the same pictures.
"""

from __future__ import annotations

import csv
import math
import os
import pathlib
import time

import numpy as np

from tercap_drake.resources import notebook_data_dir

SHORT_ENV = "TERCAP_NOTEBOOK_SHORT"
FIGURE_ENV = "TERCAP_FIGURE_DIR"
RUNS_ENV = "TERCAP_NOTEBOOK_RUNS"

#: The lawnmower walks of thesis 6.3 (Figs 27 and 29) are recorded with lanes this far apart [m].
LAWNMOWER_SPACING = 0.5

_T0 = [time.perf_counter()]


# --------------------------------------------------------------------------- mode and places

def short_mode() -> bool:
    """True in short mode (``TERCAP_NOTEBOOK_SHORT=1``)."""
    return os.environ.get(SHORT_ENV, "") == "1"


def figure_dir() -> pathlib.Path:
    path = pathlib.Path(os.environ.get(FIGURE_ENV) or "figures")
    path.mkdir(parents=True, exist_ok=True)
    return path


def runs_dir() -> pathlib.Path:
    return pathlib.Path(os.environ.get(RUNS_ENV) or "runs")


def data_dir() -> pathlib.Path:
    """The recorded runs (``notebooks/data``, installed as ``tercap_drake.notebook_data``)."""
    return notebook_data_dir()


def data_file(name: str) -> pathlib.Path:
    path = data_dir() / name
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such recorded run (notebooks/data/README.md says how to make it)")
    return path


def start() -> bool:
    """Print the mode and where things go; starts the notebook's clock (:func:`elapsed`).
    Returns :func:`short_mode`."""
    _T0[0] = time.perf_counter()
    short = short_mode()
    if short:
        print(f"short mode: recorded runs from {data_dir()}; figures to {figure_dir()}")
    else:
        print(f"full mode: physics runs into {runs_dir()}; figures to {figure_dir()}")
    return short


def elapsed() -> float:
    """Wall seconds since :func:`start`."""
    return time.perf_counter() - _T0[0]


# --------------------------------------------------------------------------- display

def show(fig, name: str, dpi: int = 110) -> pathlib.Path:
    """Save ``fig`` as ``<figure_dir>/<name>.png``, close it and display the file."""
    path = figure_dir() / f"{name}.png"
    fig.savefig(path, dpi=dpi, bbox_inches="tight")
    import matplotlib.pyplot as plt
    plt.close(fig)
    return show_png(path)


def show_png(path) -> pathlib.Path:
    """Display a PNG that is already written (e.g. by ``map_io.plot_map_png``)."""
    from IPython.display import Image, display
    display(Image(filename=str(path)))
    return pathlib.Path(path)


def markdown(text: str) -> None:
    """Display ``text`` as Markdown: prose that quotes measured numbers is built from them."""
    from IPython.display import Markdown, display
    display(Markdown(text))


def fmt_pct(x: float, digits: int = 0) -> str:
    return f"{100 * x:.{digits}f} %"


# --------------------------------------------------------------------------- footfalls

def _num(v) -> float:
    return float(v) if v not in ("", None) else math.nan


def _flag(v):
    """"1"/"0" (as ``records.CsvRecorder`` writes booleans) -> bool; empty stays ""."""
    return v in ("1", "True", "true") if v not in ("", None) else ""


def read_footfall_rows(path) -> list[dict]:
    """A footfalls.csv as the rows a run holds (``RunResult.footfalls``): numbers as float
    (nan where empty), ``leg`` and ``sequence`` int, ``accepted``, ``truth_rigid`` and
    ``truth_border`` bool."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    out = []
    for r in rows:
        out.append({**r, "time": _num(r["time"]), "leg": int(r["leg"]), "sequence": int(r["sequence"]),
                    "x": _num(r["x"]), "y": _num(r["y"]), "K": _num(r["K"]), "rse": _num(r["rse"]),
                    "mse": _num(r["mse"]), "rho": _num(r["rho"]), "accepted": _flag(r["accepted"]) is True,
                    "truth_rigid": _flag(r["truth_rigid"]), "truth_border": _flag(r.get("truth_border", ""))})
    return out


def observations(rows, rho=None) -> list:
    """The map's observations (``gp_map.Observation``) of the accepted footfalls with a finite
    rho, in the rows' order; ``rho(row)`` replaces the measured score (e.g. perfect labels)."""
    from tercap_drake.mapping.gp_map import Observation
    out = []
    for r in rows:
        if r["accepted"] and math.isfinite(r["rho"]):
            out.append(Observation(r["time"], r["leg"], r["x"], r["y"], float(r["rho"] if rho is None else rho(r)),
                                   r["sequence"]))
    return out


def footfall_arrays(rows) -> dict:
    """``x, y, rho, accepted`` as arrays (what ``map_io.plot_map_png`` draws)."""
    return {k: np.array([float(r[k]) for r in rows], float) for k in ("x", "y", "rho", "accepted")}


def classification(rows) -> dict:
    """Rigid vs deformable over the accepted footfalls against the ground truth at the
    footfall (rho < 0.5 reads rigid), and the scores by material."""
    from tercap_drake.runs.footfall_log import classification_accuracy
    acc = [r for r in rows if r["accepted"]]
    by = {}
    for r in acc:
        by.setdefault(r["truth_material"], []).append(r["rho"])
    return {"footfalls": len(rows), "accepted": len(acc), "accuracy": classification_accuracy(rows),
            "accuracy_interior": classification_accuracy(rows, interior=True),
            "border": sum(r["truth_border"] is True for r in acc), "rho_by_material": {k: np.array(v) for k, v in by.items()}}


# --------------------------------------------------------------------------- maps

def build_map(scenario, obs, config=None):
    """A :class:`~tercap_drake.mapping.gp_map.StiffnessGpMap` on the scenario's grid fed ``obs``
    (time-ordered by its heap), processed."""
    from tercap_drake.mapping.gp_map import GpMapConfig, StiffnessGpMap
    from tercap_drake.robot.scenario import map_grid
    gmap = StiffnessGpMap(config or GpMapConfig(), map_grid(scenario))
    for o in obs:
        gmap.push(o)
    gmap.process()
    return gmap


def score(scenario, smap, obs) -> dict:
    """``map_scoring.score_map`` of a map (StiffnessMap or StiffnessGpMap) over the walked area
    of ``obs`` (cells within 0.3 m of a footfall, inside the arena)."""
    from tercap_drake.mapping.map_scoring import score_map
    from tercap_drake.robot.scenario import ground_truth
    mean = smap.layers()[0] if hasattr(smap, "layers") else smap.mean
    xy = np.array([[o.x, o.y] for o in obs]) if len(obs) else np.zeros((0, 2))
    return score_map(np.asarray(mean), ground_truth(scenario), footfall_xy=xy)


def iou_of(scenario, obs, per_leg: bool = True) -> tuple[float, float]:
    """(IoU of the stiff cells, recall of the buried objects) of the map ``obs`` make, per-leg
    GPs (the thesis' map, the default) or one GP over all legs."""
    from tercap_drake.mapping.gp_map import GpMapConfig
    s = score(scenario, build_map(scenario, obs, GpMapConfig(per_leg=per_leg)), obs)
    return s["iou_stiff"], s["recall"]


# --------------------------------------------------------------------------- physics runs

def lawnmower_walk(name: str, spacing: float = LAWNMOWER_SPACING, config=None) -> list[dict]:
    """The footfalls of a lawnmower walk (lanes ``spacing`` apart) over scenario ``name``:
    short mode reads ``notebooks/data/<name>_footfalls.csv``; full mode walks it with physics
    (``runs.walking.run_walk``, as ``tercap walk --path lawnmower`` does) into
    ``<runs_dir>/<name>_lawnmower`` and says whether the walk matches the recorded one."""
    recorded = data_dir() / f"{name}_footfalls.csv"
    if short_mode():
        print(f"{name}: recorded lawnmower walk {recorded.name}")
        return read_footfall_rows(data_file(recorded.name))
    from tercap_drake.locomotion import paths
    from tercap_drake.robot import scenario as scn
    from tercap_drake.run_config import RunConfig
    from tercap_drake.runs.walking import run_walk
    sc = scn.load_scenario(name)
    out = runs_dir() / f"{name}_lawnmower"
    res = run_walk(sc, config or RunConfig().validate(), paths.make_path("lawnmower", sc, spacing=spacing),
                   path_name="lawnmower", out_dir=out)
    m = res.metrics
    print(f"{name}: walked {m['distance_m']:.1f} m of lawnmower ({spacing} m lanes) in {m['sim_time_s']:.0f} s "
          f"simulated, {m['wall_time_s']:.0f} s wall; fell: {m['fell']}; outputs in {out}")
    print(f"  {compare_with_recorded(out / 'footfalls.csv', recorded)}")
    return read_footfall_rows(out / "footfalls.csv")


def compare_with_recorded(new, recorded) -> str:
    """One line: is the run's file the same as the recorded one in notebooks/data?"""
    recorded = pathlib.Path(recorded)
    if not recorded.is_file():
        return f"no recorded {recorded.name} to compare with"
    if pathlib.Path(new).read_bytes() == recorded.read_bytes():
        return f"identical to the recorded {recorded.name}"
    return (f"differs from the recorded {recorded.name}: the short mode reads an older run "
            f"(notebooks/data/README.md says how to regenerate it)")


# --------------------------------------------------------------------------- stance analysis

PHASES = {0: ("LND", "tab:orange"), 1: ("WAS", "tab:green"), 2: ("TKO", "tab:purple"), 3: ("SWG", "0.85")}


def phase_spans(t, phase):
    """(t0, t1, phase) of each run of equal EFSM phase in a sampled trace."""
    phase = np.asarray(phase).astype(int)
    starts = np.flatnonzero(np.diff(np.r_[-1, phase]))
    ends = np.r_[starts[1:], len(phase) - 1]
    return [(float(t[s]), float(t[e]), int(phase[s])) for s, e in zip(starts, ends)]


def shade_phases(ax, t, phase, alpha: float = 0.25) -> None:
    """Colour the background of ``ax`` by EFSM phase (LND, WAS, TKO, SWG)."""
    for t0, t1, p in phase_spans(t, phase):
        ax.axvspan(t0, t1, color=PHASES[p][1], alpha=alpha, lw=0)


def phase_legend(ax, **kw) -> None:
    from matplotlib.patches import Patch
    ax.legend(handles=[Patch(color=c, alpha=0.45, label=n) for n, c in PHASES.values()], **kw)


def stances(t, phase, fz, z):
    """Every complete stance of one leg in a sampled trace (SWG -> LND ... -> SWG): a dict each
    with its start and end time, duration, time in LND / WAS / TKO, peak GRF and sinkage (the
    foot's height at touch-down minus its lowest height in the stance) [m]."""
    t, phase, fz, z = (np.asarray(a, float) for a in (t, phase, fz, z))
    phase = phase.astype(int)
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    out = []
    lands = [i for i in range(1, len(phase)) if phase[i] == 0 and phase[i - 1] == 3]
    for s in lands:
        after = np.flatnonzero(phase[s:] == 3)
        if not len(after):
            break
        e = s + int(after[0])
        seg = slice(s, e)
        out.append({"t0": float(t[s]), "t1": float(t[e]), "duration_s": float(t[e] - t[s]),
                    **{f"{PHASES[k][0]}_s": dt * int(np.sum(phase[seg] == k)) for k in (0, 1, 2)},
                    "peak_N": float(np.max(fz[seg])), "sinkage_m": float(z[s] - np.min(z[seg]))})
    return out


# --------------------------------------------------------------------------- map figures

def map_extent(smap) -> tuple:
    x, y = np.asarray(smap.x), np.asarray(smap.y)
    hx, hy = 0.5 * (x[1] - x[0]), 0.5 * (y[1] - y[0])
    return (x[0] - hx, x[-1] + hx, y[0] - hy, y[-1] + hy)


def draw_map_row(axes, smap, truth_rho, rows=None, std_max: float = 1.0, label: str = "", path_xy=None):
    """Three panels on ``axes``: ground truth rho | predicted mean | predicted std (as
    ``map_io.plot_map_png`` draws them, thesis Figs 28 and 30), the accepted footfalls of
    ``rows`` over the first two, coloured by their score (on the std panel, where colour is the
    std, as small dots), and the walked path ``path_xy`` (n x 2) over all three. Returns the
    images (for colour bars)."""
    ext = map_extent(smap)
    panels = (("ground truth", truth_rho, 1.0), ("predicted mean", smap.mean, 1.0), ("predicted std", smap.std, std_max))
    acc = [r for r in rows if r["accepted"] and math.isfinite(r["rho"])] if rows is not None else []
    images = []
    for ax, (name, img, hi) in zip(axes, panels):
        images.append(ax.imshow(np.asarray(img), origin="lower", extent=ext, vmin=0.0, vmax=hi, cmap="viridis",
                                interpolation="nearest"))
        if path_xy is not None:
            draw_path(ax, path_xy)
        if acc and name != "predicted std":
            ax.scatter([r["x"] for r in acc], [r["y"] for r in acc], c=[r["rho"] for r in acc], cmap="viridis",
                       vmin=0.0, vmax=1.0, s=8, edgecolors="k", linewidths=0.3)
        elif acc:
            ax.scatter([r["x"] for r in acc], [r["y"] for r in acc], c="k", s=2, linewidths=0)
        ax.set_title(f"{label}: {name}" if label else name, fontsize=10)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_aspect("equal")
    return images


def draw_path(ax, xy, label: str | None = None) -> None:
    """The walked path (n x 2) as a thin dark line with a light outline: visible on every colour
    of the viridis maps, yellow included."""
    import matplotlib.patheffects as pe
    xy = np.asarray(xy, float)
    ax.plot(xy[:, 0], xy[:, 1], color="#c0004e", lw=1.0, label=label,
            path_effects=[pe.Stroke(linewidth=2.2, foreground="w", alpha=0.8), pe.Normal()])


# --------------------------------------------------------------------------- the recorded exploration

#: What short mode reads of the recorded ``tercap explore`` run (notebook 05), in ``data_dir()``.
EXPLORE_RECORD = {"map.npz": "explore_map.npz", "metrics.json": "explore_metrics.json",
                  "footfalls.csv": "explore_footfalls.csv"}
EXPLORE_PATH = "explore_path.csv"


def path_from_trajectory(trajectory_csv, every_s: float = 0.25) -> np.ndarray:
    """(n, 3): time, x, y of a run's trajectory.csv (the chassis in M), one sample per
    ``every_s`` of simulated time (the last sample kept)."""
    from tercap_drake.runs.records import read_csv
    rows = [(float(r["time"]), float(r["x"]), float(r["y"])) for r in read_csv(trajectory_csv)]
    if not rows:
        return np.zeros((0, 3))
    a = np.array(rows)
    keep = np.r_[True, np.diff(np.floor(a[:, 0] / every_s)) > 0]
    keep[-1] = True
    return a[keep]


def read_path(path) -> np.ndarray:
    """(n, 3) time, x, y from an ``explore_path.csv`` (see :func:`record_exploration`)."""
    a = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return a.reshape(-1, 3)


def record_exploration(out_dir, dest=None) -> list[pathlib.Path]:
    """Make the exploration in ``out_dir`` (a ``tercap explore`` output) the recorded run short
    mode shows: its map.npz, metrics.json and footfalls.csv, and its trajectory thinned to
    ``explore_path.csv``, into ``dest`` (default :func:`data_dir`). Returns the files written."""
    import shutil
    out_dir, dest = pathlib.Path(out_dir), pathlib.Path(dest or data_dir())
    missing = [n for n in (*EXPLORE_RECORD, "trajectory.csv") if not (out_dir / n).is_file()]
    if missing:
        raise FileNotFoundError(f"{out_dir}: not a finished exploration (no {', '.join(missing)})")
    written = []
    for src, name in EXPLORE_RECORD.items():
        written.append(pathlib.Path(shutil.copyfile(out_dir / src, dest / name)))
    np.savetxt(dest / EXPLORE_PATH, path_from_trajectory(out_dir / "trajectory.csv"), delimiter=",",
               header="time,x,y", comments="", fmt="%.4f")
    return written + [dest / EXPLORE_PATH]
