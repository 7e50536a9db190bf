"""Figures written by the commands (matplotlib, Agg backend; PNG files).

Stage: visualisation (reads results, writes files; nothing else).
"""

import pathlib

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402
import numpy as np  # noqa: E402

from tercap_drake import scenario as scn  # noqa: E402


def draw_terrain(ax, scenario, alpha: float = 0.5) -> None:
    """Arena outline, patches coloured by material, buried objects dashed."""
    table = scn.resolve_materials(scenario)
    W, H = scenario.arena.size
    ax.add_patch(Rectangle((0, 0), W, H, facecolor=table[scenario.default_material].color[:3],
                           alpha=alpha * 0.6, edgecolor="k", lw=1.0))
    for p in scenario.patches:
        ax.add_patch(Rectangle((p.center[0] - p.size[0] / 2, p.center[1] - p.size[1] / 2), p.size[0], p.size[1],
                               facecolor=table[p.material].color[:3], alpha=alpha, edgecolor="none"))
    for i, b in enumerate(scenario.buried):
        ax.add_patch(Rectangle((b.center[0] - b.size[0] / 2, b.center[1] - b.size[1] / 2), b.size[0], b.size[1],
                               facecolor="none", edgecolor="crimson", lw=1.5, ls="--"))
        ax.annotate(f"buried {i}", (b.center[0], b.center[1] + b.size[1] / 2 + 0.05), ha="center",
                    fontsize=7, color="crimson")
    ax.set_xlim(-0.2, W + 0.2)
    ax.set_ylim(-0.2, H + 0.2)
    ax.set_aspect("equal")
    ax.set_xlabel("x in map frame M [m]")
    ax.set_ylabel("y in map frame M [m]")


def walk_top_view(path_png, scenario, commanded: np.ndarray, walked: np.ndarray, title: str = "") -> pathlib.Path:
    """Top view of the walked base path against the commanded one."""
    fig, ax = plt.subplots(figsize=(6.4, 6.4))
    draw_terrain(ax, scenario)
    ax.plot(commanded[:, 0], commanded[:, 1], "--o", color="tab:blue", ms=4, lw=1.2, label="commanded path")
    ax.plot(walked[:, 0], walked[:, 1], "-", color="tab:red", lw=1.5, label="walked (chassis)")
    ax.plot(walked[0, 0], walked[0, 1], "s", color="tab:green", label="start")
    ax.plot(walked[-1, 0], walked[-1, 1], "x", color="k", ms=8, label="end")
    # Headings every ~1 s.
    step = max(1, len(walked) // 25)
    if walked.shape[1] > 2:
        ax.quiver(walked[::step, 0], walked[::step, 1], np.cos(walked[::step, 2]), np.sin(walked[::step, 2]),
                  scale=30, width=0.003, color="tab:red", alpha=0.6)
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title(title or "Walked vs commanded base path")
    path_png = pathlib.Path(path_png)
    path_png.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path_png, dpi=110)
    plt.close(fig)
    return path_png
