"""Compiled foot-target arithmetic of the tripod gait for the control rate (numba).

Stage: locomotion (pure core; ``tercap_drake.locomotion.gait`` holds the readable logic and calls these).
Cycloid swing (eq. 16-19) and ground-fixed stance feet seen from the moving body, for all six
legs at once: the gait controller evaluates them at 240 Hz. (The joint targets for the feet, IK
and J^-1 pdot, are ``tercap_drake.robot.daisy_kernels.joint_targets``: numba's cache of a kernel
checks only its own file, so a kernel calling another file's kernels would keep stale copies.)
"""

from __future__ import annotations

import math

import numba
import numpy as np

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
