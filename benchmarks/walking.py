"""Walking benchmark: the closed loop's realtime factor against the plant alone and against the
previous contact defaults, all measured in the same run.

1. ``closed_loop``: the main job's pipeline (``tercap explore``: simulated Daisy, observer,
   contact estimation, EFSM, stiffness extractor, GP mapper, CMA-ES planner replanning, tripod
   gait, trajectory and footfall recording, Meshcat replay recording) for ``--seconds`` of
   simulated time on ``--scenario``. The commands the gait sent are logged.
2. ``plant_only``: the same commands replayed open loop into the plant with the current
   defaults: what the physics alone costs. The commands are logged at the plant's steps (what
   each step read, the gait's first-order hold included) and held between them, so the replay
   feeds every step exactly the command it had.
3. ``reference_plant``: the same commands into the plant with the previous defaults (time step
   4 ms, the foot and shank as Drake's tessellated sphere and cylinder at a 5 mm hint).

``python_share`` is the fraction of the closed loop's wall time not spent in the plant:
``1 - wall(plant_only) / wall(closed_loop)`` (the Python stages and their glue);
``planner_wait_share`` is the part of it the loop spent waiting for a replan still running in
the planner's worker process (``planner_wait_s`` of ``tercap explore``'s metrics). Each case runs
``--repeats`` times, interleaved, and medians are reported (the machine's speed drifts).

    python benchmarks/walking.py --scenario majority_mattress > walking.json
"""

import argparse
import dataclasses
import json
import statistics
import sys
import time

import numpy as np


def closed_loop(scenario_name: str, seconds: float, replay: bool = True, config=None):
    """The main job's run (tercap_drake.runs.run.Run, as `tercap explore` builds it) for
    ``seconds``, logging the gait's commands. ``config``: a RunConfig (default: the defaults;
    not modified)."""
    import copy

    from pydrake.systems.primitives import VectorLogSink

    from tercap_drake.robot import scenario as scn
    from tercap_drake.run_config import load_run_config
    from tercap_drake.runs import run as runs

    sc = scn.load_scenario(scenario_name)
    cfg = copy.deepcopy(config) if config is not None else load_run_config()
    if not cfg.planner.planner.distance_budget:
        cfg.planner.planner.distance_budget = 12.0
    log = []

    def add_command_log(pipe):  # the gait's commands, for the open-loop replays
        # At the plant's steps: the value each step read (and, being cached then, free to log;
        # at the gait's 240 Hz the log cost the loop an extra command evaluation per tick). The
        # plant steps in an unrestricted update (Drake's sampled output ports), so at a gait tick
        # of the same time it reads the command from before the tick, as a publish does; a logger
        # in a discrete update would see the tick's new command at the 1 in 25 steps where the
        # two coincide, and a replay of that drifts (1.4e-4 m in 3 s, measured).
        # tests/test_walking_benchmark.py holds the replay to the closed loop bit for bit.
        sink = pipe.builder.AddSystem(VectorLogSink(36, cfg.sim.time_step))
        pipe.builder.Connect(pipe.gait.GetOutputPort("desired_state"), sink.get_input_port())
        log.append(sink)

    run = runs.Run(runs.RunSpec("explore", cfg, sc, planner=True, duration=seconds, stop_when_done=False,
                                replay="replay.html" if replay else None, add_systems=add_command_log))
    w0 = time.perf_counter()
    timing = run.advance()
    wall = time.perf_counter() - w0
    if timing["error"] or timing["fell"] or timing["interrupted"] or timing["sim_time_s"] < seconds - 1e-6:
        # (a failed replan or a fall ends the run early: its RTF would measure nothing)
        run.close()
        raise RuntimeError(f"walking benchmark: the closed loop stopped at t = {timing['sim_time_s']:.2f} s of "
                           f"{seconds:g} s: {timing['error'] or ('the robot fell' if timing['fell'] else 'interrupted')}")
    status = run.eval(run.pipe.planner, "planner_status")
    data = log[0].FindLog(run.simulator.get_context())
    rows = run.footfall_log.rows
    pctx = run.pipe.planner.GetMyContextFromRoot(run.simulator.get_context())
    waits = run.pipe.planner.wait_times(pctx)
    info = {"walked_m": float(status[0]), "paths_planned": int(status[1]), "footfalls": len(rows),
            "accepted": int(sum(r["accepted"] for r in rows)),
            "replan_s": [round(x, 3) for x in run.pipe.planner.replan_times(pctx)],
            "planner_wait_s": float(sum(waits)), "planner_waits_s": [round(x, 3) for x in waits]}
    run.close()
    return seconds / wall, wall, data.sample_times().copy(), data.data().copy(), cfg, info


