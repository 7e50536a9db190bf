"""The TerCAP pipeline around any robot block, wired the Drake way (wiring only; DESIGN: diagrams/).

Each ``Add*`` function adds one stage to a ``DiagramBuilder``, connects it to what it reads and
returns its system (or port), as Drake's own ``AddMultibodyPlant`` does; :class:`Pipeline` keeps
what was added, so a run can read the stages' ports between simulator steps::

    robot --q,v,tau--> observer --F_B, p_MF--> contact estimator --contact--> EFSM
                           ^                                                   | footfall sequences
             localisation--X_MB--> (observer, gait, planner)                   v
                                                                      stiffness extractor
    gait controller <--path-- planner <--stiffness_map-- GP mapper <--measurements--+

A robot block is any system with inputs ``desired_state`` (36) and ``tau_feedforward`` (18, may be
left unconnected where the block reads it as zero) and outputs ``q``, ``v``, ``tau`` (18) and
``body_orientation`` (4): the simulated Daisy (``diagrams.simulation``), the HEBI system
(``diagrams.hardware``) or a log's playback (``diagrams.replay``); :func:`AddRobot` adds the one a
:class:`RobotSpec` names.

    pipe = Pipeline(builder := DiagramBuilder())
    AddRobot(pipe, RobotSpec("sim", scenario=sc, sim=config.sim))
    AddLocalisation(pipe, config.perception, start=sc.start)
    AddPerception(pipe, config.perception)
    AddGait(pipe, config.gait); AddFixedPath(pipe, path)
    pipe.Build()
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantValueSource, ConstantVectorSource

from tercap_drake.locomotion.gait import TripodGaitController
from tercap_drake.perception.contact import ContactEstimator
from tercap_drake.perception.efsm import EndEffectorStateMachine
from tercap_drake.perception.localisation import LegOdometry, Localisation
from tercap_drake.perception.observer import EndEffectorStateObserver
from tercap_drake.perception.stiffness import GaitTiming, StiffnessExtractor
from tercap_drake.robot import daisy as d


@dataclasses.dataclass
class RobotSpec:
    """Which robot block (``kind``) and what it needs: ``sim`` a scenario and a SimConfig (and a
    Meshcat for its visualiser); ``hardware`` a hebi-py group and a HebiConfig; ``playback`` a
    recorded run log."""
    kind: str                      # sim | hardware | playback
    scenario: object = None
    sim: object = None             # SimConfig
    group: object = None           # hebi-py group (connect_daisy, make_imitation_group, SIL)
    hardware: object = None        # HebiConfig
    info: object = None            # hebi group info (hardware)
    event_sink: object = None      # callback(t, kind, data) for the hardware's safety events
    log: object = None             # RunLog (playback)
    clock: object = None           # the hardware's watchdog clock (default: monotonic wall clock)
    publish_period: float = 1.0 / 32.0


ROBOTS = ("sim", "hardware", "playback")


@dataclasses.dataclass
class Pipeline:
    """What a diagram holds, by stage; filled by the ``Add*`` functions, then :meth:`Build`."""
    builder: DiagramBuilder
    meshcat: object = None
    robot: object = None
    robot_kind: str = ""
    handles: object = None          # simulation only: sim_robot.RobotHandles
    scenario: object = None
    X_MB_port: object = None
    localisation: object = None
    odometry_monitor: object = None
    observer: object = None
    contact: object = None
    efsm: object = None
    extractor: object = None
    gait: object = None
    mapper: object = None
    planner: object = None
    lcm: object = None              # the DrakeLcm of an LCM pose source
    pose_decoder: object = None
    logger: object = None
    visualizer: object = None
    map_visualizer: object = None   # with a Meshcat and a mapper: the map's StiffnessMapVisualizer
    contact_visualizer: object = None  # simulation with a Meshcat: the feet's contact force arrows
    diagram: object = None
    simulator: object = None
    on_build: list = dataclasses.field(default_factory=list)  # callbacks(pipeline) after Build

    def Build(self, realtime_rate: float = 0.0):
        """Build the diagram and its Simulator; ``realtime_rate`` 1.0 paces it on the wall clock
        (hardware). Returns (diagram, simulator)."""
        self.diagram = self.builder.Build()
        self.simulator = Simulator(self.diagram)
        if realtime_rate > 0:
            self.simulator.set_target_realtime_rate(realtime_rate)
        for cb in self.on_build:
            cb(self)
        return self.diagram, self.simulator

    def eval(self, system, port: str):
        """An output port's value in the running simulation."""
        return system.GetOutputPort(port).Eval(system.GetMyContextFromRoot(self.simulator.get_context()))

    def eval_port(self, port):
        return port.Eval(port.get_system().GetMyContextFromRoot(self.simulator.get_context()))

    # The hooks below let the run recorders treat every pipeline the same.
    def start_recording(self, live: bool = False) -> None:
        """Start the Meshcat recording (robot, contact forces, markers) at :data:`REPLAY_FPS` and
        key the map into it from now on, starting with the current one. ``live``: also send every
        frame to the viewers as it is made (without it, a viewer sees the first frame only)."""
        if self.visualizer is not None:
            # (the visualiser's own StartRecording would record at its publish rate, 32 Hz: twice
            # the frames, twice the page, for a motion three.js interpolates between frames anyway)
            self.meshcat.StartRecording(REPLAY_FPS, live)
            self._record_map(force=True)

    def _record_map(self, force: bool) -> None:
        if self.map_visualizer is not None and self.mapper is not None:
            self.map_visualizer.recording = True
            self.map_visualizer.record(self.eval(self.mapper, "stiffness_map"),
                                       self.simulator.get_context().get_time(), force=force)

    def save_replay(self, path, legend_html: str = ""):
        """Stop recording and write Meshcat's self-contained HTML replay (None without one); the
        map at the end is keyed into it first, ``legend_html`` goes at the end of the page's body.
        The live map layer, hidden throughout the replay (its keyed versions show the map), is
        left out of the page (3 MB on a 4.6 m arena) and drawn again for live viewers."""
        import pathlib
        if self.visualizer is None:
            return None
        self._record_map(force=True)
        self.meshcat.StopRecording()
        self.meshcat.PublishRecording()
        from tercap_drake.runs.records import write_text
        vis = self.map_visualizer
        live_layers = [f"{vis.path}/{name}" for name in ("mean", "std")] if vis is not None else []
        for node in live_layers:
            self.meshcat.Delete(node)
        html = self.meshcat.StaticHtml()
        if vis is not None and self.mapper is not None:
            vis.recording, vis.drawn_version = False, None  # (drawn again as it was, not keyed)
            vis.ForcedPublish(vis.GetMyContextFromRoot(self.simulator.get_context()))
        if legend_html:
            i = html.rfind("</body>")
            html = html[:i] + legend_html + "\n" + html[i:] if i >= 0 else html + legend_html
        return write_text(pathlib.Path(path), html)


