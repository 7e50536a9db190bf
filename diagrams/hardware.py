"""Hardware diagram: the HEBI Daisy (``hardware_interface.hebi_system``) as the robot block of the
TerCAP pipeline (``diagrams.pipeline``). Only wiring lives here.

Localisation on the robot (``perception.localisation``): ``odometry`` (the default here) is the
vision-denied leg odometry with the chassis orientation from the base modules' IMUs; ``camera``
exports an input port ``X_OP`` for an external pose source (a T265 driver system) feeding the
frame chain of eq. 1. There is no ``truth`` on a real robot. Meshcat, when given, shows a model
of the robot driven by the measured joints and X_MB, and the live map.

Run it with ``Simulator.set_target_realtime_rate(1.0)`` (``build`` does): the HEBI system polls
feedback and sends commands in its periodic event, on the wall clock.
"""

import numpy as np
from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams, Role, SceneGraph
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import BasicVector, LeafSystem
from pydrake.common.value import AbstractValue
from pydrake.systems.rendering import MultibodyPositionToGeometryPose

from tercap_drake.diagrams.pipeline import ScenarioPipelineDiagram
from tercap_drake.hardware_interface.hebi_system import HebiHardwareSystem
from tercap_drake.robot import daisy as d
from tercap_drake.robot import daisy_model
from tercap_drake.config import ConfigError


class _MeasuredPose(LeafSystem):
    """q (18) and X_MB -> the display plant's positions (floating base quaternion, xyz, joints)."""

    def __init__(self, plant, q_index):
        super().__init__()
        self._nq = plant.num_positions()
        self._qi = np.asarray(q_index)
        self._q = self.DeclareVectorInputPort("q", d.NUM_JOINTS)
        self._X = self.DeclareAbstractInputPort("X_MB", AbstractValue.Make(RigidTransform()))
        self.DeclareVectorOutputPort("positions", self._nq, self.CalcPositions)

    def CalcPositions(self, context, out: BasicVector):
        x = np.zeros(self._nq)
        X = self._X.Eval(context)
        x[:4] = X.rotation().ToQuaternion().wxyz()
        x[4:7] = X.translation()
        x[self._qi] = self._q.Eval(context)
        out.SetFromVector(x)


class HardwareDiagram(ScenarioPipelineDiagram):
    """``group``: a hebi-py group (``connect_daisy`` for the robot, ``make_imitation_group`` for
    a stand-in). ``scenario`` supplies the arena (map grid, planner bounds) and the start pose
    the odometry begins from."""

    planner_clock = "wall"  # a replan reaches the gait when it is done; the loop never waits

    def __init__(self, group, scenario, config, *, meshcat=None, perception: bool = True,
                 info=None, event_sink=None):
        self.group, self.scenario, self.info, self.event_sink = group, scenario, info, event_sink
        if config.perception.localisation == "truth":
            raise ConfigError("perception.localisation: 'truth' exists only in simulation "
                              "(use odometry, or camera with an external pose source on X_OP)")
        super().__init__(config, meshcat=meshcat, perception=perception)

    def _add_robot(self):
        return self.builder.AddNamedSystem("robot", HebiHardwareSystem(
            self.group, self.config.hardware, info=self.info, event_sink=self.event_sink))

    def _feedforward_needed(self) -> bool:
        return False  # the HEBI system reads an unconnected tau_feedforward as zero

    def _add_localisation(self, pcfg):
        source = pcfg.localisation if pcfg is not None else "odometry"
        if source == "camera":
            port = self._add_camera_chain(pcfg, None)
            return port
        pcfg = pcfg or self.config.perception
        return self._add_leg_odometry(pcfg, [*self.scenario.start.xy, d.NOMINAL_BODY_HEIGHT],
                                      self.scenario.start.yaw)

    def _add_camera_chain(self, pcfg, X_OP_port):
        from tercap_drake.perception.localisation import Localisation
        loc = self.builder.AddNamedSystem("localisation", Localisation(pcfg.frames))
        self.builder.ExportInput(loc.GetInputPort("X_OP"), "X_OP")
        self.localisation = loc
        return loc.GetOutputPort("X_MB")

    def _add_visualizer(self) -> None:
        if self.meshcat is None:
            return
        b = self.builder
        scene_graph = b.AddNamedSystem("display_scene_graph", SceneGraph())
        plant = MultibodyPlant(0.0)
        plant.RegisterAsSourceForSceneGraph(scene_graph)
        Parser(plant).AddModels(str(daisy_model.MODEL_PATH))
        plant.Finalize()
        q_index = [plant.GetJointByName(n).position_start() for n in d.joint_names()]
        pose = b.AddNamedSystem("measured_pose", _MeasuredPose(plant, q_index))
        to_geometry = b.AddNamedSystem("display_pose", MultibodyPositionToGeometryPose(plant, input_multibody_state=False))
        b.Connect(self.robot.GetOutputPort("q"), pose.GetInputPort("q"))
        b.Connect(self.X_MB_port, pose.GetInputPort("X_MB"))
        b.Connect(pose.get_output_port(), to_geometry.get_input_port())
        b.Connect(to_geometry.get_output_port(), scene_graph.get_source_pose_port(plant.get_source_id()))
        self.display_plant = plant
        self.visualizer = MeshcatVisualizer.AddToBuilder(
            b, scene_graph, self.meshcat, MeshcatVisualizerParams(publish_period=1 / 20, role=Role.kIllustration))

    def build(self):
        self.diagram = self.builder.Build()
        self.simulator = Simulator(self.diagram)
        self.simulator.set_target_realtime_rate(1.0)
        return self.diagram, self.simulator
