"""End-effector finite state machine, EFSM (thesis 5.3.5, 5.3.7, 5.3.11, Table 4).

Stage: perception, after contact estimation. Every leg i carries a phase LND, WAS, TKO or SWG
that advances on the contact array B (eqs. 3, 4) once per tick at 250 Hz. While a leg is in LND
or WAS its samples (map-frame foot height z, normal GRF F_B z, time, phase) are recorded; when
the recording ends, it leaves as one :class:`~tercap_drake.messages.FootfallSequence` for the
stiffness extractor.

Transitions implemented (Table 4 plus recovery edges; one transition per leg per tick; ``opp``
is the other tripod; rows are checked top to bottom)::

    state  condition                         next  action
    SWG    B[i] = 1                          LND   S_i += 1, latch R_i = p_MF,i, start recording  (T4)
    SWG    B[i] = 0                          SWG   (the foot is seen in the air: clear an unseen mark)
    LND    B[i] = 0                          SWG   end the recording: cut short, no WAS     (recovery)
    LND    sum(B[opp]) = 0                   WAS   record                                          (T4)
    LND    otherwise                         LND   record
    WAS    B[i] = 0                          SWG   end the recording: lifted unseen by TKO (recovery)
    WAS    sum(B) = 6                        TKO   end the recording, emit it                      (T4)
    WAS    otherwise                         WAS   record
    TKO    B[i] = 0                          SWG   -                                               (T4)
    TKO    sum(B[opp]) = 0                   SWG   mark the next touch-down unseen          (recovery)
    TKO    otherwise                         TKO   -

Recovery edges (thesis 5.3.7: the machine must right itself within the next cycle):

* LND, contact lost: the foot bounced or lifted before its tripod took the weight. The leg goes
  back to SWG; its next touch-down starts a new sequence (with a fresh R, so a bounce latches the
  final landing). The partial recording is still emitted - every sequence number is emitted
  exactly once, which keeps the accounting honest - and, having no WAS samples, it is rejected
  by the extractor's Check 1 (incomplete sequence).
* WAS, contact lost: the other tripod's landing was not seen as six contacts (a missed or late
  contact, or a gait without double support), so WAS->TKO never fired. The recording holds LND and WAS data up to lift-off, i.e.
  the whole window the regression needs, and is emitted as usual.
* TKO with the other tripod all in the air while this foot is down: this leg must already carry
  the robot again, so its lift-off and landing were missed. It goes to SWG and, the foot being
  down, lands again on the next tick. That touch-down was not observed (R is latched late, the
  foot has already sunk), so the sequence records no LND samples - the landing phase is unknown -
  and Check 1 (both LND and WAS present) rejects it. Should the foot be seen in the air first
  (SWG with B[i] = 0), the next landing is a real one and is recorded normally.

Missing feedback: a tick whose foot position or force of leg i is not finite (NaN or infinite
joint data, a gap in a replayed log) is no measurement. The open recording of that leg gets the
non-finite sample (before the step, so a recording the burst ends carries it too), which the
stiffness extractor rejects (``non_finite_samples``), and the leg's next touch-down counts as
unseen until a finite tick sees the foot in the air (a contact input of NaN, which the contact
estimator gives for non-finite forces, is not "in the air"; so a stance that resumes after the burst
is not passed off as a landing: no LND samples, Check 1 rejects it). No footfall is ever
accepted across non-finite feedback. The system counts such ticks (``nonfinite_ticks``).

Why nothing is stuck: SWG leaves on any contact; LND and WAS leave whenever the foot lifts; TKO
leaves when the foot lifts or when the other tripod is in the air. In a clean alternating
pattern every leg therefore sees, within one gait cycle, a single-support period of its own
tripod (other tripod all up) in which any state reaches WAS in at most three ticks, after which
it follows Table 4 exactly.

Abstract state: the system's memory (:class:`_Memory`) is never changed once made, so Drake's
copies of it, two per update, share it; an update copies the recorder once and stores a new
memory. The recordings are chains of immutable nodes (appending is O(1) and copying the recorder
copies six references); finished messages are frozen. The leg phases live in discrete state and
drive the ``phase`` output.
"""

import dataclasses
import math
from typing import NamedTuple

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from tercap_drake.config import MAX_RATE_HZ, field
from tercap_drake.messages import (
    OUTBOX_LENGTH,
    FootfallSequence,
    Phase,
    frozen_array,
    push_outbox,
)
from tercap_drake.robot.daisy import NUM_LEGS, TRIPODS

