"""Run-level footfall bookkeeping: footfalls.csv with ground truth, and judging the EFSM.

Stage: experiment support (reads the extractor's and the EFSM's outboxes between simulator
steps, and in simulation the plant's contact results as ground truth; writes files). Used by
``tercap walk``, ``tercap calibrate`` and ``tercap explore``.
"""

import dataclasses

import numpy as np

from tercap_drake.messages import FootholdMeasurement, Phase, newer_than
from tercap_drake.robot import daisy as d
from tercap_drake.robot import scenario as scn
from tercap_drake.robot import sim_robot
from tercap_drake.runs.records import FOOTFALL_COLUMNS, CsvRecorder

TRUE_CONTACT_N = 1.0  # a foot carrying more than this (Drake's contact force) is on the ground


def measurement_row(m: FootholdMeasurement, scenario, table) -> dict:
    material, rigid, border = "", "", ""
    if scenario is not None:
        material, rigid = scn.truth_at(scenario, m.x, m.y, table)
        if np.isfinite(m.x) and np.isfinite(m.y):
            border = scn.truth_on_border(scenario, m.x, m.y, d.FOOT_RADIUS, table)
    return {"time": m.time, "leg": m.leg, "sequence": m.sequence, "x": m.x, "y": m.y, "K": m.K,
            "rse": m.rse, "mse": m.mse, "rho": m.rho, "accepted": m.accepted,
            "reject_reason": m.reject_reason, "truth_material": material, "truth_rigid": rigid,
            "fit": m.fit, "truth_border": border, "extension": m.extension,
            "loaded_extension": m.loaded_extension, "peak_force": m.peak_force, "t_k": m.t_k}


def classification_accuracy(rows, interior: bool = False) -> float:
    """Rigid vs deformable over the accepted footfall rows, against the scenario's ground truth
    at the footfall (rigid: rho = 0 by Check 3, or a stiffness score below 0.5); nan with none.
    ``interior``: only footfalls whose foot disk lies on one kind of ground (``truth_border``
    not true)."""
    acc = [r for r in rows if r["accepted"] and not (interior and r["truth_border"] is True)]
    if not acc:
        return float("nan")
    right = sum((r["rho"] < 0.5) == bool(r["truth_rigid"]) for r in acc)
    return right / len(acc)


@dataclasses.dataclass
class StanceInterval:
    leg: int
    t0: float
    t1: float


class FootfallLog:
    """Collects foothold measurements (writing footfalls.csv as they come) and, in simulation,
    the true stance intervals of every foot, to score the EFSM and the classification."""

    def __init__(self, sim, csv_path=None, *, truth: bool = True, scenario=None):
        """``truth``: also track the plant's contacts (simulation only). ``scenario`` labels the
        rows with the ground-truth material (default: the simulation's; None: unlabelled)."""
        self.sim = sim
        self.scenario = scenario if scenario is not None else getattr(sim, "scenario", None)
        self.table = scn.resolve_materials(self.scenario) if self.scenario is not None else {}
        self.measurements: list[FootholdMeasurement] = []
        self.sequences = []
        self.rows: list[dict] = []
        self._last_measurement = 0
        self._last_sequence = 0
        self._csv = CsvRecorder(csv_path, FOOTFALL_COLUMNS) if csv_path else None
        self._truth = truth
        self._in_contact = np.zeros(d.NUM_LEGS, bool)
        self._since = np.zeros(d.NUM_LEGS)
        self.stances: list[StanceInterval] = []
        self.on_measurement = []   # callbacks(measurement)

    def poll(self) -> list[FootholdMeasurement]:
        sim = self.sim
        new = newer_than(sim.eval(sim.extractor, "foothold_measurements"), self._last_measurement)
        for m in new:
            self._last_measurement = m.id
            self.measurements.append(m)
            row = measurement_row(m, self.scenario, self.table)
            self.rows.append(row)
            if self._csv:
                self._csv.write(row)
            for cb in self.on_measurement:
                cb(m)
        for s in newer_than(sim.eval(sim.efsm, "footfall_sequences"), self._last_sequence):
            self._last_sequence = s.id
            self.sequences.append(s)
        if self._truth:
            t = sim.simulator.get_context().get_time()
            F = sim_robot.foot_contact_forces_W(sim.eval(sim.robot, "contact_results"), sim.handles)
            now = F[:, 2] > TRUE_CONTACT_N
            for leg in range(d.NUM_LEGS):
                if now[leg] and not self._in_contact[leg]:
                    self._since[leg] = t
                elif self._in_contact[leg] and not now[leg]:
                    self.stances.append(StanceInterval(leg, float(self._since[leg]), t))
            self._in_contact = now
        return new

    def close(self):
        if self._csv:
            self._csv.close()

    # ------------------------------------------------------------------ judgement
    def efsm_complete_fraction(self, after: float = 0.0, min_stance: float = 0.5) -> float:
        """Of the true footfalls that began after ``after`` and ended (from the plant's contact
        results), the fraction matched by a sequence that went LND -> WAS -> TKO (and then SWG:
        the stance ended) with an observed touch-down. A footfall is a contact lasting at least
        ``min_stance`` (a third of the gait's half cycle); shorter contacts are a swinging foot
        brushing the ground or a landing bounce, not footfalls."""
        stances = [s for s in self.stances if s.t0 > after and s.t1 - s.t0 >= min_stance]
        if not stances:
            return float("nan")
        complete = [s for s in self.sequences if s.ended_by == "TKO" and s.touchdown_observed
                    and np.any(s.phase == Phase.LND) and np.any(s.phase == Phase.WAS)]
        hit = 0
        for st in stances:
            if any(c.leg == st.leg and c.t[0] < st.t1 and c.t[-1] > st.t0 for c in complete):
                hit += 1
        return hit / len(stances)

    def classification_accuracy(self, interior: bool = False) -> float:
        """:func:`classification_accuracy` of this log's rows."""
        return classification_accuracy(self.rows, interior)

    def summary(self, after: float = 0.0) -> dict:
        acc = [r for r in self.rows if r["accepted"]]
        reasons = {}
        for r in self.rows:
            if not r["accepted"]:
                reasons[r["reject_reason"]] = reasons.get(r["reject_reason"], 0) + 1
        return {"footfalls": len(self.rows), "accepted": len(acc),
                "classification_accuracy": self.classification_accuracy(),
                "classification_accuracy_interior": self.classification_accuracy(interior=True),
                "border_footfalls": sum(r["truth_border"] is True for r in acc),
                "efsm_complete_fraction": self.efsm_complete_fraction(after),
                "rejected_by": reasons}
