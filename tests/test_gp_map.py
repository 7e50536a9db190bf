"""GP stiffness map core (tercap_drake.mapping.gp_map): exactness against scikit-learn, cut-off error,
heap order, per-leg combination."""

import math

import numpy as np
import pytest
from sklearn.gaussian_process import GaussianProcessRegressor

from tercap_drake.config import load_typed
from tercap_drake.mapping.gp_map import (DENSE_BELOW, GpField, GpMapConfig, Observation, ObservationHeap,
                                 StiffnessGpMap, cutoff_radius, make_kernel, sklearn_kernel)
from tercap_drake.messages import FootholdMeasurement
from tercap_drake.robot.scenario import MapGrid, load_scenario, map_grid

TOL = 1e-6


@pytest.fixture(scope="module")
def grid():
    return map_grid(load_scenario("majority_mattress"))


def small_grid(n=24):
    r = 0.2
    return MapGrid(-0.1 + r * (np.arange(n) + 0.5), -0.1 + r * (np.arange(n - 3) + 0.5), r)


def sk_predict(cfg, X, y, pts):
    gp = GaussianProcessRegressor(sklearn_kernel(cfg), optimizer=None, normalize_y=False)
    gp.fit(np.asarray(X), np.asarray(y) - cfg.prior_mean)
    m, s = gp.predict(pts, return_std=True)
    return m + cfg.prior_mean, s


def assert_matches(field, cfg, X, y, tol=TOL):
    m, s = sk_predict(cfg, X, y, field.grid_points())
    np.testing.assert_allclose(field.mean_grid().ravel(), m, rtol=0, atol=tol)
    # scikit-learn's std includes the WhiteKernel on the diagonal: compare the predictive std,
    # and the latent std through var = s^2 - noise.
    np.testing.assert_allclose(field.std_grid(include_noise=True).ravel(), s, rtol=0, atol=tol)
    np.testing.assert_allclose(field.var_grid().ravel(), s ** 2 - cfg.noise, rtol=0, atol=tol)


def random_data(rng, n, dup_every=7):
    X = rng.uniform(0.0, 4.6, (n, 2))
    X[::dup_every] = X[1::dup_every][: len(X[::dup_every])]  # coincident inputs, different y
    X[5] = X[4]                                            # exact duplicate (same x and y)
    y = np.clip(rng.normal(0.8, 0.3, n), 0, 1)
    y[5] = y[4]
    return X, y


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_incremental_arrivals_match_sklearn(grid, seed):
    rng = np.random.default_rng(seed)
    cfg = GpMapConfig()
    X, y = random_data(rng, 90)
    f = GpField.from_config(cfg, grid, capacity=4)  # forces several reallocations
    i = 0
    checks = 0
    while i < len(X):
        k = int(rng.integers(1, 5))
        f.add(X[i:i + k], y[i:i + k])
        i += k
        if checks < 3 and i > 20 * (checks + 1):
            assert_matches(f, cfg, X[:i], y[:i])
            checks += 1
    assert f.n == len(X)
    assert_matches(f, cfg, X, y)


def test_duplicates_with_small_noise_and_other_nu():
    rng = np.random.default_rng(3)
    g = small_grid()
    cfg = GpMapConfig(noise=1e-6, nu=2.5, length_scale=0.4, prior_mean=0.5)
    X = np.repeat(rng.uniform(0, 4, (6, 2)), 5, axis=0)  # every input five times
    y = rng.uniform(0, 1, len(X))
    f = GpField.from_config(cfg, g)
    for i in range(0, len(X), 4):
        f.add(X[i:i + 4], y[i:i + 4])
    assert np.all(np.isfinite(f.mean_grid()))
    assert_matches(f, cfg, X, y, tol=1e-6)
    f.add(X[:3], y[:3])  # the same points again, in one batch with themselves
    assert_matches(f, cfg, np.vstack([X, X[:3]]), np.concatenate([y, y[:3]]), tol=1e-6)


