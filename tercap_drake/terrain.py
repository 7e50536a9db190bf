"""Terrain geometry in Drake: a scenario's boxes as compliant hydroelastic (or point) contact.

Stage: simulated world (Drake MultibodyPlant / SceneGraph only; no pipeline logic). Builds on
``tercap_drake.scenario`` for the layout and on ``models/materials.yaml`` for the materials.

* Hydroelastic mode: every terrain box is compliant with its material's modulus; the feet are
  rigid hydroelastic spheres whose ``resolution_hint`` sets accuracy and cost. The chassis has no
  hydroelastic representation, so a fallen chassis meets the ground through point contact.
* Point mode: every contact is a point contact with the material's ``point_stiffness``: a fast,
  linear-spring variant of the same terrain.
"""

import dataclasses

import numpy as np
from pydrake.geometry import (
    AddCompliantHydroelasticProperties,
    AddContactMaterial,
    AddRigidHydroelasticProperties,
    Box,
    ProximityProperties,
    RoleAssign,
)
from pydrake.math import RigidTransform
from pydrake.multibody.plant import CoulombFriction

from tercap_drake import scenario as scn

FOOT_FRICTION = 1.0


@dataclasses.dataclass
class ContactConfig:
    """Contact model of the simulation (chosen by benchmarks/contact_settings.py)."""
    model: str = "hydroelastic"          # "hydroelastic" | "point"
    foot_resolution_hint: float = 0.005   # [m] tessellation of the rigid sphere feet
    foot_point_stiffness: float = 1.0e6   # feet's own share in point contact (combined in series)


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


@dataclasses.dataclass
class TerrainGeometry:
    """What the terrain added: geometry ids with their box description (for ground truth and
    contact attribution) and the material table used."""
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
    for k, b in enumerate(boxes):
        mat = table[b.material]
        shape = Box(b.x1 - b.x0, b.y1 - b.y0, b.thickness)
        X = RigidTransform([0.5 * (b.x0 + b.x1), 0.5 * (b.y0 + b.y1), b.z_top - 0.5 * b.thickness])
        name = f"terrain_{k}_{b.material}" if b.buried_id < 0 else f"buried_{b.buried_id}_{b.material}"
        gid = plant.RegisterCollisionGeometry(world, X, shape, name, _proximity(mat, config, sap))
        out[gid] = b
        if visual:
            color = np.array(mat.color, float)
            if b.buried_id >= 0:
                color[3] = min(color[3], 0.5)
            plant.RegisterVisualGeometry(world, X, shape, name + "_visual", color)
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


def set_chassis_contact(plant, scene_graph, geometry_ids, *, sap: bool = False) -> None:
    for gid in geometry_ids:
        props = ProximityProperties()
        AddContactMaterial(dissipation=1.0, point_stiffness=1.0e5,
                           friction=CoulombFriction(0.6, 0.6), properties=props)
        if sap:
            props.AddProperty("material", "relaxation_time", 0.01)
        scene_graph.AssignRole(plant.get_source_id(), gid, props, RoleAssign.kReplace)
