"""Run-log playback: a recorded robot block as a source system (offline replay).

Stage: robot block (recorded). ``LogPlayback`` outputs what a run log recorded (q, v, tau,
body_orientation and X_MB) as functions of time: sample k for t_k <= t < t_{k+1}. Sample k holds
the values the live update events at t_k saw (hardware_interface.run_log), so the perception and
mapping stages, run at the same rates, see exactly the inputs they saw live.

A gap in the log (samples left out by ``tercap replay --repair``: more than 1.5 recording
periods between two samples) is missing feedback: q, v, tau and body_orientation read NaN
from one period after the last sample before it until the next one, as a robot whose feedback
stopped, so perception accepts no footfall across it (the EFSM spoils the open sequences).
"""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import LeafSystem

from tercap_drake.hardware_interface.run_log import FIELDS, RunLog


class LogPlayback(LeafSystem):
    def __init__(self, log: RunLog):
        super().__init__()
        if len(log) == 0:
            raise ValueError("the run log holds no samples")
        self.log = log
        self._t = np.asarray(log.t, float)
        rate = log.header.get("rate_hz")
        period = (1.0 / rate if isinstance(rate, (int, float)) and np.isfinite(rate) and rate > 0
                  else float(np.median(np.diff(self._t))) if len(self._t) > 1 else np.inf)
        self._period = period
        for name, size in FIELDS.items():
            data = np.asarray(getattr(log, name), float)
            self.DeclareVectorOutputPort(name, size, lambda c, o, data=data, size=size: o.SetFromVector(
                                             data[self._k(c)] if not self._in_gap(c) else np.full(size, np.nan)),
                                         prerequisites_of_calc={self.time_ticket()})
        self._X = None
        if log.X_MB is not None:
            self._X = [RigidTransform(RotationMatrix(H[:3, :3]), H[:3, 3]) if np.all(np.isfinite(H)) else None
                       for H in log.X_MB]
        self.DeclareAbstractOutputPort("X_MB", lambda: AbstractValue.Make(RigidTransform()), self.CalcX_MB,
                                       prerequisites_of_calc={self.time_ticket()})

    def _k(self, context) -> int:
        # 1e-9 s absorbs rounding between the live and the replayed event times.
        k = int(np.searchsorted(self._t, context.get_time() + 1e-9, side="right")) - 1
        return min(max(k, 0), len(self._t) - 1)

    def _in_gap(self, context) -> bool:
        """True between samples more than 1.5 periods apart, from one period after the first."""
        k = self._k(context)
        if k + 1 >= len(self._t) or self._t[k + 1] - self._t[k] <= 1.5 * self._period:
            return False
        return context.get_time() + 1e-9 >= self._t[k] + self._period

    def CalcX_MB(self, context, output):
        if self._X is None:
            raise RuntimeError("the run log has no X_MB: it cannot be replayed through the observer")
        X = self._X[self._k(context)]
        output.set_value(X if X is not None else RigidTransform())

    @property
    def end_time(self) -> float:
        return float(self._t[-1])