def test_cutoff_error_below_1e9(grid):
    """The kernel cut-off and the row bound are used (tiles and rows of V left out of updates)
    and cost < 1e-9."""
    rng = np.random.default_rng(4)
    cfg = GpMapConfig()
    assert cfg.cutoff_tol > 0 and math.isfinite(cutoff_radius(make_kernel(cfg), cfg.cutoff_tol))
    cut = GpField.from_config(cfg, grid, capacity=512)
    dense = GpField.from_config(GpMapConfig(cutoff_tol=0.0), grid, capacity=512)
    # tripods along a lawnmower plus a few random ones: realistic and adversarial positions
    centres = [(x, y) for y in np.arange(0.3, 4.5, 0.6) for x in np.arange(0.2, 4.5, 0.35)]
    centres += list(rng.uniform(0, 4.6, (30, 2)))
    partial = skipped = large = 0
    for c in centres:
        Xn = np.asarray(c) + rng.normal(0, 0.3, (3, 2))
        yn = np.where(rng.uniform(size=3) < 0.3, 0.0, 1.0) + rng.normal(0, 0.1, 3)
        cut.add(Xn, yn)
        dense.add(Xn, yn)
        u = cut.last_update
        partial += u["tiles"] < cut._nt                # tiles left out (kernel cut-off)
        if u["n"] * cut.m > DENSE_BELOW:               # V large enough for the row bound
            large += 1
            skipped += u["row_tiles"] < 0.6 * u["n"] * u["tiles"]  # rows of V left out on tiles
        assert dense.last_update["row_tiles"] == dense.last_update["n"] * dense._nt
    assert partial > len(centres) / 4 and large > 20 and skipped > large / 2
    assert np.abs(cut.mean_grid() - dense.mean_grid()).max() < 1e-9
    assert np.abs(cut.std_grid() - dense.std_grid()).max() < 1e-9
    m, s = sk_predict(cfg, dense.X, dense.values, grid.points())
    assert np.abs(cut.mean_grid().ravel() - m).max() < 1e-9
    assert np.abs(cut.std_grid(True).ravel() - s).max() < 1e-9


def test_each_update_is_within_the_row_bound(grid):
    """On a lawnmower field, one update leaves out most of V yet every entry of
    k(Xn, G) - L21 V (recovered as L22 V_new) is within 2 cutoff_tol k(0) of the full sum over
    the field's own V: the kernel cut-off plus the row bound."""
    from tercap_drake.mapping.map_scoring import lawnmower_observations
    cfg = GpMapConfig()
    obs = lawnmower_observations(load_scenario("majority_mattress"), lane=0.2, step=0.07)[:603]
    X, y = np.array([[o.x, o.y] for o in obs]), np.array([o.rho for o in obs])
    f = GpField.from_config(cfg, grid, capacity=len(X))
    for i in range(0, 600, 200):
        f.add(X[i:i + 200], y[i:i + 200])
    n = f.n
    V = f._V[:, :n].copy()
    f.add(X[n:], y[n:])
    u = f.last_update
    assert u["n"] == n and u["row_tiles"] < 0.6 * n * f._nt
    A, L22 = f.L[n:, :n], f.L[n:, n:]
    full = f.kernel(X[n:], f._G) - np.einsum("ij,tjc->itc", A, V).reshape(3, -1)
    got = np.einsum("ij,tjc->itc", L22, f._V[:, n:n + 3]).reshape(3, -1)
    err = np.abs(got - full).max()
    assert 0 < err <= 2 * cfg.cutoff_tol + 1e-14


def test_threads_give_identical_results(grid):
    rng = np.random.default_rng(11)
    X, y = rng.uniform(0, 4.6, (400, 2)), rng.uniform(0, 1, 400)
    one = GpField.from_config(GpMapConfig(threads=1), grid)
    two = GpField.from_config(GpMapConfig(threads=3), grid)
    for f in (one, two):
        f.add(X[:394], y[:394])
        f.add(X[394:397], y[394:397])  # 394 x 3 x window > the threshold: split over threads
        f.add(X[397:], y[397:])
    np.testing.assert_array_equal(one.mean_grid(), two.mean_grid())
    np.testing.assert_array_equal(one.var_grid(), two.var_grid())


def test_per_leg_map_threads_give_identical_results(grid):
    # The thesis map with fields big enough that their grid updates are split over threads
    # (threads = 2), and a batch that touches every leg: bit-identical to one thread, and each
    # leg's field still scikit-learn's GP on that leg's footfalls.
    rng = np.random.default_rng(5)
    obs = [Observation(0.01 * i, i % 6, *rng.uniform(0, 4.6, 2), rng.uniform(0, 1)) for i in range(2200)]
    maps = [StiffnessGpMap(GpMapConfig(threads=t), grid) for t in (1, 2)]
    for mp in maps:
        for o in obs[:2150]:
            mp.push(o)
        mp.process()
        for o in obs[2150:]:  # 50 arrivals, all legs
            mp.push(o)
        mp.process()
        assert mp.n_obs == 2200
    for a, b in zip(maps[0].layers(), maps[1].layers()):
        np.testing.assert_array_equal(a, b)
    X = np.array([[o.x, o.y] for o in obs if o.leg == 3])
    y = np.array([o.rho for o in obs if o.leg == 3])
    cfg = GpMapConfig()
    m, s = sk_predict(cfg, X, y, grid.points())
    np.testing.assert_allclose(maps[1].fields[3].mean_grid().ravel(), m, atol=TOL)


