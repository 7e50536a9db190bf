"""Simulation diagram: the simulated Daisy (MultibodyPlant on compliant terrain) as the robot
block of the TerCAP pipeline (``diagrams.pipeline``). Only wiring lives here.

Localisation in simulation (``perception.localisation``): ``camera`` feeds the plant's chassis
pose through a simulated tracking camera (noise and drift from the config) into the frame chain
of eq. 1; ``odometry`` is the vision-denied leg odometry; ``truth`` uses the plant's pose as is.
The binary contact sensor (``perception.contact.mode: sensor``) reads the plant's contact forces.

Usage::

    sim = SimulationDiagram(scenario, run_config, meshcat=meshcat, perception=True)
    sim.add_gait(); sim.add_fixed_path(path)
    diagram, simulator = sim.build()
"""

import pathlib

from pydrake.geometry import Meshcat, MeshcatParams, MeshcatVisualizer, MeshcatVisualizerParams, Role
from pydrake.systems.analysis import Simulator

from tercap_drake.diagrams.pipeline import ScenarioPipelineDiagram
from tercap_drake.robot import daisy as d
from tercap_drake.robot import sim_robot
from tercap_drake.perception.contact import ContactSensorSim
from tercap_drake.perception.localisation import TrackingCameraSim


def make_meshcat() -> Meshcat:
    """Drake's Meshcat bound to localhost only (the default would listen on every interface)."""
    return Meshcat(MeshcatParams(host="localhost"))


class SimulationDiagram(ScenarioPipelineDiagram):

    def __init__(self, scenario, config, *, meshcat: Meshcat | None = None, perception: bool = False,
                 publish_period: float = 1.0 / 32.0):
        """``config`` is a RunConfig (a bare SimConfig is accepted for robot-only diagrams)."""
        self.scenario = scenario
        self.sim_config = getattr(config, "sim", config)
        if hasattr(config, "check_sim_step"):
            config.check_sim_step()
        self.publish_period = publish_period
        super().__init__(config, meshcat=meshcat, perception=perception)

    def _add_robot(self):
        robot, handles = sim_robot.build_simulated_daisy(self.scenario, self.sim_config)
        self.handles = handles
        return self.builder.AddNamedSystem("robot", robot)

    def _add_localisation(self, pcfg):
        source = pcfg.localisation if pcfg is not None else "truth"
        if source == "truth":
            return self.robot.GetOutputPort("X_WB")
        if source == "camera":
            camera = self.builder.AddNamedSystem("tracking_camera", TrackingCameraSim(pcfg.camera, pcfg.frames))
            self.builder.Connect(self.robot.GetOutputPort("X_WB"), camera.GetInputPort("X_WB"))
            return self._add_camera_chain(pcfg, camera.GetOutputPort("X_OP"))
        return self._add_leg_odometry(pcfg, [*self.scenario.start.xy, d.NOMINAL_BODY_HEIGHT],
                                      self.scenario.start.yaw)

    def _contact_sensor_port(self, pcfg):
        sensor = self.builder.AddNamedSystem("contact_sensor", ContactSensorSim(
            self.handles.plant, self.handles.foot_bodies, pcfg.contact_sensor))
        self.builder.Connect(self.robot.GetOutputPort("contact_results"), sensor.GetInputPort("contact_results"))
        return sensor.GetOutputPort("contact_sensor")

    def _add_visualizer(self) -> None:
        if self.meshcat is not None:
            self.visualizer = MeshcatVisualizer.AddToBuilder(
                self.builder, self.robot.GetOutputPort("query_object"), self.meshcat,
                MeshcatVisualizerParams(publish_period=self.publish_period, role=Role.kIllustration))

    def build(self):
        self.diagram = self.builder.Build()
        self.simulator = Simulator(self.diagram)
        context = self.simulator.get_mutable_context()
        sim_robot.set_initial_state(self.handles, context, self.scenario, self.sim_config)
        return self.diagram, self.simulator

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
