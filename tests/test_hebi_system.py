"""HebiHardwareSystem on hebi-py's imitation group (feedback echoes the last command).

Staleness, NaN feedback and module info are injected by a thin wrapper around the real
imitation group; lookups by a fake lookup. No timing assertions: the real-time command rate is
measured and printed only.
"""

import dataclasses
import time
import types

import numpy as np
import pytest
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RollPitchYaw, RotationMatrix
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from tercap_drake.hardware_interface import safety
from tercap_drake.hardware_interface.dry_run import dry_run, make_imitation_group
from tercap_drake.hardware_interface.hebi_system import (HebiConfig, HebiHardwareSystem,
                                            body_orientation_from_modules, connect_daisy)
from tercap_drake.hardware_interface.run_log import RunLogWriter, read_run_log
from tercap_drake.robot import daisy
from tercap_drake.config import ConfigError, load_typed

N = daisy.NUM_JOINTS
DT = 1.0 / 250.0
LIFETIME = 0.1
Q_D = np.linspace(-0.6, 0.6, N)          # distinct per joint, inside every joint's limits
V_D = np.linspace(-1.0, 1.0, N)
TAU_FF = np.linspace(-5.0, 5.0, N)


def assert_f32(actual, expected):
    np.testing.assert_allclose(actual, expected, rtol=1e-6, atol=1e-7)


def good_info(names=None):
    names = list(names or daisy.joint_names())
    types_ = [daisy.ACTUATOR_TYPES[i % 3] for i in range(N)]
    return types.SimpleNamespace(name=names, mechanical_type=types_, electrical_type=types_,
                                 firmware_type=types_, firmware_revision=["15.2"] * N,
                                 serial=[f"X-{i:05d}" for i in range(N)])


class WrappedGroup:
    """The real imitation group, with the sent commands captured and feedback faults injected."""

    def __init__(self, info=None):
        self.inner = make_imitation_group()
        self.info = info
        self.sent: list[dict] = []
        self.stale = False            # get_next_feedback times out
        self.nan_joint = None         # this joint's velocity reads NaN
        self.orientation = None       # 18 x 4 orientations to report
        self.frozen_receive_time = None  # report this receive_time_us (nonzero: "same sample")

    size = property(lambda self: self.inner.size)
    feedback_frequency = property(lambda self: self.inner.feedback_frequency,
                                  lambda self, v: setattr(self.inner, "feedback_frequency", v))
    command_lifetime = property(lambda self: self.inner.command_lifetime,
                                lambda self, v: setattr(self.inner, "command_lifetime", v))

    def request_info(self, *args, **kwargs):
        return self.info

    def send_command(self, cmd):
        self.sent.append({f: np.array(getattr(cmd, f), float) for f in (
            "position", "velocity", "effort", "position_limit_min", "position_limit_max",
            "effort_limit_min", "effort_limit_max")})
        return self.inner.send_command(cmd)

    def get_next_feedback(self, timeout_ms=None, reuse_fbk=None):
        if self.stale:
            return None
        fb = self.inner.get_next_feedback(timeout_ms=timeout_ms)
        out = types.SimpleNamespace(
            position=np.array(fb.position), velocity=np.array(fb.velocity, float),
            effort=np.array(fb.effort, float), orientation=np.array(fb.orientation),
            receive_time_us=np.zeros(N, np.uint64))
        if self.nan_joint is not None:
            out.velocity[self.nan_joint] = np.nan
        if self.orientation is not None:
            out.orientation = np.array(self.orientation, float)
        if self.frozen_receive_time is not None:
            out.receive_time_us[:] = self.frozen_receive_time
        return out


class SimClock:
    """The watchdog's clock read off the simulation (these tests run as fast as they can)."""
    sim = None

    def __call__(self) -> float:
        return self.sim.get_context().get_time() if self.sim is not None else 0.0