def test_planner_api_matches_sklearn(grid):
    rng = np.random.default_rng(5)
    cfg = GpMapConfig()
    X, y = random_data(rng, 40)
    f = GpField.from_config(cfg, grid)
    f.add(X, y)
    gp = GaussianProcessRegressor(sklearn_kernel(cfg), optimizer=None).fit(X, y - cfg.prior_mean)
    A, B = rng.uniform(0, 4.6, (5, 2)), rng.uniform(0, 4.6, (4, 2))
    _, cov = gp.predict(np.vstack([A, B]), return_cov=True)
    latent = cov - cfg.noise * np.eye(len(cov))  # sklearn's cov includes the WhiteKernel diagonal
    np.testing.assert_allclose(f.posterior_cross_covariance(A, B), latent[:5, 5:], atol=TOL)
    np.testing.assert_allclose(f.posterior_cross_covariance(A), latent[:5, :5], atol=TOL)
    m, s = f.predict(A, return_std=True, include_noise=True)
    m2, s2 = gp.predict(A, return_std=True)
    np.testing.assert_allclose(m, m2 + cfg.prior_mean, atol=TOL)
    np.testing.assert_allclose(s, s2, atol=TOL)
    Kn = f.kernel(X) + (f.noise + f.alpha) * np.eye(len(X))
    np.testing.assert_allclose(f.L @ f.L.T, Kn, atol=1e-12)
    Bm = rng.normal(size=(len(X), 3))
    np.testing.assert_allclose(f.solve(Bm), np.linalg.solve(Kn, Bm), atol=1e-9)
    np.testing.assert_allclose(f.solve_L(Bm[:, 0]), np.linalg.solve(f.L, Bm[:, 0]), atol=1e-9)
    np.testing.assert_array_equal(f.grid_points(), grid.points())
    assert f.mean_grid().shape == f.std_grid().shape == grid.shape


def test_checkpoint_rollback_is_exact(grid):
    rng = np.random.default_rng(6)
    cfg = GpMapConfig()
    X, y = random_data(rng, 30)
    f = GpField.from_config(cfg, grid, capacity=32)
    f.add(X[:20], y[:20])
    mean0, var0 = f.mean_grid().copy(), f.var_grid().copy()
    tok = f.checkpoint()
    f.add(rng.uniform(0, 4.6, (15, 2)), np.ones(15))  # fantasy footholds, forces a reallocation
    assert f.var_grid().sum() < var0.sum()
    f.rollback(tok)
    assert f.n == 20
    np.testing.assert_array_equal(f.mean_grid(), mean0)
    np.testing.assert_array_equal(f.var_grid(), var0)
    f.add(X[20:], y[20:])
    assert_matches(f, cfg, X, y)


def test_rejects_bad_input(grid):
    f = GpField.from_config(GpMapConfig(), grid)
    with pytest.raises(ValueError):
        f.add([[0.0, np.nan]], [1.0])
    with pytest.raises(ValueError):
        f.add([[0.0, 0.0]], [1.0, 2.0])
    with pytest.raises(ValueError):
        GpField.from_config(GpMapConfig(noise=0.0), grid)
    f.add(np.zeros((0, 2)), [])
    assert f.n == 0
    np.testing.assert_array_equal(f.mean_grid(), 1.0)
    np.testing.assert_array_equal(f.std_grid(), 1.0)


def test_heap_pops_in_time_order_with_latency():
    h = ObservationHeap()
    for t in [0.3, 0.1, 0.2, 0.1, 0.5]:
        h.push(Observation(t, 0, t, 0.0, 1.0, id=int(t * 10)))
    assert [o.time for o in h.pop_ready(now=0.35, latency=0.1)] == [0.1, 0.1, 0.2]
    h.push(Observation(0.15, 1, 0.0, 0.0, 1.0))  # late arrival, older than consumed ones
    assert [o.time for o in h.pop_ready(now=0.4)] == [0.15, 0.3]
    assert len(h) == 1
    assert [o.time for o in h.pop_ready()] == [0.5]


