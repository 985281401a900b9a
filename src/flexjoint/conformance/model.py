"""The rigid model in plain numpy, for the laws' references (docs/extending.md, 'Its reference').

Independent of the compiled rigid-body kernels (models/rigid.py, models/ndof.py): the two-link arm of
section 6 in its closed form, every robot read from a URDF or MJCF through Pinocchio's joint-torque
regressor (``pin.computeJointTorqueRegressor``, built from the arm's joints, placements and axes).

Everything is linear in the parameter vector P (Property 3), in the robot's own coordinates: P = (p1..p5)
for the two-link arm, the 10 n inertial parameters pi for NDOF, the r base parameters pi_b for NDOF_BASE
(Y_b = Y[:, base columns], models/base_params.py).  With the Slotine-Li regressor

    Y(q, q', beta, alpha) P = M(q) alpha + C(q, q') beta + G(q)                                     (31)

M, C beta and G at any P are read off Y by linearity.  Pinocchio gives tau = M a + C(q, v) v + G; C is the
Christoffel C, whose C(q, v) w is symmetric in (v, w), so C(q, q') beta = (c(q' + beta) - c(q' - beta)) / 4
with c(v) = C(q, v) v (polarisation).

The jet (tau, tau', tau'') of the inverse dynamics along a trajectory given by q, ..., q'''' (what the
baselines take, controllers/_baseline.py) is differentiated along the quartic Taylor path with nine-point
central differences (eighth order, h = 0.02 / rate): about 1e-12 relative, two orders below the law
kernels' own five-point jet on n-DOF trees.
"""
from __future__ import annotations

import numpy as np

from .._kinds import NDOF, NDOF_BASE, TWO_LINK

#: nine-point central differences: first and second derivative (times h and h^2), s = -4h .. 4h
_D1 = np.array([1 / 280, -4 / 105, 1 / 5, -4 / 5, 0.0, 4 / 5, -1 / 5, 4 / 105, -1 / 280])
_D2 = np.array([-1 / 560, 8 / 315, -1 / 5, 8 / 5, -205 / 72, 8 / 5, -1 / 5, 8 / 315, -1 / 560])
JET_STEP = 0.02


