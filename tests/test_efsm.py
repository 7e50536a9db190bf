"""EFSM: Table 4 transitions, recovery edges, recording, and the LeafSystem."""

import copy

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from tercap_drake.config import load_typed
from tercap_drake.robot.daisy import TRIPODS
from tercap_drake.perception.efsm import (LND, SWG, TKO, WAS, EfsmConfig, EndEffectorStateMachine,
                               FootfallRecorder, efsm_step, efsm_tick, opposite_legs)
from tercap_drake.messages import newer_than

DT = 1.0 / 250.0
CYCLE = {SWG: LND, LND: WAS, WAS: TKO, TKO: SWG}


def tripod_pattern(n_half, ss, ds, land_delay, lift_delay):
    """Contact booleans (ticks x 6) of an alternating tripod gait: in half-cycle h tripod h % 2
    carries alone for ``ss`` ticks, then the other tripod lands during ``ds`` ticks (leg i after
    ``land_delay[i]``), then tripod h % 2 lifts, leg i ``lift_delay[i]`` ticks late."""
    P = ss + ds
    T = n_half * P
    C = np.zeros((T, 6), bool)
    for h in range(n_half + 1):
        s = h * P
        for i in TRIPODS[h % 2]:
            start = 0 if h == 0 else s - ds + land_delay[i]
            C[max(start, 0):min(s + ss + ds + lift_delay[i], T), i] = True
    return C


def synthetic_feet(T):
    """p_MF and F_B that are unique per tick and leg (so R and samples can be traced)."""
    k = np.arange(T)[:, None]
    p = np.zeros((T, 18))
    F = np.zeros((T, 18))
    for i in range(6):
        p[:, 3 * i:3 * i + 3] = np.hstack([k * 1e-3 + i, k * 0.0 + 10 * i, -k * 1e-4 - 0.01 * i])
        F[:, 3 * i + 2] = (k[:, 0] % 97) + 100 * i
    return p, F


def run_core(C):
    """Run efsm_tick over a contact table; returns phases (T x 6), messages, sequence counters."""
    p, F = synthetic_feet(len(C))
    rec = FootfallRecorder()
    phase = np.full(6, SWG)
    phases, msgs, counts = [], [], []
    for k, c in enumerate(C):
        phase, out = efsm_tick(phase, rec, k * DT, c.astype(float), p[k], F[k])
        phases.append(phase)
        msgs.extend((k, m) for m in out)
        counts.append(list(rec.sequence))
    return np.array(phases), msgs, np.array(counts), rec


def test_table4_edges_and_recovery_edges():
    opp = opposite_legs()
    assert opp[0] == (1, 2, 5) and opp[1] == (0, 3, 4)
    A = np.isin(range(6), TRIPODS[0]).astype(float)
    ones, zeros = np.ones(6), np.zeros(6)
    # SWG -> LND on contact, stays otherwise.
    ph, landed, ended, missed = efsm_step([SWG] * 6, A)
    assert ph.tolist() == [LND, SWG, SWG, LND, LND, SWG] and landed == (0, 3, 4) and ended == missed == ()
    # LND -> WAS only when the other tripod is all up; LND -> SWG on lost contact.
    ph, _, ended, _ = efsm_step([LND] * 6, A)
    assert ph.tolist() == [WAS, SWG, SWG, WAS, WAS, SWG] and ended == (1, 2, 5)
    assert efsm_step([LND] * 6, ones)[0].tolist() == [LND] * 6
    # WAS -> TKO at six contacts (ends the sequence); WAS -> SWG on lost contact.
    ph, _, ended, _ = efsm_step([WAS] * 6, ones)
    assert ph.tolist() == [TKO] * 6 and ended == tuple(range(6))
    ph, _, ended, _ = efsm_step([WAS] * 6, A)
    assert ph.tolist() == [WAS, SWG, SWG, WAS, WAS, SWG] and ended == (1, 2, 5)
    # TKO -> SWG on lift-off, and when the other tripod is all up (missed swing).
    assert efsm_step([TKO] * 6, ones)[0].tolist() == [TKO] * 6
    assert efsm_step([TKO] * 6, zeros)[0].tolist() == [SWG] * 6
    step = efsm_step([TKO] * 6, A)
    assert step.phase.tolist() == [SWG] * 6 and step.missed == (0, 3, 4)
    with pytest.raises(ValueError):
        efsm_step([7] * 6, ones)


