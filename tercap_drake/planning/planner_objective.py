"""The planner's objective: the map's (weighted) covariance trace after fantasy footholds.

Stage: planning (pure; thesis 7.3, eq. 12). ``LocalTrace`` computes the trace reduction from
hypothetical footholds directly (posterior cross-covariance with the grid and a k x k solve,
never a GP refit), exploiting the kernel's decay, for a whole CMA-ES generation at once (one
layer at a time for all candidates: a few batched products per layer); ``naive_trace`` is the
scikit-learn refit it is checked against. Split out of ``tercap_drake.planning.planner``, which
re-exports it.
"""

import math

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from scipy.linalg import cho_solve
from scipy.special import ndtr

from tercap_drake.mapping.gp_map import GpMapConfig, cutoff_radius, make_kernel
from tercap_drake.messages import StiffnessMap

# ------------------------------------------------------------------------- the objective

MATERN_NUS = (0.5, 1.5, 2.5)  # the Matern smoothness values with closed forms below


def _matern(r: np.ndarray, nu: float) -> np.ndarray:
    """Unit-variance Matern of the scaled distance r = d / length_scale (in place-friendly)."""
    if nu == 0.5:
        return np.exp(-r)
    if nu == 1.5:
        a = r * math.sqrt(3.0)
        return (1.0 + a) * np.exp(-a)
    if nu == 2.5:
        a = r * math.sqrt(5.0)
        return (1.0 + a + a * a / 3.0) * np.exp(-a)
    raise ValueError(f"LocalTrace supports Matern nu {', '.join(map(str, MATERN_NUS))}, got {nu}")


def _scale(nu: float, ls: float) -> float:
    """Factor on distances for :func:`_matern_scaled`: sqrt(3) / ls for Matern 3/2, else 1 / ls."""
    return (math.sqrt(3.0) if nu == 1.5 else 1.0) / ls


def _matern_scaled(a: np.ndarray, nu: float) -> np.ndarray:
    """Matern of distances already multiplied by ``_scale(nu, ls)``: for Matern 3/2 straight
    from its a = sqrt(3) d / ls, in place (``a`` is overwritten); else ``_matern`` of r = d / ls."""
    if nu != 1.5:
        return _matern(a, nu)
    e = np.negative(a)
    np.exp(e, out=e)
    a += 1.0
    a *= e
    return a


ADAPTIVE_WEIGHTS = ("level_set", "stiff")

#: The value-weighted CMA-ES planner (objective): each cell's variance weighted by how undecided
#: the map still is about it (:func:`cell_weights`). Its first name, ``adaptive``, stays an alias
#: (the thesis' "Adaptive CMA-ES" is the covariance-trace planner, ``cmaes``).
VALUE_WEIGHTED = "cmaes_value_weighted"
PLANNER_ALIASES = {"adaptive": VALUE_WEIGHTED}


def canonical_planner(kind: str) -> str:
    """A planner or objective name with its alias resolved (``adaptive`` -> ``cmaes_value_weighted``)."""
    return PLANNER_ALIASES.get(kind, kind)


