"""Unseen-terrain benchmark (issue 20): the default ``tercap explore`` on random physics arenas
it was not tuned on, scored against each arena's ground truth.

Each arena is ``tercap_drake.robot.random_arena.random_physics_scenario(seed)`` (scenario name
``physics_SEED``): mattress or foam 0.1-0.3 m thick, soft patches of the other material, 0-2
planks, 1-3 plates 1-3 cm deep. The held-out seeds (``HELD_OUT_SEEDS``, the default) were never
used while choosing the defaults (``DEVELOPMENT_SEEDS`` were). Every arena runs the CLI as a user
would (``tercap explore --scenario physics_SEED --out DIR/physics_SEED``, in its own process,
``--jobs`` at a time) and its metrics.json is read back.

Prints one JSON object: per arena its layout (layer, majority, plate depths), recall,
false-positive blobs (and ``false_positive_blobs_strict``, which also counts blobs explained
only by the rigid floor around the arena), IoU (``iou_stiff``: cells within 0.3 m of a footfall;
``iou_stiff_walked``: cells whose map std fell below 0.8 of the prior's), distance walked and
realtime factor (the map scores recomputed from each run's map.npz and footfalls.csv with the
current scoring); then ``summary`` against the issue's targets. ``--table F`` also writes the
Markdown table that docs/unseen-terrain.md shows. ``--resume`` keeps arenas whose metrics.json
is already in DIR.

    python benchmarks/unseen_terrain.py --out-dir runs/unseen --table runs/unseen/table.md \\
        > benchmarks/results/unseen_terrain.json
"""

import argparse
import concurrent.futures
import json
import pathlib
import shutil
import statistics
import subprocess
import sys
import time


def _tercap() -> list[str]:
    exe = shutil.which("tercap")
    return [exe] if exe else [sys.executable, "-m", "tercap_drake.cli"]


def run_arena(seed: int, out_dir: pathlib.Path, extra: list[str], resume: bool) -> dict:
    from tercap_drake.robot.random_arena import random_physics_scenario
    sc = random_physics_scenario(seed)
    out = out_dir / sc.name
    metrics = out / "metrics.json"
    t0 = time.time()
    if not (resume and metrics.is_file()):
        cmd = _tercap() + ["explore", "--scenario", sc.name, "--out", str(out), "-q"] + extra
        done = subprocess.run(cmd, capture_output=True, text=True)
        if done.returncode not in (0,) and not metrics.is_file():
            return {"seed": seed, "scenario": sc.name, "error": (done.stderr or done.stdout).strip()[-500:]}
    m = json.loads(metrics.read_text())
    m.update(rescore(sc, out))
    return {
        "seed": seed, "scenario": sc.name, "size_m": sc.arena.size, "layer_m": sc.layer_thickness,
        "majority": sc.default_material, "planks": sum(p.material == "plank" for p in sc.patches),
        "plate_depths_m": [b.depth for b in sc.buried],
        "plates_under": [_material_at(sc, b.center) for b in sc.buried],
        "recall": m["recall"], "objects_found": sum(o["found"] for o in m["objects"]), "objects": len(m["objects"]),
        "false_positive_blobs": m["false_positive_blobs"],
        "false_positive_blobs_strict": m.get("false_positive_blobs_strict"), "iou_stiff": m["iou_stiff"],
        "iou_stiff_walked": m.get("iou_stiff_walked"), "rmse": m.get("rmse"),
        "distance_walked_m": m["distance_walked_m"], "distance_budget_m": m["distance_budget_m"],
        "footfalls": m["footfalls"], "accepted": m["accepted"], "realtime_factor": m["realtime_factor"],
        "fell": m.get("fell"), "wall_s": round(time.time() - t0, 1), "planner": m["planner"],
    }


def rescore(sc, out: pathlib.Path) -> dict:
    """The run's map (map.npz) and accepted footfalls (footfalls.csv) scored with the current
    scoring (tercap_drake.runs.exploration.score_run), so runs made before a scoring change
    (e.g. the floor-border rule of map_scoring) are counted the same way as later ones."""
    import types

    import numpy as np

    from tercap_drake.run_config import load_run_config
    from tercap_drake.runs.exploration import score_run
    from tercap_drake.runs.records import read_footfalls
    npz = np.load(out / "map.npz")
    ff = read_footfalls(out / "footfalls.csv")
    rows = [{"x": x, "y": y, "accepted": a > 0.5} for x, y, a in zip(ff["x"], ff["y"], ff["accepted"])]
    smap = types.SimpleNamespace(mean=npz["mean"], std=npz["std"])
    return score_run(smap, sc, types.SimpleNamespace(rows=rows), load_run_config(out / "config.yaml").mapping)


