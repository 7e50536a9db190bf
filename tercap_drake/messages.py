"""Messages carried on the abstract ports of the pipeline diagram.

Stage: shared vocabulary (no Drake context, no I/O). Every message is a frozen dataclass whose
arrays are read-only, so it is immutable: Drake clones abstract values with ``copy.deepcopy``
on every state update, and an immutable message can return itself instead of being copied
(see :class:`Message`). That keeps 250 Hz Python systems cheap.

Events travel in *outboxes*: a producer's output port carries a tuple of its most recent
messages (bounded length), each with a strictly increasing ``id``; a consumer remembers the
largest ``id`` it has handled and processes only newer ones. Rates of producer and consumer
need not match and nothing is lost as long as the outbox is longer than the messages produced
between two consumer ticks.
"""

from __future__ import annotations

import dataclasses
import math
import enum
from typing import Iterable, Sequence

import numpy as np

OUTBOX_LENGTH = 64


def frozen_array(x, dtype=float) -> np.ndarray:
    a = np.array(x, dtype=dtype)
    a.setflags(write=False)
    return a


class Shared:
    """Mixin: copy and deepcopy return the object itself. For a mutable holder that one
    simulation owns (a GP map, a planner core): the copies Drake makes of abstract state share it."""

    def __deepcopy__(self, memo):
        return self

    def __copy__(self):
        return self


class Message(Shared):
    """Mixin: immutable, so Drake's deepcopy-on-clone returns the same object."""


def newer_than(outbox: Sequence, last_id: int) -> list:
    """Messages of ``outbox`` with ``id > last_id``, oldest first."""
    return [m for m in outbox if m.id > last_id]


def push_outbox(outbox: tuple, items: Iterable, length: int = OUTBOX_LENGTH) -> tuple:
    out = tuple(outbox) + tuple(items)
    return out[-length:]


class Phase(enum.IntEnum):
    """End-effector state of the EFSM (thesis 5.3.5, 5.3.7)."""
    LND = 0  # landed, weight shared with the other tripod
    WAS = 1  # weight acceptance: this tripod carries the robot
    TKO = 2  # about to take off, all six feet down
    SWG = 3  # swing


@dataclasses.dataclass(frozen=True)
class PathNode(Message):
    """A base pose target in the map frame M: position [m] and heading [rad]."""
    x: float
    y: float
    yaw: float


@dataclasses.dataclass(frozen=True)
class Path(Message):
    """A path for the gait controller. ``id`` changes whenever the planner issues a new path;
    ``final`` says that no further path will follow (the controller then stops at the end)."""
    nodes: tuple[PathNode, ...]
    id: int = 0
    final: bool = True

    @staticmethod
    def from_array(xy_yaw, id: int = 0, final: bool = True) -> "Path":
        a = np.asarray(xy_yaw, float).reshape(-1, 3)
        return Path(tuple(PathNode(float(x), float(y), float(t)) for x, y, t in a), id, final)

    def as_array(self) -> np.ndarray:
        return np.array([[n.x, n.y, n.yaw] for n in self.nodes], float).reshape(-1, 3)

    def length(self) -> float:
        a = self.as_array()
        return float(np.sum(np.linalg.norm(np.diff(a[:, :2], axis=0), axis=1))) if len(a) > 1 else 0.0


@dataclasses.dataclass(frozen=True)
class FootfallSequence(Message):
    """What the EFSM recorded for one leg from touch-down (LND) to the end of WAS.

    Samples (equal length): time ``t`` [s], map-frame foot height ``z`` [m] (sphere centre),
    normal GRF ``fz`` [N] in B, and the leg's ``phase`` (LND or WAS) at each sample.
    ``R`` is the footfall location in M (x, y, z) latched at landing (thesis Table 4).
    ``ended_by`` is "TKO" for the regular WAS -> TKO end and "lift_off" when the foot left the
    ground early (a recovery edge); ``touchdown_observed`` is False when the EFSM never saw the
    foot in the air before this stance (then no LND samples were recorded).
    """
    id: int
    leg: int
    sequence: int
    R: tuple[float, float, float]
    t: np.ndarray
    z: np.ndarray
    fz: np.ndarray
    phase: np.ndarray
    ended_by: str = "TKO"
    touchdown_observed: bool = True


@dataclasses.dataclass(frozen=True)
class FootholdMeasurement(Message):
    """One footfall's stiffness result (thesis 5.4): the stiffness extractor's output.

    ``K`` is the regressed stiffness [N/m] (nan when not fitted), ``rho`` the score in [0, 1]
    (0 rigid, 1 as soft as the reference mattress; nan when rejected). ``reject_reason`` is ""
    for accepted footfalls, otherwise the name of the failed check.
    """
    id: int
    time: float
    leg: int
    sequence: int
    x: float
    y: float
    K: float
    rse: float
    mse: float
    rho: float
    rigid: bool
    accepted: bool
    reject_reason: str = ""
    fit: str = ""   # "linear" (5.4.3), "stiff" (poor fit, K >= 2 t_k), "kinked" (a Check 4 jump, K >= 2 t_k), "rigid" (Check 3), "buried_rigid"; "" if rejected
    # What the checks read (nan when not reached): the ramp's sinkage max(dz) - min(dz) [m], its
    # loaded part's (loaded_extension) [m], the peak GRF [N] and the leg's scale t_k used [N/m].
    extension: float = math.nan
    loaded_extension: float = math.nan
    peak_force: float = math.nan
    t_k: float = math.nan


@dataclasses.dataclass(frozen=True)
class StiffnessMap(Message):
    """A snapshot of the GP stiffness map on the grid (row-major, ``shape = (ny, nx)``).

    ``mean``/``std`` are the combined map in score units (rho: 0 rigid, 1 reference mattress);
    ``leg_mean``/``leg_std`` are the per-leg layers (6, ny, nx). ``x``/``y`` are the cell-centre
    coordinates in M. ``version`` increases on each update.
    """
    x: np.ndarray
    y: np.ndarray
    mean: np.ndarray
    std: np.ndarray
    leg_mean: np.ndarray
    leg_std: np.ndarray
    n_obs: int
    version: int = 0
    time: float = 0.0
    # Read-only handle on the live GP model (tercap_drake.mapping.gp_map.StiffnessGpMap) for planners
    # that need posterior covariances, not just the grids. The GP is append-only, so the
    # snapshot is reproduced exactly by the model's first ``leg_n_obs[i]`` observations per leg.
    model: object = None
    leg_n_obs: tuple = ()
