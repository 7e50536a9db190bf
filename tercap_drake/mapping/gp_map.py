"""GP stiffness map core: an exact, incremental Gaussian process over the arena grid.

Stage: mapping (thesis 6.1-6.3, eq. 10-11; the planner of 7.3, eq. 12, builds on it). Pure
numpy/scipy/scikit-learn, no Drake; ``tercap_drake.mapping.mapper`` wraps it in LeafSystems.

Model. ``y = f(x) + e`` with ``f ~ GP(mu0, k)``, ``k`` a scikit-learn ``Matern(length_scale,
nu)`` and ``e ~ N(0, sigma_n^2)``. The thesis' "noise kernel of length scale 0.18" is read as
scikit-learn's ``WhiteKernel(noise_level=0.18)``: ``noise_level`` is a *variance*
(sigma_n^2 = 0.18, sigma_n = 0.42). ``mu0`` (``prior_mean``) is the majority terrain, 1.0 =
mattress. Fields are in score units: rho = 0 rigid, 1 as soft as the reference mattress.

Exactness. :class:`GpField` keeps the lower Cholesky factor ``L`` of ``K(X, X) + sigma_n^2 I``
(+ scikit-learn's default jitter ``alpha = 1e-10``), ``beta = L^-1 (y - mu0)`` and
``V = L^-1 K(X, grid)`` (n x cells). Adding k points appends k rows to each (triangular solve
against the existing factor, k x k Cholesky of the Schur complement; no refactoring), then
updates the grid mean (``+ V_new^T beta_new``) and latent variance (``- sum V_new^2``) with a
rank-k update. The new rows ``V_new = L22^-1 (k(Xn, grid) - L21 V)`` are the posterior
cross-covariance between the new points and the grid (scaled by ``L22^-1``), which decays with
distance like the kernel. Two cut-offs, both at ``cutoff_tol`` (1e-12 by default, relative to
``k(0)``; ``cutoff_tol = 0`` disables both and gives the dense computation):

* the grid is cut in tiles (``band_rows`` x ``TILE_COLUMNS`` = 12 x 12 cells); a tile gets new
  rows only if a new point's prior kernel exceeds ``cutoff_tol`` on it (within
  ``cutoff_radius``, 2.87 m for the thesis kernel) or a row of ``L21 V`` is needed there;
  elsewhere ``V_new`` is zero;
* each row j of ``V`` keeps its largest magnitude on every tile, ``T[t, j] = max |V_jg|``
  (made once, with the row). Row j contributes at most ``max_i |L21_ij| T[t, j]`` to a cell
  of tile t; on each tile the rows are left out whose bounds add up to at most
  ``cutoff_tol k(0)`` (see ``GpField._plan``). So every entry of ``L21 V`` is within
  ``cutoff_tol k(0)`` of the full sum: a bound, not an estimate. At n = 1000 lawnmower
  footholds an update reads about a third of ``V``.

``tests/test_gp_map.py`` measures the resulting error in mean and std against the dense
computation and scikit-learn (< 1e-9). Cells are stored band-major (bands of grid rows, x-major
inside a band) and ``V`` tile-major (``V[t, j]`` = row j on tile t, contiguous), so the rows a
tile needs are contiguous pieces. Coincident and duplicate inputs are fine: the Schur complement
is at least ``sigma_n^2`` (``noise`` must be > 0).

Speed. An update costs O(n^2 k) for the triangular solve and, for ``L21 V``, one small GEMM per
tile over the rows it needs (read as a contiguous span of rows when they fill most of it, else
gathered into a buffer that stays in cache), which dominates: it is bound by reading ``V``
(74 MB at n = 1000). BLAS runs single-threaded inside the field (multi-threaded OpenBLAS
busy-waits and is erratic on a shared machine); tiles are spread over ``threads`` Python threads
instead, each tile made by one thread with the same calls, so results are bit-identical for
any thread count. ``benchmarks/gp_map.py`` times it (and the dense product in the same run).

Reported std. ``GpField.std_grid()`` is the latent std of f (what the map and planner want);
``std_grid(include_noise=True)`` adds ``sigma_n^2`` first, which is what scikit-learn's
``predict(return_std=True)`` returns when the WhiteKernel is part of its kernel.

Planner API (cheap per replan, all in the map frame, grid cells row-major ``(ny, nx)``):

* ``field.kernel`` (noise-free sklearn kernel), ``field.noise`` (sigma_n^2), ``field.X`` (n x 2),
  ``field.L`` (n x n view of the factor), ``field.solve_L(B)`` = L^-1 B,
  ``field.solve(B)`` = (K + sigma_n^2 I)^-1 B, ``field.grid_points()`` (cells x 2, row-major),
  ``field.mean_grid()``, ``field.var_grid()``, ``field.std_grid()``;
* ``field.posterior_cross_covariance(A, B)`` = k(A,B) - k(A,X)(K + sigma_n^2 I)^-1 k(X,B), and
  ``field.predict(A)`` for arbitrary point sets (cost O(n^2 (|A| + |B|)));
* ``field.checkpoint()`` / ``field.rollback(token)``: add fantasy observations (the thesis' mock
  k = 1.0 footholds) with ``add``, read ``var_grid()``, then undo in O(cells) -- the cheap way to
  evaluate eq. 12 for a candidate path.

:class:`StiffnessGpMap` is the thesis' map: one field per leg (normalised = per-leg mean clipped
into [0, 1]: rho is already a score made with the leg's own scale t_k, so no min/max rescaling
that would turn mattress-only noise into contrast), combined into one layer, fed through a
time-ordered :class:`ObservationHeap`. See its docstring for the combination rule.
"""

