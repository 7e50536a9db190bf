"""Simulation diagram builder: the simulated Daisy with the TerCAP stages wired around it.

Only wiring lives here (DESIGN: diagrams/). The blocks come from ``tercap_drake``; the robot
block is ``tercap_drake.sim_robot`` and could be swapped for the HEBI system by
``diagrams.hardware`` without touching the stages.

Usage::

    sim = SimulationDiagram(scenario, config, meshcat=meshcat)
    sim.connect_desired_state(source_port)      # e.g. a gait controller or a posture trajectory
    diagram, simulator = sim.build()
"""

import dataclasses
import pathlib

import numpy as np
from pydrake.geometry import Meshcat, MeshcatParams, MeshcatVisualizer, MeshcatVisualizerParams, Role
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.common.value import AbstractValue
from pydrake.systems.primitives import ConstantValueSource, ConstantVectorSource

from tercap_drake import daisy as d
from tercap_drake import sim_robot
from tercap_drake.gait import TripodGaitController
from tercap_drake.observer import EndEffectorStateObserver


def make_meshcat() -> Meshcat:
    """Drake's Meshcat bound to localhost only (the default would listen on every interface)."""
    return Meshcat(MeshcatParams(host="localhost"))


@dataclasses.dataclass
class VisualConfig:
    publish_period: float = 1.0 / 32.0


class SimulationDiagram:
    """Builds plant + terrain + robot block + observer, and optional Meshcat visualisation."""

    def __init__(self, scenario, sim_config: sim_robot.SimConfig, *, meshcat: Meshcat | None = None,
                 visual: VisualConfig | None = None):
        self.scenario = scenario
        self.sim_config = sim_config
        self.builder = DiagramBuilder()
        robot, handles = sim_robot.build_simulated_daisy(scenario, sim_config)
        self.robot = self.builder.AddNamedSystem("robot", robot)
        self.handles = handles
        self.meshcat = meshcat
        self.visualizer = None
        b = self.builder
        self.observer = b.AddNamedSystem("observer", EndEffectorStateObserver())
        for port in ("q", "v", "tau"):
            b.Connect(self.robot.GetOutputPort(port), self.observer.GetInputPort(port))
        # Localisation: in simulation without a camera model the map frame is the world frame.
        self.X_MB_port = self.robot.GetOutputPort("X_WB")
        b.Connect(self.X_MB_port, self.observer.GetInputPort("X_MB"))
        zero = b.AddNamedSystem("no_feedforward", ConstantVectorSource(np.zeros(d.NUM_JOINTS)))
        b.Connect(zero.get_output_port(), self.robot.GetInputPort("tau_feedforward"))
        if meshcat is not None:
            visual = visual or VisualConfig()
            self.visualizer = MeshcatVisualizer.AddToBuilder(
                b, self.robot.GetOutputPort("query_object"), meshcat,
                MeshcatVisualizerParams(publish_period=visual.publish_period, role=Role.kIllustration))

    def connect_desired_state(self, port) -> None:
        self.builder.Connect(port, self.robot.GetInputPort("desired_state"))

    def add_gait(self, config) -> "TripodGaitController":
        """The tripod gait controller driving the robot from X_MB (its ``path`` input is left to
        the caller: a fixed path source or a planner)."""
        gait = self.builder.AddNamedSystem("gait", TripodGaitController(config))
        self.builder.Connect(self.X_MB_port, gait.GetInputPort("X_MB"))
        self.connect_desired_state(gait.GetOutputPort("desired_state"))
        self.gait = gait
        return gait

    def add_fixed_path(self, path) -> None:
        src = self.builder.AddNamedSystem("path", ConstantValueSource(AbstractValue.Make(path)))
        self.builder.Connect(src.get_output_port(), self.gait.GetInputPort("path"))

    def build(self):
        self.diagram = self.builder.Build()
        self.simulator = Simulator(self.diagram)
        context = self.simulator.get_mutable_context()
        sim_robot.set_initial_state(self.handles, context, self.scenario, self.sim_config)
        return self.diagram, self.simulator

    # -- helpers for reading the robot block during a run
    def robot_context(self):
        return self.robot.GetMyContextFromRoot(self.simulator.get_context())

    def eval(self, system, port: str):
        return system.GetOutputPort(port).Eval(system.GetMyContextFromRoot(self.simulator.get_context()))

    def start_recording(self) -> None:
        if self.visualizer is not None:
            self.visualizer.StartRecording(set_transforms_while_recording=False)

    def save_replay(self, path: str | pathlib.Path) -> pathlib.Path | None:
        """Stop recording and write Meshcat's self-contained HTML replay."""
        if self.visualizer is None:
            return None
        self.visualizer.StopRecording()
        self.visualizer.PublishRecording()
        path = pathlib.Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(self.meshcat.StaticHtml())
        return path