LND, WAS, TKO, SWG = int(Phase.LND), int(Phase.WAS), int(Phase.TKO), int(Phase.SWG)


@dataclasses.dataclass
class EfsmConfig:
    """EFSM rate (thesis: 250 Hz), the phase every leg starts in, the recording cap (beyond it
    the newest sample overwrites the last one, so a sequence's duration stays true and Check 2
    rejects it) and the length of the ``footfall_sequences`` outbox."""
    rate_hz: float = field(250.0, rule="positive", max=MAX_RATE_HZ)
    initial_phase: str = "SWG"
    max_samples: int = field(2000, rule="at least 1", max=1_000_000)
    outbox_length: int = field(OUTBOX_LENGTH, rule="at least 1", max=100_000)


def opposite_legs(tripods=TRIPODS) -> tuple[tuple[int, ...], ...]:
    """For each leg, the legs of the other tripod."""
    return tuple(next(tuple(o) for o in tripods if leg not in o) for leg in range(NUM_LEGS))


_OPPOSITE = opposite_legs()


class EfsmStep(NamedTuple):
    """What one tick did: the new phases (int array), the legs that touched down (SWG->LND:
    start a sequence), the legs whose recording ended (WAS->TKO, or a recovery edge out of LND
    or WAS) and the legs that took the TKO recovery edge (their swing and landing were missed)."""
    phase: np.ndarray
    landed: tuple
    ended: tuple
    missed: tuple


def efsm_step(phase, contact, opposite=_OPPOSITE) -> EfsmStep:
    """One tick for all six legs (table in the module docstring)."""
    # (Python lists: indexing numpy arrays element by element costs more than the logic)
    c = [x > 0.5 for x in np.asarray(contact, float).tolist()]  # NaN (unknown): no contact
    all_down = all(c)
    new = [int(p) for p in np.asarray(phase).tolist()]
    landed, ended, missed = [], [], []
    for i, p in enumerate(new):
        opp_up = not any(c[j] for j in opposite[i])
        if p == SWG:
            if c[i]:
                new[i] = LND
                landed.append(i)
        elif p == LND:
            if not c[i]:
                new[i] = SWG
                ended.append(i)
            elif opp_up:
                new[i] = WAS
        elif p == WAS:
            if not c[i]:
                new[i] = SWG
                ended.append(i)
            elif all_down:
                new[i] = TKO
                ended.append(i)
        elif p == TKO:
            if not c[i]:
                new[i] = SWG
            elif opp_up:
                new[i] = SWG
                missed.append(i)
        else:
            raise ValueError(f"leg {i}: {p} is not a Phase value")
    return EfsmStep(np.array(new, dtype=int), tuple(landed), tuple(ended), tuple(missed))


class _Node:
    """One recorded sample, linked to the previous one (immutable)."""
    __slots__ = ("t", "z", "fz", "phase", "prev", "n")

    def __init__(self, t, z, fz, phase, prev, n):
        self.t, self.z, self.fz, self.phase, self.prev, self.n = t, z, fz, phase, prev, n

    def __deepcopy__(self, memo):
        return self


