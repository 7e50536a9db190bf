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


@numba.njit(inline="always", **_JIT)
def _cross(a0, a1, a2, b0, b1, b2):
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@numba.njit(**_JIT)
def leg_inverse_dynamics(q, v, vdot, R_PF, p_PF, axis, mass, com, inertia, reflected):
    """``M(q) vdot + C(q, v) v`` (18) of the six 3-joint legs on a chassis held still, gravity
    off: recursive Newton-Euler along each leg (Featherstone's RNEA, body quantities in the
    joints' child frames M). Per leg ``l`` and joint ``j``: ``R_PF[l, j]``, ``p_PF[l, j]`` the
    joint's parent-side frame F in the parent's M frame (the chassis for j = 0); ``axis[l, j]``
    the unit axis in F (= in M); ``mass``, ``com`` (in M), ``inertia`` (3x3 about M's origin, in
    M) of the body the joint moves; ``reflected`` (18) the actuators' reflected rotor inertia,
    which only adds ``reflected * vdot`` (as in Drake's mass matrix). Scalar code with no
    temporaries: small numpy arrays inside a kernel cost more than the arithmetic."""
    tau = np.empty(18)
    R = np.empty((3, 3, 3))   # R[j]: body j's frame M in its parent's M frame
    kin = np.zeros((4, 9))    # row j + 1: body j's angular velocity, angular acceleration,
    #                           acceleration of its origin (row 0: the chassis, at rest)
    for leg in range(6):
        for j in range(3):
            k = 3 * leg + j
            s0, s1, s2 = axis[leg, j, 0], axis[leg, j, 1], axis[leg, j, 2]
            c, sn = math.cos(q[k]), math.sin(q[k])
            t = 1.0 - c
            # Rodrigues' rotation about s by q, after the fixed pose of F on the parent
            E = ((c + t * s0 * s0, t * s0 * s1 - sn * s2, t * s0 * s2 + sn * s1),
                 (t * s0 * s1 + sn * s2, c + t * s1 * s1, t * s1 * s2 - sn * s0),
                 (t * s0 * s2 - sn * s1, t * s1 * s2 + sn * s0, c + t * s2 * s2))
            for r in range(3):
                for col in range(3):
                    R[j, r, col] = (R_PF[leg, j, r, 0] * E[0][col] + R_PF[leg, j, r, 1] * E[1][col]
                                    + R_PF[leg, j, r, 2] * E[2][col])
            p0, p1, p2 = p_PF[leg, j, 0], p_PF[leg, j, 1], p_PF[leg, j, 2]
            w0, w1, w2 = kin[j, 0], kin[j, 1], kin[j, 2]
            a0, a1, a2 = kin[j, 3], kin[j, 4], kin[j, 5]
            x0, x1, x2 = _cross(a0, a1, a2, p0, p1, p2)
            y0, y1, y2 = _cross(w0, w1, w2, p0, p1, p2)
            z0, z1, z2 = _cross(w0, w1, w2, y0, y1, y2)
            o0, o1, o2 = kin[j, 6] + x0 + z0, kin[j, 7] + x1 + z1, kin[j, 8] + x2 + z2
            qd, qdd = v[k], vdot[k]
            Rj = R[j]
            wi0 = Rj[0, 0] * w0 + Rj[1, 0] * w1 + Rj[2, 0] * w2   # R^T w_parent
            wi1 = Rj[0, 1] * w0 + Rj[1, 1] * w1 + Rj[2, 1] * w2
            wi2 = Rj[0, 2] * w0 + Rj[1, 2] * w1 + Rj[2, 2] * w2
            g0, g1, g2 = _cross(wi0, wi1, wi2, s0 * qd, s1 * qd, s2 * qd)
            kin[j + 1, 0], kin[j + 1, 1], kin[j + 1, 2] = wi0 + s0 * qd, wi1 + s1 * qd, wi2 + s2 * qd
            for r in range(3):
                kin[j + 1, 3 + r] = Rj[0, r] * a0 + Rj[1, r] * a1 + Rj[2, r] * a2
                kin[j + 1, 6 + r] = Rj[0, r] * o0 + Rj[1, r] * o1 + Rj[2, r] * o2
            kin[j + 1, 3] += g0 + s0 * qdd
            kin[j + 1, 4] += g1 + s1 * qdd
            kin[j + 1, 5] += g2 + s2 * qdd
        f0 = f1 = f2 = n0 = n1 = n2 = 0.0   # the wrench the child body needs (about its origin)
        for j in range(2, -1, -1):
            k = 3 * leg + j
            w0, w1, w2 = kin[j + 1, 0], kin[j + 1, 1], kin[j + 1, 2]
            a0, a1, a2 = kin[j + 1, 3], kin[j + 1, 4], kin[j + 1, 5]
            o0, o1, o2 = kin[j + 1, 6], kin[j + 1, 7], kin[j + 1, 8]
            c0, c1, c2 = com[leg, j, 0], com[leg, j, 1], com[leg, j, 2]
            m = mass[leg, j]
            I = inertia[leg, j]
            # the child's wrench moved into this body's frame and to its origin
            if j < 2:
                Rc = R[j + 1]
                fc0 = Rc[0, 0] * f0 + Rc[0, 1] * f1 + Rc[0, 2] * f2
                fc1 = Rc[1, 0] * f0 + Rc[1, 1] * f1 + Rc[1, 2] * f2
                fc2 = Rc[2, 0] * f0 + Rc[2, 1] * f1 + Rc[2, 2] * f2
                e0, e1, e2 = _cross(p_PF[leg, j + 1, 0], p_PF[leg, j + 1, 1], p_PF[leg, j + 1, 2], fc0, fc1, fc2)
                nc0 = Rc[0, 0] * n0 + Rc[0, 1] * n1 + Rc[0, 2] * n2 + e0
                nc1 = Rc[1, 0] * n0 + Rc[1, 1] * n1 + Rc[1, 2] * n2 + e1
                nc2 = Rc[2, 0] * n0 + Rc[2, 1] * n1 + Rc[2, 2] * n2 + e2
            else:
                fc0 = fc1 = fc2 = nc0 = nc1 = nc2 = 0.0
            # Newton about the centre of mass, Euler about the origin (I is about the origin):
            # f = m a_cm, n = I al + w x I w + m c x a_o
            x0, x1, x2 = _cross(a0, a1, a2, c0, c1, c2)
            y0, y1, y2 = _cross(w0, w1, w2, c0, c1, c2)
            z0, z1, z2 = _cross(w0, w1, w2, y0, y1, y2)
            f0, f1, f2 = m * (o0 + x0 + z0) + fc0, m * (o1 + x1 + z1) + fc1, m * (o2 + x2 + z2) + fc2
            Iw0 = I[0, 0] * w0 + I[0, 1] * w1 + I[0, 2] * w2
            Iw1 = I[1, 0] * w0 + I[1, 1] * w1 + I[1, 2] * w2
            Iw2 = I[2, 0] * w0 + I[2, 1] * w1 + I[2, 2] * w2
            g0, g1, g2 = _cross(w0, w1, w2, Iw0, Iw1, Iw2)
            h0, h1, h2 = _cross(c0, c1, c2, o0, o1, o2)
            n0 = I[0, 0] * a0 + I[0, 1] * a1 + I[0, 2] * a2 + g0 + m * h0 + nc0
            n1 = I[1, 0] * a0 + I[1, 1] * a1 + I[1, 2] * a2 + g1 + m * h1 + nc1
            n2 = I[2, 0] * a0 + I[2, 1] * a1 + I[2, 2] * a2 + g2 + m * h2 + nc2
            tau[k] = (axis[leg, j, 0] * n0 + axis[leg, j, 1] * n1 + axis[leg, j, 2] * n2
                      + reflected[k] * vdot[k])
    return tau