def cell_weights(smap: StiffnessMap, cfg, progress: float = 1.0) -> np.ndarray | None:
    """Per-cell weights of the objective (made once per replan): None (all 1) for "cmaes".

    For "cmaes_value_weighted" (alias "adaptive"; the project's variant; tmplanner's interest threshold, thesis 8.2's
    objective that knows what it looks for), with P = Phi((threshold - mean) / std) the chance
    that a cell's rho is below ``adaptive_threshold``, i.e. stiffer than the majority terrain:

    * ``adaptive_weight = "level_set"`` (default): ``max(floor, 2 min(P, 1 - P))``, the
      ambiguity of the cell's class (level-set estimation). 1 where it is a coin toss (the rims
      of what was found, half-measured candidates), 0.62 on unexplored cells (prior mean 1,
      std 1: P = 0.31), the floor where the map is already sure, soft or stiff. The budget goes
      to where the stiff/soft call can still change, and not to the inside of a plate already
      mapped, which a weight of P would keep asking for;
    * ``"stiff"``: ``max(floor, P)``, the chance itself (cells sure to be stiff weigh most).

    ``adaptive_explore`` > 0 ramps the weights in from 1 (the thesis' objective) over the first
    ``adaptive_explore`` of the distance budget (``progress``: the share walked): explore first,
    exploit later."""
    if canonical_planner(cfg.objective) != VALUE_WEIGHTED:
        return None
    std = np.maximum(np.asarray(smap.std, float), 1e-9)
    P = ndtr((cfg.adaptive_threshold - np.asarray(smap.mean, float)) / std)
    if cfg.adaptive_weight == "level_set":
        w = np.maximum(2.0 * np.minimum(P, 1.0 - P), cfg.adaptive_floor)
    elif cfg.adaptive_weight == "stiff":
        w = np.maximum(P, cfg.adaptive_floor)
    else:
        raise ValueError(f"adaptive_weight must be one of {ADAPTIVE_WEIGHTS}, got {cfg.adaptive_weight!r}")
    if cfg.adaptive_explore > 0:
        a = min(1.0, max(0.0, progress / cfg.adaptive_explore))
        w = (1.0 - a) + a * w
    return w


def combine_var(var: np.ndarray, v0, gp: GpMapConfig) -> np.ndarray:
    """Combined latent variance of per-layer variances ``var`` (L, ...), as ``StiffnessGpMap``."""
    if not gp.per_leg:
        return var[0]
    if gp.combine == "equal":
        return var.mean(axis=0)
    floor = 1e-12 * v0
    prec = np.sum(1.0 / np.maximum(var, floor), axis=0) - (len(var) - 1) / v0
    return 1.0 / np.maximum(prec, 1.0 / v0)


def map_layers_var(smap: StiffnessMap, gp: GpMapConfig) -> np.ndarray:
    """Per-layer latent variances (L, ny, nx) of a snapshot (one layer for a single GP)."""
    std = np.asarray(smap.leg_std if gp.per_leg else smap.std, float)
    var = std ** 2 - (gp.noise if gp.std_includes_noise else 0.0)
    return np.maximum(var.reshape((-1,) + np.shape(smap.mean)), 0.0)


