"""Terrain scenarios: schema, material presets, validation and ground truth.

Stage: world description (pure numpy; the Drake geometry is built from it in
``tercap_drake.robot.terrain``). A scenario is an arena in the map frame M (origin at a corner, x right,
y up, z up, terrain surface at z = 0) covered by a default material, with axis-aligned patches
on top (later entries win) and stiff objects buried below the surface of the soft layer
(thesis 5.4.5, 6.3; Figs 24, 27, 29).

Every patch is a box of the same ``layer_thickness`` whose top is the surface: Drake gives a
compliant box the stiffness E / H with H half its smallest dimension, so equal thickness means
a material's modulus alone sets how it feels. Around the arena lies a margin of ``floor`` so a
foot placed just outside the boundary still lands on something.
"""


import dataclasses
import pathlib

import numpy as np

from tercap_drake.config import ConfigError, load_typed
from tercap_drake.resources import models_dir

MODELS_DIR = models_dir()
SCENARIO_DIR = MODELS_DIR / "scenarios"
MATERIALS_FILE = MODELS_DIR / "materials.yaml"
DEFAULT_SCENARIO = "majority_mattress"


@dataclasses.dataclass
class Material:
    """Contact material of a terrain patch.

    ``hydroelastic_modulus`` [Pa] and ``dissipation`` (Hunt-Crossley, s/m) serve hydroelastic
    contact, ``point_stiffness`` [N/m] the point-contact variant, ``relaxation_time`` [s] Drake's
    SAP solver. ``rigid`` is the ground truth class used to score maps (stiff object vs soft).
    """
    hydroelastic_modulus: float = 1.0e8
    dissipation: float = 5.0
    friction: float = 0.8
    point_stiffness: float = 1.0e6
    relaxation_time: float = 0.01
    rigid: bool = True
    color: list[float] = dataclasses.field(default_factory=lambda: [0.6, 0.6, 0.6, 1.0])


@dataclasses.dataclass
class MaterialOverride:
    """A scenario's ``materials:`` entry: any field left out keeps the preset's value."""
    hydroelastic_modulus: float | None = None
    dissipation: float | None = None
    friction: float | None = None
    point_stiffness: float | None = None
    relaxation_time: float | None = None
    rigid: bool | None = None
    color: list[float] | None = None


@dataclasses.dataclass
class MaterialLibrary:
    materials: dict[str, Material] = dataclasses.field(default_factory=dict)


@dataclasses.dataclass
class Arena:
    size: list[float] = dataclasses.field(default_factory=lambda: [4.6, 4.6])
    resolution: float = 0.05
    margin: float = 0.1  # map cells beyond the arena edge: 4.6 m + 2 x 0.1 m = 96 cells of 0.05 m


@dataclasses.dataclass
class Patch:
    material: str = ""
    center: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0])
    size: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0])


@dataclasses.dataclass
class Buried:
    material: str = "plate"
    center: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0])
    size: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0])
    depth: float = 0.03       # top of the object below the surface [m]
    thickness: float = 0.01   # [m]


@dataclasses.dataclass
class Start:
    xy: list[float] = dataclasses.field(default_factory=lambda: [0.5, 0.5])
    yaw: float = 0.0


@dataclasses.dataclass
class Scenario:
    name: str = ""
    description: str = ""
    arena: Arena = dataclasses.field(default_factory=Arena)
    layer_thickness: float = 0.2   # the material presets are calibrated for 0.2 m
    default_material: str = "mattress"
    patches: list[Patch] = dataclasses.field(default_factory=list)
    buried: list[Buried] = dataclasses.field(default_factory=list)
    start: Start = dataclasses.field(default_factory=Start)
    materials: dict[str, MaterialOverride] = dataclasses.field(default_factory=dict)
    floor_margin: float = 1.0   # width of the floor border around the arena [m]

    # Filled in by load/resolve (not YAML keys users write).
    def material_table(self) -> dict[str, Material]:
        return resolve_materials(self)


