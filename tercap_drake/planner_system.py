"""Planner LeafSystems: CMA-ES informative planner, lawnmower and waypoints behind one set of ports.

Stage: planning (thesis 7.3; the cores are in ``tercap_drake.planner``). One system,
:class:`PlannerSystem`, wraps any planner core (``next_path(map, pose, walked)``):

* inputs ``stiffness_map`` (abstract StiffnessMap), ``X_MB`` (abstract RigidTransform),
  ``path_progress`` (3-vector from the gait controller: path id, target node index, done);
* output ``path`` (abstract Path; every new path has a new id, ``final`` on the last one) and
  ``planner_status`` (3-vector: distance walked [m], current path id, finished 0/1).

A periodic unrestricted update (``rate_hz``; also a forced one, for ``ExecuteForcedEvents``)
measures the distance walked from ``X_MB`` (planar, counted in moves of at least
``travel_deadband`` so localisation jitter does not add up) and plans: the first path at once,
then a new one each time the current one is consumed, until the core has nothing left. The
current path counts as consumed when the controller reports it done (``path_progress`` id is
the current id and done == 1) or when it targets the last node and ``X_MB`` is within
``end_tolerance`` of it (the gait controller raises done only for final paths). The planning
runs inside the update (~0.5-1 s wall per CMA-ES replan). When the core stops, the system
emits a final one-node path at the robot's pose (the robot stands).

State and context. The core is mutable (progress along P_g, the replan counter) and is not
copied with the context: the abstract state is a small frozen record whose core holder returns
itself from ``__deepcopy__``; the core is made, per context, at the first update (a fresh
context starts a fresh planner; contexts cloned after that share it: one simulation per
context).
"""

import dataclasses
import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, LeafSystem

from tercap_drake.gait import GaitConfig, planar_pose
from tercap_drake.gp_map import GpMapConfig
from tercap_drake.messages import Message, Path, StiffnessMap
from tercap_drake.planner import PLANNERS, PlannerConfig, make_planner


@dataclasses.dataclass
class PlannerSystemConfig:
    """Planner stage: which planner, its settings, and the system's timing."""
    kind: str = "cmaes"            # cmaes | adaptive | lawnmower | waypoints
    planner: PlannerConfig = dataclasses.field(default_factory=PlannerConfig)
    rate_hz: float = 10.0          # update rate (distance bookkeeping, consumption check)
    end_tolerance: float = 0.25    # [m] last node this close: plan the next path (> one step)
    travel_deadband: float = 0.02  # [m] smallest move added to the distance walked
    waypoints: list[list[float]] = dataclasses.field(default_factory=list)  # [x, y, yaw] in M


class _CoreHolder:
    """The planner core of one simulation; every copy Drake makes is this same object."""

    def __init__(self, core):
        self.core, self.last_path = core, None

    def __deepcopy__(self, memo):
        return self

    def __copy__(self):
        return self


@dataclasses.dataclass(frozen=True)
class _PlannerMemory(Message):
    path: Path
    walked: float = 0.0
    anchor: tuple | None = None
    finished: bool = False
    holder: _CoreHolder | None = None


