"""Terrain geometry in Drake: a scenario's boxes as compliant hydroelastic (or point) contact.

Stage: simulated world (Drake MultibodyPlant / SceneGraph only; no pipeline logic). Builds on
``tercap_drake.robot.scenario`` for the layout and on ``models/materials.yaml`` for the materials.

* Hydroelastic mode: the soft layer is compliant with each material's modulus; the feet are
  rigid hydroelastic spheres whose ``resolution_hint`` sets accuracy and cost. The chassis has no
  hydroelastic representation, so a fallen chassis meets the ground through point contact.
  Each material's whole region is one tetrahedral volume (``seamless``, the default), because
  a pressure field falls to zero on every face of its geometry: tiling one mattress with several
  boxes would put soft cracks along every patch line (measured: a foot on such a seam sinks
  55-71 mm instead of 40 mm). Only the true edges between different materials remain. The
  field is the same as a box's inside the region (linear from zero at the surface to the
  modulus at mid-thickness) and falls to zero over ``edge_width`` at a material edge.
* Point mode: every contact is a point contact with the material's ``point_stiffness``: a fast,
  linear-spring variant of the same terrain.
"""

import dataclasses

import numpy as np
from pydrake.common import MemoryFile
from pydrake.geometry import (
    AddCompliantHydroelasticProperties,
    AddContactMaterial,
    AddRigidHydroelasticProperties,
    Box,
    InMemoryMesh,
    Mesh,
    ProximityProperties,
    RoleAssign,
)
from pydrake.math import RigidTransform
from pydrake.multibody.plant import CoulombFriction

from tercap_drake.config import field
from tercap_drake.robot import foot_mesh as fm
from tercap_drake.robot import scenario as scn

FOOT_FRICTION = 1.0
FOOT_GEOMETRIES = ("mesh", "primitive")


@dataclasses.dataclass
class ContactConfig:
    """Contact model of the simulation (chosen by benchmarks/contact_settings.py)."""
    model: str = "hydroelastic"          # "hydroelastic" | "point"
    # "mesh": in soft materials the foot ball and the shank are the volume-matched coarse
    # meshes of tercap_drake.robot.foot_mesh (few contact constraints), on rigid ones the model's
    # sphere; "primitive": the model's sphere and cylinder everywhere (Drake's tessellation at
    # foot_resolution_hint, the reference).
    foot_geometry: str = "mesh"
    # The "mesh" feet's polyhedra: the foot's number of faces (20 icosahedron, 8 octahedron) and
    # the shank prism's sides. Fewer faces, fewer contact constraints: a faster plant.
    soft_foot_faces: int = fm.FOOT_FACES
    shank_sides: int = fm.SHANK_SIDES
    foot_resolution_hint: float = field(0.005, rule="positive")   # [m] tessellation of the model's sphere feet
    foot_point_stiffness: float = field(1.0e6, rule="positive")   # feet's own share in point contact (combined in series)
    seamless: bool = True                 # one volume per material (False: one box per tile)
    # The soft layer over a rigid buried object is as stiff as its own thickness (cover_boxes);
    # False: the object changes nothing until a foot touches it (the model before).
    buried_cover: bool = True


def _proximity(material: scn.Material, config: ContactConfig, sap: bool) -> ProximityProperties:
    props = ProximityProperties()
    if config.model == "hydroelastic":
        AddCompliantHydroelasticProperties(1.0, material.hydroelastic_modulus, props)
    AddContactMaterial(
        dissipation=material.dissipation,
        point_stiffness=material.point_stiffness,
        friction=CoulombFriction(material.friction, material.friction),
        properties=props)
    if sap:
        props.AddProperty("material", "relaxation_time", material.relaxation_time)
    return props


