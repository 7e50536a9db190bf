"""The TerCAP pipeline around any robot block (wiring only; DESIGN: diagrams/).

A robot block is any system with inputs ``desired_state`` (36) and ``tau_feedforward`` (18) and
outputs ``q``, ``v``, ``tau`` (18) and ``body_orientation`` (4): the simulated Daisy
(``diagrams.simulation``) or the HEBI system (``diagrams.hardware``). Everything downstream is
the same stages, wired the same way:

    robot --q,v,tau--> observer --F_B, p_MF--> contact estimator --contact--> EFSM
                           ^                                                   | footfall sequences
             localisation--X_MB--> (observer, gait, planner)                   v
                                                                      stiffness extractor
    gait controller <--path-- planner <--stiffness_map-- GP mapper <--measurements--+

Subclasses provide the robot, the localisation source and (optionally) the contact sensor.
"""

import dataclasses

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantValueSource, ConstantVectorSource

from tercap_drake.robot import daisy as d
from tercap_drake.perception.contact import ContactEstimator
from tercap_drake.perception.efsm import EndEffectorStateMachine
from tercap_drake.locomotion.gait import TripodGaitController
from tercap_drake.perception.localisation import LegOdometry, Localisation
from tercap_drake.perception.observer import EndEffectorStateObserver
from tercap_drake.robot.scenario import map_grid
from tercap_drake.perception.stiffness import StiffnessExtractor


