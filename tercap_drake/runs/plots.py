"""Figures written by the commands (PNG files).

Stage: visualisation (reads results, writes files; nothing else). Figures are drawn with
matplotlib's object API (``Figure`` + ``FigureCanvasAgg``): importing this module never selects
a backend, so a notebook that imports the package keeps its own, and nothing here touches
pyplot's global state.

Conventions of every figure: terrain classes told apart (each material its own fill and legend
entry, buried objects dashed, the floor around the arena hatched grey), the walked path dark with
a white halo, continuous colours with a colour bar, legends outside the data, titles in words.
"""

import pathlib
import textwrap

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import ListedColormap, Normalize
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch, Rectangle

from tercap_drake.mapping.map_io import draw_walked, halo
from tercap_drake.robot import scenario as scn

# Fills for the figures (print and projector: soft ground pale, rigid ground strong); materials
# not listed use their Meshcat colour.
FIGURE_COLORS = {
    "mattress": (0.95, 0.92, 0.82),
    "foam": (0.80, 0.88, 0.97),
    "plank": (0.60, 0.40, 0.20),
    "floor": (0.70, 0.70, 0.70),
    "plate": (0.30, 0.33, 0.40),
}
BURIED_EDGE = "crimson"
PLANNER_WORDS = {"cmaes": "CMA-ES", "adaptive": "value-weighted CMA-ES", "cmaes_value_weighted": "value-weighted CMA-ES",
                 "greedy": "greedy", "random": "random", "lawnmower": "lawnmower"}


def words(name) -> str:
    """An identifier as words: ``majority_mattress`` -> ``majority mattress``."""
    return str(name or "").replace("_", " ").strip()


def wrap(title: str, width: int = 64) -> str:
    """A long title over lines (a figure's title must fit its figure)."""
    return textwrap.fill(title, width)


def planner_words(kind: str) -> str:
    return f"the {PLANNER_WORDS.get(kind, words(kind))} planner"


def new_figure(figsize) -> Figure:
    """A figure that can be saved as PNG whatever the backend (no pyplot)."""
    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save(fig, path_png, dpi: int = 130) -> pathlib.Path:
    """Write a figure as PNG (creating the folder)."""
    from tercap_drake.runs.records import atomic_file
    path_png = pathlib.Path(path_png)
    path_png.parent.mkdir(parents=True, exist_ok=True)
    with atomic_file(path_png) as f:  # a reader never sees half a PNG
        fig.savefig(f, dpi=dpi, format="png")
    return path_png


def _fill(table, name, alpha: float = 1.0):
    """A material's fill, faded towards white by ``alpha`` (opaque: nothing shows through)."""
    c = np.array(FIGURE_COLORS.get(name, tuple(table[name].color[:3]) if name in table else (0.8, 0.8, 0.8)))
    return tuple(1.0 - alpha * (1.0 - c))