#: Frames per second of a replay's recording (robot, contact forces, markers): a swing of 0.75 s
#: is 12 frames, the footfall markers appear within 1/16 s of their time.
REPLAY_FPS = 16.0


# --------------------------------------------------------------------------- robot block

def AddRobot(pipe: Pipeline, spec: RobotSpec):
    """The robot block a :class:`RobotSpec` names (the one block that differs between a
    simulation, the real robot and a replayed log); returns it."""
    if spec.kind == "sim":
        from tercap_drake.diagrams.simulation import AddSimulatedDaisy
        AddSimulatedDaisy(pipe, spec.scenario, spec.sim, publish_period=spec.publish_period)
    elif spec.kind == "hardware":
        from tercap_drake.diagrams.hardware import AddHebiDaisy
        AddHebiDaisy(pipe, spec.group, spec.hardware, scenario=spec.scenario, info=spec.info,
                     event_sink=spec.event_sink, clock=spec.clock)
    elif spec.kind == "playback":
        from tercap_drake.diagrams.replay import AddLogPlayback
        AddLogPlayback(pipe, spec.log)
    else:
        raise ValueError(f"robot kind must be one of {', '.join(ROBOTS)}, got {spec.kind!r}")
    return pipe.robot


def ConnectDesiredState(pipe: Pipeline, port) -> None:
    pipe.builder.Connect(port, pipe.robot.GetInputPort("desired_state"))


# --------------------------------------------------------------------------- perception

def AddObserver(pipe: Pipeline, config=None) -> EndEffectorStateObserver:
    """The end-effector state observer on the robot's q, v, tau and the pipeline's X_MB (which
    :func:`AddLocalisation` provides; connected there)."""
    b = pipe.builder
    pipe.observer = b.AddNamedSystem("observer", EndEffectorStateObserver(config))
    for port in ("q", "v", "tau"):
        b.Connect(pipe.robot.GetOutputPort(port), pipe.observer.GetInputPort(port))
    if pipe.X_MB_port is not None:
        b.Connect(pipe.X_MB_port, pipe.observer.GetInputPort("X_MB"))
    return pipe.observer


