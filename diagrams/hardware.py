"""The HEBI Daisy (``hardware_interface.hebi_system``) as the robot block of the pipeline
(wiring only; DESIGN: diagrams/).

Localisation on the robot (``perception.localisation``): ``odometry`` is the vision-denied leg
odometry with the chassis orientation from the base modules' IMUs; ``camera`` exports an input
port ``X_OP`` for an external pose source feeding the frame chain of eq. 1. There is no ``truth``
on a real robot. Meshcat, when given, shows a model of the robot driven by the measured joints
and X_MB (:func:`AddMeasuredRobotVisualizer`), and the live map.

Build it with ``Pipeline.Build(realtime_rate=1.0)``: the HEBI system polls feedback and sends
commands in its periodic event, on the wall clock; replans reach the gait when they are ready.
"""

import numpy as np
from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams, Role, SceneGraph
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import BasicVector, LeafSystem
from pydrake.common.value import AbstractValue
from pydrake.systems.rendering import MultibodyPositionToGeometryPose

from tercap_drake.diagrams.pipeline import Pipeline
from tercap_drake.hardware_interface.hebi_system import HebiHardwareSystem
from tercap_drake.robot import daisy as d
from tercap_drake.robot import daisy_model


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


def AddHebiDaisy(pipe: Pipeline, group, config, *, scenario=None, info=None, event_sink=None, clock=None):
    """The HEBI system on ``group`` (``connect_daisy`` for the robot, ``make_imitation_group`` or a
    software-in-the-loop group as stand-ins) as ``pipe.robot``; ``scenario`` gives the arena (map
    grid, planner bounds) and the pose the odometry starts from."""
    pipe.robot = pipe.builder.AddNamedSystem("robot", HebiHardwareSystem(group, config, info=info,
                                                                         event_sink=event_sink, clock=clock))
    pipe.robot_kind, pipe.scenario = "hardware", scenario
    return pipe.robot


def AddMeasuredRobotVisualizer(pipe: Pipeline, publish_period: float = 1 / 20):
    """A display model of the Daisy driven by the measured joints and X_MB, in Meshcat."""
    if pipe.meshcat is None:
        return None
    b = pipe.builder
    scene_graph = b.AddNamedSystem("display_scene_graph", SceneGraph())
    plant = MultibodyPlant(0.0)
    plant.RegisterAsSourceForSceneGraph(scene_graph)
    Parser(plant).AddModels(str(daisy_model.MODEL_PATH))
    plant.Finalize()
    q_index = [plant.GetJointByName(n).position_start() for n in d.joint_names()]
    pose = b.AddNamedSystem("measured_pose", _MeasuredPose(plant, q_index))
    to_geometry = b.AddNamedSystem("display_pose", MultibodyPositionToGeometryPose(plant, input_multibody_state=False))
    b.Connect(pipe.robot.GetOutputPort("q"), pose.GetInputPort("q"))
    b.Connect(pipe.X_MB_port, pose.GetInputPort("X_MB"))
    b.Connect(pose.get_output_port(), to_geometry.get_input_port())
    b.Connect(to_geometry.get_output_port(), scene_graph.get_source_pose_port(plant.get_source_id()))
    pipe.visualizer = MeshcatVisualizer.AddToBuilder(
        b, scene_graph, pipe.meshcat, MeshcatVisualizerParams(publish_period=publish_period, role=Role.kIllustration))
    return pipe.visualizer
