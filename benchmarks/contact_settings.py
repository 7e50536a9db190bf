"""Contact settings benchmark: choose the simulation's contact settings by what the pipeline
reads, and say how fast each is (physics at real time).

Every candidate setting is measured against a fine reference on four things:

1. ``sinkage``: static sinkage of a foot (ball + shank) under the tripod-stance load on every
   material preset (tercap_drake.robot.sinkage), against the fine reference (the model's sphere at a
   5 mm hint, dt 0.5 ms). Criterion: soft presets within 5 % relative, rigid presets within
   1 mm absolute (no footfall reading can tell half a millimetre on a plank apart).
2. ``stiffness``: the per-leg regressed stiffness K a walking robot measures on the mattress
   (the calibration lawnmower, ``--footfalls`` footfalls after the warm-up, per-leg mean of the
   accepted deformable ones), against the previous defaults (sphere at 5 mm, dt 4 ms) walking
   the same path. Criterion: every leg's mean within 5 %.
3. ``calls``: the extractor's stiff/soft calls (rho < 0.5) on the mixed-terrain lawnmower
   (``--mixed-seconds`` simulated), footfall by footfall (the same leg's footfall within 3 cm)
   against the previous defaults. Criterion: no call changes away from material borders.
4. ``plant_rtf``: the plant alone replaying the previous defaults' own mattress walk (the
   same commands for every candidate), realtime factor on this machine: the median of
   ``--plant-repeats`` rounds in which the candidates take turns (``plant_rtf_rounds``), so a
   machine that speeds up or slows down during the run favours none of them.

``chosen`` is the fastest candidate meeting all criteria. Candidates: the model's sphere and
cylinder (``primitive``) at 5, 12.5 and 25 mm hints, the soft-ground contact meshes (``mesh``,
tercap_drake.robot.foot_mesh: the 20-face foot with a 6-, 4- or 3-sided shank prism, and
``mesh_coarse``, an 8-face foot with a 4-sided shank) and point contact. The reference walks take
a few minutes each; ``--candidates`` picks some (the reference always runs).

    python benchmarks/contact_settings.py [--quick] > contact_settings.json
"""

import argparse
import dataclasses
import json
import sys
import time

import numpy as np

PRESETS = ["floor", "plank", "plate", "foam", "mattress"]
CANDIDATES = {
    "primitive_5mm": dict(foot_geometry="primitive", foot_resolution_hint=0.005),
    "primitive_12.5mm": dict(foot_geometry="primitive", foot_resolution_hint=0.0125),
    "primitive_25mm": dict(foot_geometry="primitive", foot_resolution_hint=0.025),
    "mesh": dict(foot_geometry="mesh", foot_resolution_hint=0.005, soft_foot_faces=20, shank_sides=6),
    "mesh_shank4": dict(foot_geometry="mesh", foot_resolution_hint=0.005, shank_sides=4),
    "mesh_shank3": dict(foot_geometry="mesh", foot_resolution_hint=0.005, shank_sides=3),
    "mesh_coarse": dict(foot_geometry="mesh", foot_resolution_hint=0.005, soft_foot_faces=8, shank_sides=4),
    "point": dict(model="point"),
}
REFERENCE = "primitive_5mm"


def run_config(contact: dict):
    from tercap_drake.run_config import RunConfig
    cfg = RunConfig()
    cfg.sim.contact = dataclasses.replace(cfg.sim.contact, **contact)
    return cfg.validate()


def sinkage(contact: dict) -> dict:
    from tercap_drake.robot.sinkage import TRIPOD_LOAD_N, foot_sinkage
    kw = dict(resolution_hint=contact.get("foot_resolution_hint", 0.005),
              foot_geometry=contact.get("foot_geometry", "mesh"), contact_model=contact.get("model", "hydroelastic"),
              **{k: contact[k] for k in ("soft_foot_faces", "shank_sides") if k in contact})
    return {m: foot_sinkage(m, TRIPOD_LOAD_N, **kw).sinkage_m for m in PRESETS}