def draw_terrain(ax, scenario, alpha: float = 1.0) -> list:
    """The scenario's terrain classes: the floor around the arena (hatched grey), the arena's
    default material, each patch material, and buried objects (dashed crimson outline over a
    light fill, numbered as in metrics.json's ``objects``). Returns legend handles, one per class
    present; ``alpha`` fades the fills towards white (to put data on top; still opaque)."""
    table = scn.resolve_materials(scenario)
    W, H = scenario.arena.size
    pad = 0.25
    handles = []
    floor = Rectangle((-pad, -pad), W + 2 * pad, H + 2 * pad, facecolor=(0.88, 0.88, 0.88), edgecolor=(0.6, 0.6, 0.6),
                      hatch="///", lw=0.0, zorder=0)
    ax.add_patch(floor)
    handles.append(Patch(facecolor=(0.88, 0.88, 0.88), edgecolor=(0.6, 0.6, 0.6), hatch="///",
                         label="floor around the arena"))

    def kind(name):
        return "rigid" if name in table and table[name].rigid else "soft"

    base = scenario.default_material
    ax.add_patch(Rectangle((0, 0), W, H, facecolor=_fill(table, base, alpha), edgecolor="k", lw=1.0, zorder=1))
    handles.append(Patch(facecolor=_fill(table, base, alpha), edgecolor="k", label=f"{words(base)} ({kind(base)})"))
    seen = {base}
    for p in scenario.patches:
        ax.add_patch(Rectangle((p.center[0] - p.size[0] / 2, p.center[1] - p.size[1] / 2), p.size[0], p.size[1],
                               facecolor=_fill(table, p.material, alpha), edgecolor="none", zorder=1))
        if p.material not in seen:
            seen.add(p.material)
            handles.append(Patch(facecolor=_fill(table, p.material, alpha),
                                 label=f"{words(p.material)} ({kind(p.material)})"))
    buried_kinds = []
    for i, b in enumerate(scenario.buried):
        ax.add_patch(Rectangle((b.center[0] - b.size[0] / 2, b.center[1] - b.size[1] / 2), b.size[0], b.size[1],
                               facecolor=(*_fill(table, b.material), 0.35), edgecolor=BURIED_EDGE, lw=1.6, ls="--",
                               zorder=2))
        ax.annotate(f"{words(b.material)} {i}", (b.center[0], b.center[1] + b.size[1] / 2 + 0.04), ha="center",
                    va="bottom", fontsize=8, color=BURIED_EDGE, zorder=6, path_effects=halo(2.0))
        if b.material not in buried_kinds:
            buried_kinds.append(b.material)
            under = words(material_above(scenario, b))
            handles.append(Patch(facecolor=(*_fill(table, b.material), 0.35), edgecolor=BURIED_EDGE, ls="--", lw=1.4,
                                 label=f"buried {words(b.material)} (hidden{' under the ' + under if under else ''})"))
    ax.set_xlim(-pad, W + pad)
    ax.set_ylim(-pad, H + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x in map frame M [m]")
    ax.set_ylabel("y in map frame M [m]")
    return handles


def material_above(scenario, b) -> str:
    """The surface material over a buried object's centre."""
    return scn.material_at(scenario, b.center[0], b.center[1])


def legend_below(ax, handles, ncol: int = 2, fontsize: float = 8.5) -> None:
    """A legend under the axes, outside the data."""
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=ncol, fontsize=fontsize,
              frameon=False)


def map_png(path_png, smap, scenario, footfalls=None, walked=None, title: str = "") -> pathlib.Path:
    """map.png (:func:`map_figure`)."""
    return save(map_figure(smap, scenario, footfalls, walked, title), path_png)


def map_figure(smap, scenario, footfalls=None, walked=None, title: str = ""):
    """The map figure: the scenario's terrain (classes told apart, legend below) | predicted
    mean | std, with the footfalls and the walked path on every panel."""
    from tercap_drake.mapping.map_io import map_figure as panels

    def truth(fig, ax):
        handles = draw_terrain(ax, scenario, alpha=0.9)
        handles += [Line2D([], [], label="walked path (chassis), \u25b3 start", path_effects=halo(), color="black",
                           lw=1.3),
                    Line2D([], [], marker="o", ls="", mfc=(0.99, 0.91, 0.15), mec="black",
                           label="accepted footfall (fill: its \u03c1; white on the uncertainty panel)"),
                    Line2D([], [], marker="x", ls="", color="0.45", label="rejected footfall")]
        fig.legend(handles=handles, loc="outside lower center", ncol=4, fontsize=9, frameon=False)
    return panels(smap, footfalls=footfalls, walked=walked, title=title, draw_truth=truth,
                  arena=tuple(scenario.arena.size))


