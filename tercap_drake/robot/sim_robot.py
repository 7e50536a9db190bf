"""The simulated Daisy: MultibodyPlant + SceneGraph + terrain, behind the robot block's ports.

Stage: robot (simulation). The block is a Drake ``Diagram`` with the same ports as the hardware
system (``hardware_interface.hebi_system``), so swapping one for the other changes one block:

* inputs ``desired_state`` (36 = [q_d; v_d], model joint order) feeding the actuators' implicit
  PD controllers (HEBI's position/velocity control), ``tau_feedforward`` (18, optional);
* outputs ``q``, ``v``, ``tau`` (18; ``tau`` is the total joint actuation, what a HEBI module
  reports as effort), ``body_orientation`` (4, w x y z of the chassis in W, as an IMU would give);
* simulation-only outputs: ``X_WB`` (ground-truth chassis pose), ``contact_results``,
  ``query_object`` (for visualisers), ``plant_state``.
"""

import dataclasses

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.common.value import AbstractValue
from pydrake.geometry import ProximityProperties
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import (
    AddMultibodyPlant,
    MultibodyPlantConfig,
)
from pydrake.multibody.tree import PdControllerGains
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import MatrixGain

from tercap_drake.config import field
from tercap_drake.perception.contact import foot_forces_W
from tercap_drake.robot import daisy as d
from tercap_drake.robot import daisy_model, terrain
from tercap_drake.robot import scenario as scn


@dataclasses.dataclass
class SimConfig:
    """Physics settings. Defaults are the fastest whose foot sinkage on every preset stays
    within 10% of a fine reference (benchmarks/contact_settings.py)."""
    time_step: float = field(0.004, rule="positive", max=0.1)
    discrete_contact_approximation: str = "lagged"   # lagged | sap | similar
    contact: terrain.ContactConfig = dataclasses.field(default_factory=terrain.ContactConfig)
    kp: list[float] = field(factory=lambda: list(daisy_model.DEFAULT_KP), rule="non-negative")
    kd: list[float] = field(factory=lambda: list(daisy_model.DEFAULT_KD), rule="non-negative")
    initial_height: float = -1.0  # chassis height at t = 0 [m]; < 0: feet just touching z = 0


@dataclasses.dataclass
class RobotHandles:
    """Things the diagram builders need beyond the ports."""
    plant: object
    scene_graph: object
    model: object
    terrain: terrain.TerrainGeometry
    foot_bodies: list            # BodyIndex of the tibia carrying each foot, leg order
    foot_geometries: list        # GeometryId of each foot sphere
    shank_geometries: list       # GeometryId of each lower-shank cylinder
    chassis_geometries: list
    joint_q_index: np.ndarray    # plant q index of each model joint
    joint_v_index: np.ndarray
    soft_foot_geometries: list = dataclasses.field(default_factory=list)  # the feet in soft ground (or [])

    @property
    def leg_of_geometry(self) -> dict:
        out = {g: leg for leg, gs in enumerate(zip(self.foot_geometries, self.shank_geometries)) for g in gs}
        out.update({g: leg for leg, g in enumerate(self.soft_foot_geometries)})
        return out


class ChassisPose(LeafSystem):
    """Plant state -> ``X_WB``, the chassis pose (ground truth; read by the simulated tracking
    camera at its rate, not every tick)."""

    def __init__(self, plant):
        super().__init__()
        self._state = self.DeclareVectorInputPort("plant_state", plant.num_positions() + plant.num_velocities())
        self.DeclareAbstractOutputPort("X_WB", lambda: AbstractValue.Make(RigidTransform()),
                                       self.CalcX_WB, prerequisites_of_calc={self._state.ticket()})

    def CalcX_WB(self, context, out):
        x = self._state.Eval(context)
        quat = x[:4] / np.linalg.norm(x[:4])
        out.set_value(RigidTransform(Quaternion(quat), x[4:7]))


def _selector(rows: np.ndarray, n: int) -> np.ndarray:
    """Matrix picking ``rows`` out of a vector of size ``n`` (a MatrixGain: the selection runs in
    C++, so reading q and v every tick costs no Python call)."""
    D = np.zeros((len(rows), n))
    D[np.arange(len(rows)), rows] = 1.0
    return D


