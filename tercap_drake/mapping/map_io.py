"""Map files and figures: map.npz writer/reader and the ground truth | mean | std PNG.

Stage: mapping outputs (thesis 6.3, Figs 28 and 30). ``map.npz`` holds the keys ``x``, ``y``
(cell centres in M, metres), ``mean``, ``std`` (ny, nx; score units, 0 rigid .. 1 mattress),
``leg_mean``, ``leg_std`` (legs, ny, nx; legs = 0 for a pooled map) and ``n_obs``. The figure is
drawn with matplotlib's object API (no pyplot state), so it is safe inside a running pipeline.
"""

import pathlib

import numpy as np

from tercap_drake.messages import StiffnessMap, frozen_array

MAP_KEYS = ("x", "y", "mean", "std", "leg_mean", "leg_std", "n_obs")


def write_map_npz(path, smap: StiffnessMap) -> pathlib.Path:
    """Write ``smap`` to ``path`` (atomically: a temporary file, then rename)."""
    from tercap_drake.runs.records import atomic_file
    path = pathlib.Path(path)
    with atomic_file(path) as f:
        np.savez_compressed(f, x=smap.x, y=smap.y, mean=smap.mean, std=smap.std,
                            leg_mean=smap.leg_mean, leg_std=smap.leg_std, n_obs=np.int64(smap.n_obs))
    return path


def read_map_npz(path) -> StiffnessMap:
    with np.load(path) as d:
        missing = [k for k in MAP_KEYS if k not in d]
        if missing:
            raise ValueError(f"{path}: not a map file (missing {', '.join(missing)})")
        return StiffnessMap(**{k: frozen_array(d[k]) for k in MAP_KEYS[:-1]}, n_obs=int(d["n_obs"]))


def _extent(x, y):
    rx = 0.5 * (x[1] - x[0]) if len(x) > 1 else 0.025
    ry = 0.5 * (y[1] - y[0]) if len(y) > 1 else 0.025
    return (x[0] - rx, x[-1] + rx, y[0] - ry, y[-1] + ry)


def plot_map_png(path, smap: StiffnessMap, truth_rho=None, footfalls=None, walked=None,
                 title: str = "", std_max: float | None = None, dpi: int = 110) -> pathlib.Path:
    """Save a PNG: ground truth rho (if given) | predicted mean | std, side by side.

    ``footfalls``: a dict like :func:`tercap_drake.runs.records.read_footfalls` returns (``x``, ``y``,
    ``rho``, ``accepted``); accepted ones are drawn coloured by rho, rejected ones as small grey
    x. ``walked``: optional (N, 2) base path drawn as a line. Axes in metres."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    x, y = np.asarray(smap.x), np.asarray(smap.y)
    ext = _extent(x, y)
    panels = []
    if truth_rho is not None:
        panels.append(("ground truth", np.asarray(truth_rho), 0.0, 1.0, "truth rho (0 stiff, 1 soft)"))
    panels.append(("predicted mean", np.asarray(smap.mean), 0.0, 1.0, "mean rho (0 stiff, 1 soft)"))
    smax = float(std_max if std_max is not None else max(np.max(smap.std), 1e-6))
    panels.append(("predicted std", np.asarray(smap.std), 0.0, smax, "std [score units]"))
    fig = Figure(figsize=(5.2 * len(panels), 4.6))
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(panels), squeeze=False)[0]
    for ax, (name, img, lo, hi, label) in zip(axes, panels):
        im = ax.imshow(img, origin="lower", extent=ext, vmin=lo, vmax=hi, cmap="viridis",
                       interpolation="nearest")
        fig.colorbar(im, ax=ax, fraction=0.046, pad=0.04, label=label)
        ax.set_title(name)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_aspect("equal")
        if footfalls is not None and name != "predicted std":
            _draw_footfalls(ax, footfalls)
        if walked is not None and len(walked):
            w = np.asarray(walked, float)
            ax.plot(w[:, 0], w[:, 1], "-", color="white", lw=0.8, alpha=0.8)
        ax.set_xlim(ext[0], ext[1])
        ax.set_ylim(ext[2], ext[3])
    fig.suptitle(title or f"GP stiffness map ({smap.n_obs} observations)")
    fig.tight_layout()
    from tercap_drake.runs.records import atomic_file
    path = pathlib.Path(path)
    with atomic_file(path) as f:
        fig.savefig(f, dpi=dpi, format="png")
    return path


def _draw_footfalls(ax, ff) -> None:
    fx, fy = np.asarray(ff["x"], float), np.asarray(ff["y"], float)
    rho = np.asarray(ff["rho"], float)
    acc = np.asarray(ff["accepted"], float) == 1
    ok = acc & np.isfinite(rho)
    ax.scatter(fx[ok], fy[ok], c=rho[ok], cmap="viridis", vmin=0.0, vmax=1.0, s=9,
               edgecolors="black", linewidths=0.3)
    ax.scatter(fx[~acc], fy[~acc], marker="x", s=6, c="0.6", linewidths=0.6)