def _material_at(sc, xy) -> str:
    from tercap_drake.robot import scenario as scn
    return scn.material_at(sc, *xy)


def summary(rows: list[dict]) -> dict:
    ok = [r for r in rows if "error" not in r]
    iou = [r["iou_stiff"] for r in ok]
    walked = [r["iou_stiff_walked"] for r in ok if r.get("iou_stiff_walked") is not None]
    return {
        "arenas": len(rows), "errors": len(rows) - len(ok),
        "arenas_all_found": sum(r["recall"] == 1.0 for r in ok),
        "objects_found": sum(r["objects_found"] for r in ok), "objects": sum(r["objects"] for r in ok),
        "arenas_at_most_1_false_positive": sum(r["false_positive_blobs"] <= 1 for r in ok),
        "false_positive_blobs_max": max((r["false_positive_blobs"] for r in ok), default=None),
        "iou_stiff_median": statistics.median(iou) if iou else None,
        "iou_stiff_walked_median": statistics.median(walked) if walked else None,
        "targets": {"recall_1_on_every_arena": all(r["recall"] == 1.0 for r in ok) and len(ok) == len(rows),
                    "at_most_1_false_positive_each": all(r["false_positive_blobs"] <= 1 for r in ok),
                    "iou_median_at_least_0.8": bool(walked) and statistics.median(walked) >= 0.8},
    }


def table(rows: list[dict]) -> str:
    lines = ["| arena | size [m] | soft layer | planks | plates (depth, under) | found | false-positive blobs (counting floor-border blobs) | "
             "IoU (walked) | walked [m] |", "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        if "error" in r:
            lines.append(f"| {r['scenario']} | error: {r['error'][:80]} | | | | | | | |")
            continue
        plates = ", ".join(f"{d * 100:.1f} cm {m}" for d, m in zip(r["plate_depths_m"], r["plates_under"]))
        lines.append(f"| {r['scenario']} | {r['size_m'][0]:.2f} x {r['size_m'][1]:.2f} | {r['majority']} "
                     f"{r['layer_m'] * 100:.1f} cm | {r['planks']} | {plates} | {r['objects_found']} of {r['objects']} | "
                     f"{r['false_positive_blobs']} ({r.get('false_positive_blobs_strict', '-')}) | {r['iou_stiff_walked']:.2f} | "
                     f"{r['distance_walked_m']:.1f} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    from tercap_drake.robot.random_arena import HELD_OUT_SEEDS
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seeds", default=",".join(map(str, HELD_OUT_SEEDS)),
                   help="comma-separated arena seeds (default: the held-out seeds)")
    p.add_argument("--out-dir", default="runs/unseen", help="one run directory per arena under this")
    p.add_argument("--jobs", type=int, default=2, help="arenas run at once (default 2)")
    p.add_argument("--table", default=None, metavar="F", help="also write the Markdown table to F")
    p.add_argument("--resume", action="store_true", help="keep arenas whose metrics.json exists")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="passed to every tercap explore (e.g. --set planner.kind=cmaes)")
    args = p.parse_args(argv)
    seeds = [int(s) for s in args.seeds.split(",") if s.strip()]
    out_dir = pathlib.Path(args.out_dir)
    extra = [x for kv in args.set for x in ("--set", kv)]
    with concurrent.futures.ThreadPoolExecutor(max(1, args.jobs)) as pool:
        rows = list(pool.map(lambda s: run_arena(s, out_dir, extra, args.resume), seeds))
    result = {"benchmark": "unseen_terrain", "seeds": seeds, "set": args.set, "arenas": rows,
              "summary": summary(rows)}
    if args.table:
        pathlib.Path(args.table).parent.mkdir(parents=True, exist_ok=True)
        pathlib.Path(args.table).write_text(table(rows))
    json.dump(result, sys.stdout, indent=2)
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
