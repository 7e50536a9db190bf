"""Tripod gait controller: cycloid, stepping, clamping, the LeafSystem, and closed-loop walks."""

import json
import math

import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator

from tercap_drake.robot import daisy as d
from tercap_drake.locomotion import paths
from tercap_drake.robot import scenario as scn
from tercap_drake.locomotion.gait import (Follower, GaitConfig, Handover, TripodGait, TripodGaitController,
                               cycloid, limit_angle, next_step)
from tercap_drake.messages import Path
from tercap_drake.run_config import RunConfig
from tercap_drake.runs.walking import run_walk

from conftest import FULL


def test_cycloid_has_zero_velocity_at_lift_off_and_touch_down():
    chi0, dchi0, h0, dh0 = cycloid(0.0)
    chi1, dchi1, h1, dh1 = cycloid(1.0)
    assert (chi0, h0) == (0.0, 0.0) and chi1 == pytest.approx(1.0) and h1 == pytest.approx(0.0, abs=1e-15)
    assert dchi0 == 0.0 and dchi1 == pytest.approx(0.0, abs=1e-12)
    assert dh0 == 0.0 and dh1 == pytest.approx(0.0, abs=1e-12)
    assert cycloid(0.5)[2] == pytest.approx(1.0)  # apex at the clearance
    s = np.linspace(0, 1, 101)
    assert np.all(np.diff([cycloid(x)[0] for x in s]) >= 0)  # the foot never moves backwards


def test_swing_points_follow_eq_15():
    assert GaitConfig().swing_points == 180               # T / (2 dt) with T = 1.5, dt = 1/240
    assert GaitConfig(period=1.0, dt=1 / 240).swing_points == 120
    assert limit_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)


def test_half_cycle_moves_stance_feet_opposite_to_the_body_and_lands_swing_feet():
    core = TripodGait(GaitConfig())
    plan = core.plan(0, core.neutral, [0.1, 0.0], 0.0)
    p0, _ = core.feet(plan, 0.0)
    p1, _ = core.feet(plan, 1.0)
    stance = list(d.TRIPODS[1])
    np.testing.assert_allclose(p1[stance] - p0[stance], [[-0.1, 0, 0]] * 3, atol=1e-12)
    np.testing.assert_allclose(p1[list(d.TRIPODS[0])], plan.p_touchdown[list(d.TRIPODS[0])])
    mid, _ = core.feet(plan, 0.5)
    cfg = core.config  # from the neutral stance up to the touch-down height, plus the clearance
    assert np.all(mid[list(d.TRIPODS[0]), 2] == pytest.approx(core.neutral[0, 2] + cfg.shift_height / 2 + cfg.clearance))
    # The weight shift: the landed tripod sinks to the stance height, the other rises.
    end = core.end_of(plan)
    np.testing.assert_allclose(end[list(d.TRIPODS[0]), 2], core.neutral[0, 2])
    np.testing.assert_allclose(end[list(d.TRIPODS[1]), 2], core.neutral[0, 2] + cfg.lift_height)


def test_unreachable_step_requests_are_clamped_not_crashes():
    core = TripodGait(GaitConfig(max_step=5.0, max_turn=5.0))
    plan = core.plan(0, core.neutral, [3.0, 2.0], 4.0)  # far outside what the legs can do
    assert core.reachable(plan)
    assert np.linalg.norm(plan.step_B) < 3.0 and abs(plan.turn) < 4.0
    for s in np.linspace(0, 1, 11):
        p, dp = core.feet(plan, s)
        q, v = core.joints(p, dp)
        assert np.all(np.isfinite(q)) and np.all(np.isfinite(v))
    default = TripodGait(GaitConfig()).plan(0, core.neutral, [3.0, 0.0], 0.0)
    assert np.linalg.norm(default.step_B) == pytest.approx(GaitConfig().max_step)


def test_joint_targets_in_one_call_equal_ik_jacobian_and_solve():
    """TripodGait.joints (one compiled call) against the clamped IK, the Jacobians and the
    clipped solve called one by one, on reachable, clamped and out-of-reach foot targets."""
    from tercap_drake.robot import daisy_kernels as dk
    core = TripodGait(GaitConfig())
    rng = np.random.default_rng(5)
    clamped_seen = False
    for scale in (0.01, 0.1, 0.6):
        for _ in range(20):
            p = core.neutral + rng.normal(0.0, scale, (6, 3))
            dp = rng.normal(0.0, 1.0, (6, 3))
            q_ref, clamped = d.inverse_kinematics_clamped(p)
            v_ref = dk.joint_velocities(d.foot_jacobians_all(q_ref), dp, d.VELOCITY_LIMITS)
            q, v = core.joints(p, dp)
            np.testing.assert_array_equal(core.joints(p.ravel(), dp.ravel())[0], q)  # 18-vectors too
            np.testing.assert_array_equal(q, q_ref)
            np.testing.assert_array_equal(v, v_ref)
            clamped_seen |= bool(clamped.any())
    assert clamped_seen