import dataclasses
import heapq
import itertools
import math
import typing

import numpy as np
from scipy.linalg import solve_triangular
from scipy.linalg.lapack import dtrtrs
from sklearn.gaussian_process.kernels import Kernel, Matern, WhiteKernel
from threadpoolctl import ThreadpoolController

from tercap_drake.config import MAX_RATE_HZ, field
from tercap_drake.messages import FootholdMeasurement, StiffnessMap, frozen_array

THESIS_LENGTH_SCALE = 0.16
THESIS_NOISE = 0.18
_BLAS = ThreadpoolController()
_POOL: list = []  # one shared ThreadPoolExecutor, made on first use
COMBINES = ("bcm", "equal")  # GpMapConfig.combine: how the per-leg layers are combined
TILE_COLUMNS = 12  # a tile is band_rows x TILE_COLUMNS cells (144 by default), contiguous
GATHER_BELOW = 0.8  # a tile's rows are gathered when they fill less of their span than this
SKIP_LEVEL = 16.0  # first try at the per-row bound (x tol / n) below which rows are skipped
DENSE_ABOVE = 0.75  # one batched product over all rows when this share of them is needed
DENSE_BELOW = 3_000_000  # ... or when V holds at most this many values (n x cells): then the
                         # per-tile bookkeeping costs more than it saves


def _run_parallel(tasks) -> None:
    """Run callables, the first in this thread and the others in the shared pool."""
    if len(tasks) == 1:
        return tasks[0]()
    if not _POOL or _POOL[0]._max_workers < len(tasks) - 1:
        from concurrent.futures import ThreadPoolExecutor
        _POOL[:] = [ThreadPoolExecutor(len(tasks) - 1, thread_name_prefix="gp_map")]
    futures = [_POOL[0].submit(t) for t in tasks[1:]]
    tasks[0]()
    for f in futures:
        f.result()


def _limited(method):
    """Run a GpField method with single-threaded BLAS: the updates are rank-k products that
    stream memory, and multi-threaded OpenBLAS busy-waits (10x slower on a loaded machine);
    :meth:`GpField._grid_update` spreads the big product over Python threads instead."""
    def wrapper(self, *args, **kw):
        with _BLAS.limit(limits=1, user_api="blas"):
            return method(self, *args, **kw)
    wrapper.__name__, wrapper.__doc__ = method.__name__, method.__doc__
    return wrapper


def _lower_solve(L: np.ndarray, B: np.ndarray) -> np.ndarray:
    """L^-1 B for a small lower-triangular L (k x k); k = 1 is a division."""
    if len(L) == 1:
        return B / L[0, 0]
    return solve_triangular(L, B, lower=True, check_finite=False)


def _solve_rank_k(L22: np.ndarray, C: np.ndarray, beta: np.ndarray):
    """V = L22^-1 C (k x cells) and the mean and variance changes V^T beta, sum_i V_i^2.

    For small k by forward substitution row by row (elementwise, so every cell's result is
    the same whichever cells it is computed with)."""
    k = len(L22)
    if k > 4:
        V = _lower_solve(L22, C)
        return V, (V * beta[:, None]).sum(axis=0), (V * V).sum(axis=0)
    V = np.empty_like(C)
    dm, dv = np.zeros(C.shape[1]), np.zeros(C.shape[1])
    for i in range(k):
        v = V[i]
        np.copyto(v, C[i])
        for j in range(i):
            v -= L22[i, j] * V[j]
        v /= L22[i, i]
        dm += beta[i] * v
        dv += v * v
    return V, dm, dv