# Vertex lines are added this far either side of every edge where a region ends, so the field
# falls off over the first offset (about what a box's field does for a foot sunk that deep) and
# not over a whole coarse cell; elsewhere lines are at most _MAX_SPACING apart (the field does
# not vary horizontally inside a region, so coarse cells cost nothing in accuracy). The offsets
# are also the lines a blend overlap with a neighbouring soft material ends on.
_EDGE_OFFSETS = (0.02, 0.05, 0.1)
_MAX_SPACING = 0.3
# A material at least this many times stiffer dominates where a soft one runs on under it.
_STIFF_RATIO = 10.0
# Kuhn's split of a cube into six tetrahedra along its 000-111 diagonal: conforming between
# neighbouring cells of a rectilinear lattice because every cell is split the same way.
_KUHN = [(0, 1, 2), (0, 2, 1), (1, 0, 2), (1, 2, 0), (2, 0, 1), (2, 1, 0)]


def _lattice_lines(edges: np.ndarray, refine) -> np.ndarray:
    """Vertex lines along one axis: every tile edge, the offsets around the edges in ``refine``
    (where the region actually ends), and fill so no gap exceeds _MAX_SPACING."""
    edges = np.asarray(edges, float)
    lo, hi = float(edges[0]), float(edges[-1])
    lines = set(float(e) for e in edges)
    for e in refine:
        lines |= {e + o for o in _EDGE_OFFSETS} | {e - o for o in _EDGE_OFFSETS}
    v = np.array(sorted(x for x in lines if lo - 1e-12 <= x <= hi + 1e-12))
    # Merge lines closer than 5 mm (keeping the tile edges), then fill long gaps.
    keep = [v[0]]
    for x in v[1:]:
        if x - keep[-1] < 0.005:
            if np.min(np.abs(edges - x)) < 1e-9:
                keep[-1] = x
            continue
        keep.append(x)
    out = [keep[0]]
    for x in keep[1:]:
        n = int(np.ceil((x - out[-1]) / _MAX_SPACING - 1e-9))
        out += list(np.linspace(out[-1], x, n + 1)[1:])
    return np.array(out)


def _region_edges(xs, ys, member) -> tuple[list, list]:
    """Tile edges (x lines, y lines) across which membership of the region changes, plus the
    outer edges where the region touches the tiling's border."""
    m = np.pad(member, 1, constant_values=False)
    ex = [xs[i] for i in range(len(xs)) if np.any(m[1:-1, i] != m[1:-1, i + 1])]
    ey = [ys[j] for j in range(len(ys)) if np.any(m[j, 1:-1] != m[j + 1, 1:-1])]
    return ex, ey