def load_material_presets() -> dict[str, Material]:
    return dict(load_typed(MaterialLibrary, path=MATERIALS_FILE).materials)


def resolve_materials(scenario: Scenario) -> dict[str, Material]:
    table = load_material_presets()
    for name, ov in scenario.materials.items():
        base = table.get(name, Material())
        changes = {f.name: getattr(ov, f.name) for f in dataclasses.fields(ov) if getattr(ov, f.name) is not None}
        table[name] = dataclasses.replace(base, **changes)
    return table


def scenario_path(name_or_path: str | pathlib.Path) -> pathlib.Path:
    p = pathlib.Path(name_or_path)
    if p.suffix in (".yaml", ".yml") or p.exists():
        return p
    return SCENARIO_DIR / f"{name_or_path}.yaml"


def available_scenarios() -> list[str]:
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml"))


def scenario_yaml(sc: Scenario) -> str:
    """The scenario as a YAML file that load_scenario reads back to an equal Scenario."""
    import yaml
    data = dataclasses.asdict(sc)
    if not data["materials"]:
        del data["materials"]
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=None)


def load_scenario(name_or_path: str | pathlib.Path) -> Scenario:
    """Load and validate a scenario by name (``models/scenarios/NAME.yaml``) or path. The
    generated names (``physics_SEED``, ``random_SEED``) are resolved one stage up, by
    ``tercap_drake.robot.scenario_catalog.load_scenario``, which every command uses."""
    path = scenario_path(name_or_path)
    if not path.is_file():
        raise ConfigError(
            f"{name_or_path}: no such scenario (built-in: {', '.join(available_scenarios())}; "
            f"generated: physics_SEED, random_SEED)")
    sc = load_typed(Scenario, path=path)
    if not sc.name:
        sc.name = path.stem
    validate_scenario(sc, label=str(path))
    return sc


def parse_scenario(text: str, label: str = "<scenario>") -> Scenario:
    sc = load_typed(Scenario, text=text, label=label)
    validate_scenario(sc, label=label)
    return sc


def _err(label, where, msg):
    raise ConfigError(f"{label}: {where}: {msg}")


#: The most cells the map grid (arena plus margins, at arena.resolution) may have: the GP map keeps
#: a mean and a std per cell and leg, the planner scores every cell. 250 000 cells is a 25 m x 25 m
#: arena at the thesis' 0.05 m (the thesis' arena: 96 x 96 cells); a 300 m arena would need 36 M.
MAX_MAP_CELLS = 250_000
#: [m] the widest floor border around the arena
MAX_FLOOR_MARGIN = 100.0

# The material presets' rules (models/materials.yaml obeys them; a scenario's overrides must too).
MATERIAL_RULES = {
    "hydroelastic_modulus": ("positive", lambda v: v > 0),
    "point_stiffness": ("positive", lambda v: v > 0),
    "dissipation": ("non-negative", lambda v: v >= 0),
    "friction": ("non-negative", lambda v: v >= 0),
    "relaxation_time": ("non-negative", lambda v: v >= 0),
}


def validate_material(m: Material, where: str, label: str) -> None:
    """A material obeys the presets' rules: finite, positive modulus and point stiffness,
    non-negative dissipation, friction and relaxation time, a colour of 4 numbers (r, g, b, a) in [0, 1]."""
    for name, (rule, ok) in MATERIAL_RULES.items():
        v = getattr(m, name)
        if not (np.isfinite(v) and ok(v)):
            _err(label, f"{where}.{name}", f"must be finite and {rule}, got {v!r}")
    if len(m.color) != 4 or not all(np.isfinite(c) and 0 <= c <= 1 for c in m.color):
        _err(label, f"{where}.color", f"expected [r, g, b, a] in [0, 1], got {m.color}")


