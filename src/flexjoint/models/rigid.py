"""Rigid-body kernels of the link side: M(q), C(q, q') v, G(q) and the regressor Y.

Every kernel takes the *identifiable* parameter vector explicitly (array P
at offset po), so the same code evaluates the true model (true P) and the
controller's estimate (P_hat, read straight from the controller state).
The configuration's transcendental terms are computed once per evaluation
by ``rigid_trig`` (two-link: cos q1, cos q2, sin q2, cos(q1 + q2)) and read
by M, C, G and Y from that block (``tr`` at offset ``to``).
Constants that are not estimated (gravity g) come in ``mc``.  Vectors are
read at offsets of flat arrays, matrices are row-major at an offset; nothing
is allocated (see flexjoint/_layout.py for why).  Entry k of every operand is
at its offset + k S: S = 1 for one run, S = W when the batch steps W runs in
SIMD lanes (simulation/lanes.py).

The robot is chosen by an integer ``kind``; each robot adds its kernels and
one branch per dispatcher below (docs/extending.md): the paper's two-link
closed form, and n-DOF revolute trees from a URDF (models/ndof.py), with
the full or the base inertial parameters.
"""
from __future__ import annotations

import functools
import math

import numpy as np
from numba.core import types
from numba.core.errors import TypingError
from numba.extending import overload

from .._jit import njit
from .._trig import sin_cos
from .ndof import ndof_C, ndof_Cv, ndof_G, ndof_id, ndof_M, ndof_potential, ndof_trig, ndof_Y

from .._kinds import NDOF, NDOF_BASE, TWO_LINK, trig_size  # noqa: F401  (kind ids, re-exported)


# --------------------------------------------------------------------------
# Two-link arm of section 6 (docs/fidelity.md, 'Plant and section-6 model', fixes the garbled G).
# P = (p1, p2, p3, p4, p5), mc = (g,)
# --------------------------------------------------------------------------

@njit(nrt=False)
def two_link_trig(q, qo, tr, to, S=1):
    """cos q1, cos q2, sin q2, cos(q1 + q2) -> tr[to:to + 4], by the vectorisable sin_cos (flexjoint/_trig.py)."""
    q1 = q[qo]
    q2 = q[qo + S]
    s2, c2 = sin_cos(q2)
    tr[to] = sin_cos(q1)[1]
    tr[to + S] = c2
    tr[to + 2 * S] = s2
    tr[to + 3 * S] = sin_cos(q1 + q2)[1]


@njit(nrt=False)
def two_link_M(P, po, tr, to, M, mo, S=1):
    """Inertia matrix M(q) of section 6 (row-major 2 x 2 at M[mo:])."""
    c2 = tr[to + S]
    M[mo] = P[po] + P[po + S] + 2.0 * P[po + 2 * S] * c2
    M[mo + S] = P[po + S] + P[po + 2 * S] * c2
    M[mo + 2 * S] = M[mo + S]
    M[mo + 3 * S] = P[po + S]


@njit(nrt=False)
def two_link_Cv(P, po, tr, to, qd, qdo, v, vo, out, oo, S=1):
    """Centripetal-Coriolis term C(q, q') v of section 6."""
    s2 = tr[to + 2 * S]
    p3 = P[po + 2 * S]
    qd0 = qd[qdo]
    qd1 = qd[qdo + S]
    v0 = v[vo]
    v1 = v[vo + S]
    out[oo] = -p3 * qd1 * s2 * v0 - p3 * (qd0 + qd1) * s2 * v1
    out[oo + S] = p3 * qd0 * s2 * v0


@njit(nrt=False)
def two_link_C(P, po, tr, to, qd, qdo, C, co, S=1):
    """Centripetal-Coriolis matrix C(q, q') of section 6 (row-major)."""
    s2 = tr[to + 2 * S]
    p3 = P[po + 2 * S]
    C[co] = -p3 * qd[qdo + S] * s2
    C[co + S] = -p3 * (qd[qdo] + qd[qdo + S]) * s2
    C[co + 2 * S] = p3 * qd[qdo] * s2
    C[co + 3 * S] = 0.0