@numba.njit(**_JIT)
def observe(q, v, tau, R_MB, p_MB, g_M, vdot, dynamics, R_PF, p_PF, axis, mass, com, inertia, reflected,
            mount_angles, mount_radii, sides, l1, l2, lateral, shoulder, body_mass, body_com, singular_det):
    """The observer's four outputs in one compiled pass (``perception.observer.observe``):
    ``out[0..3]`` = p_BF, p_MF, v_BF, F_B (each 6x3); ``g_M`` gravity in the map frame. With
    ``dynamics`` the legs' own inertial torques (``leg_inverse_dynamics`` on the chain
    ``R_PF .. reflected``, at ``vdot``) are removed first, unless q or v holds a NaN (then the
    quasi-static estimate)."""
    out = np.empty((4, 6, 3))
    p_BF = foot_positions(q, mount_angles, mount_radii, sides, l1, l2, lateral, shoulder)
    J = foot_jacobians(q, mount_angles, sides, l1, l2, lateral)
    g_B = R_MB.T @ g_M
    rhs = tau + gravity_torques(q, g_B, mount_angles, mount_radii, sides, l1, shoulder, body_mass, body_com)
    if dynamics and np.isfinite(q).all() and np.isfinite(v).all():
        rhs -= leg_inverse_dynamics(q, v, vdot, R_PF, p_PF, axis, mass, com, inertia, reflected)
    F = foot_forces(J, rhs, singular_det)
    for i in range(6):
        for r in range(3):
            out[0, i, r] = p_BF[i, r]
            out[1, i, r] = R_MB[r, 0] * p_BF[i, 0] + R_MB[r, 1] * p_BF[i, 1] + R_MB[r, 2] * p_BF[i, 2] + p_MB[r]
            out[2, i, r] = J[i, r, 0] * v[3 * i] + J[i, r, 1] * v[3 * i + 1] + J[i, r, 2] * v[3 * i + 2]
            out[3, i, r] = F[i, r]
    return out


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
def joint_targets(p_BF, dp, mount_angles, mount_radii, sides, l1, l2, lateral, shoulder, lo, hi, limits):
    """Joint targets for foot targets in one call: clamped IK (q, 18), then v solving J(q) v = dp,
    clipped (``joint_velocities``): the gait's ``TripodGait.joints``."""
    q, _ = inverse_kinematics_clamped(p_BF, mount_angles, mount_radii, sides, l1, l2, lateral, shoulder, lo, hi)
    J = foot_jacobians(q, mount_angles, sides, l1, l2, lateral)
    return q, joint_velocities(J, dp, limits)
