"""Planner LeafSystems: CMA-ES informative planner, lawnmower and waypoints behind one set of ports.

Stage: planning (thesis 7.3; the cores are in ``tercap_drake.planning.planner``). One system,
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
``end_tolerance`` of it (the gait controller raises done only for final paths). When the core
stops, the system emits a final one-node path at the robot's pose (the robot stands).

Hand-over. A replan (~0.5-1 s wall of CMA-ES) never runs inside the update unless asked to: the
request goes to the core's :class:`planner_worker.Replanner` (``worker``: inline, thread or
process) and the gait keeps following the current path (standing at its end if it runs out)
until the new path is handed over:

* ``clock="sim"`` (simulation, deterministic): at the first update ``latency_s`` of simulated
  time after the request, waiting for the worker if it is not done. ``latency_s: 0`` plans and
  hands over in the same update: the behaviour of a planner inside the loop, bit for bit.
* ``clock="wall"`` (the robot): at the first update after the worker is done; never waits.

State and context. The core is mutable (progress along P_g, the replan counter) and is not
copied with the context: the abstract state is a small frozen record whose core holder returns
itself from ``__deepcopy__``; the core is made, per context, at the first update (a fresh
context starts a fresh planner; contexts cloned after that share it: one simulation per
context).
"""

import dataclasses
import math
import time

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, LeafSystem

from tercap_drake.config import MAX_RATE_HZ, field
from tercap_drake.locomotion.gait import GaitConfig, planar_pose
from tercap_drake.mapping.gp_map import GpMapConfig
from tercap_drake.messages import Message, Path, Shared, StiffnessMap
from tercap_drake.planning.planner import PLANNERS, PlannerConfig
from tercap_drake.planning.planner_worker import CoreSpec, Replanner


@dataclasses.dataclass
class PlannerSystemConfig:
    """Planner stage: which planner, its settings, and the system's timing."""
    # cmaes (the thesis' planner, eq. 12: the main job's) | cmaes_value_weighted (alias adaptive)
    # | greedy | random | lawnmower | waypoints. cmaes since issue 20: on unseen arenas the
    # value-weighted objective spent the budget around the (visible) planks.
    kind: str = "cmaes"
    planner: PlannerConfig = dataclasses.field(default_factory=PlannerConfig)
    rate_hz: float = field(10.0, rule="positive", max=MAX_RATE_HZ)          # update rate (distance bookkeeping, consumption check)
    end_tolerance: float = field(0.25, rule="positive")    # [m] last node this close: plan the next path (> one step)
    travel_deadband: float = field(0.02, rule="non-negative")  # [m] smallest move added to the distance walked
    waypoints: list[list[float]] = dataclasses.field(default_factory=list)  # [x, y, yaw] in M
    # Hand-over of a replan (module docstring): simulated seconds from the request to the new
    # path (0: plan inside the update, as a planner in the loop would), and where it runs.
    latency_s: float = field(1.0, rule="non-negative")
    worker: str = "process"
    # The distance budget when planner.distance_budget is 0 (the default): this fraction of the
    # length of the arena's full predetermined lawnmower (coverage_spacing lanes), so an arena of
    # any size is covered about as well (27.5 m on the 4.6 m built-in arenas). docs/unseen-terrain.md.
    budget_fraction: float = field(0.9, rule="non-negative", max=100.0)


class _CoreHolder(Shared):
    """The planner core of one simulation and its pending request; every copy Drake makes is
    this same object."""

    def __init__(self, replanner: Replanner):
        self.replanner, self.last_path = replanner, None
        self.pending = None        # (due time, future) of the request in flight
        self.replan_s: list[float] = []   # wall seconds each replan took in its worker
        self.wait_s: list[float] = []     # wall seconds the simulation waited at each hand-over

    @property
    def core(self):
        return self.replanner.core


@dataclasses.dataclass(frozen=True)
class _PlannerMemory(Message):
    path: Path
    walked: float = 0.0
    anchor: tuple | None = None
    finished: bool = False
    holder: _CoreHolder | None = None


