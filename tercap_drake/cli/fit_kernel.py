"""``tercap fit-kernel``: fit the GP map's length scale and noise on a recorded footfalls.csv
(thesis 6.2: Matern length scale 0.16, noise 0.18), by marginal likelihood (scikit-learn).

Stage: mapping hyperparameters. :func:`fit_kernel` is the function (usable from code), the rest
is the command (``docs/commands/fit-kernel.md``).
"""

import dataclasses
import pathlib

import numpy as np
from sklearn.gaussian_process.kernels import Matern, WhiteKernel

from tercap_drake.cli import common
from tercap_drake.config import ConfigError
from tercap_drake.mapping.gp_map import (
    THESIS_LENGTH_SCALE,
    THESIS_NOISE,
    GpMapConfig,
    sklearn_kernel,
)
from tercap_drake.runs.records import write_json

HELP = "fit GP length scale and noise on a recorded footfalls.csv"


@dataclasses.dataclass(frozen=True)
class KernelFit:
    """Marginal-likelihood fit of the map kernel on recorded footfalls (thesis values beside)."""
    length_scale: float
    noise: float
    nu: float
    prior_mean: float
    n_accepted: int
    n_used: int
    log_marginal_likelihood: float
    thesis_log_marginal_likelihood: float
    thesis_length_scale: float = THESIS_LENGTH_SCALE
    thesis_noise: float = THESIS_NOISE


def fit_kernel(footfalls_csv, config: GpMapConfig | None = None, max_points: int = 1500,
               seed: int = 0, n_restarts: int = 2) -> KernelFit:
    """Fit length scale and noise variance by maximising the log marginal likelihood
    (scikit-learn, L-BFGS with restarts) on the accepted rows of a footfalls.csv (x, y, rho), with
    ``nu`` and the prior mean from ``config``. One pooled GP over all legs (rho is already a
    per-leg score). More than ``max_points`` rows are subsampled (seeded) to bound O(n^3)."""
    from sklearn.gaussian_process import GaussianProcessRegressor

    from tercap_drake.runs.records import read_footfalls
    cfg = config or GpMapConfig()
    ff = read_footfalls(footfalls_csv)
    X = np.column_stack([ff["x"], ff["y"]])
    ok = (ff["accepted"] == 1) & np.isfinite(ff["rho"]) & np.isfinite(X).all(axis=1)
    X, y = X[ok], ff["rho"][ok]
    if len(y) < 5:
        raise ValueError(f"{len(y)} accepted footfalls with a score; need at least 5")
    rng = np.random.default_rng(seed)
    use = np.sort(rng.choice(len(y), max_points, replace=False)) if len(y) > max_points else slice(None)
    kernel = (Matern(cfg.length_scale, length_scale_bounds=(0.01, 10.0), nu=cfg.nu)
              + WhiteKernel(cfg.noise, noise_level_bounds=(1e-5, 10.0)))
    gp = GaussianProcessRegressor(kernel, normalize_y=False, n_restarts_optimizer=n_restarts,
                                  random_state=seed).fit(X[use], y[use] - cfg.prior_mean)
    thesis = sklearn_kernel(GpMapConfig(nu=cfg.nu))
    if not np.isfinite(gp.log_marginal_likelihood_value_):  # e.g. values of 1e308: the optimiser never moved
        raise ValueError(f"the fit failed (log marginal likelihood {gp.log_marginal_likelihood_value_}): "
                         f"x, y or rho out of any sane range (x, y {np.nanmin(X):.3g} .. {np.nanmax(X):.3g} m, "
                         f"rho {np.nanmin(y):.3g} .. {np.nanmax(y):.3g})")
    return KernelFit(length_scale=float(gp.kernel_.k1.length_scale), noise=float(gp.kernel_.k2.noise_level),
                     nu=cfg.nu, prior_mean=cfg.prior_mean, n_accepted=int(len(y)),
                     n_used=int(len(y[use])), log_marginal_likelihood=float(gp.log_marginal_likelihood_value_),
                     thesis_log_marginal_likelihood=float(gp.log_marginal_likelihood(thesis.theta)))


def add_arguments(parser) -> None:
    parser.add_argument("footfalls_csv", metavar="FOOTFALLS_CSV",
                        help="footfalls.csv of a run (accepted rows with x, y, rho are used)")
    parser.add_argument("--out", metavar="JSON", help="also write the fitted values to this JSON file")
    parser.add_argument("--nu", type=common.positive_float, default=GpMapConfig.nu, help="Matern smoothness (kept fixed)")
    parser.add_argument("--prior-mean", type=common.unit_float, default=GpMapConfig.prior_mean,
                        help="prior mean subtracted before fitting (majority terrain score)")
    parser.add_argument("--max-points", type=common.positive_int, default=1500,
                        help="subsample (seeded) to at most this many footfalls (the fit is O(n^3))")
    parser.add_argument("--seed", type=common.seed0_int, default=0, help="seed of the subsample and restarts")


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
    if args.out:
        common.check_writable_file(args.out)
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