class LocalTrace:
    """Weighted trace of the combined map after fantasy footholds, exact up to the kernel
    cut-offs ``cell_tol`` (cells farther than where the prior kernel falls below it) and
    ``obs_tol`` (observations whose whitened kriging weight is below it). Built once per replan
    from a snapshot whose ``model`` is the live GP map (valid for its first ``leg_n_obs``
    observations per leg; ``model=None`` means no observations). Only observations within the
    cut-off of ``box`` (x0, x1, y0, y1; default the whole map) are prepared: footholds must lie
    in it. Cell arrays are the map grid padded by one window, where weights are zero."""

    def __init__(self, smap: StiffnessMap, gp: GpMapConfig | None = None, box=None,
                 weights=None, cell_tol: float = 1e-2, obs_tol: float = 3e-3):
        model = smap.model
        gp = gp or (model.cfg if model is not None else GpMapConfig())
        self.gp, self.ls, self.nu, self.obs_tol = gp, float(gp.length_scale), float(gp.nu), obs_tol
        self.sn2 = gp.noise + (model.fields[0].alpha if model is not None else 1e-10)
        gx, gy = np.asarray(smap.x, float), np.asarray(smap.y, float)
        self.res = res = float(gx[1] - gx[0])
        self.rc = cutoff_radius(make_kernel(gp), cell_tol)
        self.hw = hw = int(math.ceil((self.rc + res / math.sqrt(2)) / res))
        self.x0, self.y0 = gx[0] - hw * res, gy[0] - hw * res  # padded grid origin
        var = map_layers_var(smap, gp)
        self.v0 = v0 = 1.0  # unit-variance Matern
        w = np.ones(var.shape[1:]) if weights is None else np.asarray(weights, float)
        vcomb = combine_var(var, v0, gp)
        self.trace0 = float(np.sum(w * (vcomb + (gp.noise if gp.std_includes_noise else 0.0))))
        pad = ((hw, hw), (hw, hw))
        self.var = np.stack([np.pad(v, pad, constant_values=v0) for v in var])
        self.w, self.vcomb = np.pad(w, pad), np.pad(vcomb, pad, constant_values=v0)
        self.floor = 1e-12 * v0
        self.inv = 1.0 / np.maximum(self.var, self.floor)
        self.prec = np.sum(self.inv, 0) - (len(var) - 1) / v0
        self.box = box if box is not None else (gx[0], gx[-1], gy[0], gy[-1])
        self._buf = np.zeros(0, np.float32)  # kernel windows scattered per layer, reused
        obs = []
        for i in range(len(var)):
            n0 = smap.leg_n_obs[i] if model is not None else 0
            X = np.array(model.fields[i].X[:n0]) if n0 else np.zeros((0, 2))
            Kinv = cho_solve((np.array(model.fields[i].L[:n0, :n0]), True), np.eye(n0)) if n0 else np.zeros((0, 0))
            obs.append((X, Kinv))
        self._set_obs(obs)

    def _set_obs(self, obs) -> None:
        """Observations per layer, those near the box first, padded to a common count with far
        dummies (zero rows of K^-1); k(x, cells) of the near ones on the padded grid."""
        bx0, bx1, by0, by1 = self.box
        L, lim = len(obs), 2 * self.rc + 2 * self.res
        prepared = []
        for X, Kinv in obs:
            dx = np.maximum(0.0, np.maximum(bx0 - X[:, 0], X[:, 0] - bx1))
            dy = np.maximum(0.0, np.maximum(by0 - X[:, 1], X[:, 1] - by1))
            far = np.hypot(dx, dy) > lim
            order = np.argsort(far, kind="stable")
            prepared.append((X[order], Kinv[np.ix_(order, order)], int(np.sum(~far))))
        self.n = n = max([len(o[0]) for o in prepared] + [1])
        self.m = m = max([o[2] for o in prepared] + [1])
        self.X = np.full((L, n, 2), 1e5) + 10.0 * np.arange(n)[None, :, None]
        self.Kinv = np.zeros((L, n, n))
        self.KXR = np.zeros((L, m) + self.var.shape[1:], np.float32)
        self.n_near = [o[2] for o in prepared]
        for i, (X, Kinv, nn) in enumerate(prepared):
            self.X[i, :len(X)], self.Kinv[i, :len(X), :len(X)] = X, Kinv
            if nn:
                bw, r, c = self._windows(X[:nn])
                w = bw.shape[1]
                for j in range(nn):
                    self.KXR[i, j, r[j]:r[j] + w, c[j]:c[j] + w] = bw[j]
        self._Xs = self.X * _scale(self.nu, self.ls)

    def _windows(self, Z: np.ndarray):
        """Kernel windows (F, w, w) float32 around points Z, and their origins (rows, cols)."""
        hw, res, ls = self.hw, self.res, self.ls
        w = 2 * hw + 1  # (a point off the map gets the nearest window on the padded grid)
        r = np.clip(np.rint((Z[:, 1] - self.y0) / res).astype(int) - hw, 0, self.var.shape[1] - w)
        c = np.clip(np.rint((Z[:, 0] - self.x0) / res).astype(int) - hw, 0, self.var.shape[2] - w)
        off = np.arange(2 * hw + 1)
        s = _scale(self.nu, ls)  # distances scaled before squaring (see _matern_scaled)
        dy = (((self.y0 + res * (r[:, None] + off)) - Z[:, 1:2]) * s).astype(np.float32)
        dx = (((self.x0 + res * (c[:, None] + off)) - Z[:, 0:1]) * s).astype(np.float32)
        a = np.square(dy)[:, :, None] + np.square(dx)[:, None, :]
        np.sqrt(a, out=a)
        return _matern_scaled(a, self.nu), r, c

    def __call__(self, xy, legs) -> float:
        """Tr_w after adding footholds ``xy`` (F, 2) made by ``legs`` (F,)."""
        return float(self.batch([(xy, legs)])[0])

    def batch(self, cands) -> np.ndarray:
        """Tr_w for each candidate ``(xy, legs)`` of a list (one CMA-ES generation at a time:
        the dense algebra of all layers and candidates runs batched)."""
        xy = [np.asarray(xy, float).reshape(-1, 2) for xy, _ in cands]
        legs = [np.asarray(lg, int).reshape(-1) for _, lg in cands]
        counts = np.array([len(z) for z in xy], int)
        if not counts.sum():
            return np.full(len(cands), self.trace0)
        return self.batch_flat(np.concatenate(xy), np.concatenate(legs), counts)

    def batch_flat(self, xy, legs, counts) -> np.ndarray:
        """:meth:`batch` for footholds given flat: ``xy`` (F, 2) and ``legs`` (F,) of all
        candidates in order, ``counts`` (P,) footholds per candidate (as
        ``KinematicGait.touchdowns_many`` returns them)."""
        return self.trace0 + self._dtrace(np.asarray(xy, float).reshape(-1, 2), np.asarray(legs, int), counts)

    def _groups(self, xy, legs, counts):
        """Footholds of all candidates grouped by (layer, candidate): ``gid = layer P + cand``,
        sorted by it, with each one's slot in its group; None without footholds."""
        L, P = len(self.var), len(counts)
        if not np.sum(counts):
            return None
        leg = legs if self.gp.per_leg else np.zeros(len(xy), int)
        gid = leg * P + np.repeat(np.arange(P), counts)
        order = np.argsort(gid, kind="stable")
        gid, xy = gid[order], xy[order]
        count = np.bincount(gid, minlength=P * L)
        first = np.concatenate([[0], np.cumsum(count)[:-1]])
        return xy, gid, count, first, np.arange(len(gid)) - first[gid]

    def _weights(self, xy, gid, slot, K: int):
        """Per group (L, P): M = [Li, -Li B] (K x (K + m), float32; S = k(Z, Z) - B k(X, Z) +
        sigma_n^2 I = Li^-1 Li^-T, B the kriging weights of the group's footholds Z on the
        layer's observations; far dummies pad groups to K footholds and give zero rows), and
        which observations matter to any group of a layer (L, m); those that do not matter to
        a group (weight in Li B at most ``obs_tol``) have weight 0 in its M."""
        L, P = len(self.var), self._P
        Zp = np.full((L * P, K, 2), 2e5) + 10.0 * np.arange(K)[:, None]  # far dummies
        Zp[gid, slot] = xy
        Zp = Zp.reshape(L, P, K, 2) * _scale(self.nu, self.ls)
        A = _matern_scaled(np.sqrt((Zp[..., :, None, 0] - Zp[..., None, :, 0]) ** 2
                                   + (Zp[..., :, None, 1] - Zp[..., None, :, 1]) ** 2), self.nu)
        Zf, Xs = Zp.reshape(L, P * K, 2), self._Xs
        Kzx = _matern_scaled(np.sqrt((Zf[:, :, None, 0] - Xs[:, None, :, 0]) ** 2
                                     + (Zf[:, :, None, 1] - Xs[:, None, :, 1]) ** 2), self.nu)
        Bt = Kzx @ self.Kinv                                   # (L, P K, n) kriging weights
        A -= Bt.reshape(L, P, K, -1) @ Kzx.reshape(L, P, K, -1).transpose(0, 1, 3, 2)
        A[..., np.arange(K), np.arange(K)] += self.sn2
        Li = np.linalg.inv(np.linalg.cholesky(A))              # (L, P, K, K)
        M = np.concatenate([Li, -(Li @ Bt.reshape(L, P, K, -1)[..., :self.m])], axis=3).astype(np.float32)
        keep = np.abs(M[..., K:]).max(axis=2) > self.obs_tol    # (L, P, m)
        for i, nn in enumerate(self.n_near):
            keep[i, :, nn:] = False
        M[..., K:] *= keep[:, :, None, :]                       # weight 0 where not kept
        return M, keep.any(axis=1)

    def _dtrace(self, xy, legs, counts) -> np.ndarray:
        """Change of Tr_w per candidate (footholds flat, as :meth:`batch_flat`).

        The reduction of layer l's variance on a cell c by a group's footholds Z is
        ``|Li (k(Z, c) - B k(X, c))|^2``, computed on the group's box (the union of its
        footholds' kernel windows) with the observations that matter to the group
        (:meth:`_weights`). One layer at a time, for all candidates at once: their k(Z, c) are
        scattered into one buffer over the union of the layer's boxes, and the observations'
        k(X, c) (kept by any candidate; zero weight where a candidate does not keep one) are
        read from ``KXR`` once, so two batched products give every candidate's reduction;
        cells outside a candidate's own box are masked to zero (each candidate's value does not
        depend on the others in the batch). The layers are then combined per cell like the
        map: with the BCM rule the layers' precision changes are summed on one canvas."""
        L, P = len(self.var), len(counts)
        dtr = np.zeros(P)
        g = self._groups(xy, legs, counts)
        if g is None:
            return dtr
        xy, gid, count, first, slot = g
        K, self._P = int(count.max()), P
        M, keep = self._weights(xy, gid, slot, K)
        Kw, R, Cc = self._windows(xy)
        w = Kw.shape[1]
        real = np.nonzero(count)[0]                          # groups with footholds
        st = first[real]
        gr0, gc0 = np.minimum.reduceat(R, st), np.minimum.reduceat(Cc, st)
        gr1, gc1 = np.maximum.reduceat(R, st) + w, np.maximum.reduceat(Cc, st) + w
        glay, gcand = real // P, real % P
        layers = np.unique(glay)
        lr0, lc0 = np.minimum.reduceat(gr0, np.searchsorted(glay, layers)), np.minimum.reduceat(gc0, np.searchsorted(glay, layers))
        lr1, lc1 = np.maximum.reduceat(gr1, np.searchsorted(glay, layers)), np.maximum.reduceat(gc1, np.searchsorted(glay, layers))
        H, W = lr1 - lr0, lc1 - lc0
        Kl = count.reshape(L, P)[layers].max(axis=1)        # footholds per group, per layer
        size = P * Kl * H * W
        base = np.concatenate([[0], np.cumsum(size)[:-1]])
        if len(self._buf) < size.sum():
            self._buf = np.zeros(int(size.sum() * 1.25), np.float32)
        buf = self._buf[:int(size.sum())]
        buf.fill(0.0)
        fl = np.searchsorted(layers, gid // P)               # foothold -> index into layers
        # every window row is a run of w cells: written through a view of all runs of buf
        starts = ((base[fl] + ((gid % P) * Kl[fl] + slot) * H[fl] * W[fl] + (R - lr0[fl]) * W[fl] + Cc - lc0[fl])[:, None]
                  + np.arange(w) * W[fl][:, None])
        sliding_window_view(buf, w, writeable=True)[starts.ravel()] = Kw.reshape(-1, w)
        bcm = self.gp.per_leg and self.gp.combine != "equal"
        if bcm:
            R0, C0, R1, C1 = lr0.min(), lc0.min(), lr1.max(), lc1.max()
            canvas = np.zeros((P, R1 - R0, C1 - C0))
        # each group's own box relative to its layer's union box
        gq = np.searchsorted(layers, glay)
        own = np.stack([gr0 - lr0[gq], gr1 - lr0[gq], gc0 - lc0[gq], gc1 - lc0[gq]], axis=1)
        partial = (own[:, 0] > 0) | (own[:, 1] < H[gq]) | (own[:, 2] > 0) | (own[:, 3] < W[gq])
        gstart = np.searchsorted(glay, layers).tolist() + [len(glay)]
        for q, i in enumerate(layers.tolist()):
            h, wd, y0, x0, k = int(H[q]), int(W[q]), int(lr0[q]), int(lc0[q]), int(Kl[q])
            # rows and columns past a layer's largest group are dummies (zero): left out
            T = np.matmul(M[i, :, :k, :k], buf[base[q]:base[q] + size[q]].reshape(P, k, h * wd))
            kp = np.flatnonzero(keep[i])
            if len(kp):
                Mx = M[i][:, :k, K + kp].reshape(P * k, -1)
                T += (Mx @ self.KXR[i][kp, y0:y0 + h, x0:x0 + wd].reshape(len(kp), -1)).reshape(T.shape)
            np.square(T, out=T)
            dv = T.sum(axis=1).reshape(P, h, wd)
            # zero outside each candidate's own box (without footholds on the layer dv is 0)
            gs = slice(gstart[q], gstart[q + 1])
            if partial[gs].any():
                a, b, e, f = own[gs].T
                rows, cols = np.ones((P, h), bool), np.ones((P, wd), bool)
                rows[gcand[gs]] = (np.arange(h) >= a[:, None]) & (np.arange(h) < b[:, None])
                cols[gcand[gs]] = (np.arange(wd) >= e[:, None]) & (np.arange(wd) < f[:, None])
                dv *= rows[:, :, None] & cols[:, None, :]
            sl = (i, slice(y0, y0 + h), slice(x0, x0 + wd))
            if not bcm:
                old = self.var[sl]
                d = np.maximum(old - dv, 0.0) - old
                dtr += d.reshape(P, -1) @ self.w[sl[1:]].reshape(-1)
                continue
            d = np.subtract(self.var[sl], dv)
            np.maximum(d, self.floor, out=d)
            np.reciprocal(d, out=d)
            d -= self.inv[sl]
            canvas[:, y0 - R0:y0 - R0 + h, x0 - C0:x0 - C0 + wd] += d
        if not bcm:
            return dtr / L
        # cells no box touches give 1/prec - vcomb = 0 exactly (the same arithmetic)
        canvas += self.prec[R0:R1, C0:C1]
        np.maximum(canvas, 1.0 / self.v0, out=canvas)
        np.reciprocal(canvas, out=canvas)
        canvas -= self.vcomb[R0:R1, C0:C1]
        return canvas.reshape(P, -1) @ self.w[R0:R1, C0:C1].reshape(-1)


def naive_trace(smap: StiffnessMap, xy, legs, gp: GpMapConfig | None = None, weights=None) -> float:
    """Reference for :class:`LocalTrace`: refit scikit-learn's GaussianProcessRegressor
    (optimizer=None, the map's kernel + WhiteKernel) per leg with the fantasy footholds added,
    predict the std over the grid, combine the legs like the map and sum (weighted) std^2."""
    from sklearn.gaussian_process import GaussianProcessRegressor

    from tercap_drake.mapping.gp_map import sklearn_kernel
    model = smap.model
    gp = gp or (model.cfg if model is not None else GpMapConfig())
    G = np.stack(np.meshgrid(smap.x, smap.y), -1).reshape(-1, 2)
    shape = np.shape(smap.mean)
    xy = np.asarray(xy, float).reshape(-1, 2)
    legs = np.asarray(legs, int) if gp.per_leg else np.zeros(len(xy), int)
    var = []
    for i in range(gp.num_legs if gp.per_leg else 1):
        n0 = smap.leg_n_obs[i] if model is not None else 0
        X = np.vstack([np.asarray(model.fields[i].X[:n0]) if n0 else np.zeros((0, 2)), xy[legs == i]])
        if len(X) == 0:
            var.append(np.ones(shape))
            continue
        reg = GaussianProcessRegressor(sklearn_kernel(gp), optimizer=None).fit(X, np.zeros(len(X)))
        std = reg.predict(G, return_std=True)[1]
        var.append(np.maximum(std ** 2 - gp.noise, 0.0).reshape(shape))
    v = combine_var(np.array(var), 1.0, gp)
    w = np.ones(shape) if weights is None else np.asarray(weights, float)
    return float(np.sum(w * (v + (gp.noise if gp.std_includes_noise else 0.0))))