class FootfallRecorder:
    """Per-leg recordings of the open footfall sequences, the sequence counters S_i, the
    latched footfall locations R_i and the message id counter (ids start at 1). A leg marked
    as having an unseen touch-down (:meth:`mark_unseen_touchdown`) records no LND samples in
    its next sequence.

    Mutable, but cheap to copy: each leg's recording is a chain of immutable nodes."""

    def __init__(self, max_samples: int = 2000, next_id: int = 1):
        self.max_samples = int(max_samples)
        self.next_id = int(next_id)
        self.sequence = [0] * NUM_LEGS
        self.R = [(np.nan, np.nan, np.nan)] * NUM_LEGS
        self._head = [None] * NUM_LEGS
        self._open = [False] * NUM_LEGS
        # The next touch-down will not have been observed: true until a foot is seen in the air,
        # so a robot that starts standing does not pass its first stance off as a landing.
        self._unseen = [True] * NUM_LEGS
        self._skip_lnd = [False] * NUM_LEGS  # the open sequence began at an unseen touch-down

    def __deepcopy__(self, memo):
        other = FootfallRecorder.__new__(FootfallRecorder)
        other.max_samples, other.next_id = self.max_samples, self.next_id
        other.sequence, other.R = list(self.sequence), list(self.R)
        other._head, other._open = list(self._head), list(self._open)
        other._unseen, other._skip_lnd = list(self._unseen), list(self._skip_lnd)
        return other

    def __copy__(self):
        return self.__deepcopy__(None)

    def is_open(self, leg: int) -> bool:
        return self._open[leg]

    def num_samples(self, leg: int) -> int:
        h = self._head[leg]
        return 0 if h is None else h.n

    def mark_unseen_touchdown(self, leg: int, unseen: bool = True) -> None:
        self._unseen[leg] = unseen

    def start(self, leg: int, R) -> None:
        """Touch-down: S_i += 1, latch R_i, open an empty recording (an unfinished one is dropped)."""
        self.sequence[leg] += 1
        self.R[leg] = tuple(float(x) for x in R)
        self._head[leg] = None
        self._open[leg] = True
        self._skip_lnd[leg], self._unseen[leg] = self._unseen[leg], False

    def append(self, leg: int, t: float, z: float, fz: float, phase: int) -> None:
        if not self._open[leg] or (phase == LND and self._skip_lnd[leg]):
            return
        h = self._head[leg]
        if h is None:
            self._head[leg] = _Node(t, z, fz, phase, None, 1)
        elif h.n >= self.max_samples:  # overwrite the newest sample: the end time stays true
            self._head[leg] = _Node(t, z, fz, phase, h.prev, h.n)
        else:
            self._head[leg] = _Node(t, z, fz, phase, h, h.n + 1)

    def spoil(self, leg: int, t: float, phase: int) -> None:
        """Non-finite feedback at ``t``: the open recording gets a NaN sample (whatever its
        phase) and the next touch-down counts as unseen."""
        if self._open[leg]:
            h = self._head[leg]
            self._head[leg] = _Node(float(t), np.nan, np.nan, int(phase), h, 1 if h is None else h.n + 1)
        self._unseen[leg] = True

    def finish(self, leg: int, ended_by: str = "TKO"):
        """Close the leg's recording; returns its FootfallSequence (next id) or None if none was open."""
        if not self._open[leg]:
            return None
        rows = []
        h = self._head[leg]
        while h is not None:
            rows.append((h.t, h.z, h.fz, h.phase))
            h = h.prev
        rows.reverse()
        a = np.array(rows, float).reshape(-1, 4)
        msg = FootfallSequence(id=self.next_id, leg=leg, sequence=self.sequence[leg], R=self.R[leg],
                               t=frozen_array(a[:, 0]), z=frozen_array(a[:, 1]),
                               fz=frozen_array(a[:, 2]), phase=frozen_array(a[:, 3], int),
                               ended_by=ended_by, touchdown_observed=not self._skip_lnd[leg])
        self.next_id += 1
        self._head[leg] = None
        self._open[leg] = False
        return msg


def efsm_tick(phase, recorder: FootfallRecorder, t: float, contact, p_MF, F_B,
              opposite=_OPPOSITE, bad=None):
    """Step the phases and record: returns ``(new_phase, finished sequences)``; mutates
    ``recorder``. ``p_MF`` and ``F_B`` are 18-vectors (6x3 leg-major); a leg whose values are
    not finite is missing feedback (module docstring). ``bad``: those legs, when the caller has
    found them already (:func:`nonfinite_legs`)."""
    if bad is None:
        bad = nonfinite_legs(p_MF, F_B)
    for i in bad:
        recorder.spoil(i, t, int(phase[i]))
    step = efsm_step(phase, contact, opposite)
    new, landed, ended, missed = step.phase.tolist(), step.landed, step.ended, step.missed
    finished = [m for m in (recorder.finish(i, "TKO" if new[i] == TKO else "lift_off") for i in ended)
                if m is not None]
    c = np.asarray(contact, float).tolist()
    for i in range(NUM_LEGS):
        if i in missed:
            recorder.mark_unseen_touchdown(i)
        elif new[i] == SWG and c[i] <= 0.5 and i not in bad:  # seen in the air (NaN: unknown): the next landing is real
            recorder.mark_unseen_touchdown(i, False)
    for i in landed:
        recorder.start(i, p_MF[3 * i:3 * i + 3])
        if i in bad:
            recorder.spoil(i, t, LND)
    t = float(t)
    z, fz = None, None
    for i in range(NUM_LEGS):
        if new[i] == LND or new[i] == WAS:
            if z is None:
                z, fz = np.asarray(p_MF, float)[2::3].tolist(), np.asarray(F_B, float)[2::3].tolist()
            recorder.append(i, t, z[i], fz[i], new[i])
    return step.phase, finished