class PlannerSystem(LeafSystem):
    """Any planner core behind the planner ports (module docstring)."""

    def __init__(self, core_factory, config: PlannerSystemConfig | None = None,
                 prior_map: StiffnessMap | None = None):
        super().__init__()
        self.config = cfg = config or PlannerSystemConfig()
        self._factory = core_factory
        default_map = prior_map if prior_map is not None else StiffnessMap(
            np.zeros(0), np.zeros(0), np.zeros((0, 0)), np.zeros((0, 0)), np.zeros((0, 0, 0)),
            np.zeros((0, 0, 0)), 0)
        self._prior = default_map  # used while ``stiffness_map`` is not connected
        self._map = self.DeclareAbstractInputPort("stiffness_map", AbstractValue.Make(default_map))
        self._X = self.DeclareAbstractInputPort("X_MB", AbstractValue.Make(RigidTransform()))
        self._progress = self.DeclareVectorInputPort("path_progress", 3)
        self._mem = self.DeclareAbstractState(AbstractValue.Make(_PlannerMemory(Path(()))))
        self.DeclarePeriodicUnrestrictedUpdateEvent(1.0 / cfg.rate_hz, 0.0, self._update)
        self.DeclareForcedUnrestrictedUpdateEvent(self._update)
        ticket = {self.abstract_state_ticket(self._mem)}
        self.DeclareAbstractOutputPort("path", lambda: AbstractValue.Make(Path(())), self._calc_path,
                                       prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("planner_status", 3, self._calc_status, prerequisites_of_calc=ticket)

    def core(self, context):
        """The planner core of this context (None before the first update)."""
        h = context.get_abstract_state(self._mem).get_value().holder
        return h.core if h is not None else None

    def _consumed(self, context, mem: _PlannerMemory, xy) -> bool:
        if not mem.path.nodes:
            return True
        pid, index, done = self._progress.Eval(context) if self._progress.HasValue(context) else (-1, 0, 0)
        if int(round(pid)) != mem.path.id:
            return False
        last = mem.path.nodes[-1]
        near = math.hypot(last.x - xy[0], last.y - xy[1]) < self.config.end_tolerance
        return done >= 0.5 or (index >= len(mem.path.nodes) - 1 and near)

    def _update(self, context, state):
        cfg = self.config
        mem = context.get_abstract_state(self._mem).get_value()
        x, y, yaw = planar_pose(self._X.Eval(context))
        walked, anchor = mem.walked, mem.anchor
        if anchor is None:
            anchor = (x, y)
        elif math.hypot(x - anchor[0], y - anchor[1]) >= cfg.travel_deadband:
            walked, anchor = walked + math.hypot(x - anchor[0], y - anchor[1]), (x, y)
        holder, path, finished = mem.holder, mem.path, mem.finished
        if not finished and self._consumed(context, mem, (x, y)):
            holder = holder or _CoreHolder(self._factory())
            if holder.last_path is not None and holder.last_path.id > path.id:
                path = holder.last_path  # this tick was already planned (a repeated evaluation)
            else:
                smap = self._map.Eval(context) if self._map.HasValue(context) else self._prior
                # Consumed early (the robot is heading for the last node, within end_tolerance):
                # plan on from that node, so the gait gets the next path before it stops and
                # walks on without a halt (a halt costs two settling half cycles per replan).
                start = (x, y, yaw)
                if path.nodes and not path.final:
                    last = path.nodes[-1]
                    start = (last.x, last.y, last.yaw)
                out = holder.core.next_path(smap, start, walked)
                nodes, final = out if out is not None else (np.array([[x, y, yaw]]), True)
                path = Path.from_array(nodes, id=path.id + 1, final=bool(final))
                holder.last_path = path
            finished = path.final
        if (walked, anchor, holder, path, finished) != (mem.walked, mem.anchor, mem.holder, mem.path, mem.finished):
            state.get_mutable_abstract_state(self._mem).set_value(
                _PlannerMemory(path, walked, anchor, finished, holder))

    def _calc_path(self, context, output):
        output.set_value(context.get_abstract_state(self._mem).get_value().path)

    def _calc_status(self, context, output: BasicVector):
        mem = context.get_abstract_state(self._mem).get_value()
        output.SetFromVector([mem.walked, mem.path.id, 1.0 if mem.finished else 0.0])


def make_planner_system(scenario, config: PlannerSystemConfig | None = None,
                        gait: GaitConfig | None = None, gp: GpMapConfig | None = None) -> PlannerSystem:
    """A :class:`PlannerSystem` for a scenario: the core starts at the scenario's start pose on
    its arena; the ``stiffness_map`` input defaults to the prior map on the scenario's grid."""
    from tercap_drake.mapper import prior_map
    from tercap_drake.scenario import map_grid
    cfg = config or PlannerSystemConfig()
    if cfg.kind not in PLANNERS:
        raise ValueError(f"planner kind must be one of {PLANNERS}, got {cfg.kind!r}")
    gp = gp or GpMapConfig()
    start = (float(scenario.start.xy[0]), float(scenario.start.xy[1]), float(scenario.start.yaw))
    wps = cfg.waypoints or None

    def factory():
        return make_planner(cfg.kind, cfg.planner, scenario.arena.size, start, gait, gp, wps)

    return PlannerSystem(factory, cfg, prior_map(gp, map_grid(scenario)))