def _add_soft_feet(plant, scene_graph, foot_bodies, foot_geoms, shank_geoms, contact: terrain.ContactConfig) -> None:
    """Coarse contact meshes for soft ground (tercap_drake.robot.foot_mesh): a second foot geometry per
    leg, an icosahedron with a face along the direction in which that foot meets the ground at
    the nominal stance (``L{n}_foot_soft``), and the shank cylinder as a prism; collision filters
    (terrain.split_feet_by_material) give rigid terrain the model's sphere and soft terrain the
    icosahedron."""
    inspector = scene_graph.model_inspector()
    source = plant.get_source_id()
    q0 = d.nominal_joint_positions()
    for leg, (body, foot, shank) in enumerate(zip(foot_bodies, foot_geoms, shank_geoms)):
        X_TG = inspector.GetPoseInFrame(foot)
        R_BT = d.tibia_rotation(leg, q0[d.leg_slice(leg)])
        down_G = (R_BT @ X_TG.rotation().matrix()).T @ np.array([0.0, 0.0, -1.0])
        foot_shape, shank_shape = terrain.contact_mesh_shapes(
            d.FOOT_RADIUS, daisy_model.SHANK_RADIUS, daisy_model.SHANK_LENGTH, down_G,
            contact.soft_foot_faces, contact.shank_sides)
        scene_graph.ChangeShape(source, shank, shank_shape)
        plant.RegisterCollisionGeometry(plant.get_body(body), X_TG, foot_shape, f"L{leg + 1}_foot_soft",
                                        ProximityProperties())


def initial_chassis_height(sc: scn.Scenario) -> float:
    """Chassis height that puts the nominal feet's bottoms on the surface z = 0."""
    return d.NOMINAL_BODY_HEIGHT


def build_simulated_daisy(scenario: scn.Scenario, config: SimConfig):
    """The robot block as a Diagram, and the handles the pipeline builders need."""
    approx = config.discrete_contact_approximation
    if approx not in ("lagged", "sap", "similar"):
        raise ValueError(f"discrete_contact_approximation '{approx}' is unknown (lagged, sap, similar);"
                         " TAMSI silently disables the implicit PD controllers")
    builder = DiagramBuilder()
    plant_config = MultibodyPlantConfig(
        time_step=config.time_step,
        contact_model="hydroelastic_with_fallback" if config.contact.model == "hydroelastic" else "point",
        discrete_contact_approximation=approx)
    plant, scene_graph = AddMultibodyPlant(plant_config, builder)
    model = Parser(plant).AddModels(str(daisy_model.MODEL_PATH))[0]
    sap = approx == "sap"
    terrain_geometry = terrain.add_terrain(plant, scenario, config.contact, sap=sap)
    inspector = scene_graph.model_inspector()
    foot_bodies = [plant.GetBodyByName(f"L{leg + 1}_tibia", model).index() for leg in range(d.NUM_LEGS)]

    def collision_geometries(suffix: str) -> list:
        # Looked up afresh each time: pybind hands out references into the plant's own vector of
        # a body's geometries, which registering another geometry on that body reallocates.
        out = []
        for leg, b in enumerate(foot_bodies):
            named = {inspector.GetName(g).split("::")[-1]: g for g in plant.GetCollisionGeometriesForBody(plant.get_body(b))}
            out.append(named[f"L{leg + 1}_{suffix}"])
        return out

    if terrain.uses_contact_meshes(config.contact):
        _add_soft_feet(plant, scene_graph, foot_bodies, collision_geometries("foot"), collision_geometries("shank"),
                       config.contact)
    foot_geoms, shank_geoms = collision_geometries("foot"), collision_geometries("shank")
    soft_feet = collision_geometries("foot_soft") if terrain.uses_contact_meshes(config.contact) else []
    chassis_geoms = list(plant.GetCollisionGeometriesForBody(plant.GetBodyByName("chassis", model)))
    terrain.set_foot_contact(plant, scene_graph, foot_geoms + shank_geoms + soft_feet, config.contact, sap=sap)
    if soft_feet:
        terrain.split_feet_by_material(scene_graph, terrain.soft_terrain_geometries(terrain_geometry),
                                       foot_geoms, soft_feet)
    terrain.set_chassis_contact(plant, scene_graph, chassis_geoms, sap=sap)
    terrain.exclude_within_bodies(plant, scene_graph, [plant.get_body(b) for b in foot_bodies])
    names = d.joint_names()
    for i, name in enumerate(names):
        act = plant.GetJointActuatorByName(name, model)
        j = i % d.JOINTS_PER_LEG
        act.set_controller_gains(PdControllerGains(p=config.kp[j], d=config.kd[j]))
    plant.Finalize()
    q_index = np.array([plant.GetJointByName(n, model).position_start() for n in names])
    v_index = np.array([plant.GetJointByName(n, model).velocity_start() for n in names])
    # The desired-state port is in actuator order; the model declares actuators in joint order.
    for i, name in enumerate(names):
        assert plant.GetJointActuatorByName(name, model).input_start() == i
    assert plant.GetBodyByName("chassis", model).floating_positions_start() == 0

    # What a HEBI module reports: joint positions and velocities (model joint order), efforts
    # (the total actuation, the actuators being declared in joint order), and the IMU's chassis
    # orientation (the floating base's quaternion w x y z, kept unit by the plant).
    nx = plant.num_positions() + plant.num_velocities()
    selections = {"q": q_index, "v": v_index + plant.num_positions(), "body_orientation": np.arange(4)}
    for port, rows in selections.items():
        gain = builder.AddNamedSystem(f"measured_{port}", MatrixGain(_selector(rows, nx)))
        builder.Connect(plant.get_state_output_port(), gain.get_input_port())
        builder.ExportOutput(gain.get_output_port(), port)
    builder.ExportOutput(plant.get_net_actuation_output_port(model), "tau")
    pose = builder.AddNamedSystem("chassis_pose", ChassisPose(plant))
    builder.Connect(plant.get_state_output_port(), pose.GetInputPort("plant_state"))
    builder.ExportOutput(pose.GetOutputPort("X_WB"), "X_WB")
    builder.ExportInput(plant.get_desired_state_input_port(model), "desired_state")
    builder.ExportInput(plant.get_actuation_input_port(model), "tau_feedforward")
    builder.ExportOutput(plant.get_contact_results_output_port(), "contact_results")
    builder.ExportOutput(scene_graph.get_query_output_port(), "query_object")
    builder.ExportOutput(plant.get_state_output_port(), "plant_state")
    diagram = builder.Build()
    diagram.set_name("simulated_daisy")
    handles = RobotHandles(plant, scene_graph, model, terrain_geometry, foot_bodies, foot_geoms,
                           shank_geoms, chassis_geoms, q_index, v_index, soft_feet)
    return diagram, handles


