"""The Drake model of Daisy is generated from the kinematics core and has the thesis' mass."""

import numpy as np
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import DiagramBuilder
from pydrake.multibody.tree import JointActuatorIndex

from tercap_drake.robot import daisy as d
from tercap_drake.robot import daisy_model


def test_committed_model_equals_generator_output():
    assert daisy_model.MODEL_PATH.read_text() == daisy_model.generate_sdf(), (
        "models/daisy/daisy.sdf is stale: run `python -m tercap_drake.robot.daisy_model`")


def test_model_mass_joints_and_actuators():
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, 0.001)
    Parser(plant).AddModels(str(daisy_model.MODEL_PATH))
    plant.Finalize()
    ctx = plant.CreateDefaultContext()
    assert abs(plant.CalcTotalMass(ctx) - 21.0) < 1e-9
    assert plant.num_actuators() == 18 and plant.num_velocities() == 24
    for i, name in enumerate(d.joint_names()):
        act = plant.get_joint_actuator(JointActuatorIndex(i))
        assert act.name() == name and act.joint().name() == name
        assert act.effort_limit() == d.EFFORT_LIMITS[i]
        assert act.has_controller()
        assert act.default_gear_ratio() == daisy_model.GEAR_RATIOS[d.ACTUATOR_TYPES[i % 3]]
        joint = act.joint()
        assert np.isclose(joint.velocity_upper_limits()[0], d.VELOCITY_LIMITS[i])
        assert np.isclose(joint.position_lower_limits()[0], d.POSITION_LIMITS_LOWER[i])
    for leg in range(6):
        foot = plant.GetBodyByName(f"L{leg + 1}_tibia")
        assert len(plant.GetCollisionGeometriesForBody(foot)) == 2  # foot ball and lower shank
