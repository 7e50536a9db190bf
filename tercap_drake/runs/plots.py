"""Figures written by the commands (matplotlib, Agg backend; PNG files).

Stage: visualisation (reads results, writes files; nothing else).
"""

import pathlib

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

from tercap_drake.robot import scenario as scn  # noqa: E402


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
    return save(fig, path_png)


def save(fig, path_png) -> pathlib.Path:
    """Write a figure as PNG (creating the folder) and close it."""
    from tercap_drake.runs.records import atomic_file
    path_png = pathlib.Path(path_png)
    fig.tight_layout()
    try:
        with atomic_file(path_png) as f:
            fig.savefig(f, dpi=110, format="png")
    finally:
        plt.close(fig)
    return path_png


def footfall_map(path_png, scenario, rows, walked: np.ndarray | None = None, title: str = "") -> pathlib.Path:
    """Footfalls coloured by stiffness score over the ground truth (thesis Fig 25)."""
    from tercap_drake.runs.meshcat_markers import rho_color

    fig, ax = plt.subplots(figsize=(6.8, 6.4))
    draw_terrain(ax, scenario, alpha=0.35)
    if walked is not None and len(walked):
        ax.plot(walked[:, 0], walked[:, 1], "-", color="0.3", lw=0.8, alpha=0.6, label="chassis path")
    acc = [r for r in rows if r["accepted"]]
    rej = [r for r in rows if not r["accepted"]]
    if acc:
        ax.scatter([r["x"] for r in acc], [r["y"] for r in acc], s=22, marker="s",
                   c=[rho_color(r["rho"]) for r in acc], edgecolors="k", linewidths=0.3,
                   label=f"accepted footfalls ({len(acc)})")
    if rej:
        ax.scatter([r["x"] for r in rej], [r["y"] for r in rej], s=14, marker="x", c="0.5",
                   linewidths=0.8, label=f"rejected ({len(rej)})")
    # Colour key for rho.
    for rho, lab in ((0.0, "rho = 0 (rigid)"), (0.5, "rho = 0.5"), (1.0, "rho = 1 (mattress)")):
        ax.scatter([], [], s=22, marker="s", c=[rho_color(rho)], edgecolors="k", linewidths=0.3, label=lab)
    ax.legend(loc="upper right", fontsize=7, framealpha=0.85)
    ax.set_title(title or "Footfall stiffness scores over the ground truth")
    return save(fig, path_png)