def test_follower_steps_toward_nodes_and_passes_intermediate_ones():
    cfg = GaitConfig()
    path = Path.from_array([[0, 0, 0], [0.1, 0, 0], [1.0, 0, 0]], id=1)
    f = Follower(path, 0, False)
    step, turn = next_step(f, (0.0, 0.0, 0.0), cfg)
    assert step[0] == pytest.approx(cfg.max_step) and turn == 0.0  # slid past the 0.1 m node
    step, turn = next_step(f, (0.9, 0.0, math.pi / 2), cfg)      # heading +90 deg: error is -y in B
    assert step[1] == pytest.approx(-0.1) and turn == pytest.approx(-math.pi / 2)
    next_step(f, (1.0, 0.0, 0.0), cfg)
    assert f.done


def test_with_force_feedback_a_reaching_foot_presses_on_to_touch_force():
    cfg = GaitConfig()
    B, z, vz = np.ones(6), np.full(6, -0.19), np.full(6, -0.05)
    light = np.full(6, cfg.touch_force - 1.0)
    # Before lift_wait, contact of every landing foot starts the rise; the feet sink on with
    # the nominal profile (nothing latched), as a foot that lands early on soft ground should.
    early = Handover(cfg, d.TRIPODS[0], -0.2)
    early.step(0.1, B, z, vz, light)
    assert early.lift_from == pytest.approx(0.1) and not early.down
    # Waiting at lift_wait, a foot that reads contact but carries less than touch_force reaches
    # on; once it carries touch_force it latches, slows to rest, and the rise starts.
    ho = Handover(cfg, d.TRIPODS[0], -0.2)
    B0 = B.copy()
    B0[0] = 0.0
    ho.step(0.3, B0, z, vz, light)
    assert ho.lift_from < 0
    for _ in range(5):
        ho.step(cfg.lift_wait, B, z, vz, light)
    assert 0 not in ho.down and ho.speed[0] == cfg.probe_speed and ho.lift_from < 0
    pressed = light.copy()
    pressed[[0, 3, 4]] = cfg.touch_force      # (legs 3, 4 were light too: they reached on as well)
    ho.step(cfg.lift_wait, B, z, vz, pressed)
    assert ho.down == {0, 3, 4}
    # at rest within probe_stop (the default, one tick, stops them at once), then the rise
    ticks = 0
    while ho.lift_from < 0 and ticks < 100:
        ho.step(cfg.lift_wait, B, z, vz, pressed)
        ticks += 1
    assert ho.lift_from == pytest.approx(cfg.lift_wait) and ticks <= max(1, int(cfg.probe_stop / cfg.dt)) + 1
    slow = Handover(GaitConfig(probe_stop=0.02), d.TRIPODS[0], -0.2)
    for _ in range(5):
        slow.step(cfg.lift_wait, B, z, vz, light)
    slow.step(cfg.lift_wait, B, z, vz, pressed)
    assert slow.down == {0, 3, 4} and slow.lift_from < 0   # still slowing down: no rise yet


def _controller(contact=None, path_id=5):
    """A gait controller walking toward x = 2 m from a fixed pose; ``contact`` fixes B."""
    cfg = GaitConfig(start_delay=0.0)
    ctrl = TripodGaitController(cfg)
    sim = Simulator(ctrl)
    ctx = sim.get_mutable_context()
    ctrl.GetInputPort("path").FixValue(ctx, Path.from_array([[0, 0, 0], [2.0, 0, 0]], id=path_id))
    ctrl.GetInputPort("X_MB").FixValue(ctx, RigidTransform())
    if contact is not None:
        ctrl.GetInputPort("contact").FixValue(ctx, contact)
    sim.Initialize()
    return cfg, ctrl, sim, ctx


def test_leaf_system_alternates_tripods_and_outputs_joint_targets():
    cfg, ctrl, sim, ctx = _controller()
    swinging = []
    for t in np.arange(0.1, 3.0, 0.1):
        sim.AdvanceTo(t)
        phase = ctrl.GetOutputPort("gait_phase").Eval(ctx)
        swinging.append(tuple(np.flatnonzero(phase)))
        xd = ctrl.GetOutputPort("desired_state").Eval(ctx)
        assert xd.shape == (36,) and np.all(np.isfinite(xd))
        assert np.all(np.abs(xd[18:]) <= d.VELOCITY_LIMITS + 1e-12)
    # tripod 0 swings, all feet down for the weight shift, then tripod 1 swings
    assert swinging[0] == d.TRIPODS[0] and () in swinging and d.TRIPODS[1] in swinging
    assert swinging.index(()) < swinging.index(d.TRIPODS[1])
    assert ctrl.GetOutputPort("path_progress").Eval(ctx)[0] == 5