def build(group, config=None, q_d=Q_D, v_d=V_D, tau_ff=None, clock=None, **kwargs):
    config = config or HebiConfig(require_module_info=False)
    b = DiagramBuilder()
    clock = clock or SimClock()
    system = b.AddSystem(HebiHardwareSystem(group, config, clock=clock, **kwargs))
    src = b.AddSystem(ConstantVectorSource(np.concatenate([q_d, v_d])))
    b.Connect(src.get_output_port(), system.GetInputPort("desired_state"))
    if tau_ff is not None:
        ff = b.AddSystem(ConstantVectorSource(np.asarray(tau_ff, float)))
        b.Connect(ff.get_output_port(), system.GetInputPort("tau_feedforward"))
    sim = Simulator(b.Build())
    if isinstance(clock, SimClock):
        clock.sim = sim
    sim.Initialize()
    ctx = system.GetMyContextFromRoot(sim.get_context())
    out = lambda name: system.GetOutputPort(name).Eval(ctx).copy()
    return sim, system, ctx, src, out


def ticks(n):
    return (n + 0.5) * DT  # half a tick past the n-th tick, so exactly n+1 ticks have run


def test_commands_and_feedback_in_joint_order_and_units():
    g = WrappedGroup()
    sim, system, ctx, _, out = build(g, tau_ff=TAU_FF)
    sim.AdvanceTo(ticks(5))
    last = g.sent[-1]  # GroupCommand holds float32 (effort, velocity) and high-res angles
    assert_f32(last["position"], Q_D)
    assert_f32(last["velocity"], V_D)
    assert_f32(last["effort"], TAU_FF)
    # The imitation group echoes the commands: the ports read them back in model order.
    np.testing.assert_allclose(out("q"), Q_D, atol=1e-6)
    np.testing.assert_allclose(out("v"), V_D, atol=1e-6)
    np.testing.assert_allclose(out("tau"), TAU_FF, atol=1e-6)
    assert out("fault")[0] == 0 and out("feedback_age")[0] == 0.0
    assert system.status(ctx)["ticks"] == 6 and system.status(ctx)["commands_sent"] == 6
    assert system.fault_events == []


def test_tau_feedforward_unconnected_reads_zero():
    g = WrappedGroup()
    sim, *_ = build(g)
    sim.AdvanceTo(ticks(1))
    np.testing.assert_array_equal(g.sent[-1]["effort"], np.zeros(N))


def test_commands_are_clamped_to_the_model_limits():
    g = WrappedGroup()
    sim, *_ = build(g, q_d=np.full(N, 5.0), v_d=np.full(N, -50.0), tau_ff=np.full(N, 100.0))
    sim.AdvanceTo(ticks(0))
    assert_f32(g.sent[-1]["position"], daisy.POSITION_LIMITS_UPPER)
    assert_f32(g.sent[-1]["velocity"], -daisy.VELOCITY_LIMITS)
    assert_f32(g.sent[-1]["effort"], daisy.EFFORT_LIMITS)


def test_firmware_limits_ride_on_every_command_and_group_settings_are_made():
    g = WrappedGroup()
    cfg = HebiConfig(require_module_info=False, firmware_position_margin=0.05,
                     command_lifetime_ms=100, feedback_frequency_hz=200.0)
    sim, *_ = build(g, cfg)
    sim.AdvanceTo(ticks(2))
    limits = safety.firmware_limits(0.05)
    for cmd in g.sent:
        for field, value in limits.items():
            assert_f32(cmd[field], value)
    np.testing.assert_allclose(limits["position_limit_max"], daisy.POSITION_LIMITS_UPPER + 0.05)
    np.testing.assert_array_equal(limits["effort_limit_max"], daisy.EFFORT_LIMITS)
    assert g.command_lifetime == 100 and g.feedback_frequency == 200.0


def _run_until_fault(sim, system, t_end):
    t = sim.get_context().get_time()
    while not system.fault_events and t < t_end:
        t += DT
        sim.AdvanceTo(t)
    return system.fault_events


