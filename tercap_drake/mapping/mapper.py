"""GP stiffness mapper and map visualiser: the mapping stage's LeafSystems.

Stage: mapping (thesis 6.2-6.3: GP updated online at 250 Hz from time-ordered observation
heaps). Thin systems around the pure core in ``tercap_drake.mapping.gp_map``:

* :class:`GpStiffnessMapper`: input ``foothold_measurements`` (outbox of FootholdMeasurement),
  output ``stiffness_map`` (StiffnessMap). A periodic unrestricted update at ``rate_hz`` takes
  the measurements with ids above the last handled one, queues the accepted ones with a finite
  rho in the heap, applies what is due (everything queued, oldest first; with a ``latency``
  only time <= now - latency) and publishes a new snapshot, only when something was applied.
* :class:`StiffnessMapVisualizer`: draws the map into a ``pydrake.geometry.Meshcat`` at 2 Hz,
  only when the map's version changed (:func:`draw_stiffness_map` does the drawing); while the
  Meshcat records a replay it also keys the map into the recording (:meth:`record`), so the
  replay shows the map as it grew.

GP and context. The GP (n x cells factors, up to ~150 MB) is not copied with the context: the
abstract state holds a small frozen record whose GP holder returns itself from ``__deepcopy__``
(Drake deep-copies abstract state on every clone and update). Consequences, by design:

* a fresh context (``CreateDefaultContext``) or ``SetDefaultContext`` starts an empty map; the
  GP is created at the first measurement, per context;
* contexts cloned from a context that has a GP *share* it: run one simulation per context
  (clone before the first measurement if you need independent copies);
* the holder records the last id it applied, so evaluating the update twice for the same tick
  (``CalcUnrestrictedUpdate`` without applying it) does not add a measurement twice.
"""

import dataclasses

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import Meshcat
from pydrake.systems.framework import LeafSystem

from tercap_drake.mapping.gp_map import GpMapConfig, StiffnessGpMap
from tercap_drake.messages import (
    Message,
    Shared,
    StiffnessMap,
    frozen_array,
    newer_than,
)


def prior_std(config: GpMapConfig) -> float:
    """The map's std before any measurement (the kernel's unit variance, plus the noise when
    the map reports an observation's std)."""
    return float(np.sqrt(1.0 + (config.noise if config.std_includes_noise else 0.0)))


def prior_map(config: GpMapConfig, grid) -> StiffnessMap:
    """The map before any measurement: prior mean and prior std everywhere."""
    shape = (len(grid.y), len(grid.x))
    legs = config.num_legs if config.per_leg else 0
    std = prior_std(config)
    return StiffnessMap(x=frozen_array(grid.x), y=frozen_array(grid.y),
                        mean=frozen_array(np.full(shape, config.prior_mean)),
                        std=frozen_array(np.full(shape, std)),
                        leg_mean=frozen_array(np.full((legs,) + shape, config.prior_mean)),
                        leg_std=frozen_array(np.full((legs,) + shape, std)), n_obs=0)


class _GpHolder(Shared):
    """The mutable GP map of one simulation; every copy Drake makes is this same object."""

    def __init__(self, gp_map: StiffnessGpMap):
        self.map = gp_map
        self.last_id = 0


@dataclasses.dataclass(frozen=True)
class _MapperMemory(Message):
    last_id: int
    snapshot: StiffnessMap
    holder: _GpHolder | None = None


class GpStiffnessMapper(LeafSystem):
    """Foothold measurements in, GP stiffness map out (module docstring for state semantics)."""

    def __init__(self, config: GpMapConfig, grid):
        super().__init__()
        self.config = config
        self.grid = grid
        self._u = self.DeclareAbstractInputPort("foothold_measurements", AbstractValue.Make(()))
        self._memory = self.DeclareAbstractState(
            AbstractValue.Make(_MapperMemory(0, prior_map(config, grid))))
        self.DeclarePeriodicUnrestrictedUpdateEvent(1.0 / config.rate_hz, 0.0, self._update)
        self.DeclareForcedUnrestrictedUpdateEvent(self._update)  # ExecuteForcedEvents: offline use
        # The first map is built (and its first snapshot drawn) now, not at the first footfall:
        # inside a 250 Hz loop that first update took ~70 ms, most of a command lifetime.
        self._prebuilt = StiffnessGpMap(config, grid)
        self._prebuilt.snapshot()
        self.DeclareAbstractOutputPort(
            "stiffness_map", lambda: AbstractValue.Make(prior_map(config, grid)),
            self.CalcStiffnessMap, prerequisites_of_calc={self.abstract_state_ticket(self._memory)})

    def gp_map(self, context) -> StiffnessGpMap | None:
        """The core map of this context (None before the first measurement)."""
        h = context.get_abstract_state(self._memory).get_value().holder
        return h.map if h is not None else None

    def _update(self, context, state):
        mem = context.get_abstract_state(self._memory).get_value()
        holder = mem.holder
        outbox = self._u.Eval(context) if self._u.HasValue(context) else ()
        new = newer_than(outbox, holder.last_id if holder is not None else mem.last_id)
        if holder is None:
            if not new:
                return
            gp, self._prebuilt = self._prebuilt, None  # (a second context builds its own)
            holder = _GpHolder(gp if gp is not None else StiffnessGpMap(self.config, self.grid))
        for m in new:
            holder.map.push_measurement(m)
        if new:
            holder.last_id = max(holder.last_id, max(m.id for m in new))
        t = context.get_time()
        holder.map.process(now=t)
        gp = holder.map
        if holder is mem.holder and holder.last_id == mem.last_id and gp.version == mem.snapshot.version:
            return  # nothing arrived, nothing due
        # (a state that lags the holder, e.g. a second evaluation of one tick, is brought up to date)
        snapshot = gp.snapshot(time=t) if gp.version != mem.snapshot.version else mem.snapshot
        state.get_mutable_abstract_state(self._memory).set_value(
            _MapperMemory(holder.last_id, snapshot, holder))

    def CalcStiffnessMap(self, context, output):
        output.set_value(context.get_abstract_state(self._memory).get_value().snapshot)


