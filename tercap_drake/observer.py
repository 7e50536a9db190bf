"""End-effector state observer (thesis 5.2, Fig 3, eq. 2).

Stage: perception. Turns joint-space feedback (q, v, tau: what the HEBI API reports) and the
localised base pose X_MB into Cartesian foot states:

* ``p_BF``: foot (sphere centre) positions in the body frame B by forward kinematics;
* ``p_MF``: the same in the map frame M, ``X_MB * p_BF``;
* ``v_BF``: foot velocities relative to B, ``J v``;
* ``F_B``: the force the ground exerts on each foot, in B, from the joint torques:
  ``F_B = -(J^T)^-1 (tau + tau_g)``, where ``tau_g`` is the generalized gravity force on the
  leg's own links (gravity expressed in B through X_MB's rotation). Removing the leg's weight
  is what lets a raised leg read ~0 N instead of the thesis' -7..-10 N (Tables 2, 3).

The stage sees only what a real Daisy also gives; it never reads simulator internals. A leg at a
kinematic singularity (stretched straight, e.g. all-zero joint readings before the first real
feedback) gets NaN forces rather than a division by ~0.
"""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem, ValueProducer

from tercap_drake import daisy as d

GRAVITY_M = np.array([0.0, 0.0, -d.GRAVITY])
SINGULAR_DET = 1e-6  # m^3; the nominal stance has |det J| ~ 0.03


def foot_forces(q: np.ndarray, tau: np.ndarray, R_MB: np.ndarray) -> np.ndarray:
    """F_B (6x3): ground force on each foot in B from joint torques (eq. 2, gravity removed)."""
    q = np.asarray(q, float)
    tau = np.asarray(tau, float)
    g_B = np.asarray(R_MB, float).T @ GRAVITY_M
    J = d.foot_jacobians_all(q)
    rhs = (tau + d.gravity_torques_all(q, g_B)).reshape(d.NUM_LEGS, 3, 1)
    # A stretched or folded leg (|det J| ~ 0) cannot tell its foot force from its torques: its
    # row is NaN (read as "no contact" downstream) instead of a huge, meaningless number.
    ok = np.abs(np.linalg.det(J)) > SINGULAR_DET
    F = np.full((d.NUM_LEGS, 3), np.nan)
    if np.any(ok):
        F[ok] = -np.linalg.solve(np.transpose(J[ok], (0, 2, 1)), rhs[ok])[..., 0]
    return F


def observe(q, v, tau, X_MB: RigidTransform):
    """All observer outputs at once: p_BF, p_MF, v_BF, F_B (each 6x3)."""
    q = np.asarray(q, float)
    v = np.asarray(v, float)
    R = X_MB.rotation().matrix()
    p_BF = d.foot_positions_all(q)
    J = d.foot_jacobians_all(q)
    v_BF = np.einsum("lij,lj->li", J, v.reshape(d.NUM_LEGS, 3))
    p_MF = p_BF @ R.T + X_MB.translation()
    return p_BF, p_MF, v_BF, foot_forces(q, tau, R)


class EndEffectorStateObserver(LeafSystem):
    """Inputs ``q``, ``v``, ``tau`` (18) and ``X_MB``; outputs ``p_BF``, ``p_MF``, ``v_BF``,
    ``F_B`` (18 each, leg-major 6x3). Outputs are computed on demand from the inputs and cached
    together, so one evaluation serves all four ports."""

    def __init__(self):
        super().__init__()
        self._q = self.DeclareVectorInputPort("q", d.NUM_JOINTS)
        self._v = self.DeclareVectorInputPort("v", d.NUM_JOINTS)
        self._tau = self.DeclareVectorInputPort("tau", d.NUM_JOINTS)
        self._X = self.DeclareAbstractInputPort("X_MB", AbstractValue.Make(RigidTransform()))
        inputs = {p.ticket() for p in (self._q, self._v, self._tau, self._X)}
        self._cache = self.DeclareCacheEntry(
            "observation",
            ValueProducer(allocate=lambda: AbstractValue.Make(np.zeros((4, d.NUM_LEGS, 3))),
                          calc=self._CalcObservation),
            prerequisites_of_calc=inputs)
        cache_ticket = {self._cache.ticket()}
        for k, name in enumerate(("p_BF", "p_MF", "v_BF", "F_B")):
            self.DeclareVectorOutputPort(
                name, d.NUM_JOINTS, lambda ctx, out, k=k: out.SetFromVector(
                    self._cache.Eval(ctx)[k].ravel()), prerequisites_of_calc=cache_ticket)

    def _CalcObservation(self, context, value):
        obs = observe(self._q.Eval(context), self._v.Eval(context), self._tau.Eval(context),
                      self._X.Eval(context))
        value.set_value(np.array(obs))
