"""Base paths for the gait controller: straight, turn in place, square, lawnmower, waypoint files.

Stage: planning (pure). A path is a list of base pose targets (x, y, yaw) in the map frame M
(``tercap_drake.messages.Path``). The lawnmower (boustrophedon) is the thesis' predetermined
coverage path (Figs 24, 27, 29) and the global base path P_g of the informative planner (7.3).
"""

import dataclasses
import math
import pathlib

import numpy as np

from tercap_drake.config import ConfigError, load_typed, read_text_file
from tercap_drake.messages import Path

BUILTIN = ("straight", "turn", "square", "lawnmower")


def straight(x0: float, y0: float, yaw: float, length: float = 2.0) -> np.ndarray:
    return np.array([[x0, y0, yaw], [x0 + length * math.cos(yaw), y0 + length * math.sin(yaw), yaw]])


def turn(x0: float, y0: float, yaw: float, angle: float = math.pi / 2) -> np.ndarray:
    return np.array([[x0, y0, yaw], [x0, y0, yaw + angle]])


def square(x0: float, y0: float, yaw: float, side: float = 1.0, turn_at_corners: bool = True) -> np.ndarray:
    """A closed square, counter-clockwise, starting along the current heading."""
    nodes = [[x0, y0, yaw]]
    x, y, h = x0, y0, yaw
    for _ in range(4):
        x, y = x + side * math.cos(h), y + side * math.sin(h)
        nodes.append([x, y, h])
        if turn_at_corners:
            h = h + math.pi / 2
            nodes.append([x, y, h])
    return np.array(nodes)


def lawnmower(x_min: float, x_max: float, y_min: float, y_max: float, spacing: float,
              start_corner=(0, 0), along: str = "x", keep_heading: bool = True,
              heading: float = 0.0) -> np.ndarray:
    """Boustrophedon lanes ``spacing`` apart covering the rectangle.

    With ``keep_heading`` the robot keeps ``heading`` and walks lanes forwards and backwards (a
    hexapod is omnidirectional), which avoids turning on the spot at every lane end.
    """
    if spacing <= 0:
        raise ValueError("lawnmower lane spacing must be positive")
    if along == "x":
        lanes = np.arange(y_min, y_max + 1e-9, spacing)
        ends = (x_min, x_max) if start_corner[0] == 0 else (x_max, x_min)
        if start_corner[1] == 1:
            lanes = lanes[::-1]
    else:
        lanes = np.arange(x_min, x_max + 1e-9, spacing)
        ends = (y_min, y_max) if start_corner[1] == 0 else (y_max, y_min)
        if start_corner[0] == 1:
            lanes = lanes[::-1]
    nodes = []
    for i, c in enumerate(lanes):
        a, b = ends if i % 2 == 0 else ends[::-1]
        for e in (a, b):
            xy = (e, c) if along == "x" else (c, e)
            if keep_heading:
                h = heading
            else:
                h = 0.0 if (along == "x" and b > a) else math.pi if along == "x" else (
                    math.pi / 2 if b > a else -math.pi / 2)
            nodes.append([xy[0], xy[1], h])
    return np.array(nodes)


def arena_lawnmower(scenario, spacing: float, margin: float = 0.6, **kw) -> np.ndarray:
    """Lawnmower over the whole arena from the start corner, ``margin`` in from its edges (the
    stance radius, 0.55 m, plus a little: every foot stays on the arena's terrain)."""
    W, H = scenario.arena.size
    sx, sy = scenario.start.xy
    corner = (0 if sx < W / 2 else 1, 0 if sy < H / 2 else 1)
    nodes = lawnmower(margin, W - margin, margin, H - margin, spacing, start_corner=corner,
                      heading=scenario.start.yaw, **kw)
    return np.vstack([[sx, sy, scenario.start.yaw], nodes])


