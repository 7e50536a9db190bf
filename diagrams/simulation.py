"""The simulated Daisy as the robot block of the pipeline (wiring only; DESIGN: diagrams/).

:func:`AddSimulatedDaisy` adds the MultibodyPlant Daisy on a scenario's compliant terrain
(``tercap_drake.robot.sim_robot``), with Drake's MeshcatVisualizer and the feet's contact
forces as arrows (``runs.meshcat_markers.FootForceArrows``, recorded into replays too) when the pipeline has a Meshcat,
and puts the robot over the scenario's start pose when the diagram is built. In simulation the
localisation's ``camera`` source is a simulated tracking camera on the plant's chassis pose and
``truth`` is that pose itself (``diagrams.pipeline.AddLocalisation``); the binary contact sensor
(``perception.contact.mode: sensor``) reads the plant's contact forces (:func:`AddContactSensorSim`).

A bare simulation (robot and a command source) for experiments and benchmarks::

    pipe = Pipeline(DiagramBuilder())
    AddSimulatedDaisy(pipe, scenario, config.sim)
    ConnectDesiredState(pipe, source.get_output_port())
    pipe.Build()
"""

import logging

from pydrake.geometry import Meshcat, MeshcatParams, MeshcatVisualizer, MeshcatVisualizerParams, Role

from tercap_drake.diagrams.pipeline import REPLAY_FPS, AddZeroFeedforward, Pipeline
from tercap_drake.robot import sim_robot


# Contact force arrows: a tripod's foot carries about 65 N, drawn 0.26 m long.
CONTACT_N_PER_M = 250.0


def make_meshcat(announce: bool = False) -> Meshcat:
    """Drake's Meshcat bound to localhost only (the default would listen on every interface).

    Drake logs "Meshcat listening for connections at ..." (INFO, logger ``drake``) when it starts
    one; unless ``announce``, that line is held back (the level of the ``drake`` logger is raised
    to WARNING while the server starts, then restored), since a Meshcat made only to record a
    replay has no viewer to tell about. Whoever shows it live says where (``web_url()``)."""
    drake = logging.getLogger("drake")
    level = drake.level
    if not announce and drake.getEffectiveLevel() < logging.WARNING:
        drake.setLevel(logging.WARNING)  # pydrake passes this on to Drake's C++ logger
    try:
        return Meshcat(MeshcatParams(host="localhost"))
    finally:
        if drake.level != level:
            drake.setLevel(level)


def AddSimulatedDaisy(pipe: Pipeline, scenario, sim_config, *, publish_period: float = 1.0 / 32.0):
    """The plant Daisy on ``scenario`` as ``pipe.robot`` (``pipe.handles`` keeps the plant, the
    terrain and the foot geometries); returns the robot block."""
    robot, handles = sim_robot.build_simulated_daisy(scenario, sim_config)
    pipe.robot = pipe.builder.AddNamedSystem("robot", robot)
    pipe.robot_kind, pipe.handles, pipe.scenario = "sim", handles, scenario
    AddZeroFeedforward(pipe)
    if pipe.meshcat is not None:
        pipe.visualizer = MeshcatVisualizer.AddToBuilder(
            pipe.builder, pipe.robot.GetOutputPort("query_object"), pipe.meshcat,
            MeshcatVisualizerParams(publish_period=publish_period, role=Role.kIllustration))
        from tercap_drake.runs.meshcat_markers import FootForceArrows
        # The arrows at the replay's frame rate at most, live too: a replay keeps one frame in
        # 1/16 s, and each draw costs ~0.5 ms of Python (1.2 % of the main job's wall time at 32 Hz).
        pipe.contact_visualizer = pipe.builder.AddNamedSystem("contact_force_arrows", FootForceArrows(
            pipe.meshcat, handles.leg_of_geometry, period=max(publish_period, 1.0 / REPLAY_FPS),
            n_per_m=CONTACT_N_PER_M))
        pipe.builder.Connect(pipe.robot.GetOutputPort("contact_results"),
                             pipe.contact_visualizer.GetInputPort("contact_results"))

    def start_pose(p: Pipeline) -> None:
        sim_robot.set_initial_state(handles, p.simulator.get_mutable_context(), scenario, sim_config)
    pipe.on_build.append(start_pose)
    return pipe.robot


def AddContactSensorSim(pipe: Pipeline, config):
    """Simulated binary contact sensors on the plant's contact forces; returns their port."""
    from tercap_drake.perception.contact import ContactSensorSim
    h = pipe.handles
    sensor = pipe.builder.AddNamedSystem("contact_sensor", ContactSensorSim(h.plant, h.foot_bodies, config))
    pipe.builder.Connect(pipe.robot.GetOutputPort("contact_results"), sensor.GetInputPort("contact_results"))
    return sensor.GetOutputPort("contact_sensor")