@dataclasses.dataclass
class GpMapConfig:
    """GP stiffness map settings (thesis 6.2-6.3 defaults)."""
    length_scale: float = field(THESIS_LENGTH_SCALE, rule="positive", max=100.0)  # Matern length scale [m]
    nu: float = field(1.5, rule="positive")                            # Matern smoothness (0.5, 1.5, 2.5, inf, ...)
    noise: float = field(THESIS_NOISE, rule="positive", max=100.0)                # WhiteKernel noise_level = sigma_n^2 (a variance)
    prior_mean: float = field(1.0, rule="in [0, 1]")                    # majority terrain score (1.0 = mattress)
    per_leg: bool = True                       # one GP per leg (thesis); False: one GP, all legs
    combine: str = "bcm"                       # per-leg combination: "bcm" or "equal" (thesis)
    rate_hz: float = field(250.0, rule="positive", max=MAX_RATE_HZ)                     # mapper update rate
    threads: int = field(2, rule="at least 1", max=256)                           # threads for the grid update (1 = none)
    latency: float | None = None               # heap: None applies all queued each tick, else
                                               # only those with time <= now - latency
    cutoff_tol: float = field(1e-12, rule="non-negative")                  # kernel cut-off (relative); 0 = dense, no cut-off
    std_includes_noise: bool = False           # report predictive std of an observation instead
    num_legs: int = 6


def make_kernel(cfg: GpMapConfig) -> Kernel:
    """The noise-free kernel of the map (sklearn ``Matern``); noise is ``cfg.noise``."""
    return Matern(length_scale=cfg.length_scale, nu=cfg.nu)


def sklearn_kernel(cfg: GpMapConfig) -> Kernel:
    """Matern + WhiteKernel, the kernel scikit-learn's GaussianProcessRegressor would use."""
    return make_kernel(cfg) + WhiteKernel(noise_level=cfg.noise)


def cutoff_radius(kernel: Kernel, tol: float) -> float:
    """Distance beyond which ``kernel(0, d) <= tol * kernel(0, 0)`` along x and y (inf if tol<=0).

    Assumes a stationary kernel that decays monotonically with distance (Matern, RBF)."""
    if tol <= 0:
        return math.inf
    zero = np.zeros((1, 2))
    k0 = float(kernel.diag(zero)[0])
    ls = np.max(np.atleast_1d(getattr(kernel, "length_scale", 1.0)))
    d = np.linspace(0.0, 200.0 * ls, 20001)
    radius = 0.0
    for axis in (0, 1):
        pts = np.zeros((len(d), 2))
        pts[:, axis] = d
        kv = kernel(zero, pts)[0] / k0
        above = np.nonzero(kv > tol)[0]
        radius = max(radius, d[min(above[-1] + 1, len(d) - 1)] if len(above) else 0.0)
    return float(radius)


