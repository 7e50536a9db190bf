"""The run's extras in a Meshcat scene: footfall markers coloured by stiffness score like the
thesis' Fig 25, the planned paths, the default camera and the replay page's legend.

Stage: visualisation (writes to a Meshcat scene only). Markers and paths added during a recorded
run are also keyed into the recording, so the HTML replay shows each from the moment it was
measured or planned.
"""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import Box, Rgba
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem

from tercap_drake.messages import FootholdMeasurement


def rho_color(rho: float, accepted: bool = True) -> tuple[float, float, float]:
    """Thesis Fig 25 colours: rho = 0 (rigid) blue; soft footfalls from pink (stiffer than the
    mattress) to dark red (as soft as the mattress); rejected footfalls grey."""
    if not accepted or not np.isfinite(rho):
        return (0.55, 0.55, 0.55)
    if rho <= 0.0:
        return (0.12, 0.35, 0.95)
    r = float(np.clip(rho, 0.0, 1.0))
    pink, dark = np.array([1.0, 0.72, 0.80]), np.array([0.60, 0.0, 0.05])
    return tuple(pink + r * (dark - pink))


class FootfallMarkers:
    def __init__(self, meshcat, visualizer=None, prefix: str = "/footfalls", size: float = 0.04):
        self.meshcat, self.visualizer, self.prefix, self.size = meshcat, visualizer, prefix, size

    def add(self, m: FootholdMeasurement, t: float) -> None:
        path = f"{self.prefix}/leg{m.leg}/{m.id}"
        r, g, b = rho_color(m.rho, m.accepted)
        h = 0.012 if m.accepted else 0.004
        self.meshcat.SetObject(path, Box(self.size, self.size, h), Rgba(r, g, b, 0.9))
        self.meshcat.SetTransform(path, RigidTransform([m.x, m.y, 0.02]))
        vis = self.visualizer
        if vis is not None:
            try:
                vis.get_mutable_recording()
            except RuntimeError:  # not recording
                return
            _key_visible_from(self.meshcat, path, t)


def _key_visible_from(meshcat, path: str, t: float) -> None:
    """In the recording: ``path`` hidden from the start, shown from time ``t`` on."""
    anim = meshcat.get_mutable_recording()
    anim.SetProperty(0, path, "visible", False)
    anim.SetProperty(anim.frame(t), path, "visible", True)


# Planned paths: one colour per path, in turn (matplotlib's tab10 without its greys and reds).
PATH_COLORS = ((0.12, 0.47, 0.71), (1.0, 0.50, 0.05), (0.17, 0.63, 0.17), (0.58, 0.40, 0.74),
               (0.09, 0.75, 0.81), (0.74, 0.74, 0.13), (0.89, 0.47, 0.76), (0.55, 0.34, 0.29))


class PathMarkers:
    """Each path the gait receives as a line above the terrain (``prefix/path<id>``), drawn when
    it arrives; during a recording it is keyed visible from that moment."""

    def __init__(self, meshcat, prefix: str = "/planned_paths", z: float = 0.05):
        self.meshcat, self.prefix, self.z = meshcat, prefix, z
        self.recording = False
        self.ids: list[int] = []

    def add(self, path, t: float) -> bool:
        """Draw ``path`` (a Path message) if it is new; returns whether it was."""
        if path is None or not getattr(path, "nodes", None) or (self.ids and path.id == self.ids[-1]):
            return False
        a = path.as_array()
        r, g, b = PATH_COLORS[len(self.ids) % len(PATH_COLORS)]
        node = f"{self.prefix}/path{path.id}"
        self.meshcat.SetLine(node, np.vstack([a[:, 0], a[:, 1], np.full(len(a), self.z)]), 4.0, Rgba(r, g, b, 1.0))
        for k, (x, y, _) in enumerate(a):  # the nodes, so the path reads in a still image too
            self.meshcat.SetObject(f"{node}/n{k}", Box(0.03, 0.03, 0.03), Rgba(r, g, b, 1.0))
            self.meshcat.SetTransform(f"{node}/n{k}", RigidTransform([x, y, self.z]))
        if self.recording:
            _key_visible_from(self.meshcat, node, t)
        self.ids.append(path.id)
        return True


def map_panels_x(scenario, std_panel: bool = True) -> tuple[float, float]:
    """The x range (m) the map covers in Meshcat: its mean layer over the arena's map grid (the
    arena and its margin) and, with ``std_panel``, the standard-deviation panel beside it, shifted
    as ``mapping.mapper.draw_stiffness_map`` does by default (``std_panel_offset``)."""
    from tercap_drake.mapping.mapper import std_panel_offset
    from tercap_drake.robot.scenario import map_grid
    x = np.asarray(map_grid(scenario).x)
    res = x[1] - x[0]
    offset = std_panel_offset(x) if std_panel else 0.0
    return float(x[0] - res / 2), float(x[-1] + res / 2 + offset)