def AddLocalisation(pipe: Pipeline, pcfg, *, X_OP_port=None, source: str | None = None):
    """X_MB from ``source`` (default ``pcfg.localisation``): ``camera`` (eq. 1 on a tracked
    camera pose ``X_OP_port``; in simulation the block's simulated camera, on the robot an input
    port ``X_OP`` of the diagram), ``odometry`` (leg odometry with the IMU orientation, fed by the
    contact estimator once :func:`AddPerception` adds one) or ``truth`` (the simulator's pose).
    Returns the X_MB port (also in ``pipe.X_MB_port``; the observer is connected to it)."""
    b = pipe.builder
    source = source or pcfg.localisation
    if source == "truth":
        if not pipe.robot.HasOutputPort("X_WB"):
            raise ValueError("localisation 'truth' exists only in simulation")
        port = pipe.robot.GetOutputPort("X_WB")
    elif source == "camera":
        loc = b.AddNamedSystem("localisation", Localisation(pcfg.frames))
        if X_OP_port is None and pipe.robot.HasOutputPort("X_WB"):
            from tercap_drake.perception.localisation import TrackingCameraSim
            camera = b.AddNamedSystem("tracking_camera", TrackingCameraSim(pcfg.camera, pcfg.frames))
            b.Connect(pipe.robot.GetOutputPort("X_WB"), camera.GetInputPort("X_WB"))
            X_OP_port = camera.GetOutputPort("X_OP")
        if X_OP_port is not None:
            b.Connect(X_OP_port, loc.GetInputPort("X_OP"))
        else:  # the robot: an external pose source connects to the diagram's X_OP input
            b.ExportInput(loc.GetInputPort("X_OP"), "X_OP")
        pipe.localisation = loc
        port = loc.GetOutputPort("X_MB")
    elif source == "lcm":
        port = AddLcmPose(pipe, pcfg)
    elif source == "odometry":
        pipe.localisation = _add_leg_odometry(pipe, pcfg, "leg_odometry")
        port = pipe.localisation.GetOutputPort("X_MB")
    else:
        raise ValueError(f"localisation must be camera, lcm, odometry or truth, got {source!r}")
    pipe.X_MB_port = port
    if pipe.observer is not None:
        b.Connect(port, pipe.observer.GetInputPort("X_MB"))
    return port


def AddLcmPose(pipe: Pipeline, pcfg, lcm=None):
    """Eq. 1 on a tracker's pose received over LCM (``pcfg.lcm_pose``): Drake's LcmSubscriberSystem
    of the documented message (localisation.LcmPoseConfig), decoded to X_OP, through the frame
    chain. ``lcm``: a DrakeLcm to use (default: one on ``lcm_pose.url``, pumped by an
    LcmInterfaceSystem in the diagram). Returns the X_MB port."""
    from drake import lcmt_viewer_draw
    from pydrake.lcm import DrakeLcm
    from pydrake.systems.lcm import LcmInterfaceSystem, LcmSubscriberSystem

    from tercap_drake.perception.localisation import LcmPoseDecoder
    b = pipe.builder
    cfg = pcfg.lcm_pose
    lcm = lcm or DrakeLcm(cfg.url)
    b.AddNamedSystem("lcm_interface", LcmInterfaceSystem(lcm))
    sub = b.AddNamedSystem("pose_subscriber", LcmSubscriberSystem.Make(channel=cfg.channel,
                                                                        lcm_type=lcmt_viewer_draw, lcm=lcm))
    dec = b.AddNamedSystem("pose_decoder", LcmPoseDecoder(cfg))
    b.Connect(sub.get_output_port(), dec.GetInputPort("lcmt_viewer_draw"))
    loc = b.AddNamedSystem("localisation", Localisation(pcfg.frames))
    b.Connect(dec.GetOutputPort("X_OP"), loc.GetInputPort("X_OP"))
    pipe.localisation = loc
    pipe.lcm, pipe.pose_decoder = lcm, dec
    return loc.GetOutputPort("X_MB")


