"""Stiffness extractor: eq. 8 displacement, checks 1-4, regression gates, eq. 9, scale file, systems."""

import dataclasses
import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from tercap_drake.perception import stiffness
from tercap_drake.config import ConfigError, load_typed
from tercap_drake.perception.efsm import EndEffectorStateMachine
from tercap_drake.messages import FootfallSequence, Phase, frozen_array, newer_than
from tercap_drake.run_config import RunConfig
from tercap_drake.perception.stiffness import (THESIS_T_K, LegScaleStats, StiffnessExtractor, StiffnessExtractorConfig, displacement, extract as _extract, fit_stiffness, fit_window, load_stiffness_scale, resolve_stiffness_scale, save_stiffness_scale, scale_from_measurements, GaitTiming)
from test_efsm import _zoh, tripod_pattern

DT = 1.0 / 250.0
CFG = StiffnessExtractorConfig(scale_file="")
T15 = GaitTiming(half_cycle=1.5)  # the thesis gait: 1.5 s half cycles


def extract(seq, config=CFG, **kw):
    kw.setdefault("timing", T15)
    return _extract(seq, config, **kw)


def spring_sequence(K=2300.0, *, peak_force=70.0, n_lnd=50, n_was=250, peak_at=100, noise=2.0,
                    leg=1, seed=0, R=(1.0, 2.0, 0.025), id=1, t0=3.0):
    """A footfall on a linear spring: the load rises to its peak ``peak_at`` samples into WAS,
    then eases off by 15 %; F = K dz + noise, z = R_z - dz."""
    n = n_lnd + n_was
    k = np.arange(n)
    rise = n_lnd + peak_at
    load = np.where(k <= rise, 0.5 - 0.5 * np.cos(np.pi * np.minimum(k, rise) / rise),
                    1.0 - 0.15 * (k - rise) / max(n - rise, 1))
    dz = peak_force / K * load
    fz = K * dz + np.random.default_rng(seed).normal(0.0, noise, n)
    phase = np.where(k < n_lnd, Phase.LND, Phase.WAS)
    return FootfallSequence(id=id, leg=leg, sequence=id, R=R, t=frozen_array(t0 + k * DT),
                            z=frozen_array(R[2] - dz), fz=frozen_array(fz), phase=frozen_array(phase, int))


def modified(seq, **arrays):
    fields = {f: getattr(seq, f) for f in ("id", "leg", "sequence", "R", "t", "z", "fz", "phase")}
    fields.update({k: frozen_array(v, int if k == "phase" else float) for k, v in arrays.items()})
    return FootfallSequence(**fields)


@pytest.mark.parametrize("K, leg", [(1500.0, 0), (2300.0, 3), (6000.0, 5), (15000.0, 2)])
def test_linear_spring_recovers_K_and_scores_eq9(K, leg):
    seq = spring_sequence(K, leg=leg, noise=2.0, seed=leg)
    np.testing.assert_allclose(displacement(seq), seq.R[2] - seq.z)
    m = extract(seq, CFG)
    assert m.accepted and not m.rigid and m.reject_reason == ""
    assert m.K == pytest.approx(K, rel=0.03)
    assert m.rho == pytest.approx(min(THESIS_T_K[leg] / m.K, 1.0))
    assert (m.x, m.y, m.leg, m.sequence, m.id) == (1.0, 2.0, leg, 1, 1)
    assert m.time == pytest.approx(3.0) and m.mse < 85 and m.rse < 35
    assert extract(seq, CFG, t_k=[K] * 6, id=9).rho == pytest.approx(min(K / m.K, 1.0)) and \
        extract(seq, CFG, id=9).id == 9


def test_fit_window_ends_at_the_was_peak_and_fit_statistics():
    seq = spring_sequence(noise=0.0)
    w = fit_window(seq)
    assert w.stop == 50 + 100 + 1
    K, b, rse, mse = fit_stiffness([0.0, 1.0, 2.0, 3.0], [1.0, 3.0, 5.0, 8.0])
    resid = np.array([1.0, 3.0, 5.0, 8.0]) - (K * np.arange(4) + b)
    assert K == pytest.approx(2.3) and mse == pytest.approx(np.sum(resid ** 2) / 4)
    assert rse == pytest.approx(math.sqrt(np.sum(resid ** 2) / 2))