def test_watchdog_trips_on_stale_feedback_within_one_command_lifetime_and_holds():
    g = WrappedGroup()
    sim, system, ctx, _, out = build(g)
    sim.AdvanceTo(ticks(10))
    q_before = out("q")
    t_last_good = system.status(ctx)["t_last_good"]
    g.stale = True
    events = _run_until_fault(sim, system, 1.0)
    assert [e.kind for e in events] == ["stale_feedback"] and events[0].action == "hold"
    delay = events[0].time - t_last_good
    assert LIFETIME - 1e-9 <= delay <= LIFETIME + DT
    sim.AdvanceTo(sim.get_context().get_time() + 5 * DT)
    hold = g.sent[-1]
    np.testing.assert_allclose(hold["position"], q_before)
    np.testing.assert_array_equal(hold["velocity"], np.zeros(N))
    assert out("fault")[0] == 1 and out("feedback_age")[0] > LIFETIME
    g.stale = False  # feedback comes back: the fault stays latched, no new event
    sim.AdvanceTo(sim.get_context().get_time() + 5 * DT)
    assert out("fault")[0] == 1 and len(system.fault_events) == 1


def test_repeated_receive_time_counts_as_stale():
    g = WrappedGroup()
    g.frozen_receive_time = 123456789
    sim, system, *_ = build(g)
    events = _run_until_fault(sim, system, 1.0)
    assert events and events[0].kind == "stale_feedback"


def test_nan_feedback_trips_at_once_and_keeps_the_last_good_measurement():
    g = WrappedGroup()
    sim, system, ctx, _, out = build(g)
    sim.AdvanceTo(ticks(5))
    v_good = out("v")
    g.nan_joint = 7
    t0 = sim.get_context().get_time()
    events = _run_until_fault(sim, system, 1.0)
    assert events[0].kind == "nan_feedback" and "v at joints [7]" in events[0].detail
    assert events[0].time - t0 <= DT + 1e-12
    np.testing.assert_array_equal(out("v"), v_good)
    assert out("fault")[0] == 1


@pytest.mark.parametrize("on_fault", ["hold", "limp"])
def test_hold_keeps_position_limp_sends_nan(on_fault):
    g = WrappedGroup()
    sim, system, ctx, src, out = build(g, HebiConfig(require_module_info=False, on_fault=on_fault))
    sim.AdvanceTo(ticks(5))
    q_at_trip = out("q")
    g.nan_joint = 0
    _run_until_fault(sim, system, 1.0)
    # The controller keeps asking for something else; the fault command wins.
    src.get_mutable_source_value(src.GetMyMutableContextFromRoot(sim.get_mutable_context())) \
        .set_value(np.concatenate([-Q_D, V_D]))
    sim.AdvanceTo(sim.get_context().get_time() + 5 * DT)
    cmd = g.sent[-1]
    if on_fault == "hold":
        np.testing.assert_allclose(cmd["position"], q_at_trip)
        np.testing.assert_array_equal(cmd["velocity"], np.zeros(N))
        np.testing.assert_array_equal(cmd["effort"], np.zeros(N))
    else:
        assert np.all(np.isnan(cmd["position"])) and np.all(np.isnan(cmd["velocity"]))
        assert np.all(np.isnan(cmd["effort"]))
    assert system.fault_events[0].action == on_fault


def test_nonfinite_command_trips_and_unconnected_desired_state_is_an_error():
    g = WrappedGroup()
    q_d = Q_D.copy()
    q_d[3] = np.nan
    sim, system, *_ = build(g, q_d=q_d)
    sim.AdvanceTo(ticks(0))
    assert system.fault_events[0].kind == "nonfinite_command"
    assert not np.isnan(g.sent[-1]["position"]).any()  # held, the NaN never reached the group

    system = HebiHardwareSystem(WrappedGroup(), HebiConfig(require_module_info=False))
    sim = Simulator(system)
    sim.Initialize()
    with pytest.raises(RuntimeError, match="desired_state input is not connected"):
        sim.AdvanceTo(ticks(0))


def test_fault_events_reach_the_event_sink_and_the_run_log(tmp_path):
    g = WrappedGroup()
    writer = RunLogWriter(tmp_path / "run.jsonl", source="hardware", rate_hz=250.0)
    sim, system, *_ = build(g, event_sink=writer.write_event)
    g.stale = True
    _run_until_fault(sim, system, 1.0)
    writer.close()
    log = read_run_log(tmp_path / "run.jsonl")
    kinds = [(e["kind"], e["data"].get("kind")) for e in log.events]
    assert ("fault", "stale_feedback") in kinds and ("orientation_fallback", None) in kinds
    fault = next(e for e in log.events if e["kind"] == "fault")
    assert fault["t"] == system.fault_events[0].time


