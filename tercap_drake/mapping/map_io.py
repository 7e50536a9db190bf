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


# The figure's path and footfalls: dark with a white halo, so they show on the darkest and the
# lightest cells of every panel alike.
PATH_STYLE = {"color": "black", "lw": 1.3, "alpha": 0.9}
RHO_LABEL = "stiffness score \u03c1 (0 rigid, 1 soft)"


def halo(width: float = 3.0):
    """A white outline for a line or marker (matplotlib path effect)."""
    from matplotlib import patheffects
    return [patheffects.withStroke(linewidth=width, foreground="white")]


def draw_walked(ax, walked, label: str | None = "walked path (chassis)") -> None:
    """The walked base path as a dark line with a white halo, its start as a triangle."""
    w = np.asarray(walked, float)
    ax.plot(w[:, 0], w[:, 1], "-", label=label, path_effects=halo(), zorder=4, **PATH_STYLE)
    ax.plot(w[0, 0], w[0, 1], "^", color="black", mfc="white", ms=7, zorder=5,
            label="start" if label else None)


def plot_map_png(path, smap: StiffnessMap, truth_rho=None, footfalls=None, walked=None,
                 title: str = "", std_max: float | None = None, dpi: int = 130, draw_truth=None,
                 arena=None) -> pathlib.Path:
    """Save :func:`map_figure` as a PNG."""
    fig = map_figure(smap, truth_rho=truth_rho, footfalls=footfalls, walked=walked, title=title, std_max=std_max,
                     draw_truth=draw_truth, arena=arena)
    from tercap_drake.runs.records import atomic_file
    path = pathlib.Path(path)
    with atomic_file(path) as f:
        fig.savefig(f, dpi=dpi, format="png")
    return path


def map_figure(smap: StiffnessMap, truth_rho=None, footfalls=None, walked=None, title: str = "",
               std_max: float | None = None, draw_truth=None, arena=None):
    """A matplotlib Figure: ground truth (if given) | predicted mean | std, side by side.

    The ground-truth panel is ``truth_rho`` as an image (0 stiff .. 1 soft), or, with
    ``draw_truth(fig, ax)``, whatever that draws (``tercap_drake.runs.plots.map_png`` draws the
    scenario's materials, buried objects and the floor around the arena apart, with a legend).
    ``footfalls``: a dict like :func:`tercap_drake.runs.records.read_footfalls` returns (``x``, ``y``,
    ``rho``, ``accepted``): accepted ones coloured by rho on the truth and mean panels, as dots on
    the std panel, rejected ones as grey x. ``walked``: optional (N, 2) base path, drawn on every
    panel. ``arena``: optional (W, H), outlined on the map panels. Axes in metres."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    x, y = np.asarray(smap.x), np.asarray(smap.y)
    ext = _extent(x, y)
    panels = []
    if draw_truth is not None:
        panels.append(("Ground truth", None, 0.0, 1.0, None, None))
    elif truth_rho is not None:
        panels.append(("Ground truth", np.asarray(truth_rho), 0.0, 1.0, "viridis", RHO_LABEL))
    panels.append(("Map: predicted stiffness score", np.asarray(smap.mean), 0.0, 1.0, "viridis", RHO_LABEL))
    smax = float(std_max if std_max is not None else max(np.max(smap.std), 1e-6))
    panels.append(("Map: uncertainty (standard deviation)", np.asarray(smap.std), 0.0, smax, "magma",
                   "standard deviation of \u03c1"))
    fig = Figure(figsize=(5.6 * len(panels), 5.4 if draw_truth is None else 6.2), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(panels), squeeze=False)[0]
    for k, (ax, (name, img, lo, hi, cmap, label)) in enumerate(zip(axes, panels)):
        std_panel = k == len(panels) - 1
        if img is None:
            draw_truth(fig, ax)
        else:
            im = ax.imshow(img, origin="lower", extent=ext, vmin=lo, vmax=hi, cmap=cmap, interpolation="nearest")
            fig.colorbar(im, ax=ax, fraction=0.046, pad=0.03, label=label, shrink=0.85)
            if arena is not None:
                from matplotlib.patches import Rectangle
                ax.add_patch(Rectangle((0, 0), arena[0], arena[1], fill=False, edgecolor="0.15", lw=0.9,
                                       ls="--", zorder=3))
        ax.set_title(name)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_aspect("equal")
        if footfalls is not None:
            _draw_footfalls(ax, footfalls, positions_only=std_panel)
        if walked is not None and len(walked):
            draw_walked(ax, walked, label=None)
        ax.set_xlim(ext[0], ext[1])
        ax.set_ylim(ext[2], ext[3])
    import textwrap
    fig.suptitle(textwrap.fill(title or f"Stiffness map ({smap.n_obs} observations)", 48 * len(panels)), fontsize=13)
    return fig


def _draw_footfalls(ax, ff, positions_only: bool = False) -> None:
    fx, fy = np.asarray(ff["x"], float), np.asarray(ff["y"], float)
    rho = np.asarray(ff["rho"], float)
    acc = np.asarray(ff["accepted"], float) == 1
    ok = acc & np.isfinite(rho)
    if positions_only:
        ax.scatter(fx[ok], fy[ok], c="white", s=8, edgecolors="black", linewidths=0.5, zorder=5)
    else:
        ax.scatter(fx[ok], fy[ok], c=rho[ok], cmap="viridis", vmin=0.0, vmax=1.0, s=14,
                   edgecolors="black", linewidths=0.5, zorder=5)
    ax.scatter(fx[~acc], fy[~acc], marker="x", s=10, c="0.45", linewidths=0.8, zorder=5)