def test_map_through_heap_out_of_order_matches_sklearn(grid):
    rng = np.random.default_rng(7)
    cfg = GpMapConfig(per_leg=False)
    mp = StiffnessGpMap(cfg, grid)
    X, y = random_data(rng, 45)
    t = rng.permutation(len(X)).astype(float) * 0.01
    order = rng.permutation(len(X))  # arrival order unrelated to time
    for j, i in enumerate(order):
        mp.push(Observation(t[i], int(rng.integers(6)), X[i, 0], X[i, 1], y[i], id=j))
        if j % 10 == 9:
            mp.process(now=np.inf)
    mp.process()
    f = mp.fields[0]
    assert mp.n_obs == len(X)
    assert_matches(f, cfg, X, y)
    mean, std, leg_mean, leg_std = mp.layers()
    m, s = sk_predict(cfg, X, y, grid.points())
    np.testing.assert_allclose(mean.ravel(), np.clip(m, 0, 1), atol=TOL)
    np.testing.assert_allclose(std.ravel(), np.sqrt(s ** 2 - cfg.noise), atol=TOL)
    assert leg_mean.shape == (0,) + grid.shape


def test_per_leg_fields_and_combination():
    g = small_grid()
    rng = np.random.default_rng(8)
    cfg = GpMapConfig(latency=0.0)
    mp = StiffnessGpMap(cfg, g)
    pts = g.points()
    data = {}
    for leg in (1, 4):
        X = rng.uniform(0, 2, (12, 2)) + (0.0 if leg == 1 else 2.0)
        y = np.clip(rng.normal(0.3 if leg == 1 else 0.9, 0.2, 12), 0, 1)
        data[leg] = (X, y)
        for i in range(12):
            mp.push(Observation(0.1 * i, leg, X[i, 0], X[i, 1], y[i]))
    assert not mp.push(Observation(2.0, 2, 1.0, 1.0, math.nan))
    assert mp.process(now=0.55) == 12  # times 0.0 .. 0.5 of both legs
    mp.process()
    mean, std, leg_mean, leg_std = mp.layers()
    assert leg_mean.shape == (6,) + g.shape
    for leg, (X, y) in data.items():
        m, s = sk_predict(cfg, X, y, pts)
        np.testing.assert_allclose(leg_mean[leg].ravel(), np.clip(m, 0, 1), atol=TOL)
        np.testing.assert_allclose(leg_std[leg].ravel(), np.sqrt(s ** 2 - cfg.noise), atol=TOL)
    for leg in (0, 2, 3, 5):  # no data: prior, not rescaled into contrast
        np.testing.assert_array_equal(leg_mean[leg], 1.0)
        np.testing.assert_array_equal(leg_std[leg], 1.0)
    # BCM: where one leg is informed and the others are at the prior, the map is that leg
    v = leg_std ** 2
    only1 = ((v[4] > 1 - 1e-12) & (np.abs(mp.fields[4].mean_grid() - 1) < 1e-10)).ravel()
    assert only1.sum() > 50
    np.testing.assert_allclose(mean.ravel()[only1], leg_mean[1].ravel()[only1], atol=1e-9)
    np.testing.assert_allclose(std.ravel()[only1], leg_std[1].ravel()[only1], atol=1e-9)
    assert np.all((mean >= 0) & (mean <= 1)) and np.all(std <= 1 + 1e-12)
    eq = StiffnessGpMap(GpMapConfig(combine="equal"), g)
    for leg, (X, y) in data.items():
        eq.fields[leg].add(X, y)
    eq.version += 1
    em, es, elm, els = eq.layers()
    np.testing.assert_allclose(em, elm.mean(axis=0))
    np.testing.assert_allclose(es, np.sqrt((els ** 2).mean(axis=0)))
    snap = mp.snapshot(time=3.0)
    assert snap.n_obs == 24 and snap.version == mp.version and snap.time == 3.0
    assert snap.mean.shape == g.shape and not snap.mean.flags.writeable


def test_mattress_only_leg_shows_no_contrast():
    g = small_grid()
    rng = np.random.default_rng(9)
    mp = StiffnessGpMap(GpMapConfig(), g)
    X = rng.uniform(0, 4, (40, 2))
    mp.fields[0].add(X, np.clip(1.0 + rng.normal(0, 0.05, 40), 0, 1))  # mattress + noise
    mp.version += 1
    mean, _, leg_mean, _ = mp.layers()
    assert leg_mean[0].min() > 0.9 and mean.min() > 0.9


