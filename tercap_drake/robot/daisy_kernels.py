"""Compiled all-legs kinematics of the Daisy for the 250 Hz loop (numba).

Stage: robot (kinematics core). The same geometry as the per-leg functions of
``tercap_drake.robot.daisy`` (which stay the readable reference; tests check both agree to 1e-12), on
all six legs at once. The observer, the contact estimator and the gait controller call these at
every control tick, where numpy's per-call overhead on 6x3 arrays cost ~0.25 ms per function:
compiled, each is a few microseconds. Compiled once per machine (``cache=True`` keeps the
machine code next to this file, or in ``NUMBA_CACHE_DIR``).
"""

from __future__ import annotations

import math

import numba
import numpy as np

_JIT = dict(cache=True, nogil=True, fastmath=False)


@numba.njit(**_JIT)
def foot_positions(q, mount_angles, mount_radii, sides, l1, l2, lateral, shoulder):
    out = np.empty((6, 3))
    for i in range(6):
        th2 = sides[i] * q[3 * i + 1]
        th23 = sides[i] * (q[3 * i + 1] - q[3 * i + 2])
        x = l1 * math.cos(th2) + l2 * math.cos(th23)
        y = -sides[i] * lateral
        z = shoulder - l1 * math.sin(th2) - l2 * math.sin(th23)
        psi = mount_angles[i] + q[3 * i]
        c, s = math.cos(psi), math.sin(psi)
        out[i, 0] = mount_radii[i] * math.cos(mount_angles[i]) + c * x - s * y
        out[i, 1] = mount_radii[i] * math.sin(mount_angles[i]) + s * x + c * y
        out[i, 2] = z
    return out


@numba.njit(**_JIT)
def foot_jacobians(q, mount_angles, sides, l1, l2, lateral):
    J = np.zeros((6, 3, 3))
    for i in range(6):
        sd = sides[i]
        th2 = sd * q[3 * i + 1]
        th23 = sd * (q[3 * i + 1] - q[3 * i + 2])
        x = l1 * math.cos(th2) + l2 * math.cos(th23)
        y = -sd * lateral
        psi = mount_angles[i] + q[3 * i]
        c, s = math.cos(psi), math.sin(psi)
        dx2 = sd * (-l1 * math.sin(th2) - l2 * math.sin(th23))
        dz2 = sd * (-l1 * math.cos(th2) - l2 * math.cos(th23))
        dx3 = sd * l2 * math.sin(th23)
        dz3 = sd * l2 * math.cos(th23)
        J[i, 0, 0] = -s * x - c * y
        J[i, 1, 0] = c * x - s * y
        J[i, 0, 1], J[i, 1, 1], J[i, 2, 1] = c * dx2, s * dx2, dz2
        J[i, 0, 2], J[i, 1, 2], J[i, 2, 2] = c * dx3, s * dx3, dz3
    return J


@numba.njit(**_JIT)
def gravity_torques(q, g_B, mount_angles, mount_radii, sides, l1, shoulder, body_mass, body_com):
    """tau_g (18): torque of gravity about each joint of everything that joint carries."""
    tau = np.empty(18)
    gx, gy, gz = g_B[0], g_B[1], g_B[2]
    for i in range(6):
        sd = sides[i]
        th2 = sd * q[3 * i + 1]
        th23 = sd * (q[3 * i + 1] - q[3 * i + 2])
        psi = mount_angles[i] + q[3 * i]
        c, s = math.cos(psi), math.sin(psi)
        mx, my = mount_radii[i] * math.cos(mount_angles[i]), mount_radii[i] * math.sin(mount_angles[i])
        # body centres of mass in the yawed leg frame
        p1 = body_com[i, 0]
        c2, s2 = math.cos(th2), math.sin(th2)
        dx, dz = body_com[i, 1, 0], body_com[i, 1, 2] - shoulder
        p2 = (c2 * dx + s2 * dz, body_com[i, 1, 1], shoulder - s2 * dx + c2 * dz)
        ex, ez = l1 * c2, shoulder - l1 * s2
        rx, ry, rz = body_com[i, 2, 0] - l1, body_com[i, 2, 1], body_com[i, 2, 2] - shoulder
        c3, s3 = math.cos(th23), math.sin(th23)
        p3 = (ex + c3 * rx + s3 * rz, ry, ez - s3 * rx + c3 * rz)
        m1, m2, m3 = body_mass[i, 0], body_mass[i, 1], body_mass[i, 2]
        # mass-weighted centres in B of what joints 3, 2, 1 carry
        S3x = m3 * (mx + c * p3[0] - s * p3[1])
        S3y = m3 * (my + s * p3[0] + c * p3[1])
        S3z = m3 * p3[2]
        S2x = S3x + m2 * (mx + c * p2[0] - s * p2[1])
        S2y = S3y + m2 * (my + s * p2[0] + c * p2[1])
        S2z = S3z + m2 * p2[2]
        S1x = S2x + m1 * (mx + c * p1[0] - s * p1[1])
        S1y = S2y + m1 * (my + s * p1[0] + c * p1[1])
        S1z = S2z + m1 * p1[2]
        M3, M2, M1 = m3, m2 + m3, m1 + m2 + m3
        ay = (-s, c, 0.0)  # the leg frame's y axis in B
        for j in range(3):
            if j == 0:
                Sx, Sy, Sz, M = S1x, S1y, S1z, M1
                px, py, pz = mx, my, 0.0
                a0, a1, a2 = 0.0, 0.0, 1.0
            elif j == 1:
                Sx, Sy, Sz, M = S2x, S2y, S2z, M2
                px, py, pz = mx, my, shoulder
                a0, a1, a2 = sd * ay[0], sd * ay[1], 0.0
            else:
                Sx, Sy, Sz, M = S3x, S3y, S3z, M3
                px, py, pz = mx + c * ex, my + s * ex, ez
                a0, a1, a2 = -sd * ay[0], -sd * ay[1], 0.0
            r0, r1, r2 = Sx - M * px, Sy - M * py, Sz - M * pz
            tau[3 * i + j] = (a0 * (r1 * gz - r2 * gy) + a1 * (r2 * gx - r0 * gz) + a2 * (r0 * gy - r1 * gx))
    return tau


