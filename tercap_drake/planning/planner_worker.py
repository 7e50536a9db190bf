"""Where a planner core runs: in the caller, in a thread, or in a process of its own.

Stage: planning (no Drake). A replan takes 0.5-1 s of CMA-ES; run inside the control loop it
would stall the real Daisy's 250 Hz robot loop for that long. A :class:`Replanner` owns
one planner core (the core is stateful: progress along P_g, its replan counter, its random
stream) and runs its ``next_path`` calls one at a time, in order, so a core gives the same
paths wherever it runs:

* ``inline``: in the caller (the call returns when the path is ready);
* ``thread``: in one worker thread of this process (numpy releases the GIL only in parts of the
  objective, so the control loop's Python stages and the replan take turns);
* ``process``: in one worker process (spawned, so it shares nothing with the simulator; the map
  snapshot travels by pickle, its grids and the GP reduced to observations and factor: ~1 MB). The measured choice for a 2-core machine: the replan runs
  on the other core (benchmarks/walking.py).

``submit`` returns a :class:`concurrent.futures.Future` of ``(out, seconds)``: the core's answer
(``(nodes, final)``, or None when it has nothing left) and the wall seconds the replan itself took
(not counting a wait for the worker).
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import multiprocessing
import time
import weakref

from tercap_drake.messages import Shared

WORKERS = ("inline", "thread", "process")

_CORE = None  # the core of a worker process


@dataclasses.dataclass(frozen=True)
class CoreSpec:
    """Everything that makes a planner core (picklable, so a worker process can make its own)."""
    kind: str
    planner: object          # PlannerConfig
    arena_size: tuple
    start_pose: tuple
    gait: object = None      # GaitConfig
    gp: object = None        # GpMapConfig
    waypoints: object = None
    factory: object = None   # a callable making the core instead (inline and thread workers only)

    def make(self):
        if self.factory is not None:
            return self.factory()
        from tercap_drake.planning.planner import make_planner
        return make_planner(self.kind, self.planner, self.arena_size, self.start_pose, self.gait, self.gp,
                            self.waypoints)


#: The worker process's nice value: a replan yields the CPU to the control loop (and, in
#: software in the loop, to the plant's process) whenever they compete for a core. Measured with
#: ``tercap hardware --sil --path explore`` on 2 cores, where the replan, the loop and the plant
#: are three busy processes: see docs/commands/hardware.md.
WORKER_NICENESS = 10


def _init_worker(spec: CoreSpec) -> None:
    global _CORE
    import os
    import signal
    # Ctrl-C reaches the whole process group: the owner handles it and shuts this worker down
    # (a KeyboardInterrupt here would only print a traceback from the pool's queue).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    os.nice(WORKER_NICENESS)
    # One BLAS thread: the objective's matrices are small, and OpenBLAS threads that spin while
    # they wait would take the core the simulation runs on (measured: closed loop RTF 1.02
    # with, 1.30 without).
    from threadpoolctl import threadpool_limits
    threadpool_limits(1)
    _CORE = spec.make()
    # What a CMA-ES replan imports on first use, imported now, while the owner builds its diagram:
    # pycma pulls in matplotlib (0.45 s warm, 1.4 s cold), which the first replan paid, and a
    # simulation waited for it at the first hand-over (1.3 s of a 30 s benchmark).
    from tercap_drake.planning.planner import VALUE_WEIGHTED, canonical_planner
    if spec.factory is None and canonical_planner(spec.kind) in ("cmaes", VALUE_WEIGHTED):
        import cma  # noqa: F401


def _ready() -> bool:
    return _CORE is not None


def _timed(core, smap, start, walked):
    t0 = time.perf_counter()
    return core.next_path(smap, start, walked), time.perf_counter() - t0


def _next_path_in_worker(smap, start, walked):
    return _timed(_CORE, smap, start, walked)


def _light(smap):
    """The snapshot with its live GP replaced by what a planner reads of it: pickling the live
    map (its grid caches, ~35 MB) held the control loop's GIL for ~65 ms at every replan."""
    model = getattr(smap, "model", None)
    if model is None or not hasattr(model, "planner_view"):
        return smap
    return dataclasses.replace(smap, model=model.planner_view())


class Replanner(Shared):  # one replanner per simulation, shared by Drake's state copies
    """One planner core behind ``submit(map, start, walked) -> Future`` (module docstring)."""

    def __init__(self, spec: CoreSpec, worker: str = "inline"):
        if worker not in WORKERS:
            raise ValueError(f"planner worker must be one of {', '.join(WORKERS)}, got {worker!r}")
        self.spec, self.worker = spec, worker
        self.core = spec.make() if worker != "process" else None  # (a process makes its own)
        self._pool = None
        if worker == "thread":
            self._pool = concurrent.futures.ThreadPoolExecutor(max_workers=1, thread_name_prefix="tercap-planner")
        elif worker == "process":
            self._pool = concurrent.futures.ProcessPoolExecutor(
                max_workers=1, mp_context=multiprocessing.get_context("spawn"),
                initializer=_init_worker, initargs=(spec,))
        if self._pool is not None:
            # Shut the worker down with its owner (or at exit), never waiting for a replan.
            self._finalizer = weakref.finalize(self, self._pool.shutdown, wait=False, cancel_futures=True)
        if worker == "process":
            self._pool.submit(_ready)  # start the process now (~2 s of imports), not at the first replan

    def submit(self, smap, start, walked) -> concurrent.futures.Future:
        if self.worker == "inline":
            f = concurrent.futures.Future()
            try:
                f.set_result(_timed(self.core, smap, start, walked))
            except BaseException as e:  # noqa: BLE001 - handed to whoever takes the result
                f.set_exception(e)
            return f
        if self.worker == "thread":
            return self._pool.submit(_timed, self.core, smap, start, walked)
        return self._pool.submit(_next_path_in_worker, _light(smap), start, walked)

    def close(self) -> None:
        if self._pool is not None:
            self._finalizer()