def test_a_late_push_before_tko_does_not_hide_the_acceptance_peak():
    """The other tripod's landing can press this foot hard in the last samples of WAS: the fit
    still ends at the acceptance peak (a plain maximum as the floor's reference moved the
    window to the end, K ~40 % low on a recorded calibration footfall)."""
    seq = spring_sequence(noise=0.0)
    fz = np.array(seq.fz)
    fz[-15:] += np.linspace(0.0, fz.max(), 15)   # the last 15 of 300 samples: the late push
    m = extract(modified(seq, fz=fz), CFG)
    assert fit_window(modified(seq, fz=fz)).stop == fit_window(seq).stop
    assert m.accepted and m.K == pytest.approx(2300.0, rel=0.01)


def test_floor_is_rigid_with_rho_zero():
    seq = spring_sequence(70.0 / 0.0008, noise=3.0)  # sinks 0.8 mm under the peak load
    m = extract(seq, CFG)
    assert m.accepted and m.rigid and m.rho == 0.0 and math.isnan(m.K) and m.reject_reason == ""
    # A mattress with an abrupt GRF is still rigid-checked first (Check 3 precedes Check 4).
    assert extract(modified(seq, fz=np.where(np.arange(300) > 60, 70.0, 0.0)), CFG).rigid


def test_check1_incomplete():
    seq = spring_sequence()
    assert extract(modified(seq, phase=np.full(300, Phase.LND)), CFG).reject_reason == "incomplete"
    assert extract(modified(seq, phase=np.full(300, Phase.WAS)), CFG).reject_reason == "incomplete"
    two = modified(seq, phase=[Phase.LND] * 2 + [Phase.WAS] * 298)
    assert extract(two, CFG).accepted
    strict = StiffnessExtractorConfig(scale_file="", min_lnd_samples=3)
    assert extract(two, strict).reject_reason == "incomplete"
    empty = modified(seq, t=[], z=[], fz=[], phase=[])
    m = extract(empty, CFG)
    assert m.reject_reason == "incomplete" and not m.accepted and math.isnan(m.time) and math.isnan(m.rho)


def test_check2_excessive_duration():
    seq = spring_sequence()  # 300 samples at 4 ms: 1.2 s
    assert extract(seq, CFG).accepted  # limit 1.5 x 1.5 s
    assert extract(spring_sequence(n_was=600, peak_at=300), CFG).reject_reason == "excessive_duration"
    short = GaitTiming(half_cycle=0.75)  # 0.75 s half cycles: limit 1.125 s
    assert extract(seq, CFG, timing=short).reject_reason == "excessive_duration"
    assert extract(spring_sequence(n_lnd=25, n_was=225), CFG, timing=short).accepted  # 1.0 s
    # A gait that may wait for a landing foot extends the limit by that wait (1.125 + 0.5 s)
    waits = GaitTiming(half_cycle=0.75, wait_allowance=0.5)
    assert extract(seq, CFG, timing=waits).accepted
    assert extract(spring_sequence(n_was=400, peak_at=300), CFG, timing=waits).reject_reason == "excessive_duration"


def test_check2_follows_the_gait_that_walks():
    g = RunConfig().validate().gait
    t = GaitTiming.of(g)
    assert t.half_cycle == g.period / 2 + g.double_support
    assert t.wait_allowance == pytest.approx(g.probe_depth / g.probe_speed)
    assert not any(f.name in ("half_cycle", "wait_allowance") for f in dataclasses.fields(StiffnessExtractorConfig))


def test_check4_discontinuities():
    seq = spring_sequence()
    keep = np.r_[0:120, 130:300]  # ten samples (40 ms) lost
    gap = modified(seq, t=seq.t[keep], z=seq.z[keep], fz=seq.fz[keep], phase=seq.phase[keep])
    assert extract(gap, CFG).reject_reason == "discontinuity"
    fz = seq.fz.copy()
    fz[80] += 60.0
    assert extract(modified(seq, fz=fz), CFG).reject_reason == "discontinuity"
    z = seq.z.copy()
    z[90:] -= 0.012
    assert extract(modified(seq, z=z), CFG).reject_reason == "discontinuity"
    bad = seq.fz.copy()
    bad[5] = np.nan
    assert extract(modified(seq, fz=bad), CFG).reject_reason == "non_finite_samples"