def layer_volume_mesh(xs, ys, mats, material: str, thickness: float, z_top: float = 0.0,
                      extend_under=(), blend_with=(), blend: float = 0.0):
    """Tetrahedral mesh (points (N, 3), tets (M, 4), positive volume) of the cells of a tiling
    (``xs``, ``ys``, ``mats`` as :func:`scenario.surface_tiling`) made of ``material``, as one
    layer of ``thickness`` below ``z_top``; three vertex levels put the field's peak at
    mid-thickness as in a box.

    ``extend_under`` (materials): the region also takes in every tile of those materials, so its
    own field is not zero at their edges; ``blend_with`` and ``blend`` [m]: it reaches ``blend``
    into neighbouring tiles of those (similar) materials."""
    xs, ys = np.asarray(xs, float), np.asarray(ys, float)
    member = np.isin(mats, [material])
    ex, ey = _region_edges(xs, ys, member)
    # A blend ends an offset beyond a region edge, a lattice line already (_EDGE_OFFSETS).
    X, Y = _lattice_lines(xs, ex), _lattice_lines(ys, ey)
    Z = np.array([z_top - thickness, z_top - 0.5 * thickness, z_top])
    cx, cy = 0.5 * (X[:-1] + X[1:]), 0.5 * (Y[:-1] + Y[1:])
    ti = np.clip(np.searchsorted(xs, cx) - 1, 0, len(xs) - 2)
    tj = np.clip(np.searchsorted(ys, cy) - 1, 0, len(ys) - 2)
    tile_mat = mats[np.ix_(tj, ti)]
    inside = (tile_mat == material) | np.isin(tile_mat, list(extend_under))  # (len(cy), len(cx))
    if blend > 0 and blend_with:
        near = np.full(inside.shape, np.inf)
        PX, PY = np.meshgrid(cx, cy)
        for r, c in zip(*np.nonzero(mats == material)):
            dx = np.maximum(np.maximum(xs[c] - PX, PX - xs[c + 1]), 0.0)
            dy = np.maximum(np.maximum(ys[r] - PY, PY - ys[r + 1]), 0.0)
            near = np.minimum(near, np.maximum(dx, dy))  # square corners: a rectangle stays one
        inside |= np.isin(tile_mat, list(blend_with)) & (near <= blend)
    nx, ny = len(X), len(Y)

    def vid(i, j, k):
        return (k * ny + j) * nx + i

    tets = []
    for j, i in zip(*np.nonzero(inside)):
        for k in range(len(Z) - 1):
            for perm in _KUHN:
                corner = [0, 0, 0]
                path = [vid(i, j, k)]
                for axis in perm:
                    corner[axis] = 1
                    path.append(vid(i + corner[0], j + corner[1], k + corner[2]))
                tets.append(path)
    tets = np.array(tets, dtype=np.int64).reshape(-1, 4)
    used, tets = np.unique(tets, return_inverse=True)
    tets = tets.reshape(-1, 4)
    k, rem = np.divmod(used, nx * ny)
    j, i = np.divmod(rem, nx)
    points = np.column_stack([X[i], Y[j], Z[k]])
    neg = _signed_volumes(points, tets) < 0
    tets[neg, 1], tets[neg, 2] = tets[neg, 2].copy(), tets[neg, 1].copy()
    return points, tets


def _signed_volumes(points, tets) -> np.ndarray:
    a, b, c, d = (points[tets[:, k]] for k in range(4))
    return np.einsum("ij,ij->i", np.cross(b - a, c - a), d - a) / 6.0


def vtk_text(points, tets, title: str = "tercap terrain") -> str:
    """Legacy ASCII VTK unstructured grid of tetrahedra (what Drake reads for compliant meshes)."""
    lines = ["# vtk DataFile Version 3.0", title, "ASCII", "DATASET UNSTRUCTURED_GRID",
             f"POINTS {len(points)} double"]
    lines += [f"{p[0]:.9g} {p[1]:.9g} {p[2]:.9g}" for p in points]
    lines.append(f"CELLS {len(tets)} {5 * len(tets)}")
    lines += [f"4 {t[0]} {t[1]} {t[2]} {t[3]}" for t in tets]
    lines.append(f"CELL_TYPES {len(tets)}")
    lines += ["10"] * len(tets)
    return "\n".join(lines) + "\n"


def _padded_tiling(scenario: scn.Scenario):
    """The surface tiling with the floor margin around the arena as extra cells."""
    xs, ys, mats = scn.surface_tiling(scenario)
    w = scenario.floor_margin
    if w <= 0:
        return xs, ys, mats
    W, H = scenario.arena.size
    xs = np.concatenate([[-w], xs, [W + w]])
    ys = np.concatenate([[-w], ys, [H + w]])
    padded = np.full((len(ys) - 1, len(xs) - 1), "floor", dtype=object)
    padded[1:-1, 1:-1] = mats
    return xs, ys, padded