@dataclasses.dataclass
class WaypointFile:
    """``waypoints: [[x, y], [x, y, yaw], ...]`` in M; yaw defaults to the direction of travel."""
    waypoints: list[list[float]] = dataclasses.field(default_factory=list)
    description: str = ""


def _csv_waypoints(path: pathlib.Path) -> list[list[float]]:
    """Rows ``x, y[, yaw]`` of a CSV file (a first line that is not numbers is a header)."""
    import csv
    rows = [r for r in csv.reader(read_text_file(path).splitlines()) if r and any(c.strip() for c in r)]
    out = []
    for i, r in enumerate(rows):
        try:
            out.append([float(c) for c in r])
        except ValueError:
            if i == 0:
                continue  # header
            raise ConfigError(f"{path}: line {i + 1}: expected numbers x, y[, yaw], got {', '.join(r)}") from None
    return out


def load_waypoints(path: str | pathlib.Path, start=None) -> np.ndarray:
    """Waypoints (x, y[, yaw]) in M from a YAML file (``WaypointFile``) or a CSV file (``.csv``:
    rows x, y[, yaw], an optional header line); the start pose, if given, goes first."""
    path = pathlib.Path(path)
    if path.suffix.lower() == ".csv":
        where, points = "row", _csv_waypoints(path)
    else:
        where, points = "waypoints", load_typed(WaypointFile, path=path).waypoints
    if not points:
        raise ConfigError(f"{path}: no waypoints (the list is empty)")
    nodes = []
    for i, w in enumerate(points):
        if len(w) not in (2, 3):
            raise ConfigError(f"{path}: {where}[{i}]: expected [x, y] or [x, y, yaw], got {w}")
        if not all(math.isfinite(v) for v in w):
            raise ConfigError(f"{path}: {where}[{i}]: not a finite number: {w}")
        nodes.append(list(w))
    prev = list(start) if start is not None else None
    out = []
    for w in nodes:
        if len(w) == 2:
            if prev is not None and math.hypot(w[0] - prev[0], w[1] - prev[1]) > 1e-9:
                yaw = math.atan2(w[1] - prev[1], w[0] - prev[0])
            else:
                yaw = prev[2] if prev is not None else 0.0
            w = [w[0], w[1], yaw]
        out.append(w)
        prev = w
    if start is not None:
        out.insert(0, list(start))
    return np.array(out, float)


def validate_in_arena(nodes: np.ndarray, scenario, label: str = "path") -> None:
    """Refuse a path whose nodes leave the arena (one clear error naming the node)."""
    W, H = scenario.arena.size
    for i, (x, y, _) in enumerate(np.asarray(nodes)):
        if not (0.0 <= x <= W and 0.0 <= y <= H):
            raise ConfigError(f"{label}: node {i} at ({x:.3f}, {y:.3f}) m is outside the "
                              f"{W} x {H} m arena of scenario '{scenario.name}'")


def make_path(name: str, scenario, *, length: float = 2.0, angle: float = math.pi / 2,
              side: float = 1.0, spacing: float = 0.5, path_id: int = 1,
              keep_heading: bool = True) -> Path:
    """A built-in path from the scenario's start pose, or a waypoint YAML file."""
    x0, y0 = scenario.start.xy
    yaw = scenario.start.yaw
    if name == "straight":
        nodes = straight(x0, y0, yaw, length)
    elif name == "turn":
        nodes = turn(x0, y0, yaw, angle)
    elif name == "square":
        nodes = square(x0, y0, yaw, side)
    elif name == "lawnmower":
        nodes = arena_lawnmower(scenario, spacing, keep_heading=keep_heading)
    else:
        p = pathlib.Path(name)
        if not p.is_file():
            raise ConfigError(f"path '{name}': not one of {', '.join(BUILTIN)} and no such file")
        nodes = load_waypoints(p, start=(x0, y0, yaw))
    validate_in_arena(nodes, scenario, label=f"path '{name}'")
    return Path.from_array(nodes, id=path_id, final=True)
