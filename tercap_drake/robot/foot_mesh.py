"""Coarse contact meshes of the Daisy's foot ball and lower shank for soft terrain.

Stage: robot (simulation geometry; pure numpy, no Drake). The SDFormat model describes the foot
as a 0.05 m sphere and the lower shank as a 0.02 m cylinder. Drake's hydroelastic contact
tessellates both by ``resolution_hint``, and every tessellation triangle that dips into the soft
layer becomes at least one contact constraint of the solver: at the 5 mm hint a foot in the
mattress makes ~500-600 constraints, and the contact solver is ~70 % of a walking step.

What a soft layer reads of a rigid body is little. In a compliant layer whose pressure grows
linearly with depth (Drake's box field, p = E z / (H / 2)), the net normal force on a closed body
is E / (H / 2) times its submerged volume (the divergence theorem: a buoyancy law). A coarse
polyhedron with the *same volume* as the sphere therefore sinks as deep as the sphere and feels
the same force-displacement slope, within a few per cent, with 20 faces instead of hundreds:

* the foot in soft ground: an icosahedron scaled to the sphere's volume, one face pointing along
  the direction in which the foot meets the ground when the leg stands (``down``);
* the shank: a prism with the cylinder's cross-section area (so its volume).

Where a polyhedron is wrong is rolling on *rigid* ground: its lowest point jumps between faces
and vertices by millimetres, which the rigid checks (millimetre thresholds) would read. So the
simulation keeps the model's fine sphere for rigid materials and uses the icosahedron only
against soft ones (collision filters, ``sim_robot``); ``benchmarks/contact_settings.py``
measures both against the fine sphere everywhere.
"""

from __future__ import annotations

import numpy as np

# The defaults of sim.contact.soft_foot_faces and sim.contact.shank_sides (benchmarks/contact_settings.py
# chose them: 6, 4 and 3 shank sides read alike, 4 and 3 run alike; 8 foot faces read the mattress soft).
FOOT_FACES = 20
SHANK_SIDES = 4


def icosahedron() -> tuple[np.ndarray, np.ndarray]:
    """Unit icosahedron: vertices (12, 3) on the unit sphere, outward triangles (20, 3)."""
    t = (1 + 5 ** 0.5) / 2
    V = np.array([(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t), (0, -1, -t),
                  (0, 1, -t), (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)], float)
    F = np.array([(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4),
                  (11, 10, 2), (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8), (3, 8, 9),
                  (4, 9, 5), (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1)])
    return V / np.linalg.norm(V, axis=1, keepdims=True), F


def octahedron() -> tuple[np.ndarray, np.ndarray]:
    """Unit octahedron: vertices (6, 3) on the unit sphere, outward triangles (8, 3)."""
    V = np.array([(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)], float)
    F = np.array([(0, 2, 4), (2, 1, 4), (1, 3, 4), (3, 0, 4), (2, 0, 5), (1, 2, 5), (3, 1, 5), (0, 3, 5)])
    return V, F


#: The foot's soft-ground polyhedron by its number of faces (``sim.contact.soft_foot_faces``).
FOOT_POLYHEDRA = {20: icosahedron, 8: octahedron}


def mesh_volume(V: np.ndarray, F: np.ndarray) -> float:
    """Enclosed volume of a closed, outward-oriented triangle mesh."""
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def _rotation_taking(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The smallest rotation taking unit vector u onto unit vector v (Rodrigues)."""
    u, v = u / np.linalg.norm(u), v / np.linalg.norm(v)
    axis, c = np.cross(u, v), float(u @ v)
    if np.linalg.norm(axis) < 1e-12:
        if c > 0:
            return np.eye(3)
        perp = np.cross(u, [1.0, 0.0, 0.0] if abs(u[0]) < 0.9 else [0.0, 1.0, 0.0])
        perp /= np.linalg.norm(perp)
        return 2.0 * np.outer(perp, perp) - np.eye(3)   # half turn about a perpendicular axis
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + K + K @ K / (1.0 + c)


def foot_mesh(radius: float, down=(0.0, 0.0, -1.0), faces: int = FOOT_FACES) -> tuple[np.ndarray, np.ndarray]:
    """The foot's soft-ground contact mesh, centred on the ball's centre: an icosahedron (or with
    ``faces`` 8 an octahedron) with the volume of a sphere of ``radius``, a face's normal along
    ``down`` (in the mesh's frame)."""
    if faces not in FOOT_POLYHEDRA:
        raise ValueError(f"soft foot mesh: {faces} faces is not one of {sorted(FOOT_POLYHEDRA)}")
    V, F = FOOT_POLYHEDRA[faces]()
    V = V * (4.0 / 3.0 * np.pi / mesh_volume(V, F)) ** (1.0 / 3.0) * radius
    a, b, c = V[F[0, 0]], V[F[0, 1]], V[F[0, 2]]
    R = _rotation_taking(np.cross(b - a, c - a), np.asarray(down, float))
    return V @ R.T, F


def shank_mesh(radius: float, length: float, sides: int = SHANK_SIDES) -> tuple[np.ndarray, np.ndarray]:
    """A closed ``sides``-gon prism along z, centred, with the cross-section area (so the volume)
    of a cylinder of ``radius`` and ``length``."""
    if int(sides) != sides or sides < 3:
        raise ValueError(f"shank mesh: a prism needs at least 3 sides, got {sides}")
    sides = int(sides)
    a = radius * np.sqrt(2 * np.pi / (sides * np.sin(2 * np.pi / sides)))
    ang = 2 * np.pi * np.arange(sides) / sides
    ring = np.column_stack([a * np.cos(ang), a * np.sin(ang)])
    V = np.vstack([np.column_stack([ring, np.full(sides, -0.5 * length)]),
                   np.column_stack([ring, np.full(sides, 0.5 * length)])])
    F = []
    n = sides
    for i in range(n):
        j = (i + 1) % n
        F += [(i, j, n + j), (i, n + j, n + i)]
    for i in range(1, n - 1):
        F += [(0, i + 1, i), (n, n + i, n + i + 1)]
    return V, np.array(F)


def support_height(V: np.ndarray, direction) -> float:
    """How far the mesh reaches along ``direction`` from its origin (its bottom, for down)."""
    u = np.asarray(direction, float)
    return float(np.max(V @ (u / np.linalg.norm(u))))


def obj_text(V: np.ndarray, F: np.ndarray) -> str:
    """Wavefront OBJ of a triangle mesh (what Drake reads for a Mesh shape)."""
    return ("".join(f"v {x:.9g} {y:.9g} {z:.9g}\n" for x, y, z in V)
            + "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in F))