def test_rse_and_mse_gates():
    # White GRF noise this large also trips Check 4 (sample-to-sample jumps): loosen it here.
    assert extract(spring_sequence(noise=15.0), CFG).reject_reason == "discontinuity"
    loose = StiffnessExtractorConfig(scale_file="", max_force_jump=1e9)
    assert extract(spring_sequence(noise=15.0), loose).reject_reason == "mse"  # RSE ~15, MSE ~225
    assert extract(spring_sequence(noise=60.0), loose).reject_reason == "rse"
    looser = StiffnessExtractorConfig(scale_file="", max_force_jump=1e9, max_mse=1e4)
    assert extract(spring_sequence(noise=15.0), looser).accepted


def test_bad_fits_are_rejected_with_a_reason(monkeypatch):
    seq = spring_sequence(noise=0.5)
    rising = modified(seq, z=2 * seq.R[2] - np.asarray(seq.z))  # the foot rises as the load grows
    m = extract(rising, StiffnessExtractorConfig(scale_file="", max_force_jump=1e9))
    assert m.reject_reason == "negative_stiffness" and m.K < 0 and not m.accepted
    early = spring_sequence(n_lnd=3, peak_at=0)
    jumpy = StiffnessExtractorConfig(scale_file="", max_force_jump=1e9,
                                     max_displacement_jump=1.0)
    assert extract(early, jumpy).reject_reason == "short_fit_window"
    flat = modified(seq, z=np.where(np.arange(300) < 160, seq.R[2], seq.R[2] - 0.006),
                    fz=np.where(np.arange(300) == 150, 75.0, 60.0))
    assert extract(flat, jumpy).reject_reason == "degenerate_fit"
    monkeypatch.setattr(stiffness, "fit_stiffness", lambda dz, fz: (math.nan, 0.0, 1.0, 1.0))
    assert extract(seq, CFG).reject_reason == "non_finite_stiffness"
    assert set(stiffness.REJECT_REASONS) >= {"incomplete", "excessive_duration", "discontinuity", "rse",
                                             "mse", "negative_stiffness", "non_finite_stiffness"}


def test_scale_file_round_trip_and_resolution(tmp_path, monkeypatch):
    stats = [LegScaleStats(2000.0 + i, 400.0, 116.0, 2705.0, 180 - i) for i in range(5)] + [LegScaleStats()]
    p = save_stiffness_scale(tmp_path / "models" / "scale.yaml", [2100.0] * 6, stats, source="unit test")
    s = load_stiffness_scale(p)
    assert s.t_k == [2100.0] * 6 and s.source == "unit test" and s.per_leg[1].count == 179
    assert math.isnan(s.per_leg[5].mean)
    assert resolve_stiffness_scale(StiffnessExtractorConfig(scale_file=str(p))) == ([2100.0] * 6, str(p))
    assert resolve_stiffness_scale(StiffnessExtractorConfig(scale_file="", t_k=[1.0] * 6))[0] == [1.0] * 6
    monkeypatch.setattr(stiffness, "DEFAULT_SCALE_FILE", tmp_path / "absent.yaml")
    assert resolve_stiffness_scale(StiffnessExtractorConfig()) == (THESIS_T_K, "config")
    monkeypatch.setattr(stiffness, "DEFAULT_SCALE_FILE", p)
    assert resolve_stiffness_scale(StiffnessExtractorConfig())[0] == [2100.0] * 6
    (tmp_path / "bad.yaml").write_text("t_k: [1, 2, 3]\n")
    with pytest.raises(ConfigError):
        load_stiffness_scale(tmp_path / "bad.yaml")
    with pytest.raises(ConfigError):
        resolve_stiffness_scale(StiffnessExtractorConfig(scale_file=str(tmp_path / "missing.yaml")))
    with pytest.raises(ValueError):
        save_stiffness_scale(tmp_path / "x.yaml", [0.0] * 6)
    c = load_typed(StiffnessExtractorConfig, text="max_rse: 30\nscale_file: ''\n")
    assert c.max_rse == 30.0 and c.t_k == THESIS_T_K


def test_scale_from_measurements():
    ms = [extract(spring_sequence(K, leg=leg, seed=int(K)), CFG)
          for leg in range(6) for K in (2000.0, 2400.0)]
    ms.append(extract(spring_sequence(1e5), CFG))  # rigid: not part of the scale
    t_k, stats = scale_from_measurements(ms)
    assert t_k == pytest.approx([2200.0] * 6, rel=0.03) and all(s.count == 2 for s in stats)
    with pytest.raises(ValueError, match=r"legs \[5\]"):
        scale_from_measurements(ms[:10])


