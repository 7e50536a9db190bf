"""Walking benchmark: the closed loop's realtime factor against the plant alone (issue: gait).

The closed loop is the simulated Daisy + observer + tripod gait controller walking straight on
the mattress. The plant-only run replays the very commands the controller sent (zero-order hold
at the controller's rate) open loop into the same plant, so the difference is the cost of the
pipeline's Python systems. Runs are interleaved and medians reported (the machine's speed
drifts between identical runs).

    python benchmarks/walking.py [--seconds 6] [--repeats 3] > walking.json
"""

import argparse
import json
import statistics
import sys
import time

import numpy as np


def closed_loop(seconds: float, scenario_name: str):
    from pydrake.systems.primitives import VectorLogSink

    from diagrams.simulation import SimulationDiagram
    from tercap_drake import paths
    from tercap_drake import scenario as scn
    from tercap_drake.run_config import RunConfig

    sc = scn.load_scenario(scenario_name)
    cfg = RunConfig()
    sim = SimulationDiagram(sc, cfg.sim)
    gait = sim.add_gait(cfg.gait)
    sim.add_fixed_path(paths.make_path("straight", sc, length=3.0))
    log = sim.builder.AddSystem(VectorLogSink(36, cfg.gait.dt))
    sim.builder.Connect(gait.GetOutputPort("desired_state"), log.get_input_port())
    sim.build()
    sim.simulator.Initialize()
    w0 = time.perf_counter()
    sim.simulator.AdvanceTo(seconds)
    wall = time.perf_counter() - w0
    data = log.FindLog(sim.simulator.get_context())
    return seconds / wall, data.sample_times().copy(), data.data().copy(), cfg


def plant_only(seconds: float, scenario_name: str, times, values, cfg) -> float:
    from pydrake.systems.primitives import TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial

    from diagrams.simulation import SimulationDiagram
    from tercap_drake import scenario as scn

    sc = scn.load_scenario(scenario_name)
    sim = SimulationDiagram(sc, cfg.sim)
    traj = PiecewisePolynomial.ZeroOrderHold(np.append(times, times[-1] + cfg.gait.dt),
                                             np.hstack([values, values[:, -1:]]))
    src = sim.builder.AddSystem(TrajectorySource(traj))
    sim.connect_desired_state(src.get_output_port())
    sim.build()
    sim.simulator.Initialize()
    w0 = time.perf_counter()
    sim.simulator.AdvanceTo(seconds)
    return seconds / (time.perf_counter() - w0)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=6.0, help="simulated seconds per run")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--scenario", default="mattress")
    args = ap.parse_args(argv)
    closed, plant = [], []
    for i in range(args.repeats):
        rtf, t, v, cfg = closed_loop(args.seconds, args.scenario)
        closed.append(rtf)
        plant.append(plant_only(args.seconds, args.scenario, t, v, cfg))
        print(f"run {i}: closed loop {closed[-1]:.3f}, plant only {plant[-1]:.3f}", file=sys.stderr)
    c, p = statistics.median(closed), statistics.median(plant)
    print(json.dumps({"closed_loop_rtf": c, "plant_only_rtf": p, "time_step_s": cfg.sim.time_step,
                      "ratio": c / p, "scenario": args.scenario, "sim_seconds": args.seconds,
                      "closed_loop_runs": closed, "plant_only_runs": plant}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
