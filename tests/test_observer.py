"""End-effector state observer: core, LeafSystem, and against Drake's ContactResults."""

import json

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw

from tercap_drake.robot import daisy as d
from tercap_drake.robot import scenario as scn
from tercap_drake.run_config import RunConfig
from tercap_drake.cli import main as tercap
from tercap_drake.perception.observer import EndEffectorStateObserver, LegDynamics, ObserverConfig, observe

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
    sys = EndEffectorStateObserver(ObserverConfig(dynamics=False))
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


def test_leaf_system_removes_leg_inertia_with_the_backward_difference_of_v():
    from pydrake.systems.analysis import Simulator
    sys = EndEffectorStateObserver(ObserverConfig(dynamics=True, rate_hz=250.0))
    ctx = sys.CreateDefaultContext()
    q = d.nominal_joint_positions() + RNG.uniform(-0.1, 0.1, 18)
    v1, v2, tau = RNG.normal(size=18), RNG.normal(size=18), RNG.normal(size=18)
    X = RigidTransform(RollPitchYaw(0.0, 0.05, 0.3), [0.5, 0.5, 0.2])
    for port, val in (("q", q), ("v", v1), ("tau", tau), ("X_MB", X)):
        sys.GetInputPort(port).FixValue(ctx, val)
    dyn = LegDynamics()
    simulator = Simulator(sys, ctx)
    simulator.Initialize()
    # before two ticks: no acceleration known, velocity terms only
    np.testing.assert_allclose(sys.GetOutputPort("F_B").Eval(ctx),
                               observe(q, v1, tau, X, dyn.torques(q, v1, np.zeros(18)))[3].ravel(), atol=1e-12)
    simulator.AdvanceTo(0.004)  # the tick at t = 0 remembers v1
    sys.GetInputPort("v").FixValue(ctx, v2)
    simulator.AdvanceTo(0.008)  # the tick at t = 0.004 sees v2: vdot
    vdot = (v2 - v1) / 0.004
    F = sys.GetOutputPort("F_B").Eval(ctx)
    np.testing.assert_allclose(F, observe(q, v2, tau, X, dyn.torques(q, v2, vdot))[3].ravel(), atol=1e-9)
    assert np.abs(F - observe(q, v2, tau, X)[3].ravel()).max() > 1.0  # the inertia is not negligible
    # NaN velocity feedback: the quasi-static estimate, no crash and no NaN forces
    sys.GetInputPort("v").FixValue(ctx, np.full(18, np.nan))
    np.testing.assert_allclose(sys.GetOutputPort("F_B").Eval(ctx), observe(q, v2, tau, X)[3].ravel(), atol=1e-12)


@pytest.mark.parametrize("seed, speed", [(0, 1.0), (1, 1.0), (2, 4.0), (3, 0.0)])
def test_leg_dynamics_is_drakes_inverse_dynamics_of_the_welded_robot(seed, speed):
    """Against Drake's own inverse dynamics of the (floating) Daisy model with the chassis at
    rest: the joint rows of CalcInverseDynamics equal LegDynamics.torques (our compiled
    Newton-Euler pass), at random postures, with fast joints (Coriolis and centrifugal terms)
    and with none (the mass matrix alone)."""
    RNG = np.random.default_rng(seed)
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant
    from pydrake.multibody.tree import MultibodyForces
    from tercap_drake.robot import daisy_model
    plant = MultibodyPlant(0.0)
    Parser(plant).AddModels(str(daisy_model.MODEL_PATH))
    plant.mutable_gravity_field().set_gravity_vector([0, 0, 0])
    plant.Finalize()
    ctx = plant.CreateDefaultContext()
    q, v, vd = d.nominal_joint_positions() + RNG.uniform(-0.6, 0.6, 18), speed * RNG.normal(size=18), RNG.normal(size=18)
    joints = [plant.GetJointByName(n) for n in d.joint_names()]
    qi, vi = [j.position_start() for j in joints], [j.velocity_start() for j in joints]
    qq, vv, aa = plant.GetPositions(ctx), np.zeros(plant.num_velocities()), np.zeros(plant.num_velocities())
    qq[qi], vv[vi], aa[vi] = q, v, vd
    plant.SetPositions(ctx, qq)
    plant.SetVelocities(ctx, vv)
    tau = plant.CalcInverseDynamics(ctx, aa, MultibodyForces(plant))[vi]
    np.testing.assert_allclose(LegDynamics().torques(q, v, vd), tau, rtol=1e-9, atol=1e-9)


def test_compiled_observer_pass_equals_the_readable_one():
    """The LeafSystem's one compiled pass (daisy.observe_all) against ``observe`` with
    LegDynamics' torques, with and without the inertial terms, on a tilted body; NaN feedback
    on one leg gives that leg NaN and the others the quasi-static estimate."""
    X = RigidTransform(RollPitchYaw(0.1, -0.2, 2.0), [1.5, -0.5, 0.25])
    R, p = X.rotation().matrix(), X.translation()
    g = np.array([0.0, 0.0, -d.GRAVITY])
    dyn = LegDynamics()
    for trial in range(5):
        q = d.nominal_joint_positions() + RNG.uniform(-0.3, 0.3, 18)
        v, tau, vdot = RNG.normal(size=18), RNG.normal(0, 5, size=18), RNG.normal(0, 10, size=18)
        if trial == 4:
            q[3:6] = np.nan
        cases = [(observe(q, v, tau, X), d.observe_all(q, v, tau, R, p, g, 1e-6)),
                 (observe(q, v, tau, X, None if trial == 4 else dyn.torques(q, v, vdot)),
                  d.observe_all(q, v, tau, R, p, g, 1e-6, vdot, dyn.params))]
        for expected, got in cases:
            expected = np.array(expected)
            np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12)
            assert np.array_equal(np.isnan(got), np.isnan(expected))
    assert np.isnan(got[3, 1]).all() and np.isfinite(got[3, [0, 2, 3, 4, 5]]).all()
    assert np.abs(cases[0][1][3] - cases[1][1][3])[[0, 2, 3, 4, 5]].max() == 0.0  # NaN: no inertia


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