@njit(nrt=False)
def two_link_G(P, po, mc, mco, tr, to, out, oo, S=1):
    """Gravity vector G(q); docs/fidelity.md, 'Plant and section-6 model' (the printed G is garbled)."""
    g = mc[mco]
    c12 = tr[to + 3 * S]
    out[oo] = P[po + 3 * S] * g * tr[to] + P[po + 4 * S] * g * c12
    out[oo + S] = P[po + 4 * S] * g * c12


@njit(nrt=False)
def two_link_Y(mc, mco, tr, to, qd, qdo, beta, bo, alpha, ao, Y, yo, S=1):
    """Regressor of eqs. (31)-(32): Y(q, q', beta, alpha) P = M alpha + C(q, q') beta + G.

    ``alpha`` is the acceleration argument (q_r'' + lambda_c s for the improved
    parameterisation, q_r'' for the standard one), ``beta`` the velocity
    argument (q_r').  Rows as in docs/fidelity.md, R8; Y row-major 2 x 5 at Y[yo:].
    """
    g = mc[mco]
    c2 = tr[to + S]
    s2 = tr[to + 2 * S]
    g1 = g * tr[to]
    g12 = g * tr[to + 3 * S]
    a0 = alpha[ao]
    a1 = alpha[ao + S]
    b0 = beta[bo]
    b1 = beta[bo + S]
    qd0 = qd[qdo]
    qd1 = qd[qdo + S]
    Y[yo] = a0
    Y[yo + S] = a0 + a1
    Y[yo + 2 * S] = c2 * (2.0 * a0 + a1) - s2 * (qd1 * b0 + (qd0 + qd1) * b1)
    Y[yo + 3 * S] = g1
    Y[yo + 4 * S] = g12
    Y[yo + 5 * S] = 0.0
    Y[yo + 6 * S] = a0 + a1
    Y[yo + 7 * S] = c2 * a0 + s2 * qd0 * b0
    Y[yo + 8 * S] = 0.0
    Y[yo + 9 * S] = g12


@njit(nrt=False)
def two_link_potential(P, po, mc, mco, q, qo):
    """Gravity potential U(q) with G = dU/dq (used by the energy test and docs)."""
    g = mc[mco]
    return P[po + 3] * g * math.sin(q[qo]) + P[po + 4] * g * math.sin(q[qo] + q[qo + 1])


# --------------------------------------------------------------------------
# n-DOF trees from a URDF (models/ndof.py, models/urdf.py).
# NDOF:      P = pi (10 per body), mc = the packed tree (ndof_mc_size(n) entries).
# NDOF_BASE: P = pi_b (the r base parameters, models/base_params.py), mc = the packed tree, then r and the
#            r base columns; the kernels evaluate M, C, G with pi' = pi_b in the base columns and 0 in the
#            others, which gives exactly M, C, G of every pi with K pi = pi_b: Y pi = Y_b pi_b (B1) at every
#            (q, q', beta, alpha), and M, C, G are read off Y pi by linearity.
# The trig block of these kinds is followed by their scratch (ndof_work_size), in the same array.
# --------------------------------------------------------------------------
@njit(nrt=False)
def _scratch(n, to, S):
    """Offset of the n-DOF kernels' scratch, after the 11 n entries of the trig block proper."""
    return to + 11 * n * S


@njit(nrt=False)
def _expand(n, P, po, mc, mco, tr, to, S):
    """pi' of NDOF_BASE (pi_b in the base columns, 0 elsewhere) -> tr at the returned offset."""
    e = to + (47 * n + 6 * n * n) * S
    for k in range(10 * n):
        tr[e + k * S] = 0.0
    h = mco + (3 + 16 * n) * S
    r = int(mc[h])
    for k in range(r):
        tr[e + int(mc[h + (1 + k) * S]) * S] = P[po + k * S]
    return e


