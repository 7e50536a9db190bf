"""Contact estimation: eqs. 6-7 cores, the estimator system, the simulated contact sensor."""

import numpy as np
import pytest
from pydrake.geometry import (AddCompliantHydroelasticProperties, AddContactMaterial,
                              AddRigidHydroelasticProperties, Box, ProximityProperties, Sphere)
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlant, CoulombFriction, MultibodyPlantConfig
from pydrake.multibody.tree import SpatialInertia, UnitInertia
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from tercap_drake.config import load_typed
from tercap_drake.perception.contact import (ContactConfig, ContactEstimator, ContactSensorConfig,
                                  ContactSensorSim, contact_from_grf, contact_from_sensor,
                                  estimate_contact, foot_forces_W, release_after, sensor_readings)


def _F_B(fz):
    F = np.zeros((6, 3))
    F[:, 2] = fz
    return F.ravel()


def test_grf_threshold_eq6():
    fz = np.array([-9.0, 0.0, 1e-6, 30.0, -0.1, 60.0])
    np.testing.assert_array_equal(contact_from_grf(fz), [0, 0, 1, 1, 0, 1])
    np.testing.assert_array_equal(contact_from_grf(fz, f_c=20.0), [0, 0, 0, 1, 0, 1])
    np.testing.assert_array_equal(estimate_contact(ContactConfig(), _F_B(fz)), [0, 0, 1, 1, 0, 1])


def test_grf_hysteresis():
    kw = dict(hysteresis=True, f_on=5.0, f_off=1.0)
    prev = np.array([0, 0, 0, 1, 1, 1], bool)
    fz = np.array([0.5, 3.0, 6.0, 0.5, 3.0, 6.0])
    np.testing.assert_array_equal(contact_from_grf(fz, prev, **kw), [0, 0, 1, 0, 1, 1])
    # A noisy signal around 3 N never toggles once on, and never turns on from off.
    noise = 3.0 + np.random.default_rng(0).uniform(-1.5, 1.5, (200, 6))
    c_on, c_off = np.ones(6, bool), np.zeros(6, bool)
    for row in noise:
        c_on, c_off = contact_from_grf(row, c_on, **kw), contact_from_grf(row, c_off, **kw)
        assert c_on.all() and not c_off.any()


def test_sensor_threshold_eq7():
    np.testing.assert_array_equal(contact_from_sensor([0.05, 0.2, 0.3, 0.0, 1.0, 0.11], [0.1] * 6),
                                  [0, 1, 1, 0, 1, 1])
    np.testing.assert_array_equal(contact_from_sensor([0.2] * 6, [0.1, 0.3, 0.1, 0.3, 0.1, 0.3]),
                                  [1, 0, 1, 0, 1, 0])


def test_config_validation_and_yaml():
    c = load_typed(ContactConfig, text="mode: sensor\nr_c: [0.2, 0.2, 0.2, 0.2, 0.2, 0.3]\n")
    assert c.mode == "sensor" and c.r_c[5] == 0.3 and c.f_c == 0.0
    for bad in (ContactConfig(mode="vision"), ContactConfig(hysteresis=True, f_on=1.0, f_off=2.0),
                ContactConfig(r_c=[0.1])):
        with pytest.raises(ValueError):
            bad.validate()
    s = load_typed(ContactSensorConfig, text="noise_std: 0.0\nseed: 4\n")
    assert s.noise_std == 0.0 and s.seed == 4


def test_estimator_system_grf_with_hysteresis():
    est = ContactEstimator(ContactConfig(hysteresis=True, f_on=5.0, f_off=1.0))
    assert est.num_input_ports() == 1 and est.get_input_port(0).get_name() == "F_B"
    ctx = est.CreateDefaultContext()
    out = est.GetOutputPort("contact")
    assert out.Eval(ctx).tolist() == [0.0] * 6
    est.GetInputPort("F_B").FixValue(ctx, _F_B([0.0] * 6))
    sim = Simulator(est, ctx)
    sim.Initialize()
    period = 1.0 / est.config.rate_hz
    for k, (fz, expected) in enumerate((([6, 3, 0, 6, 3, 0], [1, 0, 0, 1, 0, 0]),
                                        ([3, 3, 3, 0.5, 6, 6], [1, 0, 0, 0, 1, 1]),
                                        ([0.5] * 6, [0] * 6))):
        est.GetInputPort("F_B").FixValue(ctx, _F_B(fz))
        sim.AdvanceTo((k + 1) * period)  # one tick: the update at k * period reads fz
        assert out.Eval(ctx).tolist() == expected


def test_release_after_n_samples_without_contact():
    prev, misses = np.array([1, 1, 0, 1], bool), np.zeros(4)
    raw = np.array([0, 1, 0, 0], bool)
    c, misses = release_after(raw, prev, misses, 3)
    assert c.tolist() == [True, True, False, True] and misses.tolist() == [1, 0, 0, 1]
    c, misses = release_after(np.array([0, 1, 0, 1], bool), c, misses, 3)   # leg 3 back: reset
    assert c.tolist() == [True, True, False, True] and misses.tolist() == [2, 0, 0, 0]
    c, misses = release_after(np.zeros(4, bool), c, misses, 3)
    assert c.tolist() == [False, True, False, True] and misses.tolist() == [0, 1, 0, 1]
    c1, _ = release_after(raw, prev, np.zeros(4), 1)                       # n = 1: no debounce
    assert c1.tolist() == raw.tolist()
    with pytest.raises(ValueError, match="release_samples"):
        ContactConfig(release_samples=0).validate()


