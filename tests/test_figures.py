"""The figures a run writes (issue 23): terrain classes told apart, a colour bar for every
continuous colour, legends outside the data, the walked path on every panel, titles in words."""

import numpy as np
import pytest

from tercap_drake.mapping.gp_map import GpMapConfig, Observation, StiffnessGpMap
from tercap_drake.robot import scenario as scn
from tercap_drake.runs import plots


@pytest.fixture(scope="module")
def majority():
    return scn.load_scenario("majority_mattress")


def _rows(n=40, seed=0):
    rng = np.random.default_rng(seed)
    xy = rng.uniform(0.3, 4.3, (n, 2))
    rho = np.where(np.arange(n) % 4 == 0, 0.0, rng.uniform(0.2, 1.0, n))
    return [{"x": x, "y": y, "rho": r, "accepted": int(i % 7 != 0)} for i, ((x, y), r) in enumerate(zip(xy, rho))]


def _labels(handles):
    return [h.get_label() for h in handles]


def test_terrain_legend_tells_floor_mattress_planks_and_buried_plates_apart(majority):
    fig = plots.new_figure((4, 4))
    handles = plots.draw_terrain(fig.subplots(), majority)
    labels = _labels(handles)
    assert labels == ["floor around the arena", "mattress (soft)", "plank (rigid)",
                      "buried plate (hidden under the mattress)"]
    fills = [tuple(np.round(h.get_facecolor()[:3], 3)) for h in handles]
    assert len(set(fills)) == len(fills)  # four classes, four different fills


def _inside(inner, outer):
    return inner.x0 >= outer.x0 and inner.x1 <= outer.x1 and inner.y0 >= outer.y0 and inner.y1 <= outer.y1


def _overlaps(a, b):
    return a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1


def test_footfall_figure_has_a_rho_colour_bar_and_its_legend_off_the_map(majority):
    rows = _rows()
    walked = np.column_stack([np.linspace(0.6, 3.0, 50), np.full(50, 0.6)])
    fig = plots.footfall_figure(majority, rows, walked, title="Footfall stiffness scores on majority mattress")
    fig.canvas.draw()
    main, bar = fig.axes  # the map and its colour bar
    assert "\u03c1" in bar.get_ylabel()
    sc = [c for c in main.collections if c.get_array() is not None and len(c.get_array())]
    assert len(sc) == 1 and sc[0].colorbar is not None  # the coloured footfalls are the bar's mappable
    rigid = sc[0].cmap(sc[0].norm(0.0))
    assert np.allclose(rigid[:3], (0.12, 0.35, 0.95))  # rho = 0 is the rigid blue ("under")
    legend = main.get_legend()
    renderer = fig.canvas.get_renderer()
    assert not _overlaps(legend.get_window_extent(renderer), main.get_window_extent(renderer))
    assert {"plank (rigid)", "walked path (chassis)"} <= {t.get_text() for t in legend.get_texts()}
    assert "_" not in main.get_title()


def test_map_figure_draws_the_path_on_every_panel_and_a_colour_bar_per_image(majority):
    gp = StiffnessGpMap(GpMapConfig(), scn.map_grid(majority))
    for i, r in enumerate(_rows()):
        if r["accepted"]:
            gp.push(Observation(0.01 * i, i % 6, r["x"], r["y"], r["rho"]))
    gp.process()
    smap = gp.snapshot(time=1.0)
    ff = {k: np.array([r[k] for r in _rows()], float) for k in ("x", "y", "rho", "accepted")}
    walked = np.column_stack([np.linspace(0.6, 3.0, 50), np.linspace(0.6, 2.0, 50)])
    fig = plots.map_figure(smap, majority, footfalls=ff, walked=walked, title="Stiffness map after a walk")
    fig.canvas.draw()
    panels = [ax for ax in fig.axes if ax.get_title()]
    bars = [ax for ax in fig.axes if not ax.get_title()]
    assert [ax.get_title() for ax in panels] == ["Ground truth", "Map: predicted stiffness score",
                                                 "Map: uncertainty (standard deviation)"]
    assert len(bars) == 2 and not panels[0].images  # the truth panel is terrain classes, not an image
    for ax in panels:  # the walked path, dark with a white halo, on every panel
        paths = [ln for ln in ax.lines if len(ln.get_xdata()) == len(walked)]
        assert paths and paths[0].get_path_effects(), ax.get_title()
    legend = fig.legends[0]
    renderer = fig.canvas.get_renderer()
    assert {"plank (rigid)", "buried plate (hidden under the mattress)", "floor around the arena"} <= {
        t.get_text() for t in legend.get_texts()}
    assert not any(_overlaps(legend.get_window_extent(renderer), ax.get_window_extent(renderer)) for ax in panels)


def test_titles_are_words():
    assert plots.words("majority_mattress") == "majority mattress"
    assert plots.planner_words("cmaes") == "the CMA-ES planner"
    from tercap_drake.runs.exploration import score_words
    objs = [{"found": True}, {"found": False}]
    assert score_words({"objects": objs, "iou_stiff": 0.5}) == "1 of 2 buried objects found, stiff-area overlap (IoU) 0.50"
    assert score_words({"objects": [], "iou_stiff": 0.0}).startswith("no buried objects")