def _start_pose(pipe: Pipeline):
    sc = pipe.scenario
    if sc is None:
        return [0.0, 0.0, d.NOMINAL_BODY_HEIGHT], 0.0
    return [*sc.start.xy, d.NOMINAL_BODY_HEIGHT], sc.start.yaw


def _add_leg_odometry(pipe: Pipeline, pcfg, name: str) -> LegOdometry:
    cfg = pcfg.odometry
    if list(cfg.initial_xyz) == [0.0, 0.0, 0.0]:  # unset: start where the scenario starts
        xyz, yaw = _start_pose(pipe)
        cfg = dataclasses.replace(cfg, initial_xyz=list(xyz), initial_yaw=yaw)
    odo = pipe.builder.AddNamedSystem(name, LegOdometry(cfg))
    pipe.builder.Connect(pipe.robot.GetOutputPort("q"), odo.GetInputPort("q"))
    pipe.builder.Connect(pipe.robot.GetOutputPort("body_orientation"), odo.GetInputPort("body_orientation"))
    if pipe.contact is not None:
        pipe.builder.Connect(pipe.contact.GetOutputPort("contact"), odo.GetInputPort("contact"))
    return odo


def AddPerception(pipe: Pipeline, pcfg, gait_config=None, *, contact_sensor_port=None):
    """Contact estimation (GRF threshold, or the binary sensor on ``contact_sensor_port``; in
    simulation the block's simulated sensor), the EFSM and the stiffness extractor (its Check 2
    timed by ``gait_config``, the gait that walks), after the observer (:func:`AddObserver`).
    Returns the extractor."""
    b = pipe.builder
    pipe.contact = b.AddNamedSystem("contact_estimator", ContactEstimator(pcfg.contact))
    if pcfg.contact.mode == "sensor":
        if contact_sensor_port is None and pipe.handles is not None:
            from tercap_drake.diagrams.simulation import AddContactSensorSim
            contact_sensor_port = AddContactSensorSim(pipe, pcfg.contact_sensor)
        if contact_sensor_port is None:
            raise ValueError("perception.contact.mode 'sensor' needs a contact sensor port on this robot")
        b.Connect(contact_sensor_port, pipe.contact.GetInputPort("contact_sensor"))
    else:
        b.Connect(pipe.observer.GetOutputPort("F_B"), pipe.contact.GetInputPort("F_B"))
    if isinstance(pipe.localisation, LegOdometry):
        b.Connect(pipe.contact.GetOutputPort("contact"), pipe.localisation.GetInputPort("contact"))
    pipe.efsm = b.AddNamedSystem("efsm", EndEffectorStateMachine(pcfg.efsm, d.TRIPODS))
    b.Connect(pipe.contact.GetOutputPort("contact"), pipe.efsm.GetInputPort("contact"))
    b.Connect(pipe.observer.GetOutputPort("F_B"), pipe.efsm.GetInputPort("F_B"))
    b.Connect(pipe.observer.GetOutputPort("p_MF"), pipe.efsm.GetInputPort("p_MF"))
    timing = GaitTiming.of(gait_config) if gait_config is not None else GaitTiming()
    pipe.extractor = b.AddNamedSystem("stiffness_extractor", StiffnessExtractor(pcfg.extractor, timing))
    b.Connect(pipe.efsm.GetOutputPort("footfall_sequences"), pipe.extractor.GetInputPort("footfall_sequences"))
    return pipe.extractor


def AddOdometryMonitor(pipe: Pipeline, pcfg) -> LegOdometry:
    """Leg odometry beside another localisation, to report its drift (after AddPerception)."""
    if isinstance(pipe.localisation, LegOdometry):
        pipe.odometry_monitor = pipe.localisation
    else:
        pipe.odometry_monitor = _add_leg_odometry(pipe, pcfg, "odometry_monitor")
    return pipe.odometry_monitor


# --------------------------------------------------------------------------- gait, map, planner

def AddGait(pipe: Pipeline, config) -> TripodGaitController:
    """The tripod gait controller driving the robot from X_MB; with perception, its weight
    shifts wait for the landing feet (contact and F_B). Its ``path`` input is left to
    :func:`AddFixedPath` or :func:`AddPlanner`."""
    b = pipe.builder
    pipe.gait = b.AddNamedSystem("gait", TripodGaitController(config))
    b.Connect(pipe.X_MB_port, pipe.gait.GetInputPort("X_MB"))
    if pipe.contact is not None:
        b.Connect(pipe.contact.GetOutputPort("contact"), pipe.gait.GetInputPort("contact"))
        b.Connect(pipe.observer.GetOutputPort("F_B"), pipe.gait.GetInputPort("F_B"))
    ConnectDesiredState(pipe, pipe.gait.GetOutputPort("desired_state"))
    return pipe.gait