def test_walking_leg_in_the_air_reads_near_zero_against_contact_results():
    """Physics: walk 4 s on the floor; at every 250 Hz tick compare each foot's F_B z with
    Drake's ContactResults. With the legs' inertia removed a foot in the air stays below the
    contact estimator's 8 N on-threshold (measured: max 5.9 N, 99 % below 3.3 N) while the
    quasi-static estimate of the same ticks reaches 10.8 N (a phantom contact), and in stance the
    estimate stays as close to the truth as before."""
    from tercap_drake.diagrams import pipeline as wiring
    from tercap_drake.diagrams.simulation import AddSimulatedDaisy
    from tercap_drake.robot import sim_robot
    from tercap_drake.messages import Path

    sc = scn.load_scenario("flat_floor")
    cfg = RunConfig()
    sim = wiring.Pipeline(wiring.DiagramBuilder())
    AddSimulatedDaisy(sim, sc, cfg.sim)
    wiring.AddObserver(sim, cfg.perception.observer)
    wiring.AddLocalisation(sim, cfg.perception, source="truth")
    wiring.AddGait(sim, cfg.gait)
    x, y = sc.start.xy
    wiring.AddFixedPath(sim, Path.from_array(np.array([[x, y, sc.start.yaw], [x + 1.0, y, sc.start.yaw]])))
    sim.Build()
    sim.simulator.Initialize()
    dyn, static, truth = [], [], []
    for k in range(1, int(4.0 / 0.004)):
        sim.simulator.AdvanceTo(k * 0.004)
        if k * 0.004 < 1.0:
            continue
        q, v, tau = (sim.eval(sim.robot, p) for p in ("q", "v", "tau"))
        X = sim.X_MB_port.Eval(sim.X_MB_port.get_system().GetMyContextFromRoot(sim.simulator.get_context()))
        dyn.append(sim.eval(sim.observer, "F_B")[2::3])
        static.append(observe(q, v, tau, X)[3][:, 2])
        truth.append(sim_robot.foot_contact_forces_W(sim.eval(sim.robot, "contact_results"), sim.handles)[:, 2])
    dyn, static, truth = map(np.array, (dyn, static, truth))
    air, stance = truth == 0.0, truth > 20.0
    assert air.sum() > 500 and stance.sum() > 500
    on = cfg.perception.contact.f_on
    assert np.abs(dyn[air]).max() < on - 1.0 and np.percentile(np.abs(dyn[air]), 99) < 4.0
    assert np.abs(static[air]).max() > on
    assert np.median(np.abs(dyn[stance] - truth[stance])) < 1.5
    assert np.median(np.abs(dyn[stance] - truth[stance])) <= np.median(np.abs(static[stance] - truth[stance])) + 0.2


_WARM_UP_PROBE = """
import json
from tercap_drake.locomotion import gait_kernels, paths
from tercap_drake.perception import contact, observer
from tercap_drake.robot import daisy_kernels, scenario as scn
from tercap_drake.run_config import RunConfig
from tercap_drake.runs import run as runs
from tercap_drake.runs.walking import run_walk
kernels = {"observe": daisy_kernels.observe,  # (the inverse dynamics is compiled into it)
           "remember_velocity": observer.remember_velocity, "estimator_update": contact._estimator_update,
           "joint_targets": daisy_kernels.joint_targets, "gait_feet": gait_kernels.feet}
seen = {}
advance = runs.Run.advance
def spy(self, *a, **k):  # the signatures at the moment the clock would start
    seen.update({name: sorted(map(str, k.signatures)) for name, k in kernels.items()})
    return advance(self, *a, **k)
runs.Run.advance = spy
assert not any(k.signatures for k in kernels.values())  # (a fresh process: nothing called yet)
sc = scn.load_scenario("flat_floor")
run_walk(sc, RunConfig().validate(), paths.make_path("straight", sc, length=0.3), duration=2.0)
print(json.dumps({"before": seen, "after": {n: sorted(map(str, k.signatures)) for n, k in kernels.items()}}))
"""


def test_run_warms_up_every_compiled_tick_before_its_clock_starts():
    """Runs load the per-tick kernels before the simulator starts, with the argument types the
    loop passes them: a kernel compiled inside the loop (a new signature: a read-only or int
    array) would hold the real robot's 250 Hz loop for up to seconds. In a fresh process (other
    tests would have compiled them already): every kernel the pipeline ticks through has its
    signature before the clock starts, and walking adds none."""
    import subprocess
    import sys
    out = subprocess.run([sys.executable, "-c", _WARM_UP_PROBE], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    seen = json.loads(out.stdout.strip().splitlines()[-1])
    for name, before in seen["before"].items():
        assert before, f"{name} was not warmed up before the run's clock started"
        assert seen["after"][name] == before, f"{name} compiled a new signature inside the loop"