def test_handover_stops_each_foot_on_its_own_ground():
    # A synthetic ground under the landing tripod 0: leg 0's ground 2 cm higher than the sink's
    # end, leg 3's exactly there, leg 4's 3 cm lower. A foot reads contact once it is at or
    # below its ground; the nominal sink is the controller's own (TripodGait.targets).
    cfg = GaitConfig()
    core = TripodGait(cfg)
    plan = core.plan(0, core.neutral, [0.1, 0.0], 0.0)
    z_stance = core.neutral[0, 2]
    ground = np.full(6, -1.0)
    ground[[0, 3, 4]] = z_stance + np.array([0.02, 0.0, -0.03])
    ho = Handover(cfg, d.TRIPODS[0], z_stance)
    t_swing = cfg.swing_points * cfg.dt
    tick, waited, z_cmd = 0, 0, None
    while ho.lift_from < 0:
        tau = t_swing + (tick - waited) * cfg.dt
        p, dp = core.targets(plan, tau, 1.0)
        z_now = p[:, 2] if z_cmd is None else z_cmd
        B = (z_now <= ground + 1e-12).astype(float)
        waiting = ho.step((tau - t_swing) / cfg.double_support, B, p[:, 2], dp[:, 2])
        if ho.lift_from < 0:
            ho.apply(p, dp, waiting)
        z_cmd, waited, tick = p[:, 2].copy(), waited + waiting, tick + 1
        assert tick < 2000
    z_from, z_to = ho.landing_z
    legs = [0, 3, 4]
    # each foot came to rest within a few tenths of a millimetre below its ground (it slows
    # over probe_stop after touching) ...
    assert np.all(z_from[legs] <= ground[legs] + 1e-12)
    assert np.all(z_from[legs] > ground[legs] - 0.6 * cfg.probe_speed * cfg.probe_stop - 1e-3)
    # ... the clock waited while leg 4 reached 3 cm + the rest of the sink ...
    assert waited * cfg.dt == pytest.approx(0.03 / cfg.probe_speed + 0.01 / cfg.probe_speed, abs=0.08)
    # ... and from there the feet go to the stance height while the other tripod rises
    np.testing.assert_allclose(z_to[legs], z_stance, atol=1e-12)
    end = core.end_of(plan, ho.landing_z)
    np.testing.assert_allclose(end[legs, 2], z_to[legs], atol=1e-12)
    np.testing.assert_allclose(end[[1, 2, 5], 2], z_stance + cfg.lift_height)


def _feet(ctrl, ctx):
    return d.foot_positions(ctrl.GetOutputPort("desired_state").Eval(ctx)[:18])


def test_weight_shift_waits_until_every_landing_foot_is_down():
    # Tripod 0 swings first. While its feet read no contact, the shift stops at lift_wait: the
    # stance tripod keeps the body, the landing feet reach further down at probe_speed.
    contact = np.ones(6)
    contact[list(d.TRIPODS[0])] = 0.0
    cfg, ctrl, sim, ctx = _controller(contact)
    t_wait = cfg.swing_points * cfg.dt + cfg.lift_wait * cfg.double_support
    sim.AdvanceTo(t_wait + 0.05)
    progress, z0 = ctrl.GetOutputPort("gait_progress").Eval(ctx)[0], _feet(ctrl, ctx)[:, 2]
    sim.AdvanceTo(t_wait + 0.25)
    progress1, z1 = ctrl.GetOutputPort("gait_progress").Eval(ctx)[0], _feet(ctrl, ctx)[:, 2]
    assert progress1 == progress                       # the half cycle's clock waits
    landing, stance = list(d.TRIPODS[0]), list(d.TRIPODS[1])
    np.testing.assert_allclose(z1[landing] - z0[landing], -cfg.probe_speed * 0.2, atol=2e-3)
    np.testing.assert_allclose(z1[stance], ctrl.core.neutral[0, 2], atol=1e-9)  # not rising
    # Contact arrives: the feet slow to a stop, the stance tripod rises, the next half cycle
    # (tripod 1 swinging) follows after the rest of the shift.
    ctrl.GetInputPort("contact").FixValue(ctx, np.ones(6))
    sim.AdvanceTo(t_wait + 0.25 + cfg.probe_stop + (1 - cfg.lift_wait) * cfg.double_support - 0.01)
    z2 = _feet(ctrl, ctx)[:, 2]
    assert np.all(z2[stance] > ctrl.core.neutral[0, 2] + 0.9 * cfg.lift_height)
    assert np.all(z2[landing] < z1[landing] + 0.01)
    sim.AdvanceTo(sim.get_context().get_time() + 0.1)
    assert tuple(np.flatnonzero(ctrl.GetOutputPort("gait_phase").Eval(ctx))) == d.TRIPODS[1]