@njit(nrt=False, ir_inline=True)   # one call site per engine: inlined (flexjoint/_jit.py)
def base_Y(n, mc, mco, tr, to, qd, qdo, beta, bo, alpha, ao, Y, yo, S=1):
    """Y_b = Y[:, base columns] of (B1) (row-major n x r at Y[yo:])."""
    yf = to + (57 * n + 6 * n * n) * S
    ndof_Y(n, mc, mco, tr, to, qd, qdo, beta, bo, alpha, ao, tr, yf, tr, _scratch(n, to, S), S)
    h = mco + (3 + 16 * n) * S
    r = int(mc[h])
    for i in range(n):
        for k in range(r):
            Y[yo + (i * r + k) * S] = tr[yf + (i * 10 * n + int(mc[h + (1 + k) * S])) * S]


# --------------------------------------------------------------------------
# Dispatchers: one implementation per robot kind.  Compiled, the kind is a literal int (the engines pass it
# as one) and only that kind's implementation is compiled into the caller: numba's branch pruning does not
# fold comparisons of literal ints, so a kind branch in a compiled function would compile every robot's
# kernels into every run.  From Python (and with NUMBA_DISABLE_JIT=1) the same implementation is called.
# Every dispatcher takes the joint count n and the model constants mc; a kind ignores what it does not need.
# An unknown kind is refused when the model is built (models/two_link.py), so the kernels need no error path.
# --------------------------------------------------------------------------
def kind_value(kind) -> int:
    if isinstance(kind, types.IntegerLiteral):
        return kind.literal_value
    if isinstance(kind, (int, np.integer)):
        return int(kind)
    raise TypingError("the robot kind must be a literal int (the engines pass it as one; from Python use "
                      "_jit.call_with_kind)")


def by_kind(select):
    """A rigid-body dispatcher from ``select(kind, ...)``, which returns the implementation for that kind."""
    def dispatch(kind, *args):
        return select(kind, *args)(kind, *args)

    functools.update_wrapper(dispatch, select)
    overload(dispatch, prefer_literal=True, jit_options=dict(forceinline=True))(select)
    return dispatch


@by_kind
def rigid_trig(kind, n, mc, mco, q, qo, tr, to, S=1):
    """The configuration's transcendental terms of robot ``kind`` -> tr[to:] (once per evaluation)."""
    if kind_value(kind) == TWO_LINK:
        def impl(kind, n, mc, mco, q, qo, tr, to, S=1):
            two_link_trig(q, qo, tr, to, S)
    else:
        def impl(kind, n, mc, mco, q, qo, tr, to, S=1):
            ndof_trig(n, mc, mco, q, qo, tr, to, S)
    return impl


@by_kind
def rigid_M(kind, n, P, po, mc, mco, tr, to, M, mo, S=1):
    """M(q) of robot ``kind`` (Property 1: symmetric positive definite)."""
    k = kind_value(kind)
    if k == TWO_LINK:
        def impl(kind, n, P, po, mc, mco, tr, to, M, mo, S=1):
            two_link_M(P, po, tr, to, M, mo, S)
    elif k == NDOF:
        def impl(kind, n, P, po, mc, mco, tr, to, M, mo, S=1):
            ndof_M(n, P, po, mc, mco, tr, to, M, mo, tr, _scratch(n, to, S), S)
    else:
        def impl(kind, n, P, po, mc, mco, tr, to, M, mo, S=1):
            ndof_M(n, tr, _expand(n, P, po, mc, mco, tr, to, S), mc, mco, tr, to, M, mo, tr, _scratch(n, to, S), S)
    return impl


@by_kind
def rigid_Cv(kind, n, P, po, mc, mco, tr, to, qd, qdo, v, vo, out, oo, S=1):
    """C(q, q') v of robot ``kind``."""
    k = kind_value(kind)
    if k == TWO_LINK:
        def impl(kind, n, P, po, mc, mco, tr, to, qd, qdo, v, vo, out, oo, S=1):
            two_link_Cv(P, po, tr, to, qd, qdo, v, vo, out, oo, S)
    elif k == NDOF:
        def impl(kind, n, P, po, mc, mco, tr, to, qd, qdo, v, vo, out, oo, S=1):
            ndof_Cv(n, P, po, mc, mco, tr, to, qd, qdo, v, vo, out, oo, tr, _scratch(n, to, S), S)
    else:
        def impl(kind, n, P, po, mc, mco, tr, to, qd, qdo, v, vo, out, oo, S=1):
            ndof_Cv(n, tr, _expand(n, P, po, mc, mco, tr, to, S), mc, mco, tr, to, qd, qdo, v, vo, out, oo, tr,
                    _scratch(n, to, S), S)
    return impl