def test_extractor_system_handles_each_sequence_once():
    ex = StiffnessExtractor(CFG, T15)
    assert ex.t_k == THESIS_T_K and ex.scale_source == "config"
    ctx = ex.CreateDefaultContext()
    seqs = tuple(spring_sequence(2300.0, leg=i % 6, id=i + 1, seed=i) for i in range(5))
    ex.GetInputPort("footfall_sequences").FixValue(ctx, seqs[:3])
    sim = Simulator(ex, ctx)
    sim.AdvanceTo(0.05)
    out = ex.GetOutputPort("foothold_measurements").Eval(ctx)
    assert [(m.id, m.leg) for m in out] == [(1, 0), (2, 1), (3, 2)]
    ex.GetInputPort("footfall_sequences").FixValue(ctx, seqs[1:])  # an outbox that moved on
    sim.AdvanceTo(0.1)
    out = ex.GetOutputPort("foothold_measurements").Eval(ctx)
    assert [(m.id, m.leg) for m in out] == [(1, 0), (2, 1), (3, 2), (4, 3), (5, 4)]
    assert all(m.accepted and m.K == pytest.approx(2300.0, rel=0.05) for m in out)


def test_efsm_to_extractor_on_soft_and_stiff_legs():
    """EFSM + extractor on a synthetic gait: legs 0-2 on a 2300 N/m spring, 3-5 on 40 kN/m."""
    C = tripod_pattern(6, 300, 40, [0, 10, 5, 20, 15, 30], [5, 0, 10, 0, 15, 5])  # 1.36 s halves
    T = len(C)
    K = np.array([2300.0, 2300.0, 2300.0, 4e4, 4e4, 4e4])
    since = np.zeros((T, 6))
    for i in range(6):
        run = 0
        for k in range(T):
            run = run + 1 if C[k, i] else 0
            since[k, i] = run - 1 if C[k, i] else -1
    load = np.where(since >= 0, 70.0 * np.minimum(1.0, since / 150.0), 0.0)
    p = np.zeros((T, 18))
    F = np.zeros((T, 18))
    p[:, 2::3] = np.where(since >= 0, 0.025 - load / K, 0.06)
    F[:, 2::3] = load + np.random.default_rng(1).normal(0, 1.0, (T, 6))
    b = DiagramBuilder()
    efsm = b.AddSystem(EndEffectorStateMachine())
    ex = b.AddSystem(StiffnessExtractor(CFG, T15))
    for name, values in (("contact", C.astype(float)), ("p_MF", p), ("F_B", F)):
        b.Connect(b.AddSystem(_zoh(values, DT)).get_output_port(), efsm.GetInputPort(name))
    b.Connect(efsm.GetOutputPort("footfall_sequences"), ex.GetInputPort("footfall_sequences"))
    diagram = b.Build()
    sim = Simulator(diagram)
    sim.AdvanceTo((T - 2) * DT)
    ms = newer_than(ex.GetOutputPort("foothold_measurements").Eval(ex.GetMyContextFromRoot(sim.get_context())), 0)
    later = [m for m in ms if m.time > 0.5]  # the first, cut-short stance at t = 0 is rejected
    assert {m.reject_reason for m in ms if m.time < 0.5} == {"incomplete"}
    assert len(later) >= 12 and all(m.accepted for m in later)
    for m in later:
        if m.leg < 3:
            assert not m.rigid and m.K == pytest.approx(2300.0, rel=0.05)
        else:
            assert m.rigid and m.rho == 0.0


def test_a_plate_under_the_soft_layer_is_rigid_not_a_bad_fit():
    # Soft for 2 cm (a mattress), then the foot stands on a plate: the load climbs with the
    # foot barely moving. One line fits this badly; the buried check keeps it as rigid.
    n = 300
    k = np.arange(n)
    F = 80.0 * np.minimum(k / 150.0, 1.0)
    dz = np.where(F < 25.0, 0.02 * F / 25.0, 0.02 + 0.0005 * (F - 25.0) / 55.0)
    seq = FootfallSequence(id=1, leg=4, sequence=1, R=(2.0, 1.0, 0.025), t=frozen_array(3.0 + k * DT),
                           z=frozen_array(0.025 - dz), fz=frozen_array(F),
                           phase=frozen_array(np.where(k < 60, Phase.LND, Phase.WAS), int))
    m = extract(seq, CFG)
    assert m.accepted and m.rigid and m.rho == 0.0 and m.fit == "buried_rigid"
    off = extract(seq, StiffnessExtractorConfig(scale_file="", buried_check=False))
    assert not off.accepted and off.reject_reason in ("rse", "mse")  # what the thesis' gates do


