"""Static contact experiment (thesis 5.3.3, Tables 1-3, Hypothesis 1).

Stage: experiment (uses the simulation diagram; no new pipeline logic). The robot stands on all
six legs, then lifts tripod 0, then tripod 1; in each case it holds still and the vertical GRF
of every leg is averaged from the observer (joint torques, eq. 2) and from Drake's
``ContactResults`` (the physics engine's own contact forces), both expressed in the body frame B.
"""

import dataclasses

import numpy as np
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from tercap_drake.robot import daisy as d
from tercap_drake.robot import sim_robot

# Thesis Tables 1-3 (mean per leg, N) for side-by-side printing.
THESIS_TABLES = {
    "all_legs": [12.47, 31.98, 31.35, 14.73, 22.45, 30.29],
    "tripod0_raised": [-9.28, 57.0, 109.19, -7.37, -9.57, 65.19],
    "tripod1_raised": [57.05, -6.68, -10.09, 71.26, 74.41, -8.41],
}


@dataclasses.dataclass
class StaticContactConfig:
    lift_height: float = 0.08   # how far the raised tripod's feet go up [m]
    settle_time: float = 1.5    # hold before measuring [s]
    window: float = 0.5         # averaging window [s]
    move_time: float = 0.5      # time to raise/lower a tripod [s]
    sample_period: float = 0.01


CASES = (("all_legs", ()), ("tripod0_raised", d.TRIPODS[0]), ("tripod1_raised", d.TRIPODS[1]))


def posture(raised: tuple, lift: float) -> np.ndarray:
    p = d.nominal_foot_positions()
    for leg in raised:
        p[leg, 2] += lift
    return d.inverse_kinematics(p)


def posture_trajectory(cfg: StaticContactConfig):
    """Knots of the posture sequence and the measuring windows of each case."""
    times, knots, windows = [0.0], [posture((), cfg.lift_height)], []
    t = 0.0
    for name, raised in CASES:
        q = posture(raised, cfg.lift_height)
        if raised:
            times.append(t + cfg.move_time)
            knots.append(posture((), cfg.lift_height))  # lower the previous tripod first
            t += cfg.move_time
            times.append(t + cfg.move_time)
            knots.append(q)
            t += cfg.move_time
        t += cfg.settle_time
        times.append(t)
        knots.append(q)
        windows.append((name, raised, t, t + cfg.window))
        t += cfg.window
        times.append(t)
        knots.append(q)
    # Drop duplicate times (first case) while keeping knots consistent.
    T, K = [], []
    for ti, qi in zip(times, knots):
        if T and ti <= T[-1] + 1e-9:
            K[-1] = qi
            continue
        T.append(ti)
        K.append(qi)
    return np.array(T), np.array(K).T, windows


def run_static_contact(scenario, config, cfg: StaticContactConfig | None = None, *, meshcat=None,
                       progress=None, out_dir=None, replay=None):
    """Stand, lift tripod 0, lift tripod 1 (a posture sequence instead of the gait), and average
    each leg's vertical GRF in every case from the observer and from Drake's contact results.
    ``config`` is a RunConfig; returns the RunResult (metrics: the cases and sums)."""
    from tercap_drake.runs.run import Run, RunSpec
    cfg = cfg or StaticContactConfig()
    T, K, windows = posture_trajectory(cfg)
    source = TrajectorySource(PiecewisePolynomial.FirstOrderHold(T, K), output_derivative_order=1)
    spec = RunSpec("stand", config, scenario, commands=source, perception=False, mapping=False,
                   duration=float(windows[-1][3]), sample_period=cfg.sample_period, out_dir=out_dir,
                   meshcat=meshcat, replay=replay)
    run = Run(spec)
    obs = {name: [] for name, *_ in windows}
    con = {name: [] for name, *_ in windows}

    def on_sample(run, sample):
        t = sample.t
        for name, raised, t0, t1 in windows:
            if t0 - 1e-9 <= t <= t1 + 1e-9:
                pipe = run.pipe
                X_WB = pipe.eval(pipe.robot, "X_WB")
                F_B = pipe.eval(pipe.observer, "F_B").reshape(d.NUM_LEGS, 3)
                F_W = sim_robot.foot_contact_forces_W(pipe.eval(pipe.robot, "contact_results"), pipe.handles)
                obs[name].append(F_B[:, 2])
                con[name].append((F_W @ X_WB.rotation().matrix())[:, 2])

    run.advance(progress, on_sample)
    weight = d.ROBOT_MASS * d.GRAVITY
    cases = []
    for name, raised, t0, t1 in windows:
        o, k = np.mean(obs[name], axis=0), np.mean(con[name], axis=0)
        st = [leg for leg in range(d.NUM_LEGS) if leg not in raised]
        cases.append({"name": name, "stance_legs": st, "grf_observer_z": o.tolist(), "grf_contact_z": k.tolist(),
                      "sum_observer_z": float(o[st].sum()), "sum_contact_z": float(k.sum()),
                      "sum_error_pct": float(100 * (o[st].sum() - weight) / weight),
                      "max_leg_error_n": float(np.max(np.abs(o - k))), "thesis_grf_z": THESIS_TABLES[name]})
    base = run.base_metrics()
    metrics = {"scenario": scenario.name, "weight_n": weight, "cases": cases,
               **{k: base[k] for k in ("sim_time_s", "wall_time_s", "realtime_factor", "fell", "interrupted",
                                       "error", "time_step_s", "contact_model", "foot_geometry")}}
    return run.finish(metrics)


def format_table(metrics: dict) -> str:
    """Tables 1-3 style: per leg observer vs contact (N), sums, weight."""
    lines = [f"Static contact on '{metrics['scenario']}' (robot weight {metrics['weight_n']:.2f} N)"]
    for c in metrics["cases"]:
        lines.append("")
        lines.append(f"{c['name']}: stance legs {c['stance_legs']}")
        lines.append(f"  {'leg':>4} {'observer/N':>11} {'contact/N':>10} {'diff/N':>7} {'thesis/N':>9}")
        for leg in range(d.NUM_LEGS):
            o, k = c["grf_observer_z"][leg], c["grf_contact_z"][leg]
            lines.append(f"  {leg:>4} {o:11.2f} {k:10.2f} {o - k:7.2f} {c['thesis_grf_z'][leg]:9.2f}")
        lines.append(f"  stance sum: observer {c['sum_observer_z']:.2f} N, contact {c['sum_contact_z']:.2f} N,"
                     f" weight {metrics['weight_n']:.2f} N ({c['sum_error_pct']:+.2f}%)")
    return "\n".join(lines)
