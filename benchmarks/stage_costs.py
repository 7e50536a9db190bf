"""Per-tick cost of each Python stage of the closed loop (issue 18, item 3), measured on a
running diagram.

The main job's pipeline (``tercap explore`` on ``--scenario``, as benchmarks/walking.py builds
it) runs ``--warmup`` simulated seconds; then each stage's periodic callback is called directly,
``--calls`` times, on its own context in the diagram (its inputs are then cached, so this is the
stage's own cost: its Python, numpy and the numba kernels it calls, and the pybind calls it
makes, not the upstream stages it reads). The best of ``--repeats`` batches is reported (the
machine is shared). ``ticks_per_s`` is the stage's rate; ``ms_per_sim_s`` the product: what the
stage costs per simulated second. ``eval_us`` is one cached input-port ``Eval`` from Python,
which every stage pays per input read.

    python benchmarks/stage_costs.py > benchmarks/results/stage_costs.json
"""

import argparse
import json
import os
import sys
import time

import numpy as np


def _best(fn, calls: int, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        best = min(best, (time.perf_counter() - t0) / calls)
    return best


def measure(scenario: str, warmup: float, calls: int, repeats: int) -> dict:
    from pydrake.common.value import AbstractValue
    from pydrake.systems.framework import BasicVector

    from tercap_drake.robot.scenario_catalog import load_scenario
    from tercap_drake.run_config import load_run_config
    from tercap_drake.runs import run as runs
    cfg = load_run_config(None)
    cfg.planner.planner.distance_budget = 12.0
    run = runs.Run(runs.RunSpec("explore", cfg, load_scenario(scenario), planner=True, duration=warmup,
                                stop_when_done=False, replay=None))
    run.advance()
    pipe, root = run.pipe, run.simulator.get_context()
    per = cfg.perception
    out = {}

    def stage(name, system, call, rate_hz):
        ctx = system.GetMyContextFromRoot(root)
        # (an update writes the stage's own state: its inputs, read from other stages, stay cached)
        us = 1e6 * _best(lambda: call(system, ctx), calls, repeats)
        out[name] = {"us_per_tick": us, "ticks_per_s": rate_hz, "ms_per_sim_s": us * rate_hz / 1e3}

    obs_value = AbstractValue.Make(np.zeros((4, 6, 3)))
    desired = BasicVector(36)
    stage("observer", pipe.observer, lambda s, c: s._CalcObservation(c, obs_value), per.observer.rate_hz)
    stage("observer_remember", pipe.observer, lambda s, c: s._Remember(c, c.get_mutable_state()), per.observer.rate_hz)
    stage("contact", pipe.contact, lambda s, c: s._update(c, c.get_mutable_state()), per.contact.rate_hz)
    stage("efsm", pipe.efsm, lambda s, c: s._update(c, c.get_mutable_state()), per.efsm.rate_hz)
    stage("gait", pipe.gait, lambda s, c: s._Update(c, c.get_mutable_state()), 1.0 / cfg.gait.dt)
    stage("gait_desired_state", pipe.gait, lambda s, c: s.CalcDesiredState(c, desired), 1.0 / cfg.gait.dt)
    port = pipe.efsm.GetInputPort("F_B")
    ectx = pipe.efsm.GetMyContextFromRoot(root)
    eval_us = 1e6 * _best(lambda: port.Eval(ectx), calls, repeats)
    run.close()
    total = sum(v["ms_per_sim_s"] for v in out.values())
    return {"scenario": scenario, "stages": out, "eval_us": eval_us, "stages_ms_per_sim_s": total}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="majority_mattress")
    ap.add_argument("--warmup", type=float, default=6.0, help="simulated seconds before measuring (default 6)")
    ap.add_argument("--calls", type=int, default=3000)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    load0 = os.getloadavg()[0]
    res = measure(args.scenario, args.warmup, args.calls, args.repeats)
    res["loadavg_start_end"] = [round(load0, 2), round(os.getloadavg()[0], 2)]
    print(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
