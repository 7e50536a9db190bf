"""Foot sinkage rig: one Daisy foot pressed into a terrain material with a known load.

Stage: simulated world (calibration and benchmarks). A 0.05 m sphere on a vertical prismatic
joint carries a dead load (the share of the robot's weight a stance foot carries) onto a patch of
one material, with the same contact settings as the full simulation. It answers "how deep does a
foot sink in this material with these settings", which is what the material presets are
calibrated on and what ``benchmarks/contact_settings.py`` compares between settings.
"""

import dataclasses
import time

import numpy as np
from pydrake.geometry import Cylinder, Sphere
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.multibody.tree import (
    FixedOffsetFrame,
    PrismaticJoint,
    SpatialInertia,
    UnitInertia,
)
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from tercap_drake.robot import daisy as d
from tercap_drake.robot import daisy_model, sim_robot, terrain
from tercap_drake.robot import scenario as scn

TRIPOD_LOAD_N = d.ROBOT_MASS * d.GRAVITY / 3.0


@dataclasses.dataclass
class SinkageResult:
    material: str
    load_n: float
    sinkage_m: float          # depth of the sphere's bottom below the surface at rest
    wall_time_s: float
    sim_time_s: float


_SIM = sim_robot.SimConfig()


def foot_sinkage(material: str, load_n: float = TRIPOD_LOAD_N, *, time_step: float = _SIM.time_step,
                 resolution_hint: float = _SIM.contact.foot_resolution_hint,
                 foot_geometry: str = _SIM.contact.foot_geometry,
                 soft_foot_faces: int = _SIM.contact.soft_foot_faces, shank_sides: int = _SIM.contact.shank_sides,

                 approximation: str = _SIM.discrete_contact_approximation,
                 contact_model: str = "hydroelastic", settle_s: float = 1.5,
                 buried_depth: float | None = None, layer_thickness: float = scn.Scenario.layer_thickness,
                 materials: dict | None = None, patches=None, foot_xy=(0.5, 0.5),
                 seamless: bool = True, buried_cover: bool = True) -> SinkageResult:
    """Static sinkage of one foot under ``load_n`` on a 1 m patch of ``material`` (contact
    settings default to the simulation's, SimConfig).

    With ``buried_depth`` a plate lies under the patch with its top that far below the surface.
    ``patches`` (scenario patches) and ``foot_xy`` place the foot on a layout, e.g. on the edge
    between two patches.
    """
    sc = scn.Scenario(name="rig", arena=scn.Arena(size=[1.0, 1.0], margin=0.0), layer_thickness=layer_thickness,
                      default_material=material, floor_margin=0.0, start=scn.Start(xy=[0.5, 0.5]))
    if buried_depth is not None:
        sc.buried = [scn.Buried(material="plate", center=[0.5, 0.5], size=[0.4, 0.4], depth=buried_depth)]
    if materials:
        sc.materials = materials
    if patches:
        sc.patches = list(patches)
    builder = DiagramBuilder()
    cfg = MultibodyPlantConfig(time_step=time_step, discrete_contact_approximation=approximation,
                               contact_model="hydroelastic_with_fallback" if contact_model == "hydroelastic" else "point")
    plant, scene_graph = AddMultibodyPlant(cfg, builder)
    contact = terrain.ContactConfig(model=contact_model, foot_resolution_hint=resolution_hint, seamless=seamless,
                                    foot_geometry=foot_geometry, buried_cover=buried_cover,
                                    soft_foot_faces=soft_foot_faces, shank_sides=shank_sides)
    sap = approximation == "sap"
    geometry = terrain.add_terrain(plant, sc, contact, sap=sap, visual=False)
    mass = load_n / d.GRAVITY
    body = plant.AddRigidBody("foot", SpatialInertia(mass, np.zeros(3), UnitInertia.SolidSphere(d.FOOT_RADIUS)))
    # The foot ball and, above it, the lower shank (as on the robot, here vertical); with contact
    # meshes, also the ball's soft-ground mesh, filtered as on the robot (sim_robot).
    props = terrain._proximity(scn.Material(), contact, sap)
    shank_shape = Cylinder(daisy_model.SHANK_RADIUS, daisy_model.SHANK_LENGTH)
    soft = terrain.uses_contact_meshes(contact)
    if soft:
        soft_foot, shank_shape = terrain.contact_mesh_shapes(d.FOOT_RADIUS, daisy_model.SHANK_RADIUS,
                                                             daisy_model.SHANK_LENGTH, faces=contact.soft_foot_faces,
                                                             shank_sides=contact.shank_sides)
    gids = [plant.RegisterCollisionGeometry(body, RigidTransform(), Sphere(d.FOOT_RADIUS), "foot", props),
            plant.RegisterCollisionGeometry(body, RigidTransform([0, 0, 0.5 * daisy_model.SHANK_LENGTH]),
                                            shank_shape, "shank", props)]
    if soft:
        gids.append(plant.RegisterCollisionGeometry(body, RigidTransform(), soft_foot, "foot_soft", props))
    rig = plant.AddFrame(FixedOffsetFrame("rig", plant.world_frame(), RigidTransform([foot_xy[0], foot_xy[1], 0.0])))
    plant.AddJoint(PrismaticJoint("slide", rig, body.body_frame(), [0, 0, 1]))
    terrain.set_foot_contact(plant, scene_graph, gids, contact, sap=sap)
    if soft:
        terrain.split_feet_by_material(scene_graph, terrain.soft_terrain_geometries(geometry), gids[:1], gids[2:])
    plant.Finalize()
    diagram = builder.Build()
    sim = Simulator(diagram)
    pc = plant.GetMyMutableContextFromRoot(sim.get_mutable_context())
    plant.SetPositions(pc, [d.FOOT_RADIUS])
    t0 = time.time()
    sim.AdvanceTo(settle_s)
    z = plant.GetPositions(plant.GetMyContextFromRoot(sim.get_context()))[0]
    return SinkageResult(material, load_n, float(d.FOOT_RADIUS - z), time.time() - t0, settle_s)


def static_stiffness(material: str, loads=(10.0, 20.0, 35.0, 50.0, TRIPOD_LOAD_N), **kw) -> float:
    """Least-squares slope of load against sinkage [N/m] for loads up to the tripod-stance
    load: the stiffness a foot "perceives" when pressed quasi-statically (what the presets are
    calibrated on; thesis 5.4.3 fits force against displacement the same way)."""
    sink = [foot_sinkage(material, f, **kw).sinkage_m for f in loads]
    return float(np.polyfit(sink, loads, 1)[0])
