"""Compiled foot-target arithmetic of the tripod gait for the control rate (numba).

Stage: locomotion (pure core; ``tercap_drake.locomotion.gait`` holds the readable logic and calls these).
Cycloid swing (eq. 16-19) and ground-fixed stance feet seen from the moving body, for all six
legs at once, and the joint velocities J^-1 pdot: the gait controller evaluates them at 240 Hz.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from tercap_drake.robot import daisy_kernels as _dk

_JIT = dict(cache=True, nogil=True)


@numba.njit(**_JIT)
def feet(p_start, step_B, turn, p_touchdown, swing, clearance, s):
    """Foot positions in B (6x3) and their rates d/ds at phase s: stance feet hold still in the
    ground while the body moves by ``s * step_B`` and turns by ``s * turn``; swing feet (``swing``
    mask) follow the cycloid from ``p_start`` to ``p_touchdown`` with ``clearance``."""
    p = np.empty((6, 3))
    dp = np.empty((6, 3))
    a = -s * turn
    c, sn = math.cos(a), math.sin(a)
    w = 2.0 * math.pi
    chi, dchi = s - math.sin(w * s) / w, 1.0 - math.cos(w * s)
    h, dh = 0.5 * (1.0 - math.cos(w * s)), 0.5 * w * math.sin(w * s)
    for i in range(6):
        if swing[i]:
            for k in range(3):
                d = p_touchdown[i, k] - p_start[i, k]
                p[i, k] = p_start[i, k] + d * chi
                dp[i, k] = d * dchi
            p[i, 2] += clearance * h
            dp[i, 2] += clearance * dh
        else:
            # (p0 - s step) rotated by R(-s turn), and its derivative in s
            x, y, z = p_start[i, 0] - s * step_B[0], p_start[i, 1] - s * step_B[1], p_start[i, 2] - s * step_B[2]
            p[i, 0] = c * x - sn * y
            p[i, 1] = sn * x + c * y
            p[i, 2] = z
            # d/ds: R(a) (-step) + dR/da * da/ds * (x, y), da/ds = -turn
            dp[i, 0] = -(c * step_B[0] - sn * step_B[1]) + turn * (sn * x + c * y)
            dp[i, 1] = -(sn * step_B[0] + c * step_B[1]) - turn * (c * x - sn * y)
            dp[i, 2] = -step_B[2]
    return p, dp


@numba.njit(**_JIT)
def joint_velocities(J, dp, limits):
    """v (18) solving J_i v_i = dp_i per leg, clipped to the joint speed limits; all zero if a
    leg's Jacobian is singular (command no velocity rather than fail)."""
    v = np.empty(18)
    for i in range(6):
        a = J[i]
        det = (a[0, 0] * (a[1, 1] * a[2, 2] - a[1, 2] * a[2, 1]) - a[0, 1] * (a[1, 0] * a[2, 2] - a[1, 2] * a[2, 0])
               + a[0, 2] * (a[1, 0] * a[2, 1] - a[1, 1] * a[2, 0]))
        if det == 0.0:
            return np.zeros(18)
        b0, b1, b2 = dp[i, 0], dp[i, 1], dp[i, 2]
        x0 = (b0 * (a[1, 1] * a[2, 2] - a[1, 2] * a[2, 1]) - a[0, 1] * (b1 * a[2, 2] - a[1, 2] * b2)
              + a[0, 2] * (b1 * a[2, 1] - a[1, 1] * b2)) / det
        x1 = (a[0, 0] * (b1 * a[2, 2] - a[1, 2] * b2) - b0 * (a[1, 0] * a[2, 2] - a[1, 2] * a[2, 0])
              + a[0, 2] * (a[1, 0] * b2 - b1 * a[2, 0])) / det
        x2 = (a[0, 0] * (a[1, 1] * b2 - b1 * a[2, 1]) - a[0, 1] * (a[1, 0] * b2 - b1 * a[2, 0])
              + b0 * (a[1, 0] * a[2, 1] - a[1, 1] * a[2, 0])) / det
        for k, x in enumerate((x0, x1, x2)):
            lim = limits[3 * i + k]
            v[3 * i + k] = min(max(x, -lim), lim)
    return v


@numba.njit(**_JIT)
def joints(p_BF, dp, mount_angles, mount_radii, sides, l1, l2, lateral, shoulder, lo, hi, limits):
    """Joint targets for foot targets in one call: clamped IK (q, 18), then v solving J(q) v = dp,
    clipped (``joint_velocities``); the gait's :meth:`TripodGait.joints`."""
    q, _ = _dk.inverse_kinematics_clamped(p_BF, mount_angles, mount_radii, sides, l1, l2, lateral, shoulder, lo, hi)
    J = _dk.foot_jacobians(q, mount_angles, sides, l1, l2, lateral)
    return q, joint_velocities(J, dp, limits)