def test_estimator_system_keeps_contact_through_a_one_tick_dip():
    est = ContactEstimator(ContactConfig(hysteresis=True, f_on=8.0, f_off=4.0, release_samples=3))
    ctx = est.CreateDefaultContext()
    est.GetInputPort("F_B").FixValue(ctx, _F_B([0.0] * 6))
    sim = Simulator(est, ctx)
    sim.Initialize()
    period, seen = 1.0 / est.config.rate_hz, []
    for k, f in enumerate([10, 2, 9, 2, 2, 2, 9]):   # a dip of one tick, then three
        est.GetInputPort("F_B").FixValue(ctx, _F_B([f] * 6))
        sim.AdvanceTo((k + 1) * period)
        seen.append(est.GetOutputPort("contact").Eval(ctx)[0])
    assert seen == [1, 1, 1, 1, 1, 0, 1]


def test_estimator_system_sensor_mode():
    est = ContactEstimator(ContactConfig(mode="sensor", r_c=[0.1, 0.1, 0.1, 0.5, 0.5, 0.5]))
    ctx = est.CreateDefaultContext()
    est.GetInputPort("contact_sensor").FixValue(ctx, [0.2, 0.0, 0.6, 0.2, 0.0, 0.6])
    sim = Simulator(est, ctx)
    sim.AdvanceTo(0.01)
    assert est.GetOutputPort("contact").Eval(ctx).tolist() == [1, 0, 1, 0, 0, 1]


def test_sensor_curve_saturates_and_noise_is_seeded():
    cfg = ContactSensorConfig(noise_std=0.0)
    r = sensor_readings([0.0, 2.5, 20.0, 200.0, 1e4, 9.81], cfg, 0)
    assert r[0] == 0.0 and r[3] < 1.0 and r[4] == pytest.approx(1.0)
    assert np.all(np.diff(r[:5]) > 0)
    assert r[1] > 0.1 > sensor_readings([1.5], cfg, 0)[0]  # r_c = 0.1 is about 2.1 N
    noisy = ContactSensorConfig(noise_std=0.02, seed=5)
    a, b = sensor_readings([10.0] * 6, noisy, 7), sensor_readings([10.0] * 6, noisy, 7)
    assert np.array_equal(a, b) and not np.array_equal(a, sensor_readings([10.0] * 6, noisy, 8))


def _drop_plant(point_contact: bool, sphere_first: bool):
    """Six free spheres ("feet"); only leg 2's sphere is over the compliant box, the others hang
    in the air far away. Returns the diagram, the plant and the six body indices."""
    b = DiagramBuilder()
    model = "point" if point_contact else "hydroelastic_with_fallback"
    plant, _ = AddMultibodyPlant(MultibodyPlantConfig(time_step=1e-3, contact_model=model,
                                                      discrete_contact_approximation="lagged"), b)
    box = ProximityProperties()
    AddCompliantHydroelasticProperties(0.1, 1e6, box)
    AddContactMaterial(dissipation=5.0, point_stiffness=1e4, friction=CoulombFriction(0.8, 0.8),
                       properties=box)

    def add_box():
        plant.RegisterCollisionGeometry(plant.world_body(), RigidTransform([0, 0, -0.05]),
                                        Box(1.0, 1.0, 0.1), "box", box)
    if not sphere_first:
        add_box()
    bodies = []
    for leg in range(6):
        body = plant.AddRigidBody(f"foot{leg}", SpatialInertia(1.0, np.zeros(3), UnitInertia.SolidSphere(0.025)))
        props = ProximityProperties()
        AddRigidHydroelasticProperties(0.01, props)
        AddContactMaterial(point_stiffness=1e6, friction=CoulombFriction(0.8, 0.8), properties=props)
        plant.RegisterCollisionGeometry(body, RigidTransform(), Sphere(0.025), f"foot{leg}", props)
        bodies.append(body.index())
    if sphere_first:
        add_box()
    plant.Finalize()
    return b, plant, bodies