def frame_arena(meshcat, scenario, std_panel: bool = True) -> None:
    """The default camera: above the near (low y) side of the arena, or of the arena and the map's
    standard-deviation panel beside it (``std_panel``), looking down at about 50 deg onto their
    centre, far enough to see all of it in a landscape window (checked in a 1000 x 700 one)."""
    _, H = scenario.arena.size
    x0, x1 = map_panels_x(scenario, std_panel)
    width, xc = x1 - x0, 0.5 * (x0 + x1)
    size = max(0.52 * width, H)  # (Meshcat's camera: 75 deg vertical field of view)
    meshcat.SetCameraPose([xc, H / 2 - 0.8 * size, 0.95 * size], [xc, H / 2, 0.0])


#: Rigid surface patches (planks) are outlined in this colour above the map layer.
PATCH_OUTLINE = (0.40, 0.24, 0.08)


def outline_rigid_patches(meshcat, scenario, prefix: str = "/rigid_patches", width: float = 0.03,
                          z: float = 0.008) -> int:
    """A dark brown frame (four flat bars ``width`` wide, at height ``z``: above the map's mean
    layer, below the footfall markers) around each rigid surface patch of ``scenario`` (its
    planks), so they stay visible under the map whatever its colour there. Returns how many."""
    table = scenario.material_table()
    n = 0
    for i, patch in enumerate(scenario.patches):
        mat = table.get(patch.material)
        if mat is None or not mat.rigid:
            continue
        (cx, cy), (sx, sy) = patch.center, patch.size
        bars = {"s": (cx, cy - sy / 2, sx + width, width), "n": (cx, cy + sy / 2, sx + width, width),
                "w": (cx - sx / 2, cy, width, sy + width), "e": (cx + sx / 2, cy, width, sy + width)}
        for side, (x, y, bx, by) in bars.items():
            node = f"{prefix}/{patch.material}{i}/{side}"
            meshcat.SetObject(node, Box(bx, by, 0.004), Rgba(*PATCH_OUTLINE, 1.0))
            meshcat.SetTransform(node, RigidTransform([x, y, z]))
        n += 1
    return n


#: Opacity of the map's mean layer in Meshcat: it lies over the arena, whose planks and other
#: rigid patches must show through it.
MAP_MEAN_OPACITY = 0.55


def _gradient(colors) -> str:
    stops = ", ".join(f"rgb({int(255 * r)},{int(255 * g)},{int(255 * b)}) {100 * k / (len(colors) - 1):.0f}%"
                      for k, (r, g, b) in enumerate(colors))
    return f"linear-gradient(to right, {stops})"


def replay_legend_html(std_max: float = 1.0, contact_scale: float | None = None) -> str:
    """A small fixed legend for the replay page (HTML, top left, over the sky of the default
    view): footfall colours, the map's
    colour scales and what the lines and arrows are."""
    import matplotlib
    viridis = [matplotlib.colormaps["viridis"](v)[:3] for v in np.linspace(0, 1, 9)]
    magma = [matplotlib.colormaps["magma"](v)[:3] for v in np.linspace(0, 1, 9)]
    rho = [rho_color(v) for v in np.linspace(0.001, 1, 9)]

    def swatch(rgb):
        r, g, b = (int(255 * c) for c in rgb)
        return f'<span style="display:inline-block;width:11px;height:11px;background:rgb({r},{g},{b});' \
               f'border:1px solid #333;vertical-align:middle;margin-right:4px"></span>'

    bar = ('<div style="display:flex;align-items:center;gap:4px;margin:2px 0">'
           '<span>{lo}</span><span style="display:inline-block;width:110px;height:10px;background:{g};'
           'border:1px solid #333"></span><span>{hi}</span></div>')
    rows = [
        "<b>Footfalls</b> (squares, from when measured)",
        f"{swatch(rho_color(0.0))}rigid (\u03c1 = 0)",
        bar.format(lo="stiffer", g=_gradient(rho), hi="as soft as the mattress (\u03c1 = 1)"),
        f"{swatch(rho_color(np.nan))}rejected",
        "<b>Map</b> (mean \u03c1 over the arena, see-through; std beside it)",
        bar.format(lo="mean 0 rigid", g=_gradient(viridis), hi="1 soft"),
        bar.format(lo="std 0", g=_gradient(magma), hi=f"{std_max:g} (unknown)"),
        f"{swatch(PATCH_OUTLINE)}<b>Brown frames</b>: planks (rigid surface patches)",
        "<b>Lines</b>: planned paths, one colour each, from when they arrive",
    ]
    if contact_scale:
        rows.append(f"<b>Red arrows</b>: contact forces on the feet (10 cm = {contact_scale / 10:g} N)")
    body = "".join(f'<div style="margin:1px 0">{r}</div>' if not r.startswith("<div") else r for r in rows)
    return ('<div id="tercap-legend" style="position:fixed;left:10px;top:10px;z-index:10;'
            'background:rgba(255,255,255,0.88);padding:8px 10px;border-radius:6px;font:12px sans-serif;'
            f'color:#111;line-height:1.5;max-width:360px">{body}</div>')