def walk_top_view(path_png, scenario, commanded: np.ndarray, walked: np.ndarray, title: str = "") -> pathlib.Path:
    """Top view of the walked base path against the commanded one."""
    fig = new_figure((6.6, 7.6))
    ax = fig.subplots()
    handles = draw_terrain(ax, scenario, alpha=0.8)
    h_cmd, = ax.plot(commanded[:, 0], commanded[:, 1], "--o", color="tab:blue", ms=4, lw=1.2, label="commanded path",
                     zorder=3)
    ax.plot(walked[:, 0], walked[:, 1], "-", color="tab:red", lw=1.6, label="walked (chassis)", zorder=4,
            path_effects=halo())
    h_walk = Line2D([], [], color="tab:red", lw=1.6, path_effects=halo(), label="walked (chassis)")
    h_start, = ax.plot(walked[0, 0], walked[0, 1], "s", color="tab:green", label="start", zorder=5)
    h_end, = ax.plot(walked[-1, 0], walked[-1, 1], "x", color="k", ms=8, mew=2, label="end", zorder=5)
    step = max(1, len(walked) // 25)  # headings, about 25 along the walk
    if walked.shape[1] > 2:
        ax.quiver(walked[::step, 0], walked[::step, 1], np.cos(walked[::step, 2]), np.sin(walked[::step, 2]),
                  scale=30, width=0.003, color="tab:red", alpha=0.7, zorder=4)
    legend_below(ax, [h_cmd, h_walk, h_start, h_end, *handles], ncol=3)
    ax.set_title(wrap(title or "Walked and commanded base path"))
    return save(fig, path_png)


def rho_colormap():
    """The footfall colours of ``meshcat_markers.rho_color`` as a colormap over rho in (0, 1]
    (pink: stiffer than the reference mattress, dark red: as soft), with rho = 0 (rigid) as its
    'under' colour (blue) and non-finite scores grey."""
    from tercap_drake.runs.meshcat_markers import rho_color
    cmap = ListedColormap([rho_color(v) for v in np.linspace(1e-3, 1.0, 256)], name="tercap_rho").with_extremes(
        under=rho_color(0.0), bad=rho_color(np.nan))
    return cmap, Normalize(vmin=1e-6, vmax=1.0)


def footfall_map(path_png, scenario, rows, walked: np.ndarray | None = None, title: str = "") -> pathlib.Path:
    """footfalls.png (:func:`footfall_figure`)."""
    return save(footfall_figure(scenario, rows, walked, title), path_png)


def footfall_figure(scenario, rows, walked: np.ndarray | None = None, title: str = ""):
    """Footfalls coloured by stiffness score over the ground truth (thesis Fig 25), with a colour
    bar for rho (blue: rigid) and the legend below the map."""
    fig = new_figure((7.4, 8.4))
    ax = fig.subplots()
    handles = draw_terrain(ax, scenario, alpha=0.75)
    if walked is not None and len(walked):
        draw_walked(ax, walked)
        handles = [Line2D([], [], color="black", lw=1.3, path_effects=halo(), label="walked path (chassis)"),
                   *handles]
    acc = [r for r in rows if r["accepted"]]
    rej = [r for r in rows if not r["accepted"]]
    cmap, norm = rho_colormap()
    sc = ax.scatter([r["x"] for r in acc], [r["y"] for r in acc], s=26, marker="s",
                    c=[float(r["rho"]) for r in acc], cmap=cmap, norm=norm, edgecolors="k", linewidths=0.4,
                    zorder=5)
    handles.append(Line2D([], [], marker="s", ls="", mfc=cmap(0.7), mec="k", label=f"accepted footfall ({len(acc)})"))
    if rej:
        ax.scatter([r["x"] for r in rej], [r["y"] for r in rej], s=18, marker="x", c="0.35", linewidths=0.9,
                   zorder=5)
        handles.append(Line2D([], [], marker="x", ls="", color="0.35", label=f"rejected footfall ({len(rej)})"))
    bar = fig.colorbar(sc, ax=ax, extend="min", extendfrac=0.06, fraction=0.046, pad=0.03, shrink=0.9)
    bar.set_label("footfall stiffness score \u03c1 (1: as soft as the mattress)")
    bar.ax.text(1.6, -0.03, "\u03c1 = 0\n(rigid)", transform=bar.ax.transAxes, ha="left", va="top", fontsize=8)
    legend_below(ax, handles, ncol=2)
    ax.set_title(wrap(title or "Footfall stiffness scores over the ground truth"))
    return fig
