"""End-effector state observer: core, LeafSystem, and against Drake's ContactResults."""

import json

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw

from tercap_drake import daisy as d
from tercap_drake.cli import main as tercap
from tercap_drake.observer import EndEffectorStateObserver, observe

RNG = np.random.default_rng(3)


def statics(q, F_B, R_MB):
    """Joint torques that hold the legs still while the ground pushes with F_B."""
    g_B = R_MB.T @ np.array([0, 0, -d.GRAVITY])
    tau = np.empty(18)
    for leg in range(6):
        s = d.leg_slice(leg)
        J = d.leg_jacobian(leg, q[s])
        tau[s] = -J.T @ F_B[leg] - d.leg_gravity_torques(leg, q[s], g_B)
    return tau


def test_observer_recovers_foot_forces_on_a_tilted_body():
    q = d.nominal_joint_positions() + RNG.uniform(-0.1, 0.1, 18)
    X_MB = RigidTransform(RollPitchYaw(0.1, -0.15, 0.7), [1.0, 2.0, 0.2])
    F = RNG.uniform(-5, 60, (6, 3))
    tau = statics(q, F, X_MB.rotation().matrix())
    p_BF, p_MF, v_BF, F_B = observe(q, np.zeros(18), tau, X_MB)
    np.testing.assert_allclose(F_B, F, atol=1e-9)
    np.testing.assert_allclose(p_MF, [X_MB @ p for p in p_BF], atol=1e-12)
    np.testing.assert_allclose(v_BF, 0.0)


def test_raised_leg_reads_zero_force():
    q = d.nominal_joint_positions()
    tau = statics(q, np.zeros((6, 3)), np.eye(3))
    assert np.abs(observe(q, np.zeros(18), tau, RigidTransform())[3]).max() < 1e-9


def test_leaf_system_ports_match_the_core():
    sys = EndEffectorStateObserver()
    ctx = sys.CreateDefaultContext()
    q = d.nominal_joint_positions()
    v = RNG.normal(size=18)
    tau = RNG.normal(size=18)
    X = RigidTransform(RollPitchYaw(0.0, 0.05, 0.3), [0.5, 0.5, 0.2])
    sys.GetInputPort("q").FixValue(ctx, q)
    sys.GetInputPort("v").FixValue(ctx, v)
    sys.GetInputPort("tau").FixValue(ctx, tau)
    sys.GetInputPort("X_MB").FixValue(ctx, X)
    expected = observe(q, v, tau, X)
    for name, e in zip(("p_BF", "p_MF", "v_BF", "F_B"), expected):
        np.testing.assert_allclose(sys.GetOutputPort(name).Eval(ctx), e.ravel(), atol=1e-12)


@pytest.mark.parametrize("scenario", ["flat_floor", "mattress"])
def test_tercap_stand_observer_matches_contact_results(scenario, tmp_path):
    out = tmp_path / scenario
    assert tercap(["stand", "--scenario", scenario, "--out", str(out)]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["weight_n"] == pytest.approx(21 * 9.81)
    assert [c["name"] for c in m["cases"]] == ["all_legs", "tripod0_raised", "tripod1_raised"]
    assert m["cases"][1]["stance_legs"] == [1, 2, 5] and m["cases"][2]["stance_legs"] == [0, 3, 4]
    for c in m["cases"]:
        obs, con = np.array(c["grf_observer_z"]), np.array(c["grf_contact_z"])
        stance = c["stance_legs"]
        assert abs(obs[stance].sum() - m["weight_n"]) <= 0.03 * m["weight_n"]
        assert np.all(np.abs(obs - con) <= np.maximum(0.03 * np.abs(con), 1.0))
        raised = [i for i in range(6) if i not in stance]
        assert np.all(np.abs(con[raised]) < 1e-6)


def test_singular_leg_reads_nan_not_a_crash():
    q = d.nominal_joint_positions()
    q[3:6] = 0.0  # leg 1 stretched straight out: its Jacobian is singular
    F = observe(q, np.zeros(18), np.ones(18), RigidTransform())[3]
    assert np.all(np.isnan(F[1])) and np.all(np.isfinite(np.delete(F, 1, axis=0)))


def test_point_contact_variant_stands_and_matches_contact_results(tmp_path):
    cfg = tmp_path / "point.yaml"
    cfg.write_text("sim:\n  contact: {model: point}\n")
    out = tmp_path / "point"
    assert tercap(["stand", "--scenario", "mattress", "--config", str(cfg), "--out", str(out)]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["contact_model"] == "point"
    for c in m["cases"]:
        obs, con = np.array(c["grf_observer_z"]), np.array(c["grf_contact_z"])
        assert abs(c["sum_observer_z"] - m["weight_n"]) <= 0.03 * m["weight_n"]
        assert np.all(np.abs(obs - con) <= np.maximum(0.03 * np.abs(con), 1.0))