@pytest.mark.parametrize("point_contact, sphere_first", [(False, False), (False, True), (True, False)])
def test_contact_sensor_sim_on_a_resting_sphere(point_contact, sphere_first):
    b, plant, bodies = _drop_plant(point_contact, sphere_first)
    cfg = ContactSensorConfig(noise_std=0.0)
    sensor = b.AddSystem(ContactSensorSim(plant, bodies, cfg))
    est = b.AddSystem(ContactEstimator(ContactConfig(mode="sensor")))
    b.Connect(plant.get_contact_results_output_port(), sensor.GetInputPort("contact_results"))
    b.Connect(sensor.GetOutputPort("contact_sensor"), est.GetInputPort("contact_sensor"))
    diagram = b.Build()
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    pc = plant.GetMyMutableContextFromRoot(ctx)
    for leg, body in enumerate(bodies):
        xyz = [0.0, 0.0, 0.03] if leg == 2 else [10.0 + leg, 0.0, 2.0]
        plant.SetFreeBodyPose(pc, plant.get_body(body), RigidTransform(xyz))
    sim.AdvanceTo(0.6)
    results = plant.get_contact_results_output_port().Eval(pc)
    n_hydro, n_point = results.num_hydroelastic_contacts(), results.num_point_pair_contacts()
    assert (n_hydro, n_point) == ((0, 1) if point_contact else (1, 0))
    if not point_contact:  # the two registration orders put the foot on either side (M or N)
        foot_is_M = results.hydroelastic_contact_info(0).contact_surface().id_M() in sensor.foot_of_geometry
        assert foot_is_M == sphere_first
    F = foot_forces_W(results, sensor.foot_of_geometry)
    assert F[2, 2] == pytest.approx(9.81, rel=0.05)  # the box pushes the sphere up
    assert np.all(F[[0, 1, 3, 4, 5]] == 0.0)
    readings = sensor.GetOutputPort("contact_sensor").Eval(sensor.GetMyContextFromRoot(ctx))
    assert readings[2] == pytest.approx(1.0 - np.exp(-9.81 / 20.0), rel=0.05)
    assert est.GetOutputPort("contact").Eval(est.GetMyContextFromRoot(ctx)).tolist() == [0, 0, 1, 0, 0, 0]


def test_contact_sensor_sim_needs_six_feet():
    _, plant, bodies = _drop_plant(False, False)
    with pytest.raises(ValueError):
        ContactSensorSim(plant, bodies[:5])


def test_estimator_reads_non_finite_forces_as_unknown_contact():
    """Issue 22: a NaN force read as 'no contact', so the EFSM saw the foot in the air and took
    the stance resumed after a NaN burst for a landing. Now it is unknown (NaN), then recovers."""
    est = ContactEstimator(ContactConfig())
    ctx = est.CreateDefaultContext()
    out = est.GetOutputPort("contact")
    sim = Simulator(est, ctx)
    period = 1.0 / est.config.rate_hz
    for k, fz in enumerate(([50.0] * 6, [np.nan, 50, np.inf, 50, 50, 50], [50.0] * 6)):
        est.GetInputPort("F_B").FixValue(ctx, _F_B(fz))
        if k == 0:
            sim.Initialize()
        sim.AdvanceTo((k + 1) * period)
        c = out.Eval(ctx)
        if k == 1:
            assert np.isnan(c[[0, 2]]).all() and c[[1, 3, 4, 5]].tolist() == [1.0] * 4
        else:
            assert c.tolist() == [1.0] * 6


@pytest.mark.parametrize("config", [ContactConfig(), ContactConfig(hysteresis=True, f_on=6.0, f_off=2.0),
                                    ContactConfig(f_c=3.0, release_samples=3),
                                    ContactConfig(mode="sensor", r_c=[0.1, 0.2, 0.1, 0.3, 0.1, 0.1],
                                                  release_samples=2)])
def test_compiled_estimator_update_equals_the_readable_steps(config):
    """The system's one compiled tick (estimator_update) against estimate_contact, release_after
    and unknown_legs over a random 400-tick signal with NaN bursts."""
    from tercap_drake.perception.contact import (estimate_contact, estimator_update, release_after,
                                                 unknown_legs)
    rng = np.random.default_rng(7)
    n = 18 if config.mode == "grf" else 6
    c_prev, m_prev = np.zeros(6), np.zeros(6)
    c_ref, m_ref = np.zeros(6), np.zeros(6)
    seen = set()
    for k in range(400):
        signal = rng.uniform(-2.0, 9.0, n) if config.mode == "grf" else rng.uniform(0.0, 0.4, n)
        if k % 37 in (5, 6):
            signal[rng.integers(0, n, 3)] = np.nan
        previous = c_ref > 0.5
        raw = estimate_contact(config, signal, previous)
        c, m_ref = release_after(raw, previous, m_ref, int(config.release_samples))
        c_ref = np.where(unknown_legs(config, signal), np.nan, c.astype(float))
        c_prev, m_prev = estimator_update(config, signal, c_prev, m_prev)
        np.testing.assert_array_equal(c_prev, c_ref)
        np.testing.assert_array_equal(m_prev, m_ref)
        seen.update(np.nan_to_num(c_ref, nan=-1).tolist())
    assert seen == {-1.0, 0.0, 1.0}  # contact, none and unknown all happened


def test_compiled_estimator_update_refuses_a_signal_of_the_wrong_size():
    """The kernel checks no bounds: the wrapper names the sizes instead of reading past an array."""
    from tercap_drake.perception.contact import estimator_update
    with pytest.raises(ValueError, match="signal must hold 18 values"):
        estimator_update(ContactConfig(), np.ones(6), np.zeros(6), np.zeros(6))