def _add_soft_region(plant, world, xs, ys, mats, names, name, table, config, sap, t):
    """Register all tiles of the soft material ``name`` as one compliant geometry: Drake's box
    when the (extended) region is one rectangle, else a lattice volume mesh."""
    # The region runs on under every much stiffer tile (a mattress under the planks lying on
    # it, as in the thesis' arenas): otherwise its field would fall to zero at a plank's edge
    # and open a soft groove there. The stiff side dominates where both are (< 1/_STIFF_RATIO
    # error), and a soft default under rigid patches stays one rectangle: Drake's box.
    E = table[name].hydroelastic_modulus
    stiffer = [m for m in names if table[m].hydroelastic_modulus >= _STIFF_RATIO * E]
    # Two similar soft materials meet in a short overlap where both fields add; it closes the
    # gap their zero-pressure faces would leave. Measured on the rig: 2 cm for box fields and
    # 5 cm for the lattice (whose field falls off more gently at a face) go smoothly from one
    # material's sinkage to the other's.
    similar = [m for m in names if m != name and E / _STIFF_RATIO < table[m].hydroelastic_modulus
               < _STIFF_RATIO * E]
    for blend in (_EDGE_OFFSETS[0], _EDGE_OFFSETS[1]):
        points, tets = layer_volume_mesh(xs, ys, mats, name, t, extend_under=stiffer,
                                         blend_with=similar, blend=blend)
        lo, hi = points.min(axis=0), points.max(axis=0)
        rectangle = bool(np.isclose(_signed_volumes(points, tets).sum(), np.prod(hi - lo), rtol=1e-9))
        if rectangle:
            # Drake's own box: its coarse medial-axis mesh is cheaper in contact than the
            # lattice (standing: RTF 0.33 against 0.22).
            shape, X = Box(*(hi - lo)), RigidTransform(0.5 * (lo + hi))
            break
    else:
        shape = Mesh(InMemoryMesh(mesh_file=MemoryFile(vtk_text(points, tets), ".vtk", f"terrain_{name}.vtk")))
        X = RigidTransform()
    gid = plant.RegisterCollisionGeometry(world, X, shape, f"terrain_{name}", _proximity(table[name], config, sap))
    return gid, scn.TerrainBox(name, lo[0], hi[0], lo[1], hi[1], 0.0, t)


def cover_boxes(scenario: scn.Scenario, table: dict) -> list[tuple[int, scn.TerrainBox]]:
    """The soft layer left above each rigid buried object: (object index, box of the surface
    material, 2 d thick) pairs, one per surface tile the object lies under.

    Why: a soft layer of thickness h on rigid ground is stiffer the thinner it is (an elastic
    foundation's stiffness goes as E / h; Drake's compliant box of thickness h has a pressure
    gradient of E / (h / 2) from its top face down to its mid-plane). The surface layer's own
    volume knows nothing of the object inside it: alone it lets a foot sink through the same
    field down to the object's top and then stop (a plate "changes nothing until touched"). The
    cover box, added where the object lies and overlapping the layer, supplies the difference.
    It is 2 d thick (d the depth), so its field rises all the way from the surface to the
    object's top (its mid-plane; the lower half lies inside and under the rigid object, where no
    foot goes), and its modulus is 2 E (1 - d / t) (t the layer's thickness): the two fields add
    to the gradient of a d-thick layer, 2 E / d, so the foot feels the object through the soft
    layer as a real mattress over a plate does (thesis 6.3, experiment 2). At its side faces the
    cover's field falls to zero while the layer's runs on: no soft crack at the object's edge.
    See docs/terrain-physics.md."""
    xs, ys, mats = scn.surface_tiling(scenario)
    t = scenario.layer_thickness
    out = []
    for i, b in enumerate(scenario.buried):
        if not table[b.material].rigid or not 0.0 < b.depth < t:
            continue
        x0, x1 = b.center[0] - b.size[0] / 2, b.center[0] + b.size[0] / 2
        y0, y1 = b.center[1] - b.size[1] / 2, b.center[1] + b.size[1] / 2
        for r in range(len(ys) - 1):
            for c in range(len(xs) - 1):
                m = mats[r, c]
                bx0, bx1, by0, by1 = max(x0, xs[c]), min(x1, xs[c + 1]), max(y0, ys[r]), min(y1, ys[r + 1])
                if table[m].rigid or bx1 - bx0 < 1e-6 or by1 - by0 < 1e-6:
                    continue
                out.append((i, scn.TerrainBox(m, float(bx0), float(bx1), float(by0), float(by1), 0.0,
                                              2.0 * float(b.depth))))
    return out