@by_kind
def rigid_C(kind, n, P, po, mc, mco, tr, to, qd, qdo, C, co, S=1):
    """C(q, q') of robot ``kind`` (Property 2: M' - 2C skew-symmetric)."""
    k = kind_value(kind)
    if k == TWO_LINK:
        def impl(kind, n, P, po, mc, mco, tr, to, qd, qdo, C, co, S=1):
            two_link_C(P, po, tr, to, qd, qdo, C, co, S)
    elif k == NDOF:
        def impl(kind, n, P, po, mc, mco, tr, to, qd, qdo, C, co, S=1):
            ndof_C(n, P, po, mc, mco, tr, to, qd, qdo, C, co, tr, _scratch(n, to, S), S)
    else:
        def impl(kind, n, P, po, mc, mco, tr, to, qd, qdo, C, co, S=1):
            ndof_C(n, tr, _expand(n, P, po, mc, mco, tr, to, S), mc, mco, tr, to, qd, qdo, C, co, tr,
                   _scratch(n, to, S), S)
    return impl


@by_kind
def rigid_G(kind, n, P, po, mc, mco, tr, to, out, oo, S=1):
    """G(q) of robot ``kind``."""
    k = kind_value(kind)
    if k == TWO_LINK:
        def impl(kind, n, P, po, mc, mco, tr, to, out, oo, S=1):
            two_link_G(P, po, mc, mco, tr, to, out, oo, S)
    elif k == NDOF:
        def impl(kind, n, P, po, mc, mco, tr, to, out, oo, S=1):
            ndof_G(n, P, po, mc, mco, tr, to, out, oo, tr, _scratch(n, to, S), S)
    else:
        def impl(kind, n, P, po, mc, mco, tr, to, out, oo, S=1):
            ndof_G(n, tr, _expand(n, P, po, mc, mco, tr, to, S), mc, mco, tr, to, out, oo, tr, _scratch(n, to, S), S)
    return impl


@by_kind
def rigid_Y(kind, n, mc, mco, tr, to, qd, qdo, beta, bo, alpha, ao, Y, yo, S=1):
    """Regressor Y(q, q', beta, alpha) of robot ``kind`` (Property 3, eq. (31))."""
    k = kind_value(kind)
    if k == TWO_LINK:
        def impl(kind, n, mc, mco, tr, to, qd, qdo, beta, bo, alpha, ao, Y, yo, S=1):
            two_link_Y(mc, mco, tr, to, qd, qdo, beta, bo, alpha, ao, Y, yo, S)
    elif k == NDOF:
        def impl(kind, n, mc, mco, tr, to, qd, qdo, beta, bo, alpha, ao, Y, yo, S=1):
            ndof_Y(n, mc, mco, tr, to, qd, qdo, beta, bo, alpha, ao, Y, yo, tr, _scratch(n, to, S), S)
    else:
        def impl(kind, n, mc, mco, tr, to, qd, qdo, beta, bo, alpha, ao, Y, yo, S=1):
            base_Y(n, mc, mco, tr, to, qd, qdo, beta, bo, alpha, ao, Y, yo, S)
    return impl


@by_kind
def rigid_id(kind, n, P, po, mc, mco, tr, to, qd, qdo, qdd, qddo, out, oo, S=1):
    """Inverse dynamics M(q) q'' + C(q, q') q' + G(q) of an n-DOF ``kind`` (recursive Newton-Euler); the
    trig block at tr[to:] computed for q.  (The two-link baselines use their closed-form jet instead.)"""
    k = kind_value(kind)
    if k == NDOF:
        def impl(kind, n, P, po, mc, mco, tr, to, qd, qdo, qdd, qddo, out, oo, S=1):
            ndof_id(n, P, po, mc, mco, tr, to, qd, qdo, qdd, qddo, out, oo, tr, _scratch(n, to, S), S)
    elif k == NDOF_BASE:
        def impl(kind, n, P, po, mc, mco, tr, to, qd, qdo, qdd, qddo, out, oo, S=1):
            ndof_id(n, tr, _expand(n, P, po, mc, mco, tr, to, S), mc, mco, tr, to, qd, qdo, qdd, qddo, out, oo, tr,
                    _scratch(n, to, S), S)
    else:
        raise TypingError("rigid_id: the two-link arm has its closed-form jet (controllers/_baseline.py)")
    return impl