def test_clean_gait_emits_one_sequence_per_leg_per_cycle():
    ss, ds = 20, 6
    land = [0, 3, 1, 2, 5, 4]
    lift = [1, 0, 2, 0, 3, 1]
    n_half = 8
    C = tripod_pattern(n_half, ss, ds, land, lift)
    p, F = synthetic_feet(len(C))
    phases, msgs, _, _ = run_core(C)
    P = ss + ds
    for h in range(1, n_half - 1):
        s = h * P
        X, Y = TRIPODS[h % 2], TRIPODS[(h + 1) % 2]
        W = s + max(lift[j] for j in Y)      # first tick with the other tripod all up
        K = s + ss + max(land[j] for j in Y)  # first tick with six contacts
        for i in X:
            L = s - ds + land[i]
            found = [(k, m) for k, m in msgs if m.leg == i and m.t[0] == pytest.approx(L * DT)]
            assert len(found) == 1, (h, i)
            k, m = found[0]
            assert k == K and m.sequence == (h + 1) // 2 + (1 if i in TRIPODS[0] else 0)
            np.testing.assert_array_equal(m.R, p[L, 3 * i:3 * i + 3])
            np.testing.assert_allclose(m.t, np.arange(L, K) * DT)
            np.testing.assert_array_equal(m.z, p[L:K, 3 * i + 2])
            np.testing.assert_array_equal(m.fz, F[L:K, 3 * i + 2])
            np.testing.assert_array_equal(m.phase, [LND] * (W - L) + [WAS] * (K - W))
            assert phases[K, i] == TKO and phases[K - 1, i] == WAS
            assert phases[s + ss + ds + lift[i], i] == SWG
    # One message per leg per half cycle of its own tripod, ids 1, 2, 3, ...
    assert [m.id for _, m in msgs] == list(range(1, len(msgs) + 1))
    for i in range(6):
        assert [m.sequence for _, m in msgs if m.leg == i] == list(range(1, len(
            [m for _, m in msgs if m.leg == i]) + 1))


def test_recorder_cap_keeps_the_true_end_time_and_copies_cheaply():
    rec = FootfallRecorder(max_samples=5)
    rec.mark_unseen_touchdown(2, False)  # the foot was seen in the air: its landing is real
    rec.start(2, (1.0, 2.0, 0.1))
    for k in range(10):
        rec.append(2, k * DT, 0.1 - k * 1e-3, 10.0 * k, LND)
    clone = copy.deepcopy(rec)
    rec.append(2, 10 * DT, 0.0, 0.0, WAS)
    m = rec.finish(2)
    assert len(m.t) == 5 and m.t[-1] == pytest.approx(10 * DT) and m.phase[-1] == WAS
    assert clone.num_samples(2) == 5 and clone.is_open(2) and clone.finish(2).t[-1] == pytest.approx(9 * DT)
    assert rec.finish(2) is None and m.id == 1 and rec.next_id == 2
    # A touch-down that was not observed (never seen in the air, or after the TKO recovery edge)
    # records no LND samples, so Check 1 rejects it.
    rec.start(0, (0.0, 0.0, 0.0))
    rec.append(0, 0.0, 0.0, 1.0, LND)
    rec.append(0, DT, 0.0, 2.0, WAS)
    assert rec.finish(0).phase.tolist() == [WAS]
    assert copy.deepcopy(m) is m


# ------------------------------------------------------------------ property test

KINDS = ("drop", "spike", "bounce", "missed_lift", "missed_land", "long_double", "garbage")