@numba.njit(**_JIT)
def foot_forces(J, rhs, singular_det):
    """F (6x3) solving J_i^T F_i = -rhs_i per leg (Cramer's rule); NaN where |det J| is below
    ``singular_det`` or the inputs are not finite."""
    F = np.full((6, 3), np.nan)
    for i in range(6):
        # A = J^T
        a00, a01, a02 = J[i, 0, 0], J[i, 1, 0], J[i, 2, 0]
        a10, a11, a12 = J[i, 0, 1], J[i, 1, 1], J[i, 2, 1]
        a20, a21, a22 = J[i, 0, 2], J[i, 1, 2], J[i, 2, 2]
        det = (a00 * (a11 * a22 - a12 * a21) - a01 * (a10 * a22 - a12 * a20) + a02 * (a10 * a21 - a11 * a20))
        if not abs(det) > singular_det:
            continue
        b0, b1, b2 = -rhs[3 * i], -rhs[3 * i + 1], -rhs[3 * i + 2]
        F[i, 0] = (b0 * (a11 * a22 - a12 * a21) - a01 * (b1 * a22 - a12 * b2) + a02 * (b1 * a21 - a11 * b2)) / det
        F[i, 1] = (a00 * (b1 * a22 - a12 * b2) - b0 * (a10 * a22 - a12 * a20) + a02 * (a10 * b2 - b1 * a20)) / det
        F[i, 2] = (a00 * (a11 * b2 - b1 * a21) - a01 * (a10 * b2 - b1 * a20) + b0 * (a10 * a21 - a11 * a20)) / det
    return F


@numba.njit(**_JIT)
def inverse_kinematics_clamped(p_BF, mount_angles, mount_radii, sides, l1, l2, lateral, shoulder, lo, hi):
    q = np.empty(18)
    clamped = np.zeros(6, dtype=np.bool_)
    rho_min, reach_max, reach_min = 0.05, (l1 + l2) * 0.999, 0.08
    for i in range(6):
        ca, sa = math.cos(mount_angles[i]), math.sin(mount_angles[i])
        rx = p_BF[i, 0] - mount_radii[i] * ca
        ry = p_BF[i, 1] - mount_radii[i] * sa
        pz = p_BF[i, 2]
        px = ca * rx + sa * ry
        py = -sa * rx + ca * ry
        dlat = -sides[i] * lateral
        r2 = px * px + py * py
        r2_min = dlat * dlat + rho_min * rho_min
        if r2 < r2_min:
            clamped[i] = True
            f = math.sqrt(r2_min / max(r2, 1e-12))
            px, py = px * f, py * f
        r2 = max(px * px + py * py, r2_min)
        rho = math.sqrt(r2 - dlat * dlat)
        q1 = math.atan2(py, px) - math.atan2(dlat, rho)
        h = shoulder - pz
        dist = math.hypot(rho, h)
        target = min(max(dist, reach_min), reach_max)
        if target != dist:
            clamped[i] = True
        f = target / max(dist, 1e-12)
        rho, h, dist = rho * f, h * f, target
        cphi = (dist * dist - l1 * l1 - l2 * l2) / (2 * l1 * l2)
        phi = math.acos(min(max(cphi, -1.0), 1.0))
        th2 = math.atan2(h, rho) - math.atan2(l2 * math.sin(phi), l1 + l2 * math.cos(phi))
        th23 = th2 + phi
        q2 = sides[i] * th2
        q3 = q2 - sides[i] * th23
        q1 = (q1 + math.pi) % (2 * math.pi) - math.pi
        for j, v in enumerate((q1, q2, q3)):
            k = 3 * i + j
            if v < lo[k] or v > hi[k]:
                clamped[i] = True
            q[k] = min(max(v, lo[k]), hi[k])
    return q, clamped