def mattress_walk(contact: dict, footfalls: int, log_commands: bool = False):
    """Per-leg mean K on the calibration path, and (optionally) the gait's commands."""
    from tercap_drake.robot import scenario as scn
    from tercap_drake.runs.calibration import calibrate
    sc = scn.load_scenario("mattress")
    r = calibrate(sc, run_config(contact), footfalls=footfalls)
    return {"per_leg_mean_K": [p["mean"] for p in r["per_leg"]], "acceptance_rate": r["acceptance_rate"],
            "per_leg_sd_over_mean": [p["sd_over_mean"] for p in r["per_leg"]], "fell": r["fell"],
            "wall_time_s": r["wall_time_s"], "sim_time_s": r["sim_time_s"]}


def mixed_walk(contact: dict, seconds: float) -> dict:
    from tercap_drake.locomotion import paths
    from tercap_drake.robot import scenario as scn
    from tercap_drake.runs.walking import run_walk
    sc = scn.load_scenario("mixed_terrain")
    walk = run_walk(sc, run_config(contact), paths.make_path("lawnmower", sc), path_name="lawnmower",
                    duration=seconds)
    m = walk.metrics
    rows = [r for r in walk.footfalls if r["accepted"]]
    return {"rows": rows, "classification_accuracy": m.get("classification_accuracy"),
            "efsm_complete_fraction": m.get("efsm_complete_fraction"), "fell": m["fell"],
            "realtime_factor": m["realtime_factor"]}


MATCH_M = 0.03  # footfalls of the same leg this close in the two walks are the same footfall


def compare_calls(ref_rows: list, rows: list) -> dict:
    """Stiff/soft calls of the same footfalls in two walks: each accepted reference footfall is
    matched with the nearest accepted footfall of the same leg within MATCH_M (sequence numbers
    drift apart once one walk misses a footfall the other makes)."""
    matched, flips = 0, []
    for r in ref_rows:
        same_leg = [s for s in rows if s["leg"] == r["leg"]]
        if not same_leg:
            continue
        s = min(same_leg, key=lambda s: np.hypot(s["x"] - r["x"], s["y"] - r["y"]))
        if np.hypot(s["x"] - r["x"], s["y"] - r["y"]) > MATCH_M:
            continue
        matched += 1
        if (r["rho"] < 0.5) != (s["rho"] < 0.5):
            flips.append({"leg": r["leg"], "x": r["x"], "y": r["y"], "rho_reference": r["rho"], "rho": s["rho"],
                          "border": bool(r["truth_border"] or s["truth_border"])})
    return {"matched": matched, "changed": len(flips),
            "changed_away_from_borders": sum(not f["border"] for f in flips), "changes": flips}


def recorded_commands(seconds: float):
    """The previous defaults' gait commands walking straight on the mattress."""
    sys.path.insert(0, str(__import__("pathlib").Path(__file__).resolve().parent))
    from walking import closed_loop  # noqa: E402  (the walking benchmark's closed loop)
    _, _, t, v, cfg, _ = closed_loop("mattress", seconds, replay=False)
    return t, v


def plant_rtf(contact: dict, seconds: float, commands) -> float:
    sys.path.insert(0, str(__import__("pathlib").Path(__file__).resolve().parent))
    from walking import plant_only  # noqa: E402
    return plant_only("mattress", seconds, *commands, run_config(contact).sim)[0]


def plant_rtfs(names, seconds: float, commands, repeats: int) -> dict:
    """Each candidate's plant RTF, the candidates interleaved ``repeats`` times (A B C A B C ...)
    so that the machine's drift during the call hits them alike: {name: [rtf per round]}."""
    out = {n: [] for n in names}
    for _ in range(repeats):
        for n in names:
            out[n].append(plant_rtf(CANDIDATES[n], seconds, commands))
    return out