@st.composite
def perturbed_gaits(draw):
    ss = draw(st.integers(6, 14))
    ds = draw(st.integers(2, 6))
    land = draw(st.lists(st.integers(0, ds - 1), min_size=6, max_size=6))
    lift = draw(st.lists(st.integers(0, ss // 2), min_size=6, max_size=6))
    n_pre, n_tail = draw(st.integers(2, 6)), 6
    C = tripod_pattern(n_pre + n_tail, ss, ds, land, lift)
    split = n_pre * (ss + ds)
    pre, tail = C[:split].copy(), C[split:]
    for _ in range(draw(st.integers(0, 6))):
        kind = draw(st.sampled_from(KINDS))
        late = draw(st.booleans())  # half the perturbations fall in the last half cycle
        k = draw(st.integers(max(0, len(pre) - ss - ds) if late else 0, len(pre) - 1))
        leg = draw(st.integers(0, 5))
        n = draw(st.integers(1, 3 * (ss + ds)))
        col = pre[:, leg]
        edges = np.flatnonzero(np.diff(col.astype(int)))
        if kind == "drop":
            col[k:k + draw(st.integers(1, 2))] = False
        elif kind == "spike":
            col[k:k + draw(st.integers(1, 2))] = True
        elif kind == "bounce" and len(edges):
            e = edges[np.searchsorted(edges, k) % len(edges)] + 1
            col[e + 1:e + 2] = False
            col[e + 3:e + 4] = False
        elif kind in ("missed_lift", "missed_land"):
            col[k:k + n] = kind == "missed_lift"
        elif kind == "long_double":
            pre = np.insert(pre, k, np.ones((n, 6), bool), axis=0)
        elif kind == "garbage":
            pre[k:k + n // 4 + 1] = np.array(draw(st.lists(st.booleans(), min_size=6, max_size=6)))
    return np.vstack([pre, tail]), len(pre), ss, ds, C, split


@settings(max_examples=120, deadline=None)
@given(perturbed_gaits())
def test_efsm_recovers_from_perturbations(case):
    C, tail_start, ss, ds, clean, split = case
    P = ss + ds  # half a gait cycle
    phases, msgs, counts, rec = run_core(C)
    p, _ = synthetic_feet(len(C))
    # Counters only increase; ids are 1, 2, 3, ...; each leg's sequence numbers strictly increase
    # and every started sequence except the open one has been emitted exactly once.
    assert np.all(np.diff(counts, axis=0) >= 0)
    assert [m.id for _, m in msgs] == list(range(1, len(msgs) + 1))
    for i in range(6):
        seqs = [m.sequence for _, m in msgs if m.leg == i]
        assert seqs == sorted(set(seqs))
        assert set(seqs) | ({rec.sequence[i]} if rec.is_open(i) else set()) == set(range(1, rec.sequence[i] + 1))
    # Sequences hold LND then WAS samples, in time order; the first sample of one that begins
    # with LND is the touch-down (R latched there); one begun at an unseen touch-down has no LND.
    for k, m in msgs:
        assert set(m.phase.tolist()) <= {LND, WAS} and np.all(np.diff(m.phase) >= 0)
        assert np.all(np.diff(m.t) > 0) and (len(m.t) == 0 or m.t[-1] < k * DT + 1e-12)
        if len(m.t) and m.phase[0] == LND:
            L = int(round(m.t[0] / DT))
            np.testing.assert_array_equal(m.R, p[L, 3 * m.leg:3 * m.leg + 3])
            assert L > 0 and not C[L - 1, m.leg]  # an observed touch-down: in the air just before
    # Once the clean pattern resumes: nothing stays in one phase for more than a gait cycle ...
    tail = phases[tail_start:]
    for i in range(6):
        change = np.flatnonzero(np.diff(tail[:, i])) + 1
        runs = np.diff(np.concatenate([[0], change, [len(tail)]]))
        assert runs.max() <= 2 * P, (i, runs.max())
    # ... by the end of the first clean single support every leg is in the phase an unperturbed
    # run has (the tail starts as one tripod carries alone: at least 3 ticks with the other up) ...
    reference = run_core(clean)[0][split:]
    np.testing.assert_array_equal(phases[tail_start + ss - 1:], reference[ss - 1:])
    # ... and after one gait cycle every leg follows Table 4 exactly, emitting complete sequences.
    settled = tail_start + 2 * P
    for i in range(6):
        col = phases[settled:, i]
        for a, b in zip(col[:-1], col[1:]):
            assert a == b or CYCLE[int(a)] == b, (i, a, b)
    for k, m in msgs:
        if k >= settled + 2 * P:  # began after the EFSM settled (a stance is shorter than 2P)
            assert LND in m.phase and WAS in m.phase and phases[k, m.leg] == TKO


# ------------------------------------------------------------------ the system

def _zoh(values, dt):
    """A zero-order hold whose value for tick k spans [(k - 1/2) dt, (k + 1/2) dt)."""
    t = (np.arange(len(values) + 1) - 0.5) * dt
    v = np.vstack([values, values[-1:]]).T
    return TrajectorySource(PiecewisePolynomial.ZeroOrderHold(t, v))


def test_system_matches_the_core_and_fills_the_outbox():
    C = tripod_pattern(6, 20, 6, [0, 3, 1, 2, 5, 4], [1, 0, 2, 0, 3, 1])
    p, F = synthetic_feet(len(C))
    b = DiagramBuilder()
    efsm = b.AddSystem(EndEffectorStateMachine(EfsmConfig(outbox_length=8)))
    for name, values in (("contact", C.astype(float)), ("p_MF", p), ("F_B", F)):
        b.Connect(b.AddSystem(_zoh(values, DT)).get_output_port(), efsm.GetInputPort(name))
    diagram = b.Build()
    sim = Simulator(diagram)
    ctx = efsm.GetMyContextFromRoot(sim.get_context())
    out = efsm.GetOutputPort("footfall_sequences")
    last, got = 0, []
    ref_phases, ref_msgs, _, _ = run_core(C)
    for k in range(len(C) - 1):
        sim.AdvanceTo((k + 0.5) * DT)  # the tick-k event has run
        assert efsm.GetOutputPort("phase").Eval(ctx).tolist() == ref_phases[k].tolist()
        new = newer_than(out.Eval(ctx), last)
        got.extend(new)
        last = new[-1].id if new else last
    assert len(out.Eval(ctx)) == 8
    expected = [m for k, m in ref_msgs if k < len(C) - 1]
    assert [(m.id, m.leg, m.sequence) for m in got] == [(m.id, m.leg, m.sequence) for m in expected]
    for a, e in zip(got, expected):
        np.testing.assert_allclose(a.t, e.t, atol=1e-12)
        np.testing.assert_array_equal(a.fz, e.fz)


def test_config_yaml_and_validation():
    c = load_typed(EfsmConfig, text="rate_hz: 500\ninitial_phase: TKO\n")
    assert c.rate_hz == 500.0 and EndEffectorStateMachine(c).CreateDefaultContext()
    with pytest.raises(ValueError):
        EndEffectorStateMachine(EfsmConfig(initial_phase="STAND"))


def test_non_finite_feedback_spoils_the_open_sequence_and_the_resumed_stance():
    """Issue 22: a NaN burst mid-stance ended the recording cleanly, and the stance resumed after
    it started a new sequence that read rigid. Now the sequence across the burst carries a NaN and
    the resumed one has no LND samples (Check 1 rejects both)."""
    from tercap_drake.perception.efsm import LND, SWG, WAS
    rec, phase = FootfallRecorder(), np.full(6, SWG)
    p, F = np.zeros(18), np.zeros(18)
    up, down = np.zeros(6), np.ones(6)
    tri0 = np.array([1.0, 0, 0, 1, 1, 0])
    phase, _ = efsm_tick(phase, rec, 0.0, up, p, F)          # seen in the air
    phase, _ = efsm_tick(phase, rec, 0.004, tri0, p, F)      # tripod 0 lands
    phase, _ = efsm_tick(phase, rec, 0.008, tri0, p, F)
    assert phase[0] == WAS
    nan = np.full(18, np.nan)
    phase, out = efsm_tick(phase, rec, 0.012, up, nan, nan)  # NaN: no force, contact reads 0
    assert [m.leg for m in out] == [0, 3, 4] and all(np.isnan(m.fz[-1]) for m in out)
    phase, out = efsm_tick(phase, rec, 0.016, tri0, p, F)    # feedback back: the stance goes on
    assert phase[0] == LND
    for k in range(5):
        phase, out = efsm_tick(phase, rec, 0.02 + 0.004 * k, tri0, p, F)
    phase, out = efsm_tick(phase, rec, 0.04, down, p, F)
    assert [m.leg for m in out] == [0, 3, 4] and all(not m.touchdown_observed for m in out)
    assert all(LND not in m.phase for m in out)


def test_efsm_memory_is_shared_by_state_copies_and_cannot_be_changed_in_place():
    """Drake's copies of the EFSM's state share its memory (no copy per update), so the memory
    refuses changes: an update stores a new one."""
    from tercap_drake.perception.efsm import _Memory
    m = _Memory(FootfallRecorder())
    assert copy.deepcopy(m) is m
    with pytest.raises(AttributeError, match="store a new one"):
        m.outbox = ()