class PipelineDiagram:
    """Base builder. ``config`` is a RunConfig; ``perception`` adds contact estimation, the EFSM
    and the stiffness extractor (the localisation and observer are always there)."""

    # When a replan is handed to the gait (planner_system): after the configured latency of
    # simulated time, or (hardware) as soon as the worker is done.
    planner_clock = "sim"

    def __init__(self, config, *, meshcat=None, perception: bool = False):
        self.config = config
        self.meshcat = meshcat
        self.builder = DiagramBuilder()
        self.visualizer = None
        self.gait = self.efsm = self.extractor = self.contact = self.mapper = self.planner = None
        self.localisation = self.odometry_monitor = None
        b = self.builder
        self.robot = self._add_robot()
        if self._feedforward_needed():
            zero = b.AddNamedSystem("no_feedforward", ConstantVectorSource(np.zeros(d.NUM_JOINTS)))
            b.Connect(zero.get_output_port(), self.robot.GetInputPort("tau_feedforward"))
        # (a bare SimConfig, for robot-only diagrams, gets the default observer)
        ocfg = config.perception.observer if hasattr(config, "perception") else None
        self.observer = b.AddNamedSystem("observer", EndEffectorStateObserver(ocfg))
        for port in ("q", "v", "tau"):
            b.Connect(self.robot.GetOutputPort(port), self.observer.GetInputPort(port))
        pcfg = config.perception if perception else None
        self.X_MB_port = self._add_localisation(pcfg)
        b.Connect(self.X_MB_port, self.observer.GetInputPort("X_MB"))
        if pcfg is not None:
            self._add_contact_efsm_extractor(pcfg)
        self._add_visualizer()

    # ------------------------------------------------------------------ hooks
    def _add_robot(self):
        raise NotImplementedError

    def _feedforward_needed(self) -> bool:
        return True

    def _add_localisation(self, pcfg):
        raise NotImplementedError

    def _contact_sensor_port(self, pcfg):
        """Output port of 6 analog contact readings for ``contact.mode: sensor``."""
        raise NotImplementedError(f"{type(self).__name__} has no binary contact sensor")

    def _add_visualizer(self) -> None:
        pass

    # ------------------------------------------------------------------ shared wiring
    def _add_camera_chain(self, pcfg, X_OP_port):
        """Eq. 1: X_MB = X_MO X_OP X_PB from a tracked camera pose."""
        loc = self.builder.AddNamedSystem("localisation", Localisation(pcfg.frames))
        self.builder.Connect(X_OP_port, loc.GetInputPort("X_OP"))
        self.localisation = loc
        return loc.GetOutputPort("X_MB")

    def _add_leg_odometry(self, pcfg, initial_xyz, initial_yaw):
        """Vision-denied: stance-foot kinematics plus the IMU orientation; its contact input
        comes from the contact estimator once that exists."""
        odo_cfg = pcfg.odometry
        if list(odo_cfg.initial_xyz) == [0.0, 0.0, 0.0]:
            odo_cfg.initial_xyz = list(initial_xyz)
            odo_cfg.initial_yaw = initial_yaw
        odo = self.builder.AddNamedSystem("leg_odometry", LegOdometry(odo_cfg))
        self.builder.Connect(self.robot.GetOutputPort("q"), odo.GetInputPort("q"))
        self.builder.Connect(self.robot.GetOutputPort("body_orientation"), odo.GetInputPort("body_orientation"))
        self.localisation = odo
        return odo.GetOutputPort("X_MB")

    def _add_contact_efsm_extractor(self, pcfg):
        b = self.builder
        self.contact = b.AddNamedSystem("contact_estimator", ContactEstimator(pcfg.contact))
        if pcfg.contact.mode == "sensor":
            b.Connect(self._contact_sensor_port(pcfg), self.contact.GetInputPort("contact_sensor"))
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

    def add_odometry_monitor(self, pcfg, initial_xyz, initial_yaw):
        """Leg odometry alongside another localisation, to report its drift (needs perception)."""
        if isinstance(self.localisation, LegOdometry):
            self.odometry_monitor = self.localisation
            return self.localisation
        cfg = dataclasses.replace(pcfg.odometry, initial_xyz=list(initial_xyz), initial_yaw=initial_yaw)
        odo = self.builder.AddNamedSystem("odometry_monitor", LegOdometry(cfg))
        b = self.builder
        b.Connect(self.robot.GetOutputPort("q"), odo.GetInputPort("q"))
        b.Connect(self.robot.GetOutputPort("body_orientation"), odo.GetInputPort("body_orientation"))
        b.Connect(self.contact.GetOutputPort("contact"), odo.GetInputPort("contact"))
        self.odometry_monitor = odo
        return odo

    def connect_desired_state(self, port) -> None:
        self.builder.Connect(port, self.robot.GetInputPort("desired_state"))

    def add_gait(self, config=None) -> TripodGaitController:
        """The tripod gait controller driving the robot from X_MB (its ``path`` input is left to
        the caller: a fixed path source or a planner)."""
        gait = self.builder.AddNamedSystem("gait", TripodGaitController(config or self.config.gait))
        self.builder.Connect(self.X_MB_port, gait.GetInputPort("X_MB"))
        if self.contact is not None:  # weight shifts wait for the landing feet (gait.Handover)
            self.builder.Connect(self.contact.GetOutputPort("contact"), gait.GetInputPort("contact"))
            if self.observer is not None:
                self.builder.Connect(self.observer.GetOutputPort("F_B"), gait.GetInputPort("F_B"))
        self.connect_desired_state(gait.GetOutputPort("desired_state"))
        self.gait = gait
        return gait

    def add_fixed_path(self, path) -> None:
        src = self.builder.AddNamedSystem("path", ConstantValueSource(AbstractValue.Make(path)))
        self.builder.Connect(src.get_output_port(), self.gait.GetInputPort("path"))

    def add_mapper(self, grid, config=None):
        """The GP stiffness mapper fed by the stiffness extractor (needs ``perception``)."""
        from tercap_drake.mapping.mapper import GpStiffnessMapper, StiffnessMapVisualizer
        cfg = config or self.config.mapping
        self.mapper = self.builder.AddNamedSystem("gp_mapper", GpStiffnessMapper(cfg, grid))
        self.builder.Connect(self.extractor.GetOutputPort("foothold_measurements"),
                             self.mapper.GetInputPort("foothold_measurements"))
        if self.meshcat is not None:
            vis = self.builder.AddNamedSystem("map_visualizer", StiffnessMapVisualizer(self.meshcat))
            self.builder.Connect(self.mapper.GetOutputPort("stiffness_map"), vis.GetInputPort("stiffness_map"))
        return self.mapper

    def add_planner(self, scenario, config=None):
        """A planner (CMA-ES, adaptive, lawnmower or waypoints) closing the loop from the map to
        the gait controller. ``scenario`` gives the arena and the start pose."""
        from tercap_drake.planning.planner_system import make_planner_system
        cfg = config or self.config.planner
        self.planner = self.builder.AddNamedSystem("planner", make_planner_system(
            scenario, cfg, self.gait.config, self.config.mapping, clock=self.planner_clock))
        b = self.builder
        b.Connect(self.mapper.GetOutputPort("stiffness_map"), self.planner.GetInputPort("stiffness_map"))
        b.Connect(self.X_MB_port, self.planner.GetInputPort("X_MB"))
        b.Connect(self.gait.GetOutputPort("path_progress"), self.planner.GetInputPort("path_progress"))
        b.Connect(self.planner.GetOutputPort("path"), self.gait.GetInputPort("path"))
        return self.planner

    def add_run_logger(self, writer, rate_hz: float = 250.0):
        """Log the robot block's outputs, X_MB and the pipeline's measurements (flushed per
        record: hardware_interface.run_log)."""
        from tercap_drake.hardware_interface.run_log import RunLogger
        events = [p for p in ("footfall_sequences", "foothold_measurements") if self._event_source(p)]
        logger = self.builder.AddNamedSystem("run_logger", RunLogger(writer, rate_hz, event_ports=events))
        b = self.builder
        for port in ("q", "v", "tau", "body_orientation"):
            b.Connect(self.robot.GetOutputPort(port), logger.GetInputPort(port))
        if logger.HasInputPort("X_MB"):
            b.Connect(self.X_MB_port, logger.GetInputPort("X_MB"))
        for p in events:
            b.Connect(self._event_source(p), logger.GetInputPort(p))
        self.logger = logger
        return logger

    def _event_source(self, name):
        if name == "footfall_sequences" and self.efsm is not None:
            return self.efsm.GetOutputPort(name)
        if name == "foothold_measurements" and self.extractor is not None:
            return self.extractor.GetOutputPort(name)
        return None

    # ------------------------------------------------------------------ during a run
    def eval(self, system, port: str):
        return system.GetOutputPort(port).Eval(system.GetMyContextFromRoot(self.simulator.get_context()))


class ScenarioPipelineDiagram(PipelineDiagram):
    """A pipeline on a scenario's arena (simulated or real robot): ``self.scenario`` gives the
    map grid and the planner's arena and start pose."""

    def add_mapper(self, config=None):
        return super().add_mapper(map_grid(self.scenario), config)

    def add_planner(self, config=None):
        return super().add_planner(self.scenario, config)
