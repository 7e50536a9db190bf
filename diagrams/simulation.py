"""Simulation diagram builder: the simulated Daisy with the TerCAP stages wired around it.

Only wiring lives here (DESIGN: diagrams/). The blocks come from ``tercap_drake``; the robot
block is ``tercap_drake.sim_robot`` and ``diagrams.hardware`` swaps in the HEBI system without
touching the stages.

    robot --q,v,tau--> observer --F_B, p_MF--> contact estimator --contact--> EFSM
      |                   ^                                                  |
      +--X_WB--> camera sim --X_OP--> localisation --X_MB-+   footfall_sequences
                                                                             v
      gait controller <--path-- (planner or fixed path)      stiffness extractor --> measurements

Usage::

    sim = SimulationDiagram(scenario, run_config, meshcat=meshcat, perception=True)
    sim.add_gait(); sim.add_fixed_path(path)
    diagram, simulator = sim.build()
"""

import pathlib

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import Meshcat, MeshcatParams, MeshcatVisualizer, MeshcatVisualizerParams, Role
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantValueSource, ConstantVectorSource

from tercap_drake import daisy as d
from tercap_drake import sim_robot
from tercap_drake.contact import ContactEstimator, ContactSensorSim
from tercap_drake.efsm import EndEffectorStateMachine
from tercap_drake.gait import TripodGaitController
from tercap_drake.localisation import LegOdometry, Localisation, TrackingCameraSim
from tercap_drake.observer import EndEffectorStateObserver
from tercap_drake.stiffness import StiffnessExtractor


def make_meshcat() -> Meshcat:
    """Drake's Meshcat bound to localhost only (the default would listen on every interface)."""
    return Meshcat(MeshcatParams(host="localhost"))


class SimulationDiagram:
    """Plant + terrain + robot block + observer (+ localisation, contact estimation, EFSM and
    stiffness extractor when ``perception``), and optional Meshcat visualisation."""

    def __init__(self, scenario, config, *, meshcat: Meshcat | None = None, perception: bool = False,
                 publish_period: float = 1.0 / 32.0):
        """``config`` is a RunConfig (a bare SimConfig is accepted for robot-only diagrams)."""
        self.scenario = scenario
        self.config = config
        self.sim_config = getattr(config, "sim", config)
        self.builder = b = DiagramBuilder()
        robot, handles = sim_robot.build_simulated_daisy(scenario, self.sim_config)
        self.robot = b.AddNamedSystem("robot", robot)
        self.handles = handles
        self.meshcat = meshcat
        self.visualizer = None
        self.gait = None
        self.efsm = self.extractor = self.contact = None
        zero = b.AddNamedSystem("no_feedforward", ConstantVectorSource(np.zeros(d.NUM_JOINTS)))
        b.Connect(zero.get_output_port(), self.robot.GetInputPort("tau_feedforward"))
        self.observer = b.AddNamedSystem("observer", EndEffectorStateObserver())
        for port in ("q", "v", "tau"):
            b.Connect(self.robot.GetOutputPort(port), self.observer.GetInputPort(port))
        pcfg = config.perception if perception else None
        self.X_MB_port = self._add_localisation(pcfg)
        b.Connect(self.X_MB_port, self.observer.GetInputPort("X_MB"))
        if pcfg is not None:
            self._add_contact_efsm_extractor(pcfg)
        if meshcat is not None:
            self.visualizer = MeshcatVisualizer.AddToBuilder(
                b, self.robot.GetOutputPort("query_object"), meshcat,
                MeshcatVisualizerParams(publish_period=publish_period, role=Role.kIllustration))

    # ------------------------------------------------------------------ wiring
    def _add_localisation(self, pcfg):
        b = self.builder
        source = pcfg.localisation if pcfg is not None else "truth"
        if source == "truth":
            return self.robot.GetOutputPort("X_WB")
        if source == "camera":
            camera = b.AddNamedSystem("tracking_camera", TrackingCameraSim(pcfg.camera, pcfg.frames))
            b.Connect(self.robot.GetOutputPort("X_WB"), camera.GetInputPort("X_WB"))
            loc = b.AddNamedSystem("localisation", Localisation(pcfg.frames))
            b.Connect(camera.GetOutputPort("X_OP"), loc.GetInputPort("X_OP"))
            self.localisation = loc
            return loc.GetOutputPort("X_MB")
        # Vision-denied: leg odometry from the stance feet and the IMU orientation; its contact
        # input comes from the contact estimator (connected once that exists).
        odo_cfg = pcfg.odometry
        if not odo_cfg.initial_xyz or list(odo_cfg.initial_xyz) == [0.0, 0.0, 0.0]:
            odo_cfg.initial_xyz = [*self.scenario.start.xy, d.NOMINAL_BODY_HEIGHT]
            odo_cfg.initial_yaw = self.scenario.start.yaw
        odo = b.AddNamedSystem("leg_odometry", LegOdometry(odo_cfg))
        b.Connect(self.robot.GetOutputPort("q"), odo.GetInputPort("q"))
        b.Connect(self.robot.GetOutputPort("body_orientation"), odo.GetInputPort("body_orientation"))
        self.localisation = odo
        return odo.GetOutputPort("X_MB")

    def _add_contact_efsm_extractor(self, pcfg):
        b = self.builder
        self.contact = b.AddNamedSystem("contact_estimator", ContactEstimator(pcfg.contact))
        if pcfg.contact.mode == "sensor":
            sensor = b.AddNamedSystem("contact_sensor", ContactSensorSim(
                self.handles.plant, self.handles.foot_bodies, pcfg.contact_sensor))
            b.Connect(self.robot.GetOutputPort("contact_results"), sensor.GetInputPort("contact_results"))
            b.Connect(sensor.GetOutputPort("contact_sensor"), self.contact.GetInputPort("contact_sensor"))
        else:
            b.Connect(self.observer.GetOutputPort("F_B"), self.contact.GetInputPort("F_B"))
        if isinstance(self.localisation, LegOdometry):
            b.Connect(self.contact.GetOutputPort("contact"), self.localisation.GetInputPort("contact"))
        self.efsm = b.AddNamedSystem("efsm", EndEffectorStateMachine(pcfg.efsm, d.TRIPODS))
        b.Connect(self.contact.GetOutputPort("contact"), self.efsm.GetInputPort("contact"))
        b.Connect(self.observer.GetOutputPort("F_B"), self.efsm.GetInputPort("F_B"))
        b.Connect(self.observer.GetOutputPort("p_MF"), self.efsm.GetInputPort("p_MF"))
        self.extractor = b.AddNamedSystem("stiffness_extractor", StiffnessExtractor(pcfg.extractor))
        b.Connect(self.efsm.GetOutputPort("footfall_sequences"), self.extractor.GetInputPort("footfall_sequences"))

    def connect_desired_state(self, port) -> None:
        self.builder.Connect(port, self.robot.GetInputPort("desired_state"))

    def add_gait(self, config=None) -> TripodGaitController:
        """The tripod gait controller driving the robot from X_MB (its ``path`` input is left to
        the caller: a fixed path source or a planner)."""
        gait = self.builder.AddNamedSystem("gait", TripodGaitController(config or self.config.gait))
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

    # ------------------------------------------------------------------ during a run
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