class RigidReference:
    """M, C, G, the regressor and the inverse dynamics of ``rigid`` (a models.RigidModel) in numpy.

    ``P`` defaults to the model's own parameters everywhere; every method takes another (an estimate).
    """

    def __init__(self, rigid):
        self.rigid = rigid
        self.kind = int(rigid.kind)
        self.n = int(rigid.n)
        self.P = np.asarray(rigid.P, float)
        self.n_par = self.P.size
        mc = np.asarray(rigid.mc, float)
        if self.kind == TWO_LINK:
            self.g = float(mc[0])
        elif self.kind in (NDOF, NDOF_BASE):
            if rigid.arm is None:
                raise ValueError(f"{rigid.name}: an n-DOF model without its ArmModel (rigid.arm); build it with "
                                 "ArmModel.rigid_model")
            self._pin_setup(rigid.arm)
            if self.kind == NDOF_BASE:
                h = 3 + 16 * self.n
                r = int(mc[h])
                self.columns = mc[h + 1:h + 1 + r].astype(int)
        else:
            raise ValueError(f"{rigid.name}: no numpy reference for robot kind {self.kind}")

    # ---- Pinocchio: the arm's kinematic tree (the inertias do not enter the regressor)
    def _pin_setup(self, arm):
        import pinocchio as pin
        self._pin = pin
        model = pin.Model()
        for i in range(arm.n):
            R = np.asarray(arm.rotations[i], float).reshape(3, 3)
            p = np.asarray(arm.translations[i], float)
            jid = model.addJoint(arm.parents[i] + 1, pin.JointModelRevoluteUnaligned(np.asarray(arm.axes[i], float)),
                                 pin.SE3(R, p), arm.joint_names[i])
            model.appendBodyToJoint(jid, pin.Inertia.FromDynamicParameters(np.asarray(arm.pi[10 * i:10 * i + 10])),
                                    pin.SE3.Identity())
        model.gravity.linear = np.asarray(arm.gravity, float)
        self._model = model
        self._data = model.createData()

    def _Ypin(self, q, v, a):
        """Pinocchio's regressor in the model's coordinates: Y P = M(q) a + C(q, v) v + G(q)."""
        Y = np.array(self._pin.computeJointTorqueRegressor(self._model, self._data, q, v, a))
        return Y[:, self.columns] if self.kind == NDOF_BASE else Y

    def _two_link(self, q, qd, beta, alpha, P):
        """M(q) alpha + C(q, q') beta + G(q) of section 6 in closed form, as docs/fidelity.md,
        'Plant and section-6 model', reads it: M = [[p1 + p2 + 2 p3 c2, p2 + p3 c2], [p2 + p3 c2, p2]],
        C = p3 s2 [[-q2', -(q1' + q2')], [q1', 0]], G = g (p4 c1 + p5 c12, p5 c12)."""
        p1, p2, p3, p4, p5 = P
        c1, c2, s2, c12 = np.cos(q[0]), np.cos(q[1]), np.sin(q[1]), np.cos(q[0] + q[1])
        M = np.array([[p1 + p2 + 2 * p3 * c2, p2 + p3 * c2], [p2 + p3 * c2, p2]])
        C = p3 * s2 * np.array([[-qd[1], -(qd[0] + qd[1])], [qd[0], 0.0]])
        G = self.g * np.array([p4 * c1 + p5 * c12, p5 * c12])
        return M @ alpha + C @ beta + G

    # ---- the model
    def Y(self, q, qd, beta, alpha) -> np.ndarray:
        """The Slotine-Li regressor of (31): Y P = M(q) alpha + C(q, q') beta + G(q) (n x n_par)."""
        q, qd, beta, alpha = (np.asarray(v, float) for v in (q, qd, beta, alpha))
        if self.kind == TWO_LINK:                 # linear in P: column j is the model at P = e_j
            return np.column_stack([self._two_link(q, qd, beta, alpha, e) for e in np.eye(5)])
        z = np.zeros(self.n)
        return self._Ypin(q, z, alpha) + 0.25 * (self._Ypin(q, qd + beta, z) - self._Ypin(q, qd - beta, z))

    def _P(self, P):
        return self.P if P is None else np.asarray(P, float)

    def M(self, q, P=None) -> np.ndarray:
        z = np.zeros(self.n)
        G = self.Y(q, z, z, z) @ self._P(P)
        return np.column_stack([self.Y(q, z, z, e) @ self._P(P) - G for e in np.eye(self.n)])

    def G(self, q, P=None) -> np.ndarray:
        z = np.zeros(self.n)
        return self.Y(q, z, z, z) @ self._P(P)

    def Cv(self, q, qd, v, P=None) -> np.ndarray:
        """C(q, q') v."""
        z = np.zeros(self.n)
        return self.Y(q, qd, v, z) @ self._P(P) - self.G(q, P)

    def C(self, q, qd, P=None) -> np.ndarray:
        return np.column_stack([self.Cv(q, qd, e, P) for e in np.eye(self.n)])

    def inverse_dynamics(self, q, qd, qdd, P=None) -> np.ndarray:
        """tau = M(q) q'' + C(q, q') q' + G(q)."""
        return self.Y(q, qd, qd, qdd) @ self._P(P)

    def jet(self, q, d1, d2, d3, d4, P=None):
        """(tau, tau', tau'') of the inverse dynamics along the trajectory with q, q', q'', q''', q'''' at t."""
        q, d1, d2, d3, d4 = (np.asarray(v, float) for v in (q, d1, d2, d3, d4))
        rate = max(1.0, *np.abs(d1), *np.sqrt(np.abs(d2)), *np.cbrt(np.abs(d3)), *np.abs(d4) ** 0.25)
        h = JET_STEP / rate
        taus = []
        for k in range(-4, 5):
            s = k * h
            qs = q + s * d1 + s ** 2 / 2 * d2 + s ** 3 / 6 * d3 + s ** 4 / 24 * d4        # the quartic path
            vs = d1 + s * d2 + s ** 2 / 2 * d3 + s ** 3 / 6 * d4
            as_ = d2 + s * d3 + s ** 2 / 2 * d4
            taus.append(self.inverse_dynamics(qs, vs, as_, P))
        T = np.array(taus)
        return T[4], _D1 @ T / h, _D2 @ T / h ** 2