def foot_force_arrows(contact_results, leg_of_geometry: dict, num_legs: int = 6):
    """Per leg, the terrain's force on the foot and shank (W, N) and where it acts (the force-
    weighted mean of the contact points): (F (legs, 3), p (legs, 3)). Pairs within one leg (its
    foot against its own shank) are left out, as are pairs without the robot."""
    from tercap_drake.perception.contact import contact_forces, sum_by_leg
    on, other, f, at = contact_forces(contact_results, points=True)
    leg = np.fromiter((leg_of_geometry.get(g, -1) for g in on), int, len(on))
    leg_other = np.fromiter((leg_of_geometry.get(g, -1) for g in other), int, len(other))
    leg[leg == leg_other] = -1
    m = np.linalg.norm(f, axis=1)
    # one sum: the forces, the weighted points and the weights
    S = sum_by_leg(leg, np.hstack([f, m[:, None] * at, m[:, None]]), num_legs)
    F, p, w = S[:, :3], S[:, 3:6], S[:, 6]
    p[w > 0] /= w[w > 0, None]
    return F, p


class FootForceArrows(LeafSystem):
    """The ground-reaction force on each foot as an arrow in Meshcat (``prefix/leg<i>``: a red
    shaft from the contact point along the force, ``n_per_m`` newtons per metre, and a tip), hidden
    when below ``threshold``. Input ``contact_results``; drawn at ``period`` and keyed into the
    Meshcat recording when one runs, an arrow only when its force changed by more than
    ``resend_n`` or its point by more than ``resend_m`` since it was last drawn (page size).

    Why not Drake's ContactVisualizer: it draws every contact of the plant, and the Daisy's
    feet touch their own shanks (point contact within one body, kN that cancel), drawn as metres-
    long arrows; its HTML cost also doubles that of a replay. This draws the six feet only."""

    def __init__(self, meshcat, leg_of_geometry: dict, period: float = 1.0 / 32.0, n_per_m: float = 400.0,
                 threshold: float = 2.0, prefix: str = "/contact_forces", radius: float = 0.012,
                 num_legs: int = 6, resend_n: float = 1.5, resend_m: float = 0.004):
        super().__init__()
        from pydrake.geometry import Cylinder, Sphere
        self.resend_n, self.resend_m = resend_n, resend_m
        from pydrake.multibody.plant import ContactResults
        self.meshcat, self.legs, self.n_per_m, self.threshold = meshcat, dict(leg_of_geometry), n_per_m, threshold
        self.prefix, self.num_legs = prefix, num_legs
        self.DeclareAbstractInputPort("contact_results", AbstractValue.Make(ContactResults()))
        self.DeclarePeriodicPublishEvent(period, 0.0, self._publish)
        red = Rgba(0.85, 0.05, 0.05, 1.0)
        for leg in range(num_legs):
            node = f"{prefix}/leg{leg}"
            meshcat.SetObject(f"{node}/shaft/cylinder", Cylinder(radius, 1.0), red)
            meshcat.SetTransform(f"{node}/shaft/cylinder", RigidTransform([0.0, 0.0, 0.5]))
            meshcat.SetObject(f"{node}/tip/sphere", Sphere(2.0 * radius), red)
            meshcat.SetProperty(node, "visible", False)
        self._shown = [False] * num_legs
        self._drawn = [None] * num_legs  # (F, p) last sent per leg

    def _publish(self, context):
        from pydrake.math import RotationMatrix
        t = context.get_time()
        F, p = foot_force_arrows(self.get_input_port(0).Eval(context), self.legs, self.num_legs)
        for leg in range(self.num_legs):
            node, m = f"{self.prefix}/leg{leg}", float(np.linalg.norm(F[leg]))
            show = m >= self.threshold
            last = self._drawn[leg]
            moved = (last is None or np.linalg.norm(F[leg] - last[0]) > self.resend_n
                     or np.linalg.norm(p[leg] - last[1]) > self.resend_m)
            if show and moved:  # (a stance foot's force changes slowly: no frame for every publish)
                self._drawn[leg] = (F[leg].copy(), p[leg].copy())
                length = m / self.n_per_m
                R = RotationMatrix.MakeFromOneVector(F[leg] / m, 2)  # z along the force
                self.meshcat.SetTransform(node, RigidTransform(R, p[leg]), t)
                self.meshcat.SetProperty(f"{node}/shaft", "scale", [1.0, 1.0, length], t)
                self.meshcat.SetTransform(f"{node}/tip", RigidTransform([0.0, 0.0, length]), t)
            if show != self._shown[leg]:
                self.meshcat.SetProperty(node, "visible", show, t)
                self._shown[leg] = show