@by_kind
def rigid_potential(kind, n, P, po, mc, mco, q, qo, tr, to):
    """Gravity potential of robot ``kind`` (G = dU/dq); tr: a trig block of trig_size(kind, n) entries."""
    k = kind_value(kind)
    if k == TWO_LINK:
        def impl(kind, n, P, po, mc, mco, q, qo, tr, to):
            return two_link_potential(P, po, mc, mco, q, qo)
    elif k == NDOF:
        def impl(kind, n, P, po, mc, mco, q, qo, tr, to):
            ndof_trig(n, mc, mco, q, qo, tr, to)
            return ndof_potential(n, P, po, mc, mco, tr, to, tr, _scratch(n, to, 1))
    else:
        def impl(kind, n, P, po, mc, mco, q, qo, tr, to):
            ndof_trig(n, mc, mco, q, qo, tr, to)
            return ndof_potential(n, tr, _expand(n, P, po, mc, mco, tr, to, 1), mc, mco, tr, to, tr,
                                  _scratch(n, to, 1))
    return impl


# ---- compiled entries from Python (_jit.call_with_kind): the kind and S literal, so that the kernels they
# reach get the engines' own signatures and a robot's kernels compile once for Python and the engines;
# cached like every kernel (written out: numba caches only functions defined in a file)
@njit(nrt=False)
def _entry_trig(kind, n, mc, mco, q, qo, tr, to, S=1):
    rigid_trig(kind, n, mc, mco, q, qo, tr, to, S)


@njit(nrt=False)
def _entry_M(kind, n, P, po, mc, mco, tr, to, M, mo, S=1):
    rigid_M(kind, n, P, po, mc, mco, tr, to, M, mo, S)


@njit(nrt=False)
def _entry_Cv(kind, n, P, po, mc, mco, tr, to, qd, qdo, v, vo, out, oo, S=1):
    rigid_Cv(kind, n, P, po, mc, mco, tr, to, qd, qdo, v, vo, out, oo, S)


@njit(nrt=False)
def _entry_C(kind, n, P, po, mc, mco, tr, to, qd, qdo, C, co, S=1):
    rigid_C(kind, n, P, po, mc, mco, tr, to, qd, qdo, C, co, S)


@njit(nrt=False)
def _entry_G(kind, n, P, po, mc, mco, tr, to, out, oo, S=1):
    rigid_G(kind, n, P, po, mc, mco, tr, to, out, oo, S)


@njit(nrt=False)
def _entry_Y(kind, n, mc, mco, tr, to, qd, qdo, beta, bo, alpha, ao, Y, yo, S=1):
    rigid_Y(kind, n, mc, mco, tr, to, qd, qdo, beta, bo, alpha, ao, Y, yo, S)


@njit(nrt=False)
def _entry_id(kind, n, P, po, mc, mco, tr, to, qd, qdo, qdd, qddo, out, oo, S=1):
    rigid_id(kind, n, P, po, mc, mco, tr, to, qd, qdo, qdd, qddo, out, oo, S)


@njit(nrt=False)
def _entry_potential(kind, n, P, po, mc, mco, q, qo, tr, to):
    return rigid_potential(kind, n, P, po, mc, mco, q, qo, tr, to)


for _d, _e in ((rigid_trig, _entry_trig), (rigid_M, _entry_M), (rigid_Cv, _entry_Cv), (rigid_C, _entry_C),
               (rigid_G, _entry_G), (rigid_Y, _entry_Y), (rigid_id, _entry_id),
               (rigid_potential, _entry_potential)):
    _d.entry = _e


#: robot kinds the kernels know
KINDS = {TWO_LINK: "two-link", NDOF: "n-DOF tree (URDF)", NDOF_BASE: "n-DOF tree (URDF), base parameters"}