def _cover_material(material: scn.Material, depth: float, layer: float) -> scn.Material:
    """The cover's share of a d-thick layer (see cover_boxes): modulus 2 E (1 - d/t), and in
    point contact a spring k (t/d - 1) in parallel with the layer's k."""
    return dataclasses.replace(material, hydroelastic_modulus=2.0 * material.hydroelastic_modulus * (1.0 - depth / layer),
                               point_stiffness=material.point_stiffness * (layer / depth - 1.0))


@dataclasses.dataclass
class TerrainGeometry:
    """What the terrain added: geometry ids with the box they stand for (a seamless material
    volume maps to the bounding box of its region) and the material table used."""
    boxes: dict          # GeometryId -> scn.TerrainBox
    materials: dict      # name -> scn.Material


def add_terrain(plant, scenario: scn.Scenario, config: ContactConfig, *, sap: bool = False,
                visual: bool = True) -> TerrainGeometry:
    """Register the scenario's surface boxes and buried objects on the world body."""
    if config.model not in ("hydroelastic", "point"):
        raise ValueError(f"contact model '{config.model}' is unknown (use hydroelastic or point)")
    table = scn.resolve_materials(scenario)
    world = plant.world_body()
    out = {}
    boxes = scn.surface_boxes(scenario) + scn.buried_boxes(scenario)
    seamless = config.seamless and config.model == "hydroelastic"
    soft = set()
    if seamless:
        xs, ys, mats = _padded_tiling(scenario)
        names = sorted(set(mats.ravel()))
        # Rigid materials keep one box per tile: a crack in a plank is as hard as the plank
        # (< 2 mm sinkage), and a box's edge stays hard right up to the edge.
        soft = {m for m in names if not table[m].rigid}
        for name in sorted(soft):
            gid, region = _add_soft_region(plant, world, xs, ys, mats, names, name, table, config, sap,
                                           scenario.layer_thickness)
            out[gid] = region
    for k, b in enumerate(boxes):
        mat = table[b.material]
        shape = Box(b.x1 - b.x0, b.y1 - b.y0, b.thickness)
        X = RigidTransform([0.5 * (b.x0 + b.x1), 0.5 * (b.y0 + b.y1), b.z_top - 0.5 * b.thickness])
        name = f"terrain_{k}_{b.material}" if b.buried_id < 0 else f"buried_{b.buried_id}_{b.material}"
        if not (b.buried_id < 0 and b.material in soft):
            out[plant.RegisterCollisionGeometry(world, X, shape, name, _proximity(mat, config, sap))] = b
        if visual:
            color = np.array(mat.color, float)
            if b.buried_id >= 0:
                color[3] = min(color[3], 0.5)
            plant.RegisterVisualGeometry(world, X, shape, name + "_visual", color)
    if config.buried_cover:
        for k, (i, b) in enumerate(cover_boxes(scenario, table)):
            shape = Box(b.x1 - b.x0, b.y1 - b.y0, b.thickness)
            X = RigidTransform([0.5 * (b.x0 + b.x1), 0.5 * (b.y0 + b.y1), -0.5 * b.thickness])
            mat = _cover_material(table[b.material], 0.5 * b.thickness, scenario.layer_thickness)
            gid = plant.RegisterCollisionGeometry(world, X, shape, f"cover_{i}_{k}_{b.material}",
                                                  _proximity(mat, config, sap))
            out[gid] = b
    return TerrainGeometry(out, table)


def set_foot_contact(plant, scene_graph, foot_geometry_ids, config: ContactConfig, *,
                     sap: bool = False) -> None:
    """Give the sphere feet their contact properties (rigid hydroelastic + friction)."""
    for gid in foot_geometry_ids:
        props = ProximityProperties()
        if config.model == "hydroelastic":
            AddRigidHydroelasticProperties(config.foot_resolution_hint, props)
        AddContactMaterial(dissipation=0.0, point_stiffness=config.foot_point_stiffness,
                           friction=CoulombFriction(FOOT_FRICTION, FOOT_FRICTION), properties=props)
        if sap:
            props.AddProperty("material", "relaxation_time", 0.0)
        scene_graph.AssignRole(plant.get_source_id(), gid, props, RoleAssign.kReplace)