class PlannerSystem(LeafSystem):
    """Any planner core behind the planner ports (module docstring)."""

    def __init__(self, core_spec: CoreSpec, config: PlannerSystemConfig | None = None,
                 prior_map: StiffnessMap | None = None, clock: str = "sim", replanner: Replanner | None = None):
        super().__init__()
        self.config = cfg = config or PlannerSystemConfig()
        # A replanner started before the diagram was built (its worker process imports while
        # the run is set up): the first context's planner, then each context makes its own.
        if replanner is not None and (replanner.spec != core_spec or replanner.worker != cfg.worker):
            raise ValueError("PlannerSystem: the replanner given is not for this planner (spec or worker differs)")
        self._first_replanner = replanner
        if clock not in ("sim", "wall"):
            raise ValueError(f"clock must be sim or wall, got {clock!r}")
        self._spec, self.clock = core_spec, clock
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
        """The planner core of this context (None before the first update, or in a worker process)."""
        h = context.get_abstract_state(self._mem).get_value().holder
        return h.core if h is not None else None

    def replan_times(self, context) -> list[float]:
        """Wall seconds each replan so far took in its worker."""
        h = context.get_abstract_state(self._mem).get_value().holder
        return list(h.replan_s) if h is not None else []

    def _take_replanner(self) -> Replanner:
        r, self._first_replanner = self._first_replanner, None
        return r if r is not None else Replanner(self._spec, self.config.worker)

    def wait_times(self, context) -> list[float]:
        """Wall seconds the loop waited for the worker at each hand-over (``clock="sim"``: the
        replan took longer than ``latency_s`` of simulated time did; 0 when it was ready)."""
        h = context.get_abstract_state(self._mem).get_value().holder
        return list(h.wait_s) if h is not None else []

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
        if not finished:
            holder = holder or _CoreHolder(self._take_replanner())
            if holder.last_path is not None and holder.last_path.id > path.id:
                path = holder.last_path  # this tick was already handed over (a repeated evaluation)
                finished = path.final
            elif holder.pending is None and self._consumed(context, mem, (x, y)):
                smap = self._map.Eval(context) if self._map.HasValue(context) else self._prior
                # Consumed early (the robot is heading for the last node, within end_tolerance):
                # plan on from that node, so the gait gets the next path before it stops and
                # walks on without a halt (a halt costs two settling half cycles per replan).
                start = (x, y, yaw)
                if path.nodes and not path.final:
                    last = path.nodes[-1]
                    start = (last.x, last.y, last.yaw)
                future = holder.replanner.submit(smap, start, walked)
                holder.pending = (context.get_time() + cfg.latency_s, future)
            if holder.pending is not None:
                due, future = holder.pending
                ready = context.get_time() >= due - 1e-9 if self.clock == "sim" else future.done()
                if ready:
                    t0 = time.perf_counter()
                    out, seconds = future.result()  # (the simulation waits here for a slow worker)
                    holder.wait_s.append(time.perf_counter() - t0)
                    holder.replan_s.append(seconds)
                    nodes, final = out if out is not None else (np.array([[x, y, yaw]]), True)
                    path = Path.from_array(nodes, id=path.id + 1, final=bool(final))
                    holder.last_path, holder.pending = path, None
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
                        gait: GaitConfig | None = None, gp: GpMapConfig | None = None,
                        clock: str = "sim", replanner: Replanner | None = None) -> PlannerSystem:
    """A :class:`PlannerSystem` for a scenario: the core starts at the scenario's start pose on
    its arena; the ``stiffness_map`` input defaults to the prior map on the scenario's grid.
    ``clock``: ``sim`` (hand over after ``latency_s``) or ``wall`` (when ready; the robot).
    ``replanner``: one from :func:`start_replanner` with the same arguments, already running."""
    from tercap_drake.mapping.mapper import prior_map
    from tercap_drake.robot.scenario import map_grid
    cfg = config or PlannerSystemConfig()
    gp = gp or GpMapConfig()
    return PlannerSystem(core_spec(scenario, cfg, gait, gp), cfg, prior_map(gp, map_grid(scenario)), clock=clock,
                         replanner=replanner)


def core_spec(scenario, config: PlannerSystemConfig, gait: GaitConfig | None, gp: GpMapConfig) -> CoreSpec:
    """What builds the planner core of ``make_planner_system`` (also for a replanner started
    ahead of it: :func:`start_replanner`)."""
    if config.kind not in PLANNERS:
        raise ValueError(f"planner kind must be one of {PLANNERS}, got {config.kind!r}")
    start = (float(scenario.start.xy[0]), float(scenario.start.xy[1]), float(scenario.start.yaw))
    return CoreSpec(config.kind, config.planner, tuple(scenario.arena.size), start, gait, gp, config.waypoints or None)


def start_replanner(scenario, config: PlannerSystemConfig, gait: GaitConfig | None = None,
                    gp: GpMapConfig | None = None) -> Replanner | None:
    """With a ``process`` worker: the replanner of ``make_planner_system``, started now, so its
    process imports and builds its core (about 2 s) while the caller builds the diagram, not
    while the first path is due. None for the other workers (nothing to start)."""
    if config.worker != "process":
        return None
    return Replanner(core_spec(scenario, config, gait, gp or GpMapConfig()), "process")