def test_a_foot_over_a_hole_reaches_probe_depth_and_the_shift_goes_on():
    contact = np.ones(6)
    contact[0] = 0.0                     # leg 0 never finds ground
    cfg, ctrl, sim, ctx = _controller(contact)
    t_wait = cfg.swing_points * cfg.dt + cfg.lift_wait * cfg.double_support
    sim.AdvanceTo(t_wait + cfg.probe_depth / cfg.probe_speed + 0.01)
    z = _feet(ctrl, ctx)[:, 2]
    plan = ctrl.core.plan(0, ctrl.core.neutral, [0.1, 0.0], 0.0)
    z_sink = ctrl.core.targets(plan, t_wait, 1.0)[0][0, 2]   # where the sink is at lift_wait
    assert z[0] == pytest.approx(z_sink - cfg.probe_depth, abs=1.5e-3)
    sim.AdvanceTo(t_wait + cfg.probe_depth / cfg.probe_speed + (1 - cfg.lift_wait) * cfg.double_support + 0.2)
    assert tuple(np.flatnonzero(ctrl.GetOutputPort("gait_phase").Eval(ctx))) == d.TRIPODS[1]


# ---------------------------------------------------------------- closed loop (physics)

def _walk(scenario, path_name, tmp_path, **kw):
    sc = scn.load_scenario(scenario)
    path = paths.make_path(path_name, sc, **kw)
    m = run_walk(sc, RunConfig().validate(), path, path_name=path_name, out_dir=tmp_path).metrics
    assert (tmp_path / "trajectory.csv").is_file() and (tmp_path / "top_view.png").is_file()
    written = json.loads((tmp_path / "metrics.json").read_text())
    assert written["fell"] == m["fell"] and written["distance_m"] == pytest.approx(m["distance_m"])
    return m


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["flat_floor", "mattress"])
def test_walks_straight(scenario, tmp_path):
    length = 2.0 if FULL else 0.6
    m = _walk(scenario, "straight", tmp_path, length=length)
    assert not m["fell"]
    assert m["final_position_error_m"] <= 0.1
    assert m["mean_speed_mps"] >= 0.05
    assert m["max_body_height_deviation_m"] <= 0.03
    assert m["max_heading_error_rad"] < 0.1


@pytest.mark.slow
def test_turns_in_place(tmp_path):
    angle = math.pi / 2 if FULL else math.pi / 4
    m = _walk("mattress", "turn", tmp_path, angle=angle)
    assert not m["fell"]
    assert m["final_heading_error_rad"] <= 0.1
    assert m["final_position_error_m"] <= 0.1


@pytest.mark.slow
def test_square_closes(tmp_path):
    side = 1.0 if FULL else 0.3
    m = _walk("flat_floor", "square", tmp_path, side=side)
    assert not m["fell"]
    assert m["final_position_error_m"] <= 0.2


@pytest.mark.parametrize("command", ["walk", "explore"])
def test_a_failing_simulation_keeps_what_was_measured(command, tmp_path, monkeypatch, capsys):
    """Drake raising in a step (a solver failure) stops the run there: the command exits 1
    naming the failure, and the footfalls, trajectory, metrics (and for explore the map) up to
    then are all written."""
    from tercap_drake.cli import main
    from tercap_drake.diagrams.pipeline import Pipeline

    class FailingSimulator:  # Drake's Simulator, failing once simulated time passes 2.5 s
        def __init__(self, simulator):
            self._s = simulator

        def AdvanceTo(self, t):
            if t > 2.5:
                raise RuntimeError("discrete update failed (injected)")
            return self._s.AdvanceTo(t)

        def __getattr__(self, name):
            return getattr(self._s, name)

    build = Pipeline.Build

    def failing_build(self, realtime_rate=0.0):
        diagram, simulator = build(self, realtime_rate)
        self.simulator = FailingSimulator(simulator)
        return diagram, self.simulator
    monkeypatch.setattr(Pipeline, "Build", failing_build)
    out = tmp_path / "out"
    argv = [command, "--out", str(out)] + (["--duration", "30"] if command == "explore" else [])
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert "the simulation failed at t = 2.4" in err and "discrete update failed (injected)" in err
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["error"].startswith("the simulation failed at t = 2.4") and 2.3 < metrics["sim_time_s"] < 2.5
    rows = (out / "footfalls.csv").read_text().splitlines()
    assert rows[0].startswith("time,") and len((out / "trajectory.csv").read_text().splitlines()) > 100
    if command == "explore":
        assert (out / "map.npz").exists() and (out / "map.png").exists() and "recall" in metrics
