"""``tercap fit-kernel``: fit the GP map's length scale and noise on a recorded footfalls.csv
(thesis 6.2: Matern length scale 0.16, noise 0.18), by marginal likelihood (scikit-learn)."""

import dataclasses
import pathlib

from tercap_drake.config import ConfigError
from tercap_drake.gp_map import GpMapConfig, fit_kernel
from tercap_drake.records import write_json

HELP = "fit GP length scale and noise on a recorded footfalls.csv"


def add_arguments(parser) -> None:
    parser.add_argument("footfalls_csv", metavar="FOOTFALLS_CSV",
                        help="footfalls.csv of a run (accepted rows with x, y, rho are used)")
    parser.add_argument("--out", metavar="JSON", help="also write the fitted values to this JSON file")
    parser.add_argument("--nu", type=float, default=GpMapConfig.nu, help="Matern smoothness (kept fixed)")
    parser.add_argument("--prior-mean", type=float, default=GpMapConfig.prior_mean,
                        help="prior mean subtracted before fitting (majority terrain score)")
    parser.add_argument("--max-points", type=int, default=1500,
                        help="subsample (seeded) to at most this many footfalls (the fit is O(n^3))")
    parser.add_argument("--seed", type=int, default=0, help="seed of the subsample and restarts")


def format_fit(fit) -> str:
    rows = [("length_scale [m]", fit.length_scale, fit.thesis_length_scale),
            ("noise (sigma_n^2)", fit.noise, fit.thesis_noise),
            ("log marginal likelihood", fit.log_marginal_likelihood, fit.thesis_log_marginal_likelihood)]
    lines = [f"{'parameter':<26}{'fitted':>12}{'thesis':>12}"]
    lines += [f"{name:<26}{a:>12.4f}{b:>12.4f}" for name, a, b in rows]
    lines.append(f"Matern nu {fit.nu:g} (fixed), prior mean {fit.prior_mean:g}; "
                 f"{fit.n_accepted} accepted footfalls, {fit.n_used} used")
    return "\n".join(lines)


def run(args) -> int:
    path = pathlib.Path(args.footfalls_csv)
    if not path.is_file():
        raise ConfigError(f"{path}: no such file")
    cfg = GpMapConfig(nu=args.nu, prior_mean=args.prior_mean)
    try:
        fit = fit_kernel(path, cfg, max_points=args.max_points, seed=args.seed)
    except (ValueError, KeyError) as e:
        raise ConfigError(f"{path}: {e}") from None
    print(format_fit(fit))
    if args.out:
        out = write_json(args.out, {"source": str(path), **dataclasses.asdict(fit)})
        print(f"\nfit: {out}")
    return 0