def set_initial_state(handles: RobotHandles, root_context, scenario: scn.Scenario,
                      config: SimConfig, q_joints: np.ndarray | None = None) -> None:
    """Put the chassis over the scenario's start pose with the nominal stance, at rest."""
    plant = handles.plant
    pc = plant.GetMyMutableContextFromRoot(root_context)
    q_joints = d.nominal_joint_positions() if q_joints is None else np.asarray(q_joints)
    z = config.initial_height if config.initial_height >= 0 else initial_chassis_height(scenario)
    yaw = scenario.start.yaw
    X_WB = RigidTransform(RollPitchYaw(0, 0, yaw), [scenario.start.xy[0], scenario.start.xy[1], z])
    plant.SetFreeBodyPose(pc, plant.GetBodyByName("chassis", handles.model), X_WB)
    q = plant.GetPositions(pc)
    q[handles.joint_q_index] = q_joints
    plant.SetPositions(pc, q)
    plant.SetVelocities(pc, np.zeros(plant.num_velocities()))


def foot_contact_forces_W(contact_results, handles: RobotHandles) -> np.ndarray:
    """Force of the terrain on each leg's foot and shank in W (6x3), from Drake's contact
    results: ground truth for the observer (simulation only)."""
    return foot_forces_W(contact_results, handles.leg_of_geometry)


def chassis_in_contact(contact_results, handles: RobotHandles) -> bool:
    """True when the chassis box touches anything (the robot fell)."""
    chassis = handles.plant.GetBodyByName("chassis", handles.model).index()
    for i in range(contact_results.num_point_pair_contacts()):
        info = contact_results.point_pair_contact_info(i)
        if chassis in (info.bodyA_index(), info.bodyB_index()):
            return True
    return False