def nonfinite_legs(p_MF, F_B) -> tuple:
    """The legs whose foot position or force holds a NaN or an infinity."""
    if math.isfinite(float(np.sum(p_MF)) + float(np.sum(F_B))):  # every tick but a burst: one check
        return ()
    ok = np.isfinite(np.reshape(p_MF, (NUM_LEGS, 3))).all(axis=1) & np.isfinite(np.reshape(F_B, (NUM_LEGS, 3))).all(axis=1)
    return tuple(int(i) for i in np.flatnonzero(~ok))


class _Memory:
    """The EFSM's abstract state: the recorder, the outbox (an immutable tuple) and the number
    of ticks with non-finite feedback. Never changed once made (an update stores a new one,
    with its own copy of the recorder), so Drake's copies of the state, two per update, can
    share it: copying the recorder there cost ~15 us a tick. Its recorder is mutable: whoever
    changes it works on a copy (``recorder.__deepcopy__(None)``), as the update does."""
    __slots__ = ("recorder", "outbox", "nonfinite")

    def __init__(self, recorder, outbox=(), nonfinite=0):
        for name, value in zip(self.__slots__, (recorder, outbox, nonfinite)):
            object.__setattr__(self, name, value)

    def __setattr__(self, name, value):
        raise AttributeError("the EFSM's memory is shared by Drake's state copies: store a new one")

    def __deepcopy__(self, memo):
        return self


class EndEffectorStateMachine(LeafSystem):
    """The EFSM as a system (periodic unrestricted update at ``rate_hz``).

    Inputs ``contact`` (6), ``F_B`` (18), ``p_MF`` (18); outputs ``phase`` (6, Phase values as
    floats; discrete state) and ``footfall_sequences`` (outbox: tuple of the most recent
    FootfallSequence messages, ids increasing)."""

    def __init__(self, config: EfsmConfig = EfsmConfig(), tripods=TRIPODS):
        super().__init__()
        if config.initial_phase not in Phase.__members__:
            raise ValueError(f"EfsmConfig.initial_phase '{config.initial_phase}' is not one of "
                             f"{', '.join(Phase.__members__)}")
        self.config = config
        self._opposite = opposite_legs(tripods)
        self._contact = self.DeclareVectorInputPort("contact", NUM_LEGS)
        self._F_B = self.DeclareVectorInputPort("F_B", 3 * NUM_LEGS)
        self._p_MF = self.DeclareVectorInputPort("p_MF", 3 * NUM_LEGS)
        self._phase = self.DeclareDiscreteState(np.full(NUM_LEGS, float(Phase[config.initial_phase])))
        self._memory = self.DeclareAbstractState(
            AbstractValue.Make(_Memory(FootfallRecorder(config.max_samples))))
        self.DeclarePeriodicUnrestrictedUpdateEvent(1.0 / config.rate_hz, 0.0, self._update)
        self.DeclareStateOutputPort("phase", self._phase)
        self.DeclareAbstractOutputPort("footfall_sequences", lambda: AbstractValue.Make(()),
                                       self.CalcFootfallSequences,
                                       prerequisites_of_calc={self.abstract_state_ticket(self._memory)})

    def _update(self, context, state):
        memory = context.get_abstract_state(self._memory).get_value()
        recorder = memory.recorder.__deepcopy__(None)
        p_MF, F_B = self._p_MF.Eval(context), self._F_B.Eval(context)
        bad = nonfinite_legs(p_MF, F_B)
        phase, finished = efsm_tick(
            context.get_discrete_state(self._phase).value(), recorder, context.get_time(),
            self._contact.Eval(context), p_MF, F_B, self._opposite, bad)
        outbox = push_outbox(memory.outbox, finished, self.config.outbox_length) if finished else memory.outbox
        nonfinite = memory.nonfinite + bool(bad)
        state.get_mutable_discrete_state(self._phase).SetFromVector(phase.astype(float))
        state.get_mutable_abstract_state(self._memory).set_value(_Memory(recorder, outbox, nonfinite))

    def nonfinite_ticks(self, context) -> int:
        """Ticks so far whose foot positions or forces held a NaN or an infinity."""
        return int(context.get_abstract_state(self._memory).get_value().nonfinite)

    def CalcFootfallSequences(self, context, output):
        output.set_value(context.get_abstract_state(self._memory).get_value().outbox)
