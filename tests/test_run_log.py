"""Run logs: exact round trip, truncated last line, and what RunLogger samples in a diagram."""

import dataclasses
import json

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantValueSource

from tercap_drake.hardware_interface.run_log import (FIELDS, RunLogger, RunLogWriter, X_MB_to_list,
                                        read_run_log)
from tercap_drake.robot import daisy

N = daisy.NUM_JOINTS
DT = 1.0 / 250.0


def bits(a):
    return np.ascontiguousarray(np.asarray(a, np.float64)).view(np.uint64)


def random_sample(rng):
    return [rng.normal(size=N) * 10.0 ** rng.integers(-300, 300, N), rng.normal(size=N),
            rng.normal(size=N), rng.normal(size=4)]


def test_samples_and_events_read_back_exactly(tmp_path):
    rng = np.random.default_rng(0)
    path = tmp_path / "run.jsonl"
    samples = [random_sample(rng) for _ in range(20)]
    samples[3][0][:4] = [np.nan, np.inf, -0.0, 0.1 + 0.2]
    X = RigidTransform(RollPitchYaw(0.1, -0.2, 0.3), [0.1, 2.0 / 3.0, 1e-17])
    with RunLogWriter(path, source="sim", rate_hz=250.0, scenario="majority_mattress",
                      config={"rate_hz": 250.0, "names": daisy.joint_names()}) as w:
        for k, s in enumerate(samples):
            w.write_sample(k * DT, *s, X_MB=X if k % 2 else None)
        w.write_event(0.5, "fault", {"kind": "stale_feedback", "x": np.float64(1 / 3)})
    log = read_run_log(path, allow_nonfinite=True)  # the format keeps NaN; replay refuses it by default
    assert len(log) == 20 and not log.truncated
    assert np.array_equal(bits(log.t), bits([k * DT for k in range(20)]))
    for i, name in enumerate(FIELDS):
        assert np.array_equal(bits(getattr(log, name)), bits([s[i] for s in samples]))
    np.testing.assert_array_equal(log.X_MB[1], X.GetAsMatrix4())
    assert np.all(np.isnan(log.X_MB[0]))
    RigidTransform(log.X_MB[1])  # the reader's matrices make RigidTransforms
    assert log.events == [{"type": "event", "t": 0.5, "kind": "fault",
                           "data": {"kind": "stale_feedback", "x": 1 / 3}}]
    h = log.header
    assert h["source"] == "sim" and h["scenario"] == "majority_mattress" and h["rate_hz"] == 250.0
    assert h["joint_names"] == daisy.joint_names() and h["fields"]["q"] == 18
    assert h["config"]["names"] == daisy.joint_names()


@settings(max_examples=30, deadline=None)
@given(st.lists(st.floats(allow_nan=False, width=64), min_size=N, max_size=N))
def test_any_float64_survives(tmp_path_factory, q):
    path = tmp_path_factory.mktemp("h") / "run.jsonl"
    with RunLogWriter(path, source="hardware", rate_hz=250.0) as w:
        w.write_sample(0.1, q, np.zeros(N), np.zeros(N), [1.0, 0, 0, 0])
    assert np.array_equal(bits(read_run_log(path, allow_nonfinite=True).q[0]), bits(q))


def test_truncated_last_line_is_dropped_and_flagged(tmp_path):
    path = tmp_path / "run.jsonl"
    rng = np.random.default_rng(1)
    with RunLogWriter(path, source="hardware", rate_hz=250.0) as w:
        for k in range(5):
            w.write_sample(k * DT, *random_sample(rng))
    data = path.read_bytes()
    path.write_bytes(data[:-40])  # a crash in the middle of the last record
    log = read_run_log(path)
    assert len(log) == 4 and log.truncated
    path.write_bytes(data[:-1])  # complete record, only the newline lost
    assert len(read_run_log(path)) == 5
    lines = data.decode().split("\n")
    lines[2] = lines[2][:30]
    path.write_text("\n".join(lines))
    with pytest.raises(ValueError, match=":3: not a JSON line"):
        read_run_log(path)  # damage anywhere else is an error, not silently skipped
    path.write_text("")
    with pytest.raises(ValueError, match="no header"):
        read_run_log(path)