# ---------------------------------------------------------------------- Meshcat heatmap

def _tile_mesh(x, y, z):
    """Vertices (3, 4 cells) and faces (3, 2 cells) of one flat square tile per grid cell."""
    rx = 0.5 * (x[1] - x[0]) if len(x) > 1 else 0.025
    ry = 0.5 * (y[1] - y[0]) if len(y) > 1 else 0.025
    X, Y = np.meshgrid(x, y)
    cx, cy = X.ravel(), Y.ravel()
    corners = np.array([[-rx, -ry], [rx, -ry], [rx, ry], [-rx, ry]])
    vx = (cx[:, None] + corners[None, :, 0]).ravel()
    vy = (cy[:, None] + corners[None, :, 1]).ravel()
    verts = np.asfortranarray(np.vstack([vx, vy, np.full(vx.shape, z)]))
    base = 4 * np.arange(len(cx))[:, None]
    faces = np.concatenate([base + [0, 1, 2], base + [0, 2, 3]], axis=0)
    return verts, np.asfortranarray(faces.T.astype(np.int32))


def _colors(values, vmin, vmax, cmap):
    import matplotlib
    rgba = matplotlib.colormaps[cmap](np.clip((np.ravel(values) - vmin) / (vmax - vmin), 0.0, 1.0))
    return np.asfortranarray(np.repeat(rgba[:, :3], 4, axis=0).T)


def std_panel_offset(x) -> float:
    """How far [m] in x the standard-deviation panel is drawn beside the map whose cell centres
    are ``x``: one map width (cell edges included) plus 0.3 m."""
    x = np.asarray(x)
    return float((x[-1] - x[0]) + 2 * (x[1] - x[0]) + 0.3)


def draw_stiffness_map(meshcat: Meshcat, smap: StiffnessMap, path: str = "/stiffness_map",
                       z: float = 0.003, show_std: bool = True, std_offset: float | None = None,
                       cmap: str = "viridis", std_max: float = 1.0, std_cmap: str = "magma",
                       mean_opacity: float = 1.0) -> None:
    """Draw ``smap.mean`` (0..1, ``cmap``) as coloured tiles at height ``z`` under ``path/mean`` and,
    with ``show_std``, ``smap.std`` (0..std_max, ``std_cmap``: map.png's colours) under ``path/std`` shifted ``std_offset`` in x (by
    default :func:`std_panel_offset`). ``mean_opacity`` < 1 makes the mean layer see-through (it lies
    over the arena, whose planks should show; the std panel stays opaque; Meshcat's ``opacity``
    property, set after the mesh: a new mesh is opaque). Each call replaces the meshes (SetTriangleColorMesh, a
    SetObject), so it can be called repeatedly; the current meshes are part of
    ``meshcat.StaticHtml()``. A Meshcat recording animates transforms and properties only, so in a
    replay page this layer is the last map drawn; :meth:`StiffnessMapVisualizer.record` keys the
    versions of the map into the recording instead."""
    x, y = np.asarray(smap.x), np.asarray(smap.y)
    verts, faces = _tile_mesh(x, y, z)
    meshcat.SetTriangleColorMesh(f"{path}/mean", verts, faces, _colors(smap.mean, 0.0, 1.0, cmap))
    if mean_opacity < 1.0:
        meshcat.SetProperty(f"{path}/mean", "opacity", float(mean_opacity))
    if show_std:
        if std_offset is None:
            std_offset = std_panel_offset(x)
        shifted = verts.copy(order="F")
        shifted[0] += std_offset
        meshcat.SetTriangleColorMesh(f"{path}/std", shifted, faces, _colors(smap.std, 0.0, std_max, std_cmap))


def _smooth_mesh(x, y, z, stride: int):
    """Vertices at every ``stride``-th cell centre (3, n) and two triangles per square between
    them (3, m): a vertex-coloured surface (colours blend between cells), about a quarter of the
    size of :func:`_tile_mesh` at the same resolution."""
    xs, ys = np.asarray(x)[::stride], np.asarray(y)[::stride]
    X, Y = np.meshgrid(xs, ys)
    verts = np.asfortranarray(np.vstack([X.ravel(), Y.ravel(), np.full(X.size, z)]))
    nx, ny = len(xs), len(ys)
    i = (np.arange(ny - 1)[:, None] * nx + np.arange(nx - 1)[None, :]).ravel()
    faces = np.concatenate([np.stack([i, i + 1, i + nx + 1], 1), np.stack([i, i + nx + 1, i + nx], 1)])
    return verts, np.asfortranarray(faces.T.astype(np.int32))