class FakeLookup:
    def __init__(self, entries, group=None):
        self._entries = entries
        self._group = group
        self.asked = None

    @property
    def entrylist(self):
        return iter([types.SimpleNamespace(family=f, name=n) for f, n in self._entries])

    def get_group_from_names(self, families, names, timeout_ms=None):
        self.asked = (families, names)
        return self._group


def test_missing_modules_give_a_clear_error():
    names = daisy.joint_names()
    seen = [("Daisy", n) for n in names if n not in ("L2_J3_elbow", "L5_J1_base")]
    seen.append(("Arm", "J1_base"))
    with pytest.raises(safety.HardwareStartupError) as err:
        connect_daisy(HebiConfig(), lookup=FakeLookup(seen))
    msg = str(err.value)
    assert "2 of 18 modules of family 'Daisy' not found: L2_J3_elbow, L5_J1_base" in msg
    assert "the lookup saw 17 module(s)" in msg and "Arm/J1_base" in msg


def test_connect_daisy_asks_for_the_configured_family_and_names():
    group = make_imitation_group()
    lookup = FakeLookup([], group)
    cfg = HebiConfig(family="Daisy2")
    assert connect_daisy(cfg, lookup=lookup) is group
    assert lookup.asked == (["Daisy2"], daisy.joint_names())


def test_mismatched_actuator_type_refuses_to_start():
    info = good_info()
    info.mechanical_type = list(info.mechanical_type)
    info.mechanical_type[4] = "X8-9"   # L2_J2_shoulder must be an X8-16
    info.electrical_type = info.firmware_type = None
    with pytest.raises(safety.HardwareStartupError, match="L2_J2_shoulder: expected X8-16, module reports X8-9"):
        HebiHardwareSystem(WrappedGroup(info), HebiConfig())
    HebiHardwareSystem(WrappedGroup(good_info()), HebiConfig())  # the right types start


def test_missing_module_info_or_wrong_order_refuses_to_start():
    with pytest.raises(safety.HardwareStartupError, match="module info unavailable"):
        HebiHardwareSystem(make_imitation_group(), HebiConfig())
    with pytest.raises(safety.HardwareStartupError, match="not in model order"):
        HebiHardwareSystem(WrappedGroup(good_info(daisy.joint_names()[::-1])), HebiConfig())
    with pytest.raises(safety.HardwareStartupError, match="the Daisy needs 18"):
        HebiHardwareSystem(types.SimpleNamespace(size=6), HebiConfig(require_module_info=False))


def test_parse_actuator_type_variants():
    assert safety.parse_actuator_type("X8-16") == "X8-16"
    assert safety.parse_actuator_type("x8-9 rev B") == "X8-9"
    assert safety.parse_actuator_type("X-Series") is None and safety.parse_actuator_type(None) is None


def _random_R(rng):
    return RollPitchYaw(rng.uniform(-0.4, 0.4, 3)).ToRotationMatrix().matrix()


def test_body_orientation_fuses_base_modules():
    rng = np.random.default_rng(3)
    R_BM = [RotationMatrix.MakeZRotation(a).matrix() for a in daisy.MOUNT_ANGLES]
    R_WB = _random_R(rng)
    quats = [RotationMatrix(R_WB @ R).ToQuaternion().wxyz() for R in R_BM]
    wxyz, used = body_orientation_from_modules(quats, R_BM, [0, 0, -9.81])
    assert used == 6
    np.testing.assert_allclose(RotationMatrix(Quaternion(wxyz)).matrix(), R_WB, atol=1e-12)
    # Other modules' yaws drift: tilt is still exact, yaw follows the first valid module.
    drift = [RotationMatrix.MakeZRotation(d).matrix() for d in rng.uniform(-1, 1, 6)]
    drift[0] = np.eye(3)
    quats = [RotationMatrix(D @ R_WB @ R).ToQuaternion().wxyz() for D, R in zip(drift, R_BM)]
    quats[1] = [np.nan] * 4
    wxyz2, used2 = body_orientation_from_modules(quats, R_BM, [0, 0, -9.81])
    assert used2 == 5
    np.testing.assert_allclose(wxyz2, wxyz, atol=1e-12)
    # No module orientation: the fallback gravity sets the tilt (straight down: identity).
    ident, used0 = body_orientation_from_modules(np.full((6, 4), np.nan), R_BM, [0, 0, -9.81])
    assert used0 == 0 and np.allclose(ident, [1, 0, 0, 0])