def choose(settings: dict):
    """The fastest (median plant RTF) setting that meets every criterion, or None."""
    passing = [n for n, v in settings.items() if v["passes"]]
    return max(passing, key=lambda n: settings[n]["plant_rtf"]) if passing else None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="shorter walks (a smoke run, not a verdict)")
    ap.add_argument("--footfalls", type=int, default=150)
    ap.add_argument("--mixed-seconds", type=float, default=70.0)
    ap.add_argument("--plant-seconds", type=float, default=8.0)
    ap.add_argument("--plant-repeats", type=int, default=3, help="interleaved rounds of the plant RTF (median)")
    ap.add_argument("--candidates", default=",".join(CANDIDATES))
    args = ap.parse_args(argv)
    if args.quick:
        args.footfalls, args.mixed_seconds, args.plant_seconds = 36, 15.0, 3.0
    names = [REFERENCE] + [n for n in args.candidates.split(",") if n != REFERENCE]
    t0 = time.time()
    from tercap_drake.robot.sinkage import TRIPOD_LOAD_N, foot_sinkage
    fine = {m: foot_sinkage(m, TRIPOD_LOAD_N, time_step=0.0005, resolution_hint=0.005,
                            foot_geometry="primitive").sinkage_m for m in PRESETS}
    from tercap_drake.robot.scenario import load_material_presets
    rigid = {m for m, mat in load_material_presets().items() if mat.rigid}
    commands = recorded_commands(args.plant_seconds)
    out, ref = {}, {}
    for name in names:
        contact = CANDIDATES[name]
        print(f"{name}: sinkage ...", file=sys.stderr, flush=True)
        s = sinkage(contact)
        print(f"{name}: mattress walk ...", file=sys.stderr, flush=True)
        walk = mattress_walk(contact, args.footfalls)
        print(f"{name}: mixed-terrain walk ...", file=sys.stderr, flush=True)
        mixed = mixed_walk(contact, args.mixed_seconds)
        if name == REFERENCE:
            ref = {"walk": walk, "mixed": mixed}
        k_err = [k / r - 1 for k, r in zip(walk["per_leg_mean_K"], ref["walk"]["per_leg_mean_K"])]
        calls = compare_calls(ref["mixed"]["rows"], mixed["rows"])
        soft_err = {m: s[m] / fine[m] - 1 for m in PRESETS if m not in rigid}
        rigid_err = {m: s[m] - fine[m] for m in PRESETS if m in rigid}
        ok = {"soft_sinkage_within_5pc": all(abs(e) <= 0.05 for e in soft_err.values()),
              "rigid_sinkage_within_1mm": all(abs(e) <= 0.001 for e in rigid_err.values()),
              "per_leg_K_within_5pc": all(abs(e) <= 0.05 for e in k_err),
              "calls_unchanged_away_from_borders": calls["changed_away_from_borders"] == 0,
              "no_fall": not (walk["fell"] or mixed["fell"])}
        out[name] = {"contact": contact, "sinkage_m": s, "soft_sinkage_rel_error": soft_err,
                     "rigid_sinkage_abs_error_m": rigid_err, "mattress_walk": walk, "per_leg_K_rel_error": k_err,
                     "mixed_terrain": {k: v for k, v in mixed.items() if k != "rows"}, "calls": calls,
                     "criteria": ok, "passes": all(ok.values())}
        print(f"{name}: K error {np.round(k_err, 3).tolist()}, calls changed "
              f"{calls['changed']} ({calls['changed_away_from_borders']} away from borders), passes {all(ok.values())}",
              file=sys.stderr, flush=True)
    print("plant RTF, every candidate interleaved ...", file=sys.stderr, flush=True)
    for name, rtfs in plant_rtfs(names, args.plant_seconds, commands, args.plant_repeats).items():
        out[name]["plant_rtf"], out[name]["plant_rtf_rounds"] = float(np.median(rtfs)), rtfs
    chosen = choose(out)
    print(json.dumps({"reference": REFERENCE, "fine_sinkage_reference": {"time_step_s": 0.0005, "resolution_hint_m": 0.005,
                                                                         "sinkage_m": fine},
                      "criteria": "soft sinkage and per-leg K within 5 %, rigid sinkage within 1 mm, "
                                  "stiff/soft calls unchanged away from material borders",
                      "footfalls": args.footfalls, "mixed_seconds": args.mixed_seconds, "settings": out,
                      "chosen": chosen, "wall_time_s": time.time() - t0}, indent=2, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