def validate_scenario(sc: Scenario, label: str = "<scenario>") -> None:
    from tercap_drake.config import nonfinite_keys
    for key, bad in nonfinite_keys(sc):  # NaN or inf anywhere (a NaN patch centre was ignored)
        _err(label, key, f"must be a finite number, got {bad!r}")
    table = resolve_materials(sc)
    for name in sc.materials:
        validate_material(table[name], f"materials.{name}", label)
    known = ", ".join(sorted(table))
    a = sc.arena
    if len(a.size) != 2 or min(a.size) <= 0:
        _err(label, "arena.size", f"expected two positive lengths, got {a.size}")
    if a.resolution <= 0 or a.resolution > min(a.size):
        _err(label, "arena.resolution", f"must be positive and smaller than the arena, got {a.resolution}")
    if a.margin < 0:
        _err(label, "arena.margin", f"must not be negative, got {a.margin}")
    cells = float(np.round((a.size[0] + 2 * a.margin) / a.resolution) * np.round((a.size[1] + 2 * a.margin) / a.resolution))
    if cells > MAX_MAP_CELLS:
        _err(label, "arena", f"a map grid of {cells:.3g} cells ({a.size[0]:g} x {a.size[1]:g} m, margin "
                             f"{a.margin:g} m, resolution {a.resolution:g} m) is more than {MAX_MAP_CELLS} cells "
                             f"(e.g. 25 m x 25 m at 0.05 m): use a smaller arena or a coarser arena.resolution")
    if not 0 <= sc.floor_margin <= MAX_FLOOR_MARGIN:
        _err(label, "floor_margin", f"must be in 0 .. {MAX_FLOOR_MARGIN:g} m, got {sc.floor_margin}")
    if sc.layer_thickness <= 0:
        _err(label, "layer_thickness", f"must be positive, got {sc.layer_thickness}")
    if sc.default_material not in table:
        _err(label, "default_material", f"unknown material '{sc.default_material}' (known: {known})")
    W, H = a.size
    tol = 1e-9
    for kind, items in (("patches", sc.patches), ("buried", sc.buried)):
        for i, p in enumerate(items):
            where = f"{kind}[{i}]"
            if p.material not in table:
                _err(label, f"{where}.material", f"unknown material '{p.material}' (known: {known})")
            if len(p.center) != 2:
                _err(label, f"{where}.center", f"expected [x, y], got {p.center}")
            if len(p.size) != 2:
                _err(label, f"{where}.size", f"expected [width, height], got {p.size}")
            if min(p.size) <= 0:
                _err(label, f"{where}.size", f"sizes must be positive, got {p.size}")
            lo = np.array(p.center) - 0.5 * np.array(p.size)
            hi = np.array(p.center) + 0.5 * np.array(p.size)
            if lo[0] < -tol or lo[1] < -tol or hi[0] > W + tol or hi[1] > H + tol:
                _err(label, where, f"extends outside the {W} x {H} m arena "
                                   f"(x {lo[0]:.3f}..{hi[0]:.3f}, y {lo[1]:.3f}..{hi[1]:.3f})")
    for i, b in enumerate(sc.buried):
        if not 0 < b.depth < sc.layer_thickness:
            _err(label, f"buried[{i}].depth", f"must lie inside the {sc.layer_thickness} m layer, got {b.depth}")
        if b.thickness <= 0 or b.depth + b.thickness > sc.layer_thickness + tol:
            _err(label, f"buried[{i}].thickness", f"must be positive and end inside the layer, got {b.thickness}")
    if len(sc.start.xy) != 2:
        _err(label, "start.xy", f"expected [x, y], got {sc.start.xy}")
    if not (0 <= sc.start.xy[0] <= W and 0 <= sc.start.xy[1] <= H):
        _err(label, "start.xy", f"{sc.start.xy} is outside the arena")


# --------------------------------------------------------------------------- geometry