def test_body_orientation_port_from_module_orientations():
    rng = np.random.default_rng(5)
    R_WB = _random_R(rng)
    orient = np.full((N, 4), np.nan)
    for leg in range(6):
        orient[3 * leg] = RotationMatrix(
            R_WB @ RotationMatrix.MakeZRotation(daisy.MOUNT_ANGLES[leg]).matrix()).ToQuaternion().wxyz()
    g = WrappedGroup()
    g.orientation = orient
    sim, system, ctx, _, out = build(g)
    sim.AdvanceTo(ticks(1))
    expected = RotationMatrix(R_WB).ToQuaternion().wxyz()
    expected = expected if expected[0] >= 0 else -expected
    np.testing.assert_allclose(out("body_orientation"), expected, atol=1e-12)
    assert out("orientation_valid")[0] == 1.0
    np.testing.assert_array_equal(out("module_orientation"), orient.ravel())


def test_imitation_orientation_falls_back_to_identity_and_is_flagged():
    sim, system, ctx, _, out = build(make_imitation_group())
    sim.AdvanceTo(ticks(1))
    np.testing.assert_array_equal(out("body_orientation"), [1, 0, 0, 0])
    assert out("orientation_valid")[0] == 0.0


def test_config_from_yaml_and_bad_on_fault():
    cfg = load_typed(HebiConfig, text="on_fault: limp\nrate_hz: 200\ncommand_lifetime_ms: 50\n")
    assert cfg.on_fault == "limp" and cfg.rate_hz == 200.0 and cfg.names == daisy.joint_names()
    with pytest.raises(ConfigError, match="on_fault"):
        HebiHardwareSystem(make_imitation_group(), dataclasses.replace(cfg, on_fault="run"))


def test_dry_run_reports_found_missing_and_types():
    lines = []
    names = daisy.joint_names()
    report = dry_run(HebiConfig(), lookup=FakeLookup([("Daisy", n) for n in names[1:]]),
                     out=lines.append)
    assert report.missing == ["L1_J1_base"] and not report.ok
    assert any("missing 1 of 18" in line for line in lines)
    lines.clear()
    report = dry_run(HebiConfig(), lookup=FakeLookup([("Daisy", n) for n in names],
                                                     WrappedGroup(good_info())), out=lines.append)
    assert report.ok and report.modules["L1_J2_shoulder"]["actuator_type"] == "X8-16"
    assert any("firmware" in line and "L6_J3_elbow" in line for line in lines)


def test_effective_command_rate_in_real_time():
    """Closed loop (desired held constant) at real-time rate 1.0: print commands per second."""
    g = make_imitation_group()
    sim, system, ctx, _, out = build(g)
    sim.set_target_realtime_rate(1.0)
    c0, t0 = system.status(ctx)["commands_sent"], time.perf_counter()
    sim.AdvanceTo(sim.get_context().get_time() + 2.0)
    rate = (system.status(ctx)["commands_sent"] - c0) / (time.perf_counter() - t0)
    print(f"\neffective command rate on the imitation group: {rate:.1f} Hz "
          f"(target 250 Hz, realtime factor {sim.get_actual_realtime_rate():.3f})")
    assert system.fault_events == []


# ---------------------------------------------------------------- the loop on the wall clock

class StallableClock:
    """Simulation time plus whatever stalls the test injects (the wall clock running on while
    the process did not)."""
    sim = None
    offset = 0.0

    def __call__(self) -> float:
        return (self.sim.get_context().get_time() if self.sim is not None else 0.0) + self.offset