def test_writer_checks_sizes(tmp_path):
    with RunLogWriter(tmp_path / "r.jsonl", source="sim", rate_hz=250.0) as w:
        with pytest.raises(ValueError, match="q: expected 18"):
            w.write_sample(0.0, np.zeros(3), np.zeros(N), np.zeros(N), np.zeros(4))
    with pytest.raises(ValueError, match="source"):
        RunLogWriter(tmp_path / "r2.jsonl", source="real", rate_hz=250.0)


class Robotish(LeafSystem):
    """Outputs q, v, tau, body_orientation as discrete state, new random values every tick."""

    def __init__(self, seed=0):
        super().__init__()
        self._rng = np.random.default_rng(seed)
        for name, size in FIELDS.items():
            self.DeclareStateOutputPort(name, self.DeclareDiscreteState(size))
        self.DeclarePeriodicDiscreteUpdateEvent(DT, 0.0, self._update)

    def _update(self, context, xd):
        for i, size in enumerate(FIELDS.values()):
            xd.get_mutable_vector(i).SetFromVector(self._rng.normal(size=size))


class Efsmish(LeafSystem):
    """Records q as an unrestricted update at the robot's rate sees it (like the EFSM)."""

    def __init__(self):
        super().__init__()
        self.seen = []
        self._q = self.DeclareVectorInputPort("q", N)
        self.DeclareAbstractState(AbstractValue.Make(0))
        self.DeclarePeriodicUnrestrictedUpdateEvent(DT, 0.0, self._update)

    def _update(self, context, state):
        self.seen.append((context.get_time(), self._q.Eval(context).copy()))


@dataclasses.dataclass(frozen=True)
class Msg:
    id: int
    K: float


def test_logger_records_what_the_update_events_see(tmp_path):
    b = DiagramBuilder()
    robot = b.AddSystem(Robotish())
    efsm = b.AddSystem(Efsmish())
    writer = RunLogWriter(tmp_path / "run.jsonl", source="sim", rate_hz=250.0)
    logger = b.AddSystem(RunLogger(writer, 250.0, event_ports=("foothold_measurements",)))
    for name in FIELDS:
        b.Connect(robot.GetOutputPort(name), logger.GetInputPort(name))
    b.Connect(robot.GetOutputPort("q"), efsm.GetInputPort("q"))
    X = RigidTransform([1.0, 2.0, 0.3])
    b.Connect(b.AddSystem(ConstantValueSource(AbstractValue.Make(X))).get_output_port(),
              logger.GetInputPort("X_MB"))
    outbox = (Msg(1, 1e5), Msg(2, 2.5e5))
    b.Connect(b.AddSystem(ConstantValueSource(AbstractValue.Make(outbox))).get_output_port(),
              logger.GetInputPort("foothold_measurements"))
    sim = Simulator(b.Build())
    sim.AdvanceTo(40 * DT)
    writer.close()
    log = read_run_log(tmp_path / "run.jsonl")
    assert len(log) == len(efsm.seen) + 1  # the logger also records the final time
    for k, (t, q) in enumerate(efsm.seen):
        assert log.t[k] == t and np.array_equal(bits(log.q[k]), bits(q))
    np.testing.assert_array_equal(log.X_MB[-1], X.GetAsMatrix4())
    assert [e["data"] for e in log.events] == [{"id": 1, "K": 1e5}, {"id": 2, "K": 2.5e5}]
    assert json.loads((tmp_path / "run.jsonl").read_text().split("\n")[1])["X_MB"] == \
        X_MB_to_list(X)