@dataclasses.dataclass(frozen=True)
class TerrainBox:
    """A surface box: [x0, x1] x [y0, y1] in M, top at z_top, given thickness."""
    material: str
    x0: float
    x1: float
    y0: float
    y1: float
    z_top: float
    thickness: float
    buried_id: int = -1   # >= 0 for buried objects


def surface_tiling(sc: Scenario) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The arena cut along every patch edge: cell edges ``xs`` (nx+1), ``ys`` (ny+1) and each
    cell's material ``mats`` (ny, nx); patches resolved, later entries win."""
    W, H = sc.arena.size
    xs = {0.0, W}
    ys = {0.0, H}
    for p in sc.patches:
        xs |= {p.center[0] - p.size[0] / 2, p.center[0] + p.size[0] / 2}
        ys |= {p.center[1] - p.size[1] / 2, p.center[1] + p.size[1] / 2}
    xs = np.array(sorted(x for x in xs if -1e-12 <= x <= W + 1e-12))
    ys = np.array(sorted(y for y in ys if -1e-12 <= y <= H + 1e-12))
    cx = 0.5 * (xs[:-1] + xs[1:])
    cy = 0.5 * (ys[:-1] + ys[1:])
    mats = np.full((len(cy), len(cx)), sc.default_material, dtype=object)
    for p in sc.patches:
        inx = np.abs(cx - p.center[0]) < p.size[0] / 2
        iny = np.abs(cy - p.center[1]) < p.size[1] / 2
        mats[np.ix_(iny, inx)] = p.material
    return xs, ys, mats


def surface_boxes(sc: Scenario) -> list[TerrainBox]:
    """Non-overlapping boxes that tile the arena (patches resolved, later entries win), merged
    into as few boxes as the layout allows, plus the floor border around the arena."""
    W, H = sc.arena.size
    xs, ys, mats = surface_tiling(sc)
    # Greedy rectangle merge: grow along x, then along y while whole rows match.
    used = np.zeros(mats.shape, bool)
    boxes = []
    t = sc.layer_thickness
    nx, ny = len(xs) - 1, len(ys) - 1
    for j in range(ny):
        for i in range(nx):
            if used[j, i]:
                continue
            m = mats[j, i]
            i1 = i
            while i1 + 1 < nx and not used[j, i1 + 1] and mats[j, i1 + 1] == m:
                i1 += 1
            j1 = j
            while j1 + 1 < ny and all(not used[j1 + 1, k] and mats[j1 + 1, k] == m for k in range(i, i1 + 1)):
                j1 += 1
            used[j:j1 + 1, i:i1 + 1] = True
            boxes.append(TerrainBox(m, xs[i], xs[i1 + 1], ys[j], ys[j1 + 1], 0.0, t))
    w = sc.floor_margin
    if w > 0:
        boxes += [
            TerrainBox("floor", -w, W + w, -w, 0.0, 0.0, t),
            TerrainBox("floor", -w, W + w, H, H + w, 0.0, t),
            TerrainBox("floor", -w, 0.0, 0.0, H, 0.0, t),
            TerrainBox("floor", W, W + w, 0.0, H, 0.0, t),
        ]
    return boxes


def buried_boxes(sc: Scenario) -> list[TerrainBox]:
    return [TerrainBox(b.material, b.center[0] - b.size[0] / 2, b.center[0] + b.size[0] / 2,
                       b.center[1] - b.size[1] / 2, b.center[1] + b.size[1] / 2,
                       -b.depth, b.thickness, buried_id=i)
            for i, b in enumerate(sc.buried)]


# --------------------------------------------------------------------------- ground truth

