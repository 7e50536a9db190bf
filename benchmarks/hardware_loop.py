"""Hardware loop benchmark: effective command rate of `tercap hardware --imitation` (the full
pipeline: HEBI system, observer, leg odometry, contact estimation, EFSM, stiffness extractor, GP
mapper, gait controller) at real-time rate 1.0 against hebi-py's imitation group.

    python benchmarks/hardware_loop.py [--duration 5] > hardware_loop.json
"""

import argparse
import json
import pathlib
import sys
import tempfile


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=5.0)
    args = ap.parse_args(argv)
    from tercap_drake.cli import main as tercap
    with tempfile.TemporaryDirectory() as tmp:
        rc = tercap(["hardware", "--imitation", "--duration", str(args.duration), "--out", tmp])
        m = json.loads((pathlib.Path(tmp) / "metrics.json").read_text())
    print(json.dumps({"effective_command_rate_hz": m["effective_command_rate_hz"],
                      "target_rate_hz": m["control_rate_hz"], "duration_s": m["duration_s"],
                      "wall_time_s": m["wall_time_s"], "commands_sent": m["commands_sent"],
                      "faulted": m["faulted"], "exit_code": rc}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