def test_push_measurement_filters():
    mp = StiffnessGpMap(GpMapConfig(), small_grid())
    base = dict(id=1, time=0.0, leg=2, sequence=0, x=1.0, y=1.0, K=1e4, rse=0.0, mse=0.0,
                rho=0.4, rigid=False, accepted=True)
    assert mp.push_measurement(FootholdMeasurement(**base))
    assert not mp.push_measurement(FootholdMeasurement(**{**base, "accepted": False}))
    assert not mp.push_measurement(FootholdMeasurement(**{**base, "rho": math.nan}))
    assert mp.process() == 1 and mp.fields[2].n == 1


def test_config_yaml_and_validation():
    cfg = load_typed(GpMapConfig, text="length_scale: 0.2\nnu: 2.5\nper_leg: false\n")
    assert cfg.length_scale == 0.2 and cfg.nu == 2.5 and not cfg.per_leg and cfg.noise == 0.18
    cfg = load_typed(GpMapConfig, text="latency: 0.05\nthreads: 1\ncombine: equal\n")
    assert cfg.latency == 0.05 and cfg.threads == 1 and cfg.combine == "equal"
    assert load_typed(GpMapConfig, text="latency: null\n").latency is None
    d = GpMapConfig()
    assert (d.length_scale, d.nu, d.noise, d.prior_mean, d.per_leg, d.rate_hz) == (0.16, 1.5, 0.18, 1.0, True, 250.0)
    with pytest.raises(ValueError):
        StiffnessGpMap(GpMapConfig(combine="max"), small_grid())


def write_footfalls(path, X, rho, accepted):
    from tercap_drake.runs.records import FOOTFALL_COLUMNS, CsvRecorder
    with CsvRecorder(path, FOOTFALL_COLUMNS) as rec:
        for i, ((x, y), r, a) in enumerate(zip(X, rho, accepted)):
            rec.write({"time": 0.1 * i, "leg": i % 6, "sequence": i, "x": x, "y": y, "K": 1e4,
                       "rse": 1.0, "mse": 1.0, "rho": r, "accepted": a,
                       "reject_reason": "" if a else "rse", "truth_material": "mattress",
                       "truth_rigid": False})


def test_fit_kernel_recovers_hyperparameters_and_cli(tmp_path, capsys):
    import json

    from tercap_drake.cli import main
    from tercap_drake.cli.fit_kernel import fit_kernel
    rng = np.random.default_rng(10)
    n = 300
    X = rng.uniform(0, 3.0, (n, 2))
    true = GpMapConfig(length_scale=0.3, noise=0.1)
    K = make_kernel(true)(X) + true.noise * np.eye(n)
    rho = 1.0 + np.linalg.cholesky(K) @ rng.standard_normal(n)
    accepted = np.ones(n, bool)
    accepted[::10] = False
    rho[::10] = 50.0  # rejected rows carry garbage: they must be ignored
    rho[3] = np.nan   # accepted without a score: ignored
    csv = tmp_path / "footfalls.csv"
    write_footfalls(csv, X, rho, accepted)
    fit = fit_kernel(csv, n_restarts=0)
    assert fit.n_accepted == n - 30 - 1 == fit.n_used
    assert 0.2 < fit.length_scale < 0.45 and 0.05 < fit.noise < 0.2
    assert fit.log_marginal_likelihood > fit.thesis_log_marginal_likelihood
    out = tmp_path / "fit.json"
    assert main(["fit-kernel", str(csv), "--out", str(out), "--max-points", "200"]) == 0
    text = capsys.readouterr().out
    assert "0.1600" in text and "0.1800" in text and "200 used" in text
    data = json.loads(out.read_text())
    assert data["thesis_length_scale"] == 0.16 and data["n_used"] == 200 and data["source"] == str(csv)
    assert main(["fit-kernel", str(tmp_path / "missing.csv")]) == 2
    write_footfalls(tmp_path / "few.csv", X[:3], rho[:3] * 0 + 1, [True] * 3)
    assert main(["fit-kernel", str(tmp_path / "few.csv")]) == 2
    assert "need at least 5" in capsys.readouterr().err
    (tmp_path / "other.csv").write_text("time,leg,x,y\n0.1,0,1.0,1.0\n")  # a CSV, not a footfalls.csv
    assert main(["fit-kernel", str(tmp_path / "other.csv")]) == 2
    assert "not a footfalls.csv: no column rho, accepted" in capsys.readouterr().err
