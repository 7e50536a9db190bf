"""Localisation stage: eq. 1 chain, the simulated tracking camera, leg odometry, drift report."""

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantValueSource

from tercap_drake.robot import daisy
from tercap_drake.config import load_typed
from tercap_drake.perception.localisation import (
    LegOdometry, LegOdometryConfig, Localisation, LocalisationConfig, PoseConfig,
    TrackingCameraConfig, TrackingCameraSim, camera_noise, compose_map_pose, leg_odometry_step,
    odometry_drift, quaternion_to_rotation, rot_z, yaw_of)

CHAIN = LocalisationConfig(X_MO=PoseConfig(xyz=[1.0, -2.0, 0.1], rpy=[0.0, 0.0, 0.7]),
                           X_PB=PoseConfig(xyz=[-0.25, 0.0, -0.08], rpy=[0.05, -0.1, 0.2]))
X_WB_TRUE = RigidTransform(RollPitchYaw(0.02, -0.03, 1.1), [2.0, 1.5, 0.21])


def _camera_diagram(camera_config, chain=CHAIN, X_WB=X_WB_TRUE):
    b = DiagramBuilder()
    src = b.AddSystem(ConstantValueSource(AbstractValue.Make(X_WB)))
    cam = b.AddSystem(TrackingCameraSim(camera_config, chain))
    loc = b.AddSystem(Localisation(chain))
    b.Connect(src.get_output_port(), cam.GetInputPort("X_WB"))
    b.Connect(cam.GetOutputPort("X_OP"), loc.GetInputPort("X_OP"))
    b.ExportOutput(loc.GetOutputPort("X_MB"), "X_MB")
    b.ExportOutput(cam.GetOutputPort("X_OP"), "X_OP")
    return b.Build()


def test_chain_is_eq1():
    X_OP = RigidTransform(RollPitchYaw(0.1, 0.2, 0.3), [0.4, 0.5, 0.6])
    loc = Localisation(CHAIN)
    ctx = loc.CreateDefaultContext()
    loc.GetInputPort("X_OP").FixValue(ctx, X_OP)
    X_MB = loc.GetOutputPort("X_MB").Eval(ctx)
    expected = CHAIN.X_MO.to_rigid_transform() @ X_OP @ CHAIN.X_PB.to_rigid_transform()
    assert X_MB.IsNearlyEqualTo(expected, 1e-12)
    assert compose_map_pose(RigidTransform(), X_OP, RigidTransform()).IsExactlyEqualTo(X_OP)


def test_ideal_camera_round_trip_gives_truth():
    diagram = _camera_diagram(TrackingCameraConfig())
    sim = Simulator(diagram)
    sim.Initialize()
    ctx = sim.get_context()
    assert diagram.GetOutputPort("X_MB").Eval(ctx).IsNearlyEqualTo(X_WB_TRUE, 1e-9)
    sim.AdvanceTo(0.05)
    assert diagram.GetOutputPort("X_MB").Eval(ctx).IsNearlyEqualTo(X_WB_TRUE, 1e-9)


def _noisy_config(seed=3):
    return TrackingCameraConfig(rate_hz=200.0, position_std=0.002, rpy_std=[0.001, 0.001, 0.003],
                                position_drift=0.01, rpy_drift=[0.0, 0.0, 0.01], seed=seed)


def _run_camera(config, t=0.2):
    diagram = _camera_diagram(config)
    sim = Simulator(diagram)
    sim.AdvanceTo(t)
    return diagram.GetOutputPort("X_OP").Eval(sim.get_context())


def test_camera_noise_is_seeded_and_reproducible():
    a, b = _run_camera(_noisy_config(3)), _run_camera(_noisy_config(3))
    assert a.IsExactlyEqualTo(b)
    c = _run_camera(_noisy_config(4))
    assert not a.IsNearlyEqualTo(c, 1e-6)
    ideal = _run_camera(TrackingCameraConfig())
    assert not a.IsNearlyEqualTo(ideal, 1e-5)


def test_camera_noise_statistics():
    cfg = _noisy_config()
    n, T = 4000, 1.0
    drift = np.zeros(6)
    white, final = [], []
    for k in range(n):
        d_new, err = camera_noise(cfg, k, drift)
        white.append(err - d_new)
        drift = d_new
    white = np.array(white)
    assert np.std(white[:, 0]) == pytest.approx(cfg.position_std, rel=0.1)
    assert np.std(white[:, 5]) == pytest.approx(cfg.rpy_std[2], rel=0.1)
    # Random walk: many independent 1 s walks (200 samples each) have std drift_rate * sqrt(1 s).
    for seed in range(200):
        c = TrackingCameraConfig(rate_hz=200.0, position_drift=0.01, seed=seed)
        d = np.zeros(6)
        for k in range(int(T * c.rate_hz) + 1):
            d, _ = camera_noise(c, k, d)
        final.append(d[0])
    assert np.std(final) == pytest.approx(0.01 * np.sqrt(T), rel=0.25)


def _body_path(n):
    """Body poses in M along a curved path (translation, yaw, small roll/pitch)."""
    s = np.linspace(0.0, 1.0, n)
    return [RigidTransform(RollPitchYaw(0.02 * np.sin(3 * u), -0.01 * u, 0.4 * u),
                           [0.3 * u, 0.1 * u * u, 0.21 + 0.01 * np.sin(5 * u)]) for u in s]