def contact_mesh_shapes(foot_radius: float, shank_radius: float, shank_length: float, down_G=(0.0, 0.0, -1.0),
                        faces: int = fm.FOOT_FACES, shank_sides: int = fm.SHANK_SIDES):
    """The foot's and shank's soft-ground contact meshes (tercap_drake.robot.foot_mesh) as Drake Mesh
    shapes: the foot (``faces`` faces) with a face along ``down_G`` (its stance direction in the
    geometry frame), the shank a ``shank_sides`` prism."""

    def shape(V, F, name):
        return Mesh(InMemoryMesh(mesh_file=MemoryFile(fm.obj_text(V, F), ".obj", name)))
    return (shape(*fm.foot_mesh(foot_radius, down_G, faces), "foot.obj"),
            shape(*fm.shank_mesh(shank_radius, shank_length, shank_sides), "shank.obj"))


def soft_terrain_geometries(terrain_geometry: "TerrainGeometry") -> list:
    """GeometryIds of the terrain made of non-rigid materials."""
    table = terrain_geometry.materials
    return [g for g, box in terrain_geometry.boxes.items() if not table[box.material].rigid]


def split_feet_by_material(scene_graph, soft_terrain, hard_feet, soft_feet) -> None:
    """Collision filters for feet made of two geometries: ``hard_feet`` (the model's spheres)
    meet everything but the soft terrain, ``soft_feet`` (the coarse meshes) only the soft
    terrain."""
    from pydrake.geometry import CollisionFilterDeclaration, GeometrySet, Role
    inspector = scene_graph.model_inspector()
    everything = set(inspector.GetAllGeometryIds(Role.kProximity))
    others = sorted(everything - set(soft_terrain) - set(soft_feet), key=lambda g: g.get_value())
    manager = scene_graph.collision_filter_manager()
    manager.Apply(CollisionFilterDeclaration().ExcludeBetween(GeometrySet(list(hard_feet)), GeometrySet(list(soft_terrain))))
    manager.Apply(CollisionFilterDeclaration().ExcludeBetween(GeometrySet(list(soft_feet)), GeometrySet(others)))
    manager.Apply(CollisionFilterDeclaration().ExcludeWithin(GeometrySet(list(soft_feet))))


def exclude_within_bodies(plant, scene_graph, bodies) -> None:
    """No contact between the collision geometries of one body (the tibia's foot sphere, shank
    and meshes overlap by design). SceneGraph does not filter geometries of one frame by itself:
    without this, each foot reported a point contact of ~12 kN with its own shank, a force that
    cancels on the body (both sides act on it) but showed in the contact results and cost the
    contact solver a constraint per foot."""
    from pydrake.geometry import CollisionFilterDeclaration, GeometrySet
    manager = scene_graph.collision_filter_manager()
    for body in bodies:
        manager.Apply(CollisionFilterDeclaration().ExcludeWithin(
            GeometrySet(list(plant.GetCollisionGeometriesForBody(body)))))


def uses_contact_meshes(config: ContactConfig) -> bool:
    if config.foot_geometry not in FOOT_GEOMETRIES:
        raise ValueError(f"foot geometry '{config.foot_geometry}' is unknown (use {' or '.join(FOOT_GEOMETRIES)})")
    return config.model == "hydroelastic" and config.foot_geometry == "mesh"


def set_chassis_contact(plant, scene_graph, geometry_ids, *, sap: bool = False) -> None:
    for gid in geometry_ids:
        props = ProximityProperties()
        AddContactMaterial(dissipation=1.0, point_stiffness=1.0e5,
                           friction=CoulombFriction(0.6, 0.6), properties=props)
        if sap:
            props.AddProperty("material", "relaxation_time", 0.01)
        scene_graph.AssignRole(plant.get_source_id(), gid, props, RoleAssign.kReplace)
