"""Rigid-body kernels of the link side: M(q), C(q, q') v, G(q) and the regressor Y.

Every kernel takes the *identifiable* parameter vector ``P`` explicitly, so the
same code evaluates the true model (true P) and the controller's estimate
(P_hat).  Model-fixed constants that are not estimated (gravity g) come in
``mc``.  The robot is chosen by an integer ``kind``; each robot adds its own
kernels and one branch in the dispatchers below (see docs/extending.md).

All kernels write into caller-owned arrays and allocate nothing, so that the
simulation loop runs allocation-free (STYLE.md, Pinocchio's model/data split).
"""
from __future__ import annotations

import math

from .._jit import njit

#: kind id of the two-link arm of the paper's section 6 (ref. [23]).
TWO_LINK = 0


# --------------------------------------------------------------------------
# Two-link arm of section 6 (SPEC section 1 fixes the garbled G).
# P = (p1, p2, p3, p4, p5), mc = (g,)
# --------------------------------------------------------------------------
@njit
def two_link_M(P, q, out):
    """Inertia matrix M(q) of section 6."""
    c2 = math.cos(q[1])
    out[0, 0] = P[0] + P[1] + 2.0 * P[2] * c2
    out[0, 1] = P[1] + P[2] * c2
    out[1, 0] = out[0, 1]
    out[1, 1] = P[1]


@njit
def two_link_Cv(P, q, qd, v, out):
    """Centripetal-Coriolis term C(q, q') v of section 6."""
    s2 = math.sin(q[1])
    p3 = P[2]
    out[0] = -p3 * qd[1] * s2 * v[0] - p3 * (qd[0] + qd[1]) * s2 * v[1]
    out[1] = p3 * qd[0] * s2 * v[0]


@njit
def two_link_C(P, q, qd, out):
    """Centripetal-Coriolis matrix C(q, q') of section 6."""
    s2 = math.sin(q[1])
    p3 = P[2]
    out[0, 0] = -p3 * qd[1] * s2
    out[0, 1] = -p3 * (qd[0] + qd[1]) * s2
    out[1, 0] = p3 * qd[0] * s2
    out[1, 1] = 0.0


@njit
def two_link_G(P, mc, q, out):
    """Gravity vector G(q); SPEC section 1 (the seed's G is garbled)."""
    g = mc[0]
    c12 = math.cos(q[0] + q[1])
    out[0] = P[3] * g * math.cos(q[0]) + P[4] * g * c12
    out[1] = P[4] * g * c12


@njit
def two_link_Y(mc, q, qd, beta, alpha, out):
    """Regressor of eqs. (31)-(32): Y(q, q', beta, alpha) P = M alpha + C(q, q') beta + G.

    ``alpha`` is the acceleration argument (q_r'' + lambda_c s for the improved
    parameterisation, q_r'' for the standard one), ``beta`` the velocity
    argument (q_r').  Rows as in SPEC section 4.
    """
    g = mc[0]
    c2 = math.cos(q[1])
    s2 = math.sin(q[1])
    g1 = g * math.cos(q[0])
    g12 = g * math.cos(q[0] + q[1])
    out[0, 0] = alpha[0]
    out[0, 1] = alpha[0] + alpha[1]
    out[0, 2] = c2 * (2.0 * alpha[0] + alpha[1]) - s2 * (qd[1] * beta[0] + (qd[0] + qd[1]) * beta[1])
    out[0, 3] = g1
    out[0, 4] = g12
    out[1, 0] = 0.0
    out[1, 1] = alpha[0] + alpha[1]
    out[1, 2] = c2 * alpha[0] + s2 * qd[0] * beta[0]
    out[1, 3] = 0.0
    out[1, 4] = g12


@njit
def two_link_potential(P, mc, q):
    """Gravity potential U(q) with G = dU/dq (used by the energy test and docs)."""
    g = mc[0]
    return P[3] * g * math.sin(q[0]) + P[4] * g * math.sin(q[0] + q[1])


# --------------------------------------------------------------------------
# Dispatchers: one branch per robot kind.
# --------------------------------------------------------------------------
@njit
def rigid_M(kind, P, q, out):
    """M(q) of robot ``kind`` (Property 1: symmetric positive definite)."""
    if kind == TWO_LINK:
        two_link_M(P, q, out)
    else:
        raise ValueError("unknown rigid model kind")


@njit
def rigid_Cv(kind, P, q, qd, v, out):
    """C(q, q') v of robot ``kind``."""
    if kind == TWO_LINK:
        two_link_Cv(P, q, qd, v, out)
    else:
        raise ValueError("unknown rigid model kind")


@njit
def rigid_C(kind, P, q, qd, out):
    """C(q, q') of robot ``kind`` (Property 2: M' - 2C skew-symmetric)."""
    if kind == TWO_LINK:
        two_link_C(P, q, qd, out)
    else:
        raise ValueError("unknown rigid model kind")


@njit
def rigid_G(kind, P, mc, q, out):
    """G(q) of robot ``kind``."""
    if kind == TWO_LINK:
        two_link_G(P, mc, q, out)
    else:
        raise ValueError("unknown rigid model kind")


@njit
def rigid_Y(kind, mc, q, qd, beta, alpha, out):
    """Regressor Y(q, q', beta, alpha) of robot ``kind`` (Property 3, eq. (31))."""
    if kind == TWO_LINK:
        two_link_Y(mc, q, qd, beta, alpha, out)
    else:
        raise ValueError("unknown rigid model kind")


@njit
def rigid_potential(kind, P, mc, q):
    """Gravity potential of robot ``kind``."""
    if kind == TWO_LINK:
        return two_link_potential(P, mc, q)
    raise ValueError("unknown rigid model kind")