def test_leg_odometry_core_recovers_a_body_moving_over_fixed_feet():
    rng = np.random.default_rng(0)
    poses = _body_path(40)
    p_MF = daisy.nominal_foot_positions() + np.array([0.0, 0.0, 0.21])  # fixed stance feet in M
    p_MB = poses[0].translation()
    p_BF_prev = np.array([poses[0].inverse() @ p for p in p_MF])
    A, B = np.isin(range(6), daisy.TRIPODS[0]), np.isin(range(6), daisy.TRIPODS[1])
    pattern = [A] * 8 + [A | B] * 2 + [B] * 8 + [A | B] * 2  # tripod stance with double support
    contact_prev = pattern[0]
    for k in range(1, len(poses)):
        X = poses[k]
        contact = pattern[k % len(pattern)]
        p_BF = np.array([X.inverse() @ p for p in p_MF])
        p_BF[~contact] += rng.normal(0, 0.05, (int((~contact).sum()), 3))  # swing feet move freely
        p_MB = leg_odometry_step(p_MB, poses[k - 1].rotation().matrix(), X.rotation().matrix(),
                                 p_BF_prev, p_BF, contact & contact_prev)
        p_BF_prev, contact_prev = p_BF, contact
        np.testing.assert_allclose(p_MB, X.translation(), atol=1e-12)
    assert np.array_equal(leg_odometry_step(p_MB, np.eye(3), np.eye(3), p_BF, p_BF + 1.0,
                                            np.zeros(6, bool)), p_MB)


def test_quaternion_helpers():
    R = RotationMatrix(RollPitchYaw(0.1, -0.2, 2.5))
    np.testing.assert_allclose(quaternion_to_rotation(R.ToQuaternion().wxyz()), R.matrix(), atol=1e-12)
    assert yaw_of(rot_z(-1.2)) == pytest.approx(-1.2)


def test_leg_odometry_system_tracks_translation_and_yaw_offset():
    cfg = LegOdometryConfig(initial_xyz=[1.0, 2.0, 0.21], initial_yaw=0.5)
    sys = LegOdometry(cfg)
    ctx = sys.CreateDefaultContext()
    assert sys.GetOutputPort("X_MB").Eval(ctx).translation().tolist() == [1.0, 2.0, 0.21]
    yaw_in0 = -0.3  # the orientation sensor's own heading at start (arbitrary)
    R_GB = rot_z(yaw_in0)
    p_GF = daisy.nominal_foot_positions() @ R_GB.T  # feet fixed in the sensor frame G, B at its origin
    sys.GetInputPort("contact").FixValue(ctx, np.ones(6))
    sys.GetInputPort("body_orientation").FixValue(ctx, RotationMatrix(R_GB).ToQuaternion().wxyz())
    for k in range(12):
        p_GB = R_GB @ np.array([0.005 * k, 0.0, 0.0])  # forward along its heading over fixed feet
        sys.GetInputPort("q").FixValue(ctx, daisy.inverse_kinematics((p_GF - p_GB) @ R_GB))
        ctx.SetDiscreteState(sys.EvalUniquePeriodicDiscreteUpdate(ctx).value())
    X = sys.GetOutputPort("X_MB").Eval(ctx)
    assert yaw_of(X.rotation().matrix()) == pytest.approx(0.5, abs=1e-9)
    expected = np.array([1.0, 2.0, 0.21]) + rot_z(0.5) @ np.array([0.005 * 11, 0.0, 0.0])
    np.testing.assert_allclose(X.translation(), expected, atol=1e-6)


def test_odometry_drift_report():
    truth = [RigidTransform(RotationMatrix.MakeZRotation(0.0), [x, 0.0, 0.2]) for x in np.linspace(0, 2, 21)]
    est = [RigidTransform(RotationMatrix.MakeZRotation(0.01 * i), X.translation() + [0.0, 0.001 * i, 0.0])
           for i, X in enumerate(truth)]
    r = odometry_drift(est, truth)
    assert r.final == pytest.approx(0.02) and r.max == pytest.approx(0.02)
    assert r.path_length == pytest.approx(2.0) and r.final_percent == pytest.approx(1.0)
    assert r.yaw_final == pytest.approx(0.2)
    r2 = odometry_drift(np.zeros((3, 3)), np.zeros((3, 3)))
    assert r2.final == 0.0 and np.isnan(r2.final_percent) and np.isnan(r2.yaw_max)
    with pytest.raises(ValueError):
        odometry_drift(np.zeros((3, 3)), np.zeros((2, 3)))


def test_configs_load_from_yaml():
    c = load_typed(LocalisationConfig, text="X_MO: {xyz: [1, 2, 3], rpy: [0, 0, 0.5]}\n")
    assert c.X_MO.xyz == [1.0, 2.0, 3.0] and c.X_PB.rpy == [0.0, 0.0, 0.0]
    t = load_typed(TrackingCameraConfig, text="rate_hz: 100\nposition_std: 0.001\nseed: 7\n")
    assert t.rate_hz == 100.0 and t.seed == 7
    o = load_typed(LegOdometryConfig, text="initial_yaw: 1.0\n")
    assert o.initial_yaw == 1.0 and o.rate_hz == 250.0