@dataclasses.dataclass(frozen=True)
class MapGrid:
    """Cell-centred grid over the arena plus its margin (the GP map's grid)."""
    x: np.ndarray   # (nx,) cell-centre x in M
    y: np.ndarray   # (ny,)
    resolution: float

    @property
    def shape(self) -> tuple[int, int]:
        return len(self.y), len(self.x)

    def points(self) -> np.ndarray:
        """(ny*nx, 2) cell centres, row-major (y outer)."""
        X, Y = np.meshgrid(self.x, self.y)
        return np.column_stack([X.ravel(), Y.ravel()])

    def index_of(self, xy) -> tuple[int, int]:
        """(row, col) of the cell containing xy (clipped to the grid)."""
        c = int(np.clip(np.floor((xy[0] - self.x[0]) / self.resolution + 0.5), 0, len(self.x) - 1))
        r = int(np.clip(np.floor((xy[1] - self.y[0]) / self.resolution + 0.5), 0, len(self.y) - 1))
        return r, c


def map_grid(sc: Scenario) -> MapGrid:
    r = sc.arena.resolution
    W, H = sc.arena.size
    m = sc.arena.margin
    nx = int(round((W + 2 * m) / r))
    ny = int(round((H + 2 * m) / r))
    return MapGrid(-m + r * (np.arange(nx) + 0.5), -m + r * (np.arange(ny) + 0.5), r)


@dataclasses.dataclass(frozen=True)
class GroundTruth:
    grid: MapGrid
    material: np.ndarray   # (ny, nx) object array of material names at the surface
    stiff: np.ndarray      # (ny, nx) bool: rigid surface or a buried object under the cell
    buried_id: np.ndarray  # (ny, nx) int, -1 where nothing is buried
    rho: np.ndarray        # (ny, nx) expected score: 0 stiff, 1 soft (thesis eq. 9)


def material_at(sc: Scenario, x: float, y: float) -> str:
    W, H = sc.arena.size
    if not (0 <= x <= W and 0 <= y <= H):
        return "floor"
    m = sc.default_material
    for p in sc.patches:
        if abs(x - p.center[0]) <= p.size[0] / 2 and abs(y - p.center[1]) <= p.size[1] / 2:
            m = p.material
    return m


def buried_at(sc: Scenario, x: float, y: float) -> int:
    for i, b in enumerate(sc.buried):
        if abs(x - b.center[0]) <= b.size[0] / 2 and abs(y - b.center[1]) <= b.size[1] / 2:
            return i
    return -1


def truth_at(sc: Scenario, x: float, y: float, table: dict[str, Material] | None = None) -> tuple[str, bool]:
    """(surface material, stiff?) at a point: stiff if the surface is rigid or an object is buried."""
    table = table or resolve_materials(sc)
    m = material_at(sc, x, y)
    return m, bool(table[m].rigid or buried_at(sc, x, y) >= 0)


def truth_on_border(sc: Scenario, x: float, y: float, radius: float,
                    table: dict[str, Material] | None = None, points: int = 8) -> bool:
    """Whether ground of both kinds (stiff and not, as in :func:`truth_at`) lies within
    ``radius`` of (x, y): a foot there stands on a border, where either reading is right."""
    table = table or resolve_materials(sc)
    a = np.linspace(0.0, 2.0 * np.pi, points, endpoint=False)
    kinds = {truth_at(sc, x + radius * np.cos(t), y + radius * np.sin(t), table)[1] for t in a}
    kinds.add(truth_at(sc, x, y, table)[1])
    return len(kinds) > 1


def ground_truth(sc: Scenario) -> GroundTruth:
    grid = map_grid(sc)
    table = resolve_materials(sc)
    ny, nx = grid.shape
    mat = np.empty((ny, nx), dtype=object)
    bid = np.full((ny, nx), -1, int)
    for r, y in enumerate(grid.y):
        for c, x in enumerate(grid.x):
            mat[r, c] = material_at(sc, x, y)
            bid[r, c] = buried_at(sc, x, y)
    stiff = np.vectorize(lambda m: table[m].rigid)(mat).astype(bool) | (bid >= 0)
    return GroundTruth(grid, mat, stiff, bid, np.where(stiff, 0.0, 1.0))
