"""Contact settings benchmark: foot sinkage accuracy vs plant speed (issue: foundation, item 5).

For each (time step, foot resolution_hint) it measures the static sinkage of a Daisy foot under
the tripod-stance load on every material preset (tercap_drake.sinkage), compares it with a fine
reference (hint 0.005 m, dt 0.5 ms), and times the full robot plant alone (no pipeline: a
posture sequence replayed open loop on the mattress, the most expensive preset). The default
settings in SimConfig are the fastest row whose sinkage stays within 10% on every preset.

    python benchmarks/contact_settings.py [--quick] > contact_settings.json
"""

import argparse
import itertools
import json
import sys
import time



def plant_rtf(time_step: float, hint: float, approx: str, sim_seconds: float) -> float:
    from pydrake.systems.primitives import TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial

    from diagrams.simulation import SimulationDiagram
    from tercap_drake import scenario as scn
    from tercap_drake import sim_robot, terrain
    from tercap_drake.static_contact import StaticContactConfig, posture_trajectory

    sc = scn.load_scenario("mattress")
    cfg = sim_robot.SimConfig(time_step=time_step, discrete_contact_approximation=approx,
                              contact=terrain.ContactConfig(foot_resolution_hint=hint))
    T, K, _ = posture_trajectory(StaticContactConfig(settle_time=0.3, window=0.2, move_time=0.4))
    sim = SimulationDiagram(sc, cfg)
    src = sim.builder.AddSystem(TrajectorySource(PiecewisePolynomial.FirstOrderHold(T, K), 1))
    sim.connect_desired_state(src.get_output_port())
    _, simulator = sim.build()
    simulator.Initialize()
    t = min(sim_seconds, T[-1])
    w0 = time.perf_counter()
    simulator.AdvanceTo(t)
    return t / (time.perf_counter() - w0)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer settings (for a smoke run)")
    ap.add_argument("--approximation", default="lagged")
    ap.add_argument("--tolerance", type=float, default=0.10)
    args = ap.parse_args(argv)
    from tercap_drake.sinkage import TRIPOD_LOAD_N, foot_sinkage

    presets = ["floor", "plank", "plate", "foam", "mattress"]
    ref = {m: foot_sinkage(m, TRIPOD_LOAD_N, time_step=0.0005, resolution_hint=0.005,
                           approximation=args.approximation).sinkage_m for m in presets}
    steps = [0.001, 0.002] if args.quick else [0.0005, 0.001, 0.002, 0.004]
    hints = [0.0125, 0.025] if args.quick else [0.005, 0.0125, 0.025, 0.05]
    rows = []
    for dt, hint in itertools.product(steps, hints):
        err = {}
        for m in presets:
            s = foot_sinkage(m, TRIPOD_LOAD_N, time_step=dt, resolution_hint=hint,
                             approximation=args.approximation).sinkage_m
            err[m] = abs(s - ref[m]) / ref[m]
        rtf = plant_rtf(dt, hint, args.approximation, sim_seconds=2.0)
        rows.append({"time_step_s": dt, "resolution_hint_m": hint,
                     "sinkage_rel_error": err, "max_sinkage_rel_error": max(err.values()),
                     "plant_realtime_factor": rtf})
        print(f"dt {dt} hint {hint}: max sinkage error {max(err.values()):.3f}, plant RTF {rtf:.2f}",
              file=sys.stderr)
    ok = [r for r in rows if r["max_sinkage_rel_error"] <= args.tolerance]
    chosen = max(ok, key=lambda r: r["plant_realtime_factor"]) if ok else None
    print(json.dumps({"approximation": args.approximation, "reference": {"time_step_s": 0.0005,
                      "resolution_hint_m": 0.005, "sinkage_m": ref},
                      "tolerance": args.tolerance, "settings": rows, "chosen": chosen}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