def _vertex_colors(values, stride, vmin, vmax, cmap):
    import matplotlib
    v = np.asarray(values)[::stride, ::stride].ravel()
    rgba = matplotlib.colormaps[cmap](np.clip((v - vmin) / (vmax - vmin), 0.0, 1.0))
    return np.asfortranarray(rgba[:, :3].T)


class StiffnessMapVisualizer(LeafSystem):
    """Input ``stiffness_map``; redraws it in Meshcat every ``period`` s when its version changed.
    The last drawn version is kept on the system (a publish event cannot change state): one
    visualiser per Meshcat scene and simulation.

    Replays. While ``recording`` is set (the run sets it when its Meshcat starts recording), a
    changed map is also keyed into the Meshcat recording, at most once per ``record_period``
    simulated seconds (and once more at the end, :meth:`record` with ``force``): each keyed
    version is its own vertex-coloured mesh under ``path/replay/v<k>`` (every
    ``record_stride``-th cell), visible in the recording from its time until the next version's,
    and the live layer is hidden in the recording. So the replay shows the map growing, at a cost
    of about 0.13 MB of HTML per version and layer at the default stride 2 on a 4.6 m arena."""

    def __init__(self, meshcat: Meshcat, period: float = 0.5, path: str = "/stiffness_map",
                 record_period: float = 5.0, record_stride: int = 2, **draw_kw):
        super().__init__()
        self.meshcat = meshcat
        self.path = path
        self.draw_kw = draw_kw
        self.drawn_version = None
        self.draw_count = 0
        self.recording = False
        self.record_period, self.record_stride = float(record_period), int(record_stride)
        self.recorded: list[tuple[float, int]] = []   # (time, map version) of each keyed version
        # (an empty tuple models "no map yet": Drake >= 1.52 cannot make an AbstractValue of None)
        self._u = self.DeclareAbstractInputPort("stiffness_map", AbstractValue.Make(()))
        self.DeclarePeriodicPublishEvent(period, 0.0, self._publish)
        self.DeclareForcedPublishEvent(self._publish)

    def _publish(self, context):
        smap = self._u.Eval(context) if self._u.HasValue(context) else None
        if not isinstance(smap, StiffnessMap) or smap.version == self.drawn_version:
            return
        draw_stiffness_map(self.meshcat, smap, self.path, **self.draw_kw)
        self.drawn_version = smap.version
        self.draw_count += 1
        if self.recording:
            self.record(smap, context.get_time())

    def record(self, smap: StiffnessMap, t: float, force: bool = False) -> bool:
        """Key ``smap`` into the Meshcat recording at time ``t`` (class docstring): skipped if it
        is the version keyed last, or (unless ``force``) within ``record_period`` of it. Returns
        whether it was keyed."""
        last_t, last_version = self.recorded[-1] if self.recorded else (-np.inf, None)
        if smap.version == last_version or (not force and t - last_t < self.record_period - 1e-9):
            return False
        anim = self.meshcat.get_mutable_recording()
        kw = self.draw_kw
        z, stride = kw.get("z", 0.003) + 0.001, self.record_stride
        x, y = np.asarray(smap.x), np.asarray(smap.y)
        verts, faces = _smooth_mesh(x, y, z, stride)
        layers = [("mean", verts, smap.mean, 1.0, kw.get("cmap", "viridis"))]
        if kw.get("show_std", True):
            offset = kw.get("std_offset")
            shifted = verts.copy(order="F")
            shifted[0] += std_panel_offset(x) if offset is None else offset
            layers.append(("std", shifted, smap.std, kw.get("std_max", 1.0), kw.get("std_cmap", "magma")))
        k = len(self.recorded)
        frame = anim.frame(t)
        if k == 0:  # the live layer shows the last map only: not in the replay
            for name, *_ in layers:
                anim.SetProperty(0, f"{self.path}/{name}", "visible", False)
        for name, V, values, vmax, cmap in layers:
            node = f"{self.path}/replay/v{k}/{name}"
            self.meshcat.SetTriangleColorMesh(node, V, faces, _vertex_colors(values, stride, 0.0, vmax, cmap))
            if name == "mean" and kw.get("mean_opacity", 1.0) < 1.0:
                self.meshcat.SetProperty(node, "opacity", float(kw["mean_opacity"]))
        node = f"{self.path}/replay/v{k}"
        self.meshcat.SetProperty(node, "visible", False)  # live viewers keep the live layer only
        anim.SetProperty(0, node, "visible", False)
        anim.SetProperty(frame, node, "visible", True)
        if k > 0:
            anim.SetProperty(frame, f"{self.path}/replay/v{k - 1}", "visible", False)
        self.recorded.append((float(t), smap.version))
        return True
