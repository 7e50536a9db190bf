"""Base paths and their validation."""

import math

import numpy as np
import pytest

from tercap_drake.locomotion import paths
from tercap_drake.robot import scenario as scn
from tercap_drake.config import ConfigError


@pytest.fixture
def arena():
    return scn.load_scenario("mattress")


def test_builtin_paths_start_at_the_scenario_start(arena):
    for name in paths.BUILTIN:
        p = paths.make_path(name, arena)
        a = p.as_array()
        np.testing.assert_allclose(a[0, :2], arena.start.xy)
    assert paths.make_path("straight", arena).length() == pytest.approx(2.0)
    sq = paths.make_path("square", arena).as_array()
    np.testing.assert_allclose(sq[-1, :2], sq[0, :2], atol=1e-12)
    t = paths.make_path("turn", arena).as_array()
    assert t[-1, 2] - t[0, 2] == pytest.approx(math.pi / 2)


def test_lawnmower_covers_lanes_with_the_given_spacing():
    nodes = paths.lawnmower(0.4, 4.2, 0.4, 4.2, 0.5)
    ys = np.unique(np.round(nodes[:, 1], 9))
    np.testing.assert_allclose(np.diff(ys), 0.5)
    assert nodes[:, 0].min() == 0.4 and nodes[:, 0].max() == 4.2


def test_path_leaving_the_arena_is_refused(arena):
    with pytest.raises(ConfigError, match="node 1 at .* outside the 4.6 x 4.6 m arena"):
        paths.make_path("straight", arena, length=5.0)


def test_waypoint_file(tmp_path, arena):
    f = tmp_path / "wp.yaml"
    f.write_text("waypoints:\n  - [1.5, 2.3]\n  - [1.5, 3.0, 1.57]\n")
    p = paths.make_path(str(f), arena).as_array()
    assert p.shape == (3, 3)
    assert p[1, 2] == pytest.approx(0.0)          # direction of travel from the start
    assert p[2, 2] == pytest.approx(1.57)
    f.write_text("waypoints: []\n")
    with pytest.raises(ConfigError, match="empty"):
        paths.make_path(str(f), arena)
    f.write_text("waypoint: [[1, 1]]\n")
    with pytest.raises(ConfigError, match="unknown key"):
        paths.make_path(str(f), arena)


def test_waypoint_csv_file_and_bad_values(tmp_path, arena):
    """A CSV of x, y[, yaw] rows (header optional) gives the same path as the YAML file; a
    NaN, a wrong column count or a stray word is refused naming the row."""
    y = tmp_path / "wp.yaml"
    y.write_text("waypoints:\n  - [1.5, 2.3]\n  - [1.5, 3.0, 1.57]\n")
    c = tmp_path / "wp.csv"
    c.write_text("x,y,yaw\n1.5,2.3\n1.5,3.0,1.57\n\n")
    np.testing.assert_array_equal(paths.make_path(str(c), arena).as_array(), paths.make_path(str(y), arena).as_array())
    c.write_text("1.5,2.3\n")  # no header
    assert paths.make_path(str(c), arena).as_array().shape == (2, 3)
    for text, match in [("x,y\n1.0,nan\n", r"row\[0\]: not a finite number"),
                        ("x,y\n1.0,1.0,0.0,4.0\n", r"row\[0\]: expected \[x, y\] or \[x, y, yaw\]"),
                        ("x,y\n1.0,1.0\none,2\n", "line 3: expected numbers"),
                        ("x,y\n", "no waypoints")]:
        c.write_text(text)
        with pytest.raises(ConfigError, match=match):
            paths.make_path(str(c), arena)
    y.write_text("waypoints:\n  - [1.5, .nan]\n")
    with pytest.raises(ConfigError, match=r"waypoints\[0\]: not a finite number"):
        paths.make_path(str(y), arena)
