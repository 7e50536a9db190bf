"""Daisy kinematics core against hebi-py's RobotModel and Drake's MultibodyPlant."""

import numpy as np
import pytest
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable

from tercap_drake.robot import daisy as d
from tercap_drake.robot import daisy_model

from conftest import SHARED_DAISY

hebi_rm = pytest.importorskip("hebi.robot_model")

RNG = np.random.default_rng(7)


def hebi_leg(side: str):
    """HEBI's own kinematics of one Daisy leg, built from the same description (left/right)."""
    m = hebi_rm.RobotModel()
    m.add_actuator("X8-9")
    m.add_bracket("X5-HeavyBracket", f"{side}-inside")
    m.add_actuator("X8-16")
    m.add_link("X5", 0.325, np.pi)
    m.add_actuator("X8-9")
    m.add_link("X5", 0.325, 0.0)
    m.add_end_effector("custom")
    return m


def random_q(n=18):
    return RNG.uniform(-0.9, 0.9, n)


@pytest.mark.parametrize("leg", range(6))
def test_fk_and_jacobian_match_hebi(leg):
    m = hebi_leg("left" if d.SIDES[leg] > 0 else "right")
    R_mount = d._rot_z(d.MOUNT_ANGLES[leg])
    for _ in range(20):
        q = RNG.uniform(-1.0, 1.0, 3)
        p_hebi = m.get_end_effector(q)[:3, 3]           # in the leg mount frame
        J_hebi = m.get_jacobian_end_effector(q)[:3]
        p_mine = R_mount.T @ (d.leg_fk(leg, q) - d.mount_position(leg))
        J_mine = R_mount.T @ d.leg_jacobian(leg, q)
        np.testing.assert_allclose(p_mine, p_hebi, atol=1e-6)
        np.testing.assert_allclose(J_mine, J_hebi, atol=1e-6)


@pytest.mark.skipif(not SHARED_DAISY.is_dir(), reason="HEBI's HRDF files are not next to the repo")
@pytest.mark.parametrize("side,leg", [("left", 0), ("right", 1)])
def test_fk_and_gravity_match_hebi_hrdf(side, leg):
    m = hebi_rm.import_from_hrdf(str(SHARED_DAISY / f"{side}.hrdf"))
    R_mount = d._rot_z(d.MOUNT_ANGLES[leg])
    g_mount = np.array([0.4, -0.3, -9.81])
    for _ in range(10):
        q = RNG.uniform(-1.0, 1.0, 3)
        p_mine = R_mount.T @ (d.leg_fk(leg, q) - d.mount_position(leg))
        np.testing.assert_allclose(p_mine, m.get_end_effector(q)[:3, 3], atol=1e-6)
        # hebi's grav-comp efforts hold the leg: they are minus the generalized gravity force.
        tau_g = d.leg_gravity_torques(leg, q, R_mount @ g_mount)
        np.testing.assert_allclose(-tau_g, m.get_grav_comp_efforts(q, g_mount), atol=1e-4)
    np.testing.assert_allclose(sum(m.masses), sum(pm.mass for pm in d.leg_point_masses(d.SIDES[leg])), atol=1e-6)


@pytest.fixture(scope="module")
def plant():
    p = MultibodyPlant(0.0)
    Parser(p).AddModels(str(daisy_model.MODEL_PATH))
    p.Finalize()
    return p


def test_fk_jacobian_gravity_match_drake_plant(plant):
    ctx = plant.CreateDefaultContext()
    names = d.joint_names()
    B = plant.GetBodyByName("chassis").body_frame()
    for _ in range(5):
        q = random_q()
        for i, n in enumerate(names):
            plant.GetJointByName(n).set_angle(ctx, q[i])
        tau_g = plant.CalcGravityGeneralizedForces(ctx)
        cols = [plant.GetJointByName(n).velocity_start() for n in names]
        np.testing.assert_allclose(tau_g[cols], d.gravity_torques(q, [0, 0, -9.81]), atol=1e-6)
        for leg in range(6):
            F = plant.GetFrameByName(f"L{leg + 1}_foot_center")
            p = plant.CalcRelativeTransform(ctx, B, F).translation()
            np.testing.assert_allclose(p, d.leg_fk(leg, q[d.leg_slice(leg)]), atol=1e-8)
            J = plant.CalcJacobianTranslationalVelocity(ctx, JacobianWrtVariable.kV, F, [0, 0, 0], B, B)
            np.testing.assert_allclose(J[:, cols[3 * leg:3 * leg + 3]], d.leg_jacobian(leg, q[d.leg_slice(leg)]), atol=1e-8)


def test_ik_round_trip_on_the_knee_up_branch():
    nominal = d.nominal_foot_positions()
    for _ in range(50):
        target = nominal + RNG.uniform(-0.12, 0.12, (6, 3))
        q = d.inverse_kinematics(target)
        np.testing.assert_allclose(d.foot_positions(q), target, atol=1e-9)


def test_nominal_stance_is_the_hebi_demo_stance():
    p = d.foot_positions(d.nominal_joint_positions())
    np.testing.assert_allclose(np.hypot(p[:, 0], p[:, 1]), 0.55, atol=1e-9)
    np.testing.assert_allclose(p[:, 2], -d.NOMINAL_BODY_HEIGHT + d.FOOT_RADIUS, atol=1e-9)


@pytest.mark.parametrize("target,reason", [
    ([1.2, 0.7, -0.2], "beyond"),
    (list(d.mount_position(0) + [0.017, 0.01, 0.0]), "J1 axis"),
    ([np.nan, 0.0, 0.0], "not finite"),
])
def test_unreachable_targets_are_reported_clearly(target, reason):
    with pytest.raises(d.UnreachableTargetError) as e:
        d.leg_ik(0, np.array(target))
    msg = str(e.value)
    assert "leg 0" in msg and reason in msg


def test_clamped_ik_returns_the_nearest_reachable_pose():
    far = np.array([1.5, 0.9, -0.2])
    q = d.leg_ik(0, far, clamp=True)
    p = d.leg_fk(0, q)
    assert np.linalg.norm(p - d.mount_position(0)) < np.linalg.norm(far - d.mount_position(0))
    assert np.all(q >= d.POSITION_LIMITS_LOWER[:3]) and np.all(q <= d.POSITION_LIMITS_UPPER[:3])


def test_joint_names_follow_hebi_modules():
    names = d.joint_names()
    assert names[:3] == ["L1_J1_base", "L1_J2_shoulder", "L1_J3_elbow"]
    assert names[-1] == "L6_J3_elbow" and len(names) == 18


def test_vectorised_kinematics_equal_the_per_leg_functions():
    for _ in range(30):
        q = RNG.uniform(-1.2, 1.2, 18)
        g = RNG.normal(size=3)
        np.testing.assert_allclose(d.foot_positions_all(q), d.foot_positions(q), atol=1e-12)
        np.testing.assert_allclose(d.foot_jacobians_all(q), d.foot_jacobians(q), atol=1e-12)
        np.testing.assert_allclose(d.gravity_torques_all(q, g), d.gravity_torques(q, g), atol=1e-12)
        P = d.nominal_foot_positions() + RNG.uniform(-0.4, 0.4, (6, 3))
        q_vec, clamped = d.inverse_kinematics_clamped(P)
        np.testing.assert_allclose(q_vec, np.concatenate([d.leg_ik(i, P[i], clamp=True) for i in range(6)]), atol=1e-12)
        for leg in range(6):
            if not clamped[leg]:
                np.testing.assert_allclose(d.leg_fk(leg, q_vec[3 * leg:3 * leg + 3]), P[leg], atol=1e-9)