def replay_plant(scenario_name: str, times, values, sim_config):
    """The plant alone on ``scenario_name``, fed the logged commands (held between the samples);
    returns (pipeline, initialised simulator)."""
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial

    from tercap_drake.diagrams.pipeline import ConnectDesiredState, Pipeline
    from tercap_drake.diagrams.simulation import AddSimulatedDaisy
    from tercap_drake.robot import scenario as scn

    pipe = Pipeline(DiagramBuilder())
    AddSimulatedDaisy(pipe, scn.load_scenario(scenario_name), sim_config)
    dt = times[1] - times[0]
    traj = PiecewisePolynomial.ZeroOrderHold(np.append(times, times[-1] + dt), np.hstack([values, values[:, -1:]]))
    src = pipe.builder.AddSystem(TrajectorySource(traj))
    ConnectDesiredState(pipe, src.get_output_port())
    _, simulator = pipe.Build()
    simulator.Initialize()
    return pipe, simulator


def plant_only(scenario_name: str, seconds: float, times, values, sim_config) -> tuple[float, float]:
    _, simulator = replay_plant(scenario_name, times, values, sim_config)
    w0 = time.perf_counter()
    simulator.AdvanceTo(seconds)
    wall = time.perf_counter() - w0
    return seconds / wall, wall


def reference_sim_config(sim_config):
    """The previous defaults: 4 ms step, tessellated primitives at a 5 mm hint."""
    contact = dataclasses.replace(sim_config.contact, foot_geometry="primitive", foot_resolution_hint=0.005)
    return dataclasses.replace(sim_config, time_step=0.004, contact=contact)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="majority_mattress")
    ap.add_argument("--seconds", type=float, default=30.0, help="simulated seconds per run (>= 20 s of walking "
                    "after the gait's start delay)")
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--no-replay", action="store_true", help="closed loop without the Meshcat replay recording")
    from tercap_drake.cli import common
    common.add_config_args(ap)  # --config and --set, as tercap's: for the closed loop and the plant
    args = ap.parse_args(argv)
    config = common.run_config(args)
    runs = {"closed_loop": [], "plant_only": [], "reference_plant": []}
    walls = {k: [] for k in runs}
    waits = []  # wall seconds the closed loop waited for its planner worker, per repeat
    for i in range(args.repeats):
        rtf, wall, t, v, cfg, info = closed_loop(args.scenario, args.seconds, replay=not args.no_replay,
                                                 config=config)
        runs["closed_loop"].append(rtf)
        walls["closed_loop"].append(wall)
        waits.append(info["planner_wait_s"])
        for key, sim_cfg in (("plant_only", cfg.sim), ("reference_plant", reference_sim_config(cfg.sim))):
            r, w = plant_only(args.scenario, args.seconds, t, v, sim_cfg)
            runs[key].append(r)
            walls[key].append(w)
        print(f"run {i}: closed loop {runs['closed_loop'][-1]:.3f}, plant only {runs['plant_only'][-1]:.3f}, "
              f"reference plant {runs['reference_plant'][-1]:.3f} ({info})", file=sys.stderr)
    med = {k: statistics.median(v) for k, v in runs.items()}
    shares = [1.0 - p / c for p, c in zip(walls["plant_only"], walls["closed_loop"])]
    out = {
        "closed_loop_rtf": med["closed_loop"],
        "plant_only_rtf": med["plant_only"],
        "reference_plant_rtf": med["reference_plant"],
        "speedup_vs_reference": med["closed_loop"] / med["reference_plant"],
        "plant_speedup_vs_reference": med["plant_only"] / med["reference_plant"],
        "python_share": statistics.median(shares),
        # of that share, the hand-overs that waited for a replan still running in the worker (on
        # a quiet machine the first one only: the worker process is still starting, ~1.3 s; later
        # replans, ~0.5 s, fit in the 1 s simulated latency)
        "planner_wait_share": statistics.median(w / c for w, c in zip(waits, walls["closed_loop"])),
        # the closed loop's RTF with those waits taken out of its wall time
        "closed_loop_rtf_without_planner_wait": statistics.median(
            args.seconds / (c - w) for w, c in zip(waits, walls["closed_loop"])),
        "scenario": args.scenario,
        "sim_seconds": args.seconds,
        "walking_seconds": args.seconds - cfg.gait.start_delay,
        "replay_recording": not args.no_replay,
        "time_step_s": cfg.sim.time_step,
        "foot_geometry": cfg.sim.contact.foot_geometry,
        "soft_foot_faces": cfg.sim.contact.soft_foot_faces,
        "shank_sides": cfg.sim.contact.shank_sides,
        "closed_loop": info,
        "runs": runs,
    }
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