def AddFixedPath(pipe: Pipeline, path) -> None:
    src = pipe.builder.AddNamedSystem("path", ConstantValueSource(AbstractValue.Make(path)))
    pipe.builder.Connect(src.get_output_port(), pipe.gait.GetInputPort("path"))


def AddMapping(pipe: Pipeline, config, grid):
    """The GP stiffness mapper fed by the stiffness extractor (and, with Meshcat, its heat map)."""
    from tercap_drake.mapping.mapper import GpStiffnessMapper, StiffnessMapVisualizer
    b = pipe.builder
    pipe.mapper = b.AddNamedSystem("gp_mapper", GpStiffnessMapper(config, grid))
    b.Connect(pipe.extractor.GetOutputPort("foothold_measurements"), pipe.mapper.GetInputPort("foothold_measurements"))
    if pipe.meshcat is not None:
        from tercap_drake.runs.meshcat_markers import MAP_MEAN_OPACITY
        vis = pipe.map_visualizer = b.AddNamedSystem(
            "map_visualizer", StiffnessMapVisualizer(pipe.meshcat, mean_opacity=MAP_MEAN_OPACITY))
        b.Connect(pipe.mapper.GetOutputPort("stiffness_map"), vis.GetInputPort("stiffness_map"))
    return pipe.mapper


def AddPlanner(pipe: Pipeline, scenario, config, gait_config, mapping_config, *, clock: str = "sim",
               replanner=None):
    """A planner (CMA-ES, adaptive, lawnmower or waypoints) closing the loop from the map to the
    gait; ``clock``: ``sim`` hands a replan over after ``config.latency_s`` of simulated time,
    ``wall`` (the robot) as soon as it is ready. ``replanner``: its worker, started ahead
    (``planner_system.start_replanner`` with the same arguments)."""
    from tercap_drake.planning.planner_system import make_planner_system
    b = pipe.builder
    pipe.planner = b.AddNamedSystem("planner", make_planner_system(scenario, config, gait_config, mapping_config,
                                                                   clock=clock, replanner=replanner))
    b.Connect(pipe.mapper.GetOutputPort("stiffness_map"), pipe.planner.GetInputPort("stiffness_map"))
    b.Connect(pipe.X_MB_port, pipe.planner.GetInputPort("X_MB"))
    b.Connect(pipe.gait.GetOutputPort("path_progress"), pipe.planner.GetInputPort("path_progress"))
    b.Connect(pipe.planner.GetOutputPort("path"), pipe.gait.GetInputPort("path"))
    return pipe.planner


def AddRunLogger(pipe: Pipeline, writer, rate_hz: float = 250.0):
    """Log the robot block's outputs, X_MB and the pipeline's measurements (flushed per record:
    hardware_interface.run_log)."""
    from tercap_drake.hardware_interface.run_log import RunLogger
    sources = {"footfall_sequences": pipe.efsm, "foothold_measurements": pipe.extractor}
    events = [p for p, s in sources.items() if s is not None]
    b = pipe.builder
    pipe.logger = b.AddNamedSystem("run_logger", RunLogger(writer, rate_hz, event_ports=events))
    for port in ("q", "v", "tau", "body_orientation"):
        b.Connect(pipe.robot.GetOutputPort(port), pipe.logger.GetInputPort(port))
    if pipe.logger.HasInputPort("X_MB") and pipe.X_MB_port is not None:
        b.Connect(pipe.X_MB_port, pipe.logger.GetInputPort("X_MB"))
    for p in events:
        b.Connect(sources[p].GetOutputPort(p), pipe.logger.GetInputPort(p))
    return pipe.logger


def AddZeroFeedforward(pipe: Pipeline) -> None:
    """Blocks that need their ``tau_feedforward`` input connected (the plant) get zeros."""
    zero = pipe.builder.AddNamedSystem("no_feedforward", ConstantVectorSource(np.zeros(d.NUM_JOINTS)))
    pipe.builder.Connect(zero.get_output_port(), pipe.robot.GetInputPort("tau_feedforward"))