class GpField:
    """One exact incremental GP on a rectilinear grid (``x``: nx centres, ``y``: ny centres)."""

    def __init__(self, kernel: Kernel, noise: float, x, y, prior_mean: float = 0.0,
                 cutoff_tol: float = 1e-12, alpha: float = 1e-10, capacity: int = 256,
                 band_rows: int = 12, threads: int = 2):
        if not noise > 0:
            raise ValueError(f"noise variance must be positive, got {noise}")
        self.kernel = kernel
        self.noise = float(noise)
        self.alpha = float(alpha)
        self.threads = max(int(threads), 1)
        self.prior_mean = float(prior_mean)
        self.grid_x = np.asarray(x, float)
        self.grid_y = np.asarray(y, float)
        self.cutoff_tol = float(cutoff_tol)
        self.cutoff_radius = cutoff_radius(kernel, cutoff_tol)
        nx, ny = len(self.grid_x), len(self.grid_y)
        self.shape = (ny, nx)
        # Band-major internal cell order: band b = rows [r0, r1); inside, x-major then row.
        # Tiles are runs of ``ts`` consecutive internal cells (padded at the end with copies of
        # the last cell, whose values are never read).
        order = []
        for r0 in range(0, ny, band_rows):
            order += [r * nx + c for c in range(nx) for r in range(r0, min(r0 + band_rows, ny))]
        self.m = nx * ny
        self._ts = ts = band_rows * TILE_COLUMNS
        self._nt = nt = -(-self.m // ts)
        padded = np.concatenate([order, np.full(nt * ts - self.m, order[-1])]).astype(int)
        self._nat_to_int = np.argsort(np.array(order))
        self._G = self.grid_points()[padded]
        Gt = self._G.reshape(nt, ts, 2)
        self._box_lo, self._box_hi = Gt.min(axis=1), Gt.max(axis=1)  # (nt, 2) tile boxes
        self._prior_var = kernel.diag(self._G)
        self._theta0 = self.cutoff_tol * float(self._prior_var.max())
        self._mean = np.full(len(self._G), self.prior_mean)
        self._var = self._prior_var.copy()
        self.n = 0
        self.version = 0
        self._changes = 0  # counts every add and rollback (grid cache key)
        self._cache = (-1, None, None)
        self.last_update = {}  # the last add's tiles, (row, tile) products and n before it
        self._cap = 0
        self._reserve(max(int(capacity), 1))

    # ------------------------------------------------------------------ storage
    def _reserve(self, need: int) -> None:
        if need <= self._cap:
            return
        cap = max(need, 2 * self._cap)
        n = self.n
        X, r, beta = np.zeros((cap, 2)), np.zeros(cap), np.zeros(cap)
        L = np.zeros((cap, cap), order="F")
        V = np.zeros((self._nt, cap, self._ts))  # tile-major: V[t, j] = row j on tile t
        T = np.zeros((self._nt, cap))            # T[t, j] = max |V[t, j]|
        if n:
            X[:n], r[:n], beta[:n] = self._X[:n], self._r[:n], self._beta[:n]
            L[:n, :n] = self._L[:n, :n]
            V[:, :n], T[:, :n] = self._V[:, :n], self._T[:, :n]
        self._X, self._r, self._beta, self._L, self._V, self._T, self._cap = X, r, beta, L, V, T, cap
        self._bufs = []  # gather buffers (one per thread), sized to the capacity

    def _in_window(self, Xn: np.ndarray) -> np.ndarray:
        """Tiles (bool, nt) with a cell within cutoff_radius of a point of Xn."""
        R = self.cutoff_radius
        if not math.isfinite(R):
            return np.ones(self._nt, bool)
        d = np.maximum(0.0, np.maximum(self._box_lo[:, None] - Xn[None], Xn[None] - self._box_hi[:, None]))
        return (np.einsum("tkd,tkd->tk", d, d) <= R * R).any(axis=1)

    # ------------------------------------------------------------------ updates
    @_limited
    def add(self, X_new, y_new) -> None:
        """Condition on observations ``y_new`` (k,) at ``X_new`` (k, 2); exact rank-k update."""
        Xn = np.atleast_2d(np.asarray(X_new, float))
        yn = np.atleast_1d(np.asarray(y_new, float))
        if Xn.shape[1] != 2 or len(Xn) != len(yn):
            raise ValueError(f"expected X (k, 2) and y (k,), got {Xn.shape} and {yn.shape}")
        if not (np.isfinite(Xn).all() and np.isfinite(yn).all()):
            raise ValueError("observations must be finite")
        k, n = len(Xn), self.n
        if k == 0:
            return
        self._reserve(n + k)
        rn = yn - self.prior_mean
        S = self.kernel(Xn) + (self.noise + self.alpha) * np.eye(k)
        if n:
            L21T = self.solve_L(self.kernel(self._X[:n], Xn))  # (n, k)
            S -= L21T.T @ L21T
            rhs = rn - L21T.T @ self._beta[:n]
        else:
            rhs = rn
        L22 = np.linalg.cholesky(S) if k > 1 else np.sqrt(S)
        if not np.all(np.isfinite(L22)):
            raise np.linalg.LinAlgError("Schur complement is not positive definite")
        beta_new = _lower_solve(L22, rhs)
        A = np.ascontiguousarray(L21T.T) if n else None
        self._grid_update(Xn, A, L22, beta_new)
        self._X[n:n + k] = Xn
        self._r[n:n + k] = rn
        self._beta[n:n + k] = beta_new
        if n:
            self._L[n:n + k, :n] = L21T.T
        self._L[n:n + k, n:n + k] = L22
        self.n = n + k
        self.version += 1
        self._changes += 1

    def _plan(self, Xn, A):
        """Which tiles get new rows of V, and which old rows of V each of them needs.

        Row j of ``A V`` contributes at most ``P[t, j] = a_j T[t, j]`` (``a_j = max_i |A_ij|``)
        to a cell of tile t. On each tile the rows are skipped whose bounds sum to at most
        ``tol = cutoff_tol k(0)``: those with ``P <= SKIP_LEVEL tol / n`` if their sum stays
        within tol, else those with ``P <= tol / n``; so no entry of ``A V`` changes by more
        than tol. A tile is updated if a row is needed there or the prior kernel of a new point
        exceeds cutoff_tol on it. Returns the tiles and, unless every row is used (also for a
        small V, see ``DENSE_BELOW``), the needed rows ``rows[off[t]:off[t + 1]]`` of each tile
        t (ascending)."""
        n = self.n
        inwin = self._in_window(Xn)
        if A is None or self._theta0 == 0.0:
            return np.flatnonzero(inwin), None, None
        P = self._T[:, :n] * np.abs(A).max(axis=0)
        need = P > SKIP_LEVEL * self._theta0 / n
        over = np.flatnonzero(np.where(need, 0.0, P).sum(axis=1) > self._theta0)
        need[over] = P[over] > self._theta0 / n
        cnt = np.count_nonzero(need, axis=1)
        tiles = np.flatnonzero(inwin | (cnt > 0))
        if n * self.m <= DENSE_BELOW:
            return tiles, None, None
        off = np.zeros(self._nt + 1, int)
        np.cumsum(cnt, out=off[1:])
        return tiles, np.nonzero(need)[1], off

    def _grid_update(self, Xn, A, L22, beta_new) -> None:
        """New rows of V on the tiles of :meth:`_plan`, and the rank-k mean and variance
        updates: ``V_new = L22^-1 (k(Xn, G) - A V)`` (A = L21, k x n).

        ``A V`` is the one O(n x cells) step, bound by reading V: on each tile it is one small
        GEMM over the rows that the tile needs, read as their span of contiguous rows when
        they fill most of it, else gathered first (into a buffer that stays in cache). When
        nearly every row is needed everywhere, batched products over runs of adjacent tiles.
        Tiles are spread over ``threads`` Python threads (BLAS itself runs single-threaded);
        each tile is made by one thread with the same calls, so results do not depend on it."""
        n, k, ts, nt = self.n, len(Xn), self._ts, self._nt
        tiles, rows, off = self._plan(Xn, A)
        if len(tiles) == 0:
            self.last_update = {"tiles": 0, "row_tiles": 0, "n": n}
            return
        if rows is not None:
            cnt = off[tiles + 1] - off[tiles]
            pad = np.append(rows, 0)  # a valid index where a tile needs no row
            first = pad[off[tiles]]
            span = np.where(cnt > 0, pad[off[tiles + 1] - 1] + 1 - first, 0)
            hull = cnt >= GATHER_BELOW * span
            work = np.where(hull, span, cnt)
        if rows is None or work.sum() >= DENSE_ABOVE * n * len(tiles):
            rows, work = None, np.full(len(tiles), n)  # batched products over runs of tiles
        self.last_update = {"tiles": len(tiles), "row_tiles": int(work.sum()), "n": n}
        groups = [np.arange(len(tiles))]
        if self.threads > 1 and work.sum() * k * ts > 3_000_000:  # split by work, in order
            cuts = np.searchsorted(np.cumsum(work + 1), np.linspace(0, work.sum() + len(work), self.threads + 1)[1:-1])
            groups = [g for g in np.split(groups[0], cuts) if len(g)]
        while len(self._bufs) < len(groups):
            self._bufs.append(np.empty((self._cap, ts)))
        if rows is not None:
            Ar = A[:, rows]
            plan = list(zip(tiles.tolist(), off[tiles].tolist(), cnt.tolist(), first.tolist(),
                            span.tolist(), hull.tolist()))
        G3, mean2, var2 = self._G.reshape(nt, ts, 2), self._mean.reshape(nt, ts), self._var.reshape(nt, ts)

        def run(g, buf):
            sel = tiles[g]
            C = np.zeros((len(sel), k, ts))
            if A is not None and rows is None:
                cut = [0, *(np.flatnonzero(np.diff(sel) != 1) + 1).tolist(), len(sel)]
                for a, b in zip(cut[:-1], cut[1:]):
                    np.matmul(A, self._V[sel[a]:sel[b - 1] + 1, :n], out=C[a:b])
            elif A is not None:
                for i, (t, o, c, j0, w, contiguous) in enumerate(plan[g[0]:g[-1] + 1]):
                    if contiguous and c:
                        np.dot(A[:, j0:j0 + w], self._V[t, j0:j0 + w], out=C[i])
                    elif c:
                        sub = np.take(self._V[t], rows[o:o + c], axis=0, out=buf[:c], mode="clip")
                        np.dot(Ar[:, o:o + c], sub, out=C[i])
            c = self.kernel(Xn, G3[sel].reshape(-1, 2))
            c -= C.transpose(1, 0, 2).reshape(k, -1)
            Vn, dm, dv = _solve_rank_k(L22, c, beta_new)
            Vt = Vn.reshape(k, len(sel), ts)
            self._V[sel, n:n + k] = Vt.transpose(1, 0, 2)
            self._T[sel, n:n + k] = np.abs(Vt).max(axis=2).T
            mean2[sel] += dm.reshape(-1, ts)
            var2[sel] -= dv.reshape(-1, ts)

        _run_parallel([lambda g=g, b=b: run(g, b) for g, b in zip(groups, self._bufs)])

    def checkpoint(self) -> tuple:
        """A token to undo later ``add`` calls with :meth:`rollback` (cost O(cells))."""
        return (self.n, self.version, self._mean.copy(), self._var.copy())

    def rollback(self, token: tuple) -> None:
        n0, version, mean, var = token
        if n0 > self.n:
            raise ValueError("checkpoint is newer than the field")
        self._V[:, n0:self.n] = 0.0
        self._T[:, n0:self.n] = 0.0
        self._L[n0:self.n, :self.n] = 0.0
        self.n, self.version = n0, version
        self._mean[:], self._var[:] = mean, var
        self._changes += 1

    # ------------------------------------------------------------------ access
    @property
    def X(self) -> np.ndarray:
        return self._X[:self.n]

    @property
    def values(self) -> np.ndarray:
        """Observed values y (n,), prior mean included."""
        return self._r[:self.n] + self.prior_mean

    @property
    def L(self) -> np.ndarray:
        """Lower Cholesky factor of K(X, X) + (noise + alpha) I (a read-only view)."""
        v = self._L[:self.n, :self.n]
        v.flags.writeable = False
        return v

    def solve_L(self, B) -> np.ndarray:
        """L^-1 B for B (n, k) or (n,)."""
        B = np.asarray(B, float)
        if self.n == 0:
            return B.copy()
        vec = B.ndim == 1
        out, info = dtrtrs(self._L[:, :self.n], np.asfortranarray(B.reshape(self.n, -1)), lower=1)
        if info != 0:
            raise np.linalg.LinAlgError(f"triangular solve failed (info {info})")
        return out[:, 0] if vec else out

    def solve(self, B) -> np.ndarray:
        """(K(X, X) + sigma_n^2 I)^-1 B."""
        Z = self.solve_L(B)
        if self.n == 0:
            return Z
        out, _ = dtrtrs(self._L[:, :self.n], np.asfortranarray(Z.reshape(self.n, -1)), lower=1, trans=1)
        return out[:, 0] if np.ndim(B) == 1 else out

    def grid_points(self) -> np.ndarray:
        """(ny*nx, 2) cell centres, row-major (y outer), like ``MapGrid.points``."""
        X, Y = np.meshgrid(self.grid_x, self.grid_y)
        return np.column_stack([X.ravel(), Y.ravel()])

    def _to_grid(self, v: np.ndarray) -> np.ndarray:
        return v[self._nat_to_int].reshape(self.shape)

    def _grids(self) -> tuple[np.ndarray, np.ndarray]:
        """(mean, latent variance) on the grid, read-only, cached until the next change."""
        if self._cache[0] != self._changes:
            mean, var = self._to_grid(self._mean), np.maximum(self._to_grid(self._var), 0.0)
            mean.flags.writeable = var.flags.writeable = False
            self._cache = (self._changes, mean, var)
        return self._cache[1], self._cache[2]

    def mean_grid(self) -> np.ndarray:
        """Posterior mean on the grid (ny, nx), read-only."""
        return self._grids()[0]

    def var_grid(self, include_noise: bool = False) -> np.ndarray:
        """Latent posterior variance on the grid (ny, nx), read-only; + sigma_n^2 with noise."""
        v = self._grids()[1]
        return v + self.noise if include_noise else v

    def std_grid(self, include_noise: bool = False) -> np.ndarray:
        return np.sqrt(self.var_grid(include_noise))

    def prior_var_grid(self) -> np.ndarray:
        return self._to_grid(self._prior_var)

    @_limited
    def posterior_cross_covariance(self, A, B=None) -> np.ndarray:
        """k(A,B) - k(A,X)(K + sigma_n^2 I)^-1 k(X,B) (latent f); B defaults to A."""
        A = np.atleast_2d(np.asarray(A, float))
        same = B is None
        B = A if same else np.atleast_2d(np.asarray(B, float))
        kab = self.kernel(A, B)
        if self.n == 0:
            return kab
        VA = self.solve_L(self.kernel(self._X[:self.n], A))
        VB = VA if same else self.solve_L(self.kernel(self._X[:self.n], B))
        return kab - VA.T @ VB

    @_limited
    def predict(self, A, return_std: bool = False, include_noise: bool = False):
        """Posterior mean (and latent std, or predictive with include_noise) at points A."""
        A = np.atleast_2d(np.asarray(A, float))
        if self.n == 0:
            mean, var = np.full(len(A), self.prior_mean), self.kernel.diag(A)
        else:
            VA = self.solve_L(self.kernel(self._X[:self.n], A))
            mean = self.prior_mean + VA.T @ self._beta[:self.n]
            var = np.maximum(self.kernel.diag(A) - np.einsum("ij,ij->j", VA, VA), 0.0)
        if not return_std:
            return mean
        return mean, np.sqrt(var + (self.noise if include_noise else 0.0))

    @classmethod
    def from_config(cls, cfg: GpMapConfig, grid, **kw) -> "GpField":
        return cls(make_kernel(cfg), cfg.noise, grid.x, grid.y, prior_mean=cfg.prior_mean,
                   cutoff_tol=cfg.cutoff_tol, threads=cfg.threads, **kw)


# ---------------------------------------------------------------------- observation heap

class Observation(typing.NamedTuple):
    time: float
    leg: int
    x: float
    y: float
    rho: float
    id: int = 0


class ObservationHeap:
    """Time-ordered heap of pending observations (thesis 6.3: "time-ordered observation heaps").

    ``pop_ready(now, latency)`` removes and returns, oldest first, every observation with
    ``time <= now - latency``; that is what "consumed" means (the map pops with ``now = inf``,
    i.e. everything queued, unless ``GpMapConfig.latency`` is set). An observation that arrives late
    (its time is older than ones already consumed) is still applied, at the next pop, in time
    order among the pending ones; the exact GP posterior does not depend on the order, so the
    heap only fixes a deterministic processing order. Ties keep push order."""

    def __init__(self):
        self._h: list = []
        self._count = itertools.count()

    def push(self, obs: Observation) -> None:
        heapq.heappush(self._h, (float(obs.time), next(self._count), obs))

    def pop_ready(self, now: float = math.inf, latency: float = 0.0) -> list[Observation]:
        out = []
        while self._h and self._h[0][0] <= now - latency:
            out.append(heapq.heappop(self._h)[2])
        return out

    def __len__(self) -> int:
        return len(self._h)


# ---------------------------------------------------------------------- the stiffness map

class GpFieldView(typing.NamedTuple):
    """A field's observations as a planner reads them (``StiffnessGpMap.planner_view``)."""
    X: np.ndarray
    L: np.ndarray
    alpha: float
    n: int


class GpModelView(typing.NamedTuple):
    """A light, picklable stand-in for :class:`StiffnessGpMap` in a map snapshot sent to a
    planner process: ``cfg`` and ``fields`` as the planner objective reads them."""
    cfg: GpMapConfig
    fields: tuple


class StiffnessGpMap:
    """Per-leg GP stiffness map with a combined layer (thesis 6.2, last paragraph).

    ``per_leg`` (default): one :class:`GpField` per leg, fed with that leg's rho; each leg's
    mean is clipped into [0, 1] ("normalised": rho is already a per-leg score, see module doc).
    Combination (``combine``) over legs, per cell:

    * ``"bcm"`` (default): Bayesian committee machine, ``1/v = sum_l 1/v_l - (L-1)/v0`` and
      ``m = mu0 + v sum_l (m_l - mu0)/v_l`` (then clipped into [0, 1]). Legs have equal standing
      and each counts by the information its own data give at the cell: a leg with no data
      nearby has ``m_l = mu0, v_l = v0`` and drops out exactly, so the map is not diluted
      towards the prior by legs that never stepped there; with one informed leg the map is that
      leg's posterior; with no data it is the prior.
    * ``"equal"``: the thesis read literally, ``m = mean_l m_l``; legs without data count with
      the prior mean (dilution), ``v = mean_l v_l``.

    ``per_leg = False``: one GP over all legs; the leg layers are then empty (0, ny, nx).
    """

    def __init__(self, cfg: GpMapConfig, grid, capacity: int = 64):
        if cfg.combine not in COMBINES:
            raise ValueError(f"combine must be one of {COMBINES}, got {cfg.combine!r}")
        self.cfg = cfg
        self.x, self.y = np.asarray(grid.x, float), np.asarray(grid.y, float)
        n_fields = cfg.num_legs if cfg.per_leg else 1
        self.fields = [GpField.from_config(cfg, grid, capacity=capacity) for _ in range(n_fields)]
        self.heap = ObservationHeap()
        self.version = 0
        self._cache_version = -1
        self._cache = None

    @property
    def n_obs(self) -> int:
        return sum(f.n for f in self.fields)

    def push(self, obs: Observation) -> bool:
        """Queue one observation; returns False (and ignores it) if rho or x, y is not finite."""
        if not (math.isfinite(obs.rho) and math.isfinite(obs.x) and math.isfinite(obs.y)):
            return False
        if not 0 <= obs.leg < self.cfg.num_legs:
            raise ValueError(f"leg {obs.leg} out of range")
        self.heap.push(obs)
        return True

    def push_measurement(self, m: FootholdMeasurement) -> bool:
        """Queue an accepted measurement with finite rho (others are ignored)."""
        return bool(m.accepted) and self.push(Observation(m.time, m.leg, m.x, m.y, m.rho, m.id))

    def process(self, now: float = math.inf) -> int:
        """Apply the queued observations that are due (all of them when ``latency`` is None,
        else those with time <= now - latency), oldest first; returns how many."""
        lat = self.cfg.latency
        ready = self.heap.pop_ready(math.inf if lat is None else now, lat or 0.0)
        groups: dict[int, list[Observation]] = {}
        for o in ready:  # time order is kept inside each leg's batch
            groups.setdefault(o.leg if self.cfg.per_leg else 0, []).append(o)
        for f, obs in sorted(groups.items()):
            self.fields[f].add([[o.x, o.y] for o in obs], [o.rho for o in obs])
        if ready:
            self.version += 1
        return len(ready)

    def layers(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(mean, std, leg_mean, leg_std) on the grid; cached per version."""
        if self._cache_version == self.version:
            return self._cache
        cfg = self.cfg
        noisy = cfg.std_includes_noise
        means = np.array([np.clip(f.mean_grid(), 0.0, 1.0) for f in self.fields])
        var = np.array([f.var_grid() for f in self.fields])
        if not cfg.per_leg:
            mean, v = means[0], var[0]
            leg_mean = leg_std = np.zeros((0,) + mean.shape)
        else:
            leg_mean, leg_std = means, np.sqrt(var + (cfg.noise if noisy else 0.0))
            if cfg.combine == "equal":
                mean, v = means.mean(axis=0), var.mean(axis=0)
            else:
                v0 = self.fields[0].prior_var_grid()
                floor = 1e-12 * v0
                prec = np.sum(1.0 / np.maximum(var, floor), axis=0) - (len(var) - 1) / v0
                v = 1.0 / np.maximum(prec, 1.0 / v0)
                mu0 = cfg.prior_mean
                mean = np.clip(mu0 + v * np.sum((means - mu0) / np.maximum(var, floor), axis=0), 0.0, 1.0)
        std = np.sqrt(v + (cfg.noise if noisy else 0.0))
        self._cache = (mean, std, leg_mean, leg_std)
        self._cache_version = self.version
        return self._cache

    def planner_view(self) -> "GpModelView":
        """What a planner reads of this map (per field: the observed points, the Cholesky factor
        and the jitter; the configuration), without the grid caches: a snapshot sent to a planner
        process pickles this instead of the live map (with the grids, ~1 MB instead of ~35 MB)."""
        return GpModelView(self.cfg, tuple(
            GpFieldView(np.array(f.X[:f.n]), np.array(f.L[:f.n, :f.n]), f.alpha, f.n) for f in self.fields))

    def snapshot(self, time: float = 0.0) -> StiffnessMap:
        """The current map as an immutable :class:`StiffnessMap` message; ``model`` is this map
        (live: it keeps growing), ``leg_n_obs`` the per-field counts at the snapshot."""
        mean, std, leg_mean, leg_std = self.layers()
        return StiffnessMap(x=frozen_array(self.x), y=frozen_array(self.y), mean=frozen_array(mean),
                            std=frozen_array(std), leg_mean=frozen_array(leg_mean),
                            leg_std=frozen_array(leg_std), n_obs=self.n_obs, version=self.version,
                            time=float(time), model=self, leg_n_obs=tuple(f.n for f in self.fields))