def _advance_ticks(sim, n):
    sim.AdvanceTo(sim.get_context().get_time() + n * DT)


def test_a_stall_longer_than_the_command_lifetime_is_a_fault_that_holds():
    """Measured on the clock, not on simulated time: 300 ms without a command (the process was
    stopped) trips 'loop_stall' at the next tick, which sends the hold at once."""
    g, clock = WrappedGroup(), StallableClock()
    sim, system, ctx, _, out = build(g, clock=clock)
    clock.sim = sim
    _advance_ticks(sim, 10)
    q_before = out("q")
    clock.offset += 0.3
    _advance_ticks(sim, 1)
    assert [e.kind for e in system.fault_events] == ["loop_stall"]
    st = system.status(ctx)
    assert st["faulted"] and st["fault_reason"].startswith("loop_stall: the control loop stalled: 30")
    assert st["command_gaps_over_lifetime"] == 1 and st["command_gap_max_ms"] > 300
    np.testing.assert_allclose(g.sent[-1]["position"], q_before)
    np.testing.assert_array_equal(g.sent[-1]["velocity"], np.zeros(N))


def test_a_short_stall_skips_to_the_present_without_a_burst():
    """The simulator catches a 60 ms stall up in a burst of ticks; they send nothing until the
    clock allows the next command: no late commands, and no fault below the lifetime."""
    g, clock = WrappedGroup(), StallableClock()
    sim, system, ctx, _, out = build(g, clock=clock)
    clock.sim = sim
    _advance_ticks(sim, 10)
    sent_before = len(g.sent)
    # a stall: the clock runs on 60 ms, then 15 ticks arrive within 2 ms of it (catching up)
    clock.offset += 0.06
    for k in range(15):
        clock.offset -= DT - 0.002 / 15
        _advance_ticks(sim, 1)
    assert not system.fault_events
    assert len(g.sent) - sent_before <= 2           # one command for the present, not 15
    st = system.status(ctx)
    assert st["catch_up_ticks_skipped"] >= 13 and st["burst_max_commands_per_100ms"] <= 1.5 * 250 * 0.1


def test_safe_stop_sends_a_hold_and_logs_it(tmp_path):
    g = WrappedGroup()
    writer = RunLogWriter(tmp_path / "run.jsonl", source="hardware", rate_hz=250.0)
    sim, system, ctx, _, out = build(g, event_sink=writer.write_event)
    _advance_ticks(sim, 5)
    q = out("q")
    n = len(g.sent)
    system.hold_now("SIGTERM", t=sim.get_context().get_time())
    writer.close()
    assert len(g.sent) == n + 1
    np.testing.assert_allclose(g.sent[-1]["position"], q)
    np.testing.assert_array_equal(g.sent[-1]["velocity"], np.zeros(N))
    stops = [e for e in read_run_log(tmp_path / "run.jsonl").events if e["kind"] == "safe_stop"]
    assert stops and stops[0]["data"] == {"reason": "SIGTERM", "action": "hold"}


@pytest.mark.parametrize("change, needle", [
    ({"rate_hz": float("inf")}, "hebi.rate_hz: must be a positive finite number, got inf"),
    ({"rate_hz": 5.0}, "hebi.rate_hz: 5 Hz sends fewer than 4 commands per command lifetime (100 ms): at least 40 Hz"),
    ({"rate_hz": 5000.0}, "hebi.rate_hz: must be at most 1000 Hz"),
    ({"command_lifetime_ms": 60000}, "hebi.command_lifetime_ms: must be within 10-5000 ms"),
    ({"firmware_position_margin": -10.0}, "hebi.firmware_position_margin: must be within 0-0.5 rad"),
    ({"feedback_frequency_hz": 0.0}, "hebi.feedback_frequency_hz: must be a positive finite number"),
])
def test_a_configuration_the_modules_cannot_take_is_refused_before_anything_is_sent(change, needle):
    g = WrappedGroup()
    with pytest.raises(ConfigError, match=needle.replace("(", r"\(").replace(")", r"\)")):
        HebiHardwareSystem(g, dataclasses.replace(HebiConfig(require_module_info=False), **change))
    assert g.sent == []