def _ramp_sequence(dz, F):
    k = np.arange(len(F))
    return FootfallSequence(id=1, leg=0, sequence=1, R=(2.0, 1.0, 0.025), t=frozen_array(3.0 + k * DT),
                            z=frozen_array(0.025 - np.asarray(dz)), fz=frozen_array(F),
                            phase=frozen_array(np.where(k < 60, Phase.LND, Phase.WAS), int))


def test_a_plate_under_a_thin_soft_layer_is_rigid():
    # What the handover gait records on majority_mattress's plates (2 cm under the mattress):
    # the foot comes down slowly and sinks 6-8 mm at 10-25 N, then the load climbs to ~110 N with
    # the foot still (0-0.4 mm). The ramp is shorter than 2 x rigid_extension, so the check needs
    # its own, lower minimum (``buried_min_extension``).
    n = 300
    F = np.concatenate([np.linspace(10.0, 25.0, 150), np.linspace(25.0, 110.0, 150)])
    dz = np.concatenate([np.linspace(0.0, 0.007, 150), 0.007 + np.linspace(0.0, 0.0003, 150)])
    m = extract(_ramp_sequence(dz, F), CFG)
    assert len(F) == n and m.accepted and m.rigid and m.fit == "buried_rigid"
    old = extract(_ramp_sequence(dz, F), dataclasses.replace(CFG, buried_min_extension=0.008))
    assert not (old.accepted and old.rigid)  # the previous minimum rejected or mis-scored it


def test_a_foot_that_barely_sank_under_a_light_load_is_not_called_rigid():
    # A foot re-touching its own pit in the mattress (recorded at 24 N): it does not sink, but it
    # was never pressed like a stance foot (85-135 N on planks and plates), so it is no evidence.
    still = np.full(300, 0.0001)
    light = extract(_ramp_sequence(still, np.linspace(12.0, 25.0, 300)), CFG)
    assert not light.accepted and light.reject_reason == "light_load"
    assert "light_load" in stiffness.REJECT_REASONS
    pressed = extract(_ramp_sequence(still, np.linspace(12.0, 90.0, 300)), CFG)
    assert pressed.accepted and pressed.rigid and pressed.fit == "rigid"
    off = extract(_ramp_sequence(still, np.linspace(12.0, 25.0, 300)), dataclasses.replace(CFG, rigid_min_force=0.0))
    assert off.accepted and off.rigid


def test_a_soft_ramp_ending_in_a_load_step_is_not_read_as_buried():
    # Mattress (recorded on majority_mattress): 25 mm of linear ramp to 85 N, then the load steps
    # up to 125 N while the foot is nearly still (the other tripod lifting). Above 65 % of the
    # peak it sank only 1.3 mm, as a foot on a plate would; above 40 % (buried_fraction) it sank
    # 11.7 mm, where a foot on a plate under a thin layer has long stopped (it stops by ~25 %).
    F = np.concatenate([np.linspace(10.0, 85.0, 250), np.linspace(85.0, 125.0, 50)])
    dz = np.concatenate([np.linspace(0.0, 0.025, 250), 0.025 + np.linspace(0.0, 0.00005, 50)])
    seq = _ramp_sequence(dz, F)
    m = extract(seq, CFG)
    assert not m.rigid and m.fit != "buried_rigid"
    for loose in (dict(buried_fraction=0.65), dict(buried_fraction=0.65, buried_max_loaded=0.004)):
        assert extract(seq, dataclasses.replace(CFG, **loose)).fit == "buried_rigid"  # what it prevents


def test_a_poor_fit_far_stiffer_than_the_reference_is_kept_as_stiff():
    cfg = StiffnessExtractorConfig(scale_file="", max_force_jump=1e9)
    seq = spring_sequence(12000.0, noise=25.0, leg=0, seed=4)  # noisy: fails the MSE gate
    m = extract(seq, cfg)
    assert m.accepted and m.fit == "stiff" and m.mse > cfg.max_mse
    assert m.rho == pytest.approx(THESIS_T_K[0] / m.K) and m.rho < 0.5
    soft = extract(spring_sequence(3000.0, noise=25.0, leg=0, seed=4), cfg)  # same noise, soft
    assert not soft.accepted and soft.reject_reason in ("rse", "mse")
    off = extract(seq, StiffnessExtractorConfig(scale_file="", max_force_jump=1e9, stiff_ratio=0.0))
    assert not off.accepted
