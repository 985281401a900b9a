r"""n-DOF rigid-body dynamics of a revolute-joint tree, and its Slotine-Li regressor, as compiled kernels.

The robot comes from a URDF (models/urdf.py, ``ArmModel``) packed into two
flat float64 arrays, as every kernel of the package takes its operands:

- ``mc`` (the model constants, ``ndof_mc_size(n) = 3 + 16 n`` entries):
  the gravity vector g (3, base frame), then per joint i (block at 3 + 16 i):
  parent index (as a float, -1 for the base), the rotation R0_i (9, row-major)
  and the translation p_i (3) of joint i's frame in its parent's frame at
  q_i = 0 (Pinocchio's ``jointPlacements[i]``), and the unit joint axis a_i
  (3) in joint i's own frame.  Joints are numbered parents first
  (parent(i) < i), as Pinocchio numbers them.
- ``P`` (the inertial parameters, 10 n entries): per body i, in joint i's
  frame, pi_i = (m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz),
  the order of Pinocchio's ``Inertia.toDynamicParameters`` (I is the
  rotational inertia about the joint frame's origin: I = I_C + m S(c)^T S(c)).
  The kernels take P as an argument, so they evaluate the true model and a
  controller's estimate pi_hat alike.

As in models/rigid.py, the configuration's transcendental terms are computed
once per evaluation (``ndof_trig``: sin q_i, cos q_i and the rotation R_i(q)
of each joint, ``ndof_trig_size(n) = 11 n`` entries) and read by the other
kernels; scratch comes in as a work array of ``ndof_work_size(n) = 36 n +
6 n^2`` entries (layout in :func:`ndof_work_size`).  Nothing is allocated; entry
k of every operand is at its offset + k S (S = 1 for one run, the lane count
in the batch engine's SIMD lanes).  The loops run over range(n): compiled for
a literal n (``_jit.call_literal``) they have constant trip counts.

Notation (Featherstone, *Rigid Body Dynamics Algorithms*, 2008, ch. 2-6;
Pinocchio's conventions).  A spatial motion is m = (m_l, m_a) (linear part
first, at the frame's origin), a spatial force f = (f_l, f_a) (force, moment
about the origin).  Everything of body i is in joint i's frame.  Joint i's
frame sits in its parent lambda(i)'s at x_lambda = R_i x_i + p_i with

    R_i(q_i) = R0_i Rot(a_i, q_i),
    Rot(a, q) = cos q 1 + sin q [a]x + (1 - cos q) a a^T            (N1, Rodrigues)

and its motion subspace is S_i = (0, a_i).  The transforms are

    iXl m  = (R^T (m_l + m_a x p), R^T m_a)                          (N2, motion, parent -> child)
    lXi* f = (R f_l, R f_a + p x R f_l)                              (N3, force, child -> parent)
    m x n  = (m_a x n_l + m_l x n_a, m_a x n_a)                      (N4, motion cross product)
    m x* f = (m_a x f_l, m_l x f_l + m_a x f_a)                      (N5, force cross product)
    I m    = (m m_l + m_a x h, h x m_l + I m_a),  h = m c            (N6, spatial inertia at the origin)

Algorithms
----------
M(q), the composite-rigid-body algorithm (Featherstone, Table 6.2): with
I^c_i = I_i + sum over children j of lXj* I^c_j jXl,

    F = I^c_i S_i = (a_i x h^c_i, I^c_i a_i),  M_ii = a_i . F_a     (M1)
    F <- lXj* F, j <- lambda(j), M_ij = M_ji = a_j . F_a            (M2, up the ancestors j of i)
    I^c_lambda += lXi* I^c_i iXl:  m' = m, h' = R h + m p,
    I' = R I R^T + m (|p|^2 1 - p p^T) + 2 (p . h_r) 1 - (p h_r^T + h_r p^T), h_r = R h   (M3)

(M3 is the parallel-axis theorem in the parameters: I about the new origin is
I_C + m S(c')^T S(c') with c' = p + R c, and no division by m appears.)

The two-velocity Newton-Euler recursion.  With the body velocities
v_i = J_i(q) q' and w_i = J_i(q) beta (J_i the body Jacobian of body i),

    v_i = iXl v_l + S_i q'_i,  w_i = iXl w_l + S_i beta_i                    (E1)
    a_i = iXl a_l + S_i alpha_i + w_i x S_i q'_i,  a_0 = (-g, 0)            (E2)
    u_i = a_i + 1/2 v_i x w_i                                                (E3)
    f_i = I_i u_i + 1/2 (v_i x* I_i w_i + w_i x* I_i v_i)                    (E4)
    tau_i = S_i^T f_i = a_i . f_i,a;  f_lambda += lXi* f_i                   (E5)

gives tau = M(q) alpha + C(q, q') beta + G(q), with C the Christoffel
(Christoffel-consistent) Coriolis matrix.  For beta = q' it is the ordinary
recursive Newton-Euler algorithm (Featherstone, Table 5.1: then u = a and
f = I a + v x* I v), i.e. the inverse dynamics; with alpha = 0 it is
C(q, q') beta + G, and without a_0 = -g it is C(q, q') beta alone.

Why (E1)-(E5) give the Christoffel C.  Differentiating w_i = J_i(q) beta at
fixed beta along the motion, d/dt(iXl) = -(S_i q'_i) x iXl gives (E2)'s
velocity term: a_i - J_i alpha - (gravity) = J_i'(q') beta, where J_i' is the
time derivative of J_i along q'.  Summing over the bodies, (E1)-(E5) compute

    C(q, q') beta = sum_i J_i^T [ I_i J_i'(q') beta + B_i(v_i) w_i ],
    B_i(v) w = 1/2 ( v x* I_i w + w x* I_i v + I_i (v x w) ).           (E6)

(a) C(q, q') q' is the Newton-Euler c(q, q'): B_i(v) v = v x* I_i v.
(b) B_i(v) is skew for every v: the matrix of w -> v x* I w + I (v x w) is
    v x* I + I (v x) = X - X^T with X = I (v x) (as v x* = -(v x)^T), and the
    map w -> w x* f is skew since x . (w x* f) = f . (x x w).  Since I_i is
    constant in its body's frame, M' = sum_i (J_i'^T I_i J_i + J_i^T I_i J_i'),
    so M' - 2C = sum_i (J_i'^T I_i J_i - J_i^T I_i J_i') - 2 sum_i J_i^T B_i J_i
    is skew: Property 2, M' = C + C^T.
(c) C(q, x) y = C(q, y) x for all x, y: with the body-Jacobian columns
    S^_k = iXk S_k, J_i'(x) y = sum_{k<j} S^_k y_k x S^_j x_j over pairs of
    ancestors k of j of i, so J_i'(x) y - J_i'(y) x = -(J_i x) x (J_i y) and
    J_i'(x) y + 1/2 (J_i x) x (J_i y) = u_i is symmetric in (x, y); the rest of
    (E4) is symmetric by sight.
The C with (b) and (c) is unique: the difference D of two such is a trilinear
form d(z, x, y) = z^T D(x) y symmetric in (x, y) and antisymmetric in (z, y),
and such a form vanishes (d(z,x,y) = d(z,y,x) = -d(x,y,z) = -d(x,z,y) =
d(y,z,x) = d(y,x,z) = -d(z,x,y)).  The Christoffel-symbol C, C_kj = sum_i
Gamma_kji q'_i with Gamma_kji = 1/2 (dM_kj/dq_i + dM_ki/dq_j - dM_ij/dq_k),
has (b) and (c), so it is this one.  Pinocchio documents its
``computeCoriolisMatrix`` only by c(q, q') = C(q, q') q'; a C with that
property alone is not unique (add any skew S(q') with S(q') q' = 0), so
tests/test_ndof.py checks it: Pinocchio's C equals the C assembled from the
Christoffel symbols of Pinocchio's exact dM/dq (from its RNEA derivatives),
and ours equals both to 1e-10 (measured: about 1e-15), with (b) and (c).
So C(q, q') beta here is exactly Pinocchio's ``computeCoriolisMatrix(q, q') @ beta``.

The Slotine-Li regressor (Slotine and Li, 1987; Niemeyer and Slotine, 1991,
who compute M q_r'' + C q_r' + G by a Newton-Euler recursion on two
velocities): f_i of (E4) is linear in pi_i, f_i = Phi_i pi_i, and tau_j =
(S^_j)^T f_i summed over the bodies i in joint j's subtree, with S^_j = iXj S_j
the column of body i's Jacobian (computed by (N2) down the tree, (Y0)).  So

    Y[j, 10 i : 10 i + 10] = (S^_j)^T Phi_i  (j = i or an ancestor of i), else 0   (Y1)

and the columns of Phi_i, from (E4) with I_i = each basis inertia, are

    m:           (a_l + v_a x w_l, 0)                                                 (Y2)
    h = m c_k:   f_l = u_a x e_k + 1/2 (w_a v_a,k + v_a w_a,k) - (v_a . w_a) e_k,
                 f_a = e_k x u_l + 1/2 (w_a v_l,k + v_a w_l,k - w_l v_a,k - v_l w_a,k)   (Y3)
    I_E:         (0, E u_a + 1/2 (v_a x E w_a + w_a x E v_a))                        (Y4)

(E the symmetric basis matrices in the order xx, xy, yy, xz, yz, zz; (Y3) by
the vector triple products).  Then Y pi = M alpha + C beta + G exactly, with
the same C, and for beta = q' Y is Pinocchio's ``computeJointTorqueRegressor``.
"""
from __future__ import annotations

from .._jit import njit
from .._trig import sin_cos


def ndof_mc_size(n: int) -> int:
    """Entries of the packed model constants: gravity (3) and 16 per joint (module docstring)."""
    return 3 + 16 * n


def ndof_trig_size(n: int) -> int:
    """Entries of the configuration block that :func:`ndof_trig` writes: per joint sin, cos and R (9)."""
    return 11 * n


def ndof_work_size(n: int) -> int:
    """Scratch entries the kernels need: 36 n + 6 n^2.

    Layout (entries, times the stride S): v [0, 6n), w [6n, 12n), a [12n, 18n),
    f [18n, 24n) (6 per body: linear, angular), composite inertias [24n, 34n)
    (10 per body), a unit vector [34n, 35n) and a column [35n, 36n) for
    :func:`ndof_C`, and the body-Jacobian columns S^_j of each body i [36n,
    36n + 6 n^2) (6 per pair (i, j)) for :func:`ndof_Y`.
    """
    return 36 * n + 6 * n * n


# --------------------------------------------------------------------------
# 3-vector helpers (inlined: tuples of floats, no allocation)
# --------------------------------------------------------------------------
@njit(nrt=False)
def _cross(a0, a1, a2, b0, b1, b2):
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@njit(nrt=False)
def _ld3(X, o, S):
    return X[o], X[o + S], X[o + 2 * S]


@njit(nrt=False)
def _st3(X, o, S, x0, x1, x2):
    X[o] = x0
    X[o + S] = x1
    X[o + 2 * S] = x2


@njit(nrt=False)
def _ldR(tr, o, S):
    """The 9 entries of a row-major rotation at tr[o:]."""
    return (tr[o], tr[o + S], tr[o + 2 * S], tr[o + 3 * S], tr[o + 4 * S], tr[o + 5 * S],
            tr[o + 6 * S], tr[o + 7 * S], tr[o + 8 * S])


@njit(nrt=False)
def _Rx(R, x0, x1, x2):
    """R x."""
    return (R[0] * x0 + R[1] * x1 + R[2] * x2, R[3] * x0 + R[4] * x1 + R[5] * x2,
            R[6] * x0 + R[7] * x1 + R[8] * x2)


@njit(nrt=False)
def _RTx(R, x0, x1, x2):
    """R^T x."""
    return (R[0] * x0 + R[3] * x1 + R[6] * x2, R[1] * x0 + R[4] * x1 + R[7] * x2,
            R[2] * x0 + R[5] * x1 + R[8] * x2)


@njit(nrt=False)
def _inertia(P, b, S, xl0, xl1, xl2, xa0, xa1, xa2):
    """I x of (N6) for body parameters pi at P[b:] (10 entries): (m x_l + x_a x h, h x x_l + I x_a)."""
    m = P[b]
    h0 = P[b + S]
    h1 = P[b + 2 * S]
    h2 = P[b + 3 * S]
    Ixx = P[b + 4 * S]
    Ixy = P[b + 5 * S]
    Iyy = P[b + 6 * S]
    Ixz = P[b + 7 * S]
    Iyz = P[b + 8 * S]
    Izz = P[b + 9 * S]
    c0, c1, c2 = _cross(xa0, xa1, xa2, h0, h1, h2)
    d0, d1, d2 = _cross(h0, h1, h2, xl0, xl1, xl2)
    return (m * xl0 + c0, m * xl1 + c1, m * xl2 + c2,
            d0 + Ixx * xa0 + Ixy * xa1 + Ixz * xa2,
            d1 + Ixy * xa0 + Iyy * xa1 + Iyz * xa2,
            d2 + Ixz * xa0 + Iyz * xa1 + Izz * xa2)


@njit(nrt=False)
def _jbase(mco, i, S):
    """Offset of joint i's block in mc."""
    return mco + (3 + 16 * i) * S


# --------------------------------------------------------------------------
# Configuration: sin, cos and R_i(q) of every joint (once per evaluation)
# --------------------------------------------------------------------------
@njit(nrt=False)
def ndof_trig(n, mc, mco, q, qo, tr, to, S=1):
    """sin q_i, cos q_i and R_i(q_i) = R0_i Rot(a_i, q_i) (N1) -> tr[to + 11 i S ...] for every joint."""
    for i in range(n):
        b = _jbase(mco, i, S)
        ax = mc[b + 13 * S]
        ay = mc[b + 14 * S]
        az = mc[b + 15 * S]
        s, c = sin_cos(q[qo + i * S])
        t = 1.0 - c
        # Rot(a, q) of (N1)
        E00 = c + t * ax * ax
        E01 = t * ax * ay - s * az
        E02 = t * ax * az + s * ay
        E10 = t * ax * ay + s * az
        E11 = c + t * ay * ay
        E12 = t * ay * az - s * ax
        E20 = t * ax * az - s * ay
        E21 = t * ay * az + s * ax
        E22 = c + t * az * az
        o = to + 11 * i * S
        tr[o] = s
        tr[o + S] = c
        for r in range(3):
            P0 = mc[b + (1 + 3 * r) * S]
            P1 = mc[b + (2 + 3 * r) * S]
            P2 = mc[b + (3 + 3 * r) * S]
            tr[o + (2 + 3 * r) * S] = P0 * E00 + P1 * E10 + P2 * E20
            tr[o + (3 + 3 * r) * S] = P0 * E01 + P1 * E11 + P2 * E21
            tr[o + (4 + 3 * r) * S] = P0 * E02 + P1 * E12 + P2 * E22


# --------------------------------------------------------------------------
# M(q): composite rigid bodies
# --------------------------------------------------------------------------
@njit(nrt=False)
def ndof_M(n, P, po, mc, mco, tr, to, M, mo, wk, wo, S=1):
    """Joint-space inertia matrix M(q) (row-major n x n at M[mo:]) by the composite-rigid-body
    algorithm (M1)-(M3); ``tr`` from :func:`ndof_trig`, ``wk`` of :func:`ndof_work_size` entries."""
    ic = wo + 24 * n * S
    for k in range(n * n):
        M[mo + k * S] = 0.0
    for k in range(10 * n):
        wk[ic + k * S] = P[po + k * S]
    for i in range(n - 1, -1, -1):
        b = _jbase(mco, i, S)
        ax, ay, az = _ld3(mc, b + 13 * S, S)
        c = ic + 10 * i * S
        m = wk[c]
        h0, h1, h2 = _ld3(wk, c + S, S)
        Ixx = wk[c + 4 * S]
        Ixy = wk[c + 5 * S]
        Iyy = wk[c + 6 * S]
        Ixz = wk[c + 7 * S]
        Iyz = wk[c + 8 * S]
        Izz = wk[c + 9 * S]
        # (M1): F = I^c_i S_i
        Fl0, Fl1, Fl2 = _cross(ax, ay, az, h0, h1, h2)
        Fa0 = Ixx * ax + Ixy * ay + Ixz * az
        Fa1 = Ixy * ax + Iyy * ay + Iyz * az
        Fa2 = Ixz * ax + Iyz * ay + Izz * az
        M[mo + (i * n + i) * S] = ax * Fa0 + ay * Fa1 + az * Fa2
        # (M2): up the ancestors
        j = i
        pj = int(mc[_jbase(mco, j, S)])
        while pj >= 0:
            bj = _jbase(mco, j, S)
            R = _ldR(tr, to + (11 * j + 2) * S, S)
            p0, p1, p2 = _ld3(mc, bj + 10 * S, S)
            Fl0, Fl1, Fl2 = _Rx(R, Fl0, Fl1, Fl2)                 # (N3)
            Fa0, Fa1, Fa2 = _Rx(R, Fa0, Fa1, Fa2)
            c0, c1, c2 = _cross(p0, p1, p2, Fl0, Fl1, Fl2)
            Fa0 += c0
            Fa1 += c1
            Fa2 += c2
            j = pj
            bj = _jbase(mco, j, S)
            a0, a1, a2 = _ld3(mc, bj + 13 * S, S)
            Mij = a0 * Fa0 + a1 * Fa1 + a2 * Fa2
            M[mo + (i * n + j) * S] = Mij
            M[mo + (j * n + i) * S] = Mij
            pj = int(mc[bj])
        # (M3): add I^c_i to its parent's composite inertia
        par = int(mc[b])
        if par >= 0:
            R = _ldR(tr, to + (11 * i + 2) * S, S)
            p0, p1, p2 = _ld3(mc, b + 10 * S, S)
            hr0, hr1, hr2 = _Rx(R, h0, h1, h2)
            # T = R I, then R I R^T (symmetric: six entries)
            T00 = R[0] * Ixx + R[1] * Ixy + R[2] * Ixz
            T01 = R[0] * Ixy + R[1] * Iyy + R[2] * Iyz
            T02 = R[0] * Ixz + R[1] * Iyz + R[2] * Izz
            T10 = R[3] * Ixx + R[4] * Ixy + R[5] * Ixz
            T11 = R[3] * Ixy + R[4] * Iyy + R[5] * Iyz
            T12 = R[3] * Ixz + R[4] * Iyz + R[5] * Izz
            T20 = R[6] * Ixx + R[7] * Ixy + R[8] * Ixz
            T21 = R[6] * Ixy + R[7] * Iyy + R[8] * Iyz
            T22 = R[6] * Ixz + R[7] * Iyz + R[8] * Izz
            Jxx = T00 * R[0] + T01 * R[1] + T02 * R[2]
            Jxy = T00 * R[3] + T01 * R[4] + T02 * R[5]
            Jyy = T10 * R[3] + T11 * R[4] + T12 * R[5]
            Jxz = T00 * R[6] + T01 * R[7] + T02 * R[8]
            Jyz = T10 * R[6] + T11 * R[7] + T12 * R[8]
            Jzz = T20 * R[6] + T21 * R[7] + T22 * R[8]
            pp = p0 * p0 + p1 * p1 + p2 * p2
            ph = 2.0 * (p0 * hr0 + p1 * hr1 + p2 * hr2)
            d = ic + 10 * par * S
            wk[d] += m
            wk[d + S] += hr0 + m * p0
            wk[d + 2 * S] += hr1 + m * p1
            wk[d + 3 * S] += hr2 + m * p2
            wk[d + 4 * S] += Jxx + m * (pp - p0 * p0) + ph - 2.0 * p0 * hr0
            wk[d + 5 * S] += Jxy - m * p0 * p1 - (p0 * hr1 + hr0 * p1)
            wk[d + 6 * S] += Jyy + m * (pp - p1 * p1) + ph - 2.0 * p1 * hr1
            wk[d + 7 * S] += Jxz - m * p0 * p2 - (p0 * hr2 + hr0 * p2)
            wk[d + 8 * S] += Jyz - m * p1 * p2 - (p1 * hr2 + hr1 * p2)
            wk[d + 9 * S] += Jzz + m * (pp - p2 * p2) + ph - 2.0 * p2 * hr2


# --------------------------------------------------------------------------
# The two-velocity recursive Newton-Euler algorithm (E1)-(E5)
# --------------------------------------------------------------------------
@njit(nrt=False)
def _forward(n, mc, mco, tr, to, qd, qdo, beta, bo, alpha, ao, grav, acc, same, wk, wo, S):
    """(E1)-(E2): v_i, w_i, a_i of every body -> the v, w, a blocks of wk.
    grav: a_0 = -g (else 0); acc: alpha in (E2) (else 0); same: beta is q' (w = v).

    The kernels below pass the three switches as ``bool(0)`` / ``bool(1)``, not ``False`` / ``True``:
    numba types a literal True as a type of its own, and compiled this recursion (and :func:`_rnea`) once
    per combination of switches, about 1 s each on a cold cache.  As plain bools they compile once, and
    LLVM still folds the constants where the recursion is inlined (the same machine code)."""
    V = wo
    W = wo + 6 * n * S
    A = wo + 12 * n * S
    g0, g1, g2 = _ld3(mc, mco, S)
    for i in range(n):
        b = _jbase(mco, i, S)
        par = int(mc[b])
        ax, ay, az = _ld3(mc, b + 13 * S, S)
        qdi = qd[qdo + i * S]
        bi = qdi if same else beta[bo + i * S]
        ali = alpha[ao + i * S] if acc else 0.0
        if par < 0:
            vl0 = vl1 = vl2 = va0 = va1 = va2 = 0.0
            wl0 = wl1 = wl2 = wa0 = wa1 = wa2 = 0.0
            aa0 = aa1 = aa2 = 0.0
            if grav:
                al0 = -g0
                al1 = -g1
                al2 = -g2
            else:
                al0 = al1 = al2 = 0.0
        else:
            vp = V + 6 * par * S
            wp = W + 6 * par * S
            ap = A + 6 * par * S
            vl0, vl1, vl2 = _ld3(wk, vp, S)
            va0, va1, va2 = _ld3(wk, vp + 3 * S, S)
            wl0, wl1, wl2 = _ld3(wk, wp, S)
            wa0, wa1, wa2 = _ld3(wk, wp + 3 * S, S)
            al0, al1, al2 = _ld3(wk, ap, S)
            aa0, aa1, aa2 = _ld3(wk, ap + 3 * S, S)
        R = _ldR(tr, to + (11 * i + 2) * S, S)
        p0, p1, p2 = _ld3(mc, b + 10 * S, S)
        # (E1) with (N2)
        c0, c1, c2 = _cross(va0, va1, va2, p0, p1, p2)
        vl0, vl1, vl2 = _RTx(R, vl0 + c0, vl1 + c1, vl2 + c2)
        va0, va1, va2 = _RTx(R, va0, va1, va2)
        va0 += ax * qdi
        va1 += ay * qdi
        va2 += az * qdi
        if same:
            wl0, wl1, wl2, wa0, wa1, wa2 = vl0, vl1, vl2, va0, va1, va2
        else:
            c0, c1, c2 = _cross(wa0, wa1, wa2, p0, p1, p2)
            wl0, wl1, wl2 = _RTx(R, wl0 + c0, wl1 + c1, wl2 + c2)
            wa0, wa1, wa2 = _RTx(R, wa0, wa1, wa2)
            wa0 += ax * bi
            wa1 += ay * bi
            wa2 += az * bi
        # (E2): a_i = iXl a_l + S alpha_i + w_i x S q'_i (N4)
        c0, c1, c2 = _cross(aa0, aa1, aa2, p0, p1, p2)
        al0, al1, al2 = _RTx(R, al0 + c0, al1 + c1, al2 + c2)
        aa0, aa1, aa2 = _RTx(R, aa0, aa1, aa2)
        d0, d1, d2 = _cross(wl0, wl1, wl2, ax, ay, az)
        e0, e1, e2 = _cross(wa0, wa1, wa2, ax, ay, az)
        al0 += qdi * d0
        al1 += qdi * d1
        al2 += qdi * d2
        aa0 += ax * ali + qdi * e0
        aa1 += ay * ali + qdi * e1
        aa2 += az * ali + qdi * e2
        vi = V + 6 * i * S
        wi = W + 6 * i * S
        ai = A + 6 * i * S
        _st3(wk, vi, S, vl0, vl1, vl2)
        _st3(wk, vi + 3 * S, S, va0, va1, va2)
        _st3(wk, wi, S, wl0, wl1, wl2)
        _st3(wk, wi + 3 * S, S, wa0, wa1, wa2)
        _st3(wk, ai, S, al0, al1, al2)
        _st3(wk, ai + 3 * S, S, aa0, aa1, aa2)


@njit(nrt=False)
def _rnea(n, P, po, mc, mco, tr, to, qd, qdo, beta, bo, alpha, ao, grav, acc, same, out, oo, wk, wo, S):
    """(E1)-(E5): out = M alpha [acc] + C(q, q') beta + G [grav] (beta = q' if same)."""
    _forward(n, mc, mco, tr, to, qd, qdo, beta, bo, alpha, ao, grav, acc, same, wk, wo, S)
    V = wo
    W = wo + 6 * n * S
    A = wo + 12 * n * S
    F = wo + 18 * n * S
    for i in range(n):
        vi = V + 6 * i * S
        wi = W + 6 * i * S
        ai = A + 6 * i * S
        vl0, vl1, vl2 = _ld3(wk, vi, S)
        va0, va1, va2 = _ld3(wk, vi + 3 * S, S)
        wl0, wl1, wl2 = _ld3(wk, wi, S)
        wa0, wa1, wa2 = _ld3(wk, wi + 3 * S, S)
        al0, al1, al2 = _ld3(wk, ai, S)
        aa0, aa1, aa2 = _ld3(wk, ai + 3 * S, S)
        pb = po + 10 * i * S
        if same:
            # f = I a + v x* I v (Featherstone, Table 5.1)
            k0, k1, k2, k3, k4, k5 = _inertia(P, pb, S, al0, al1, al2, aa0, aa1, aa2)
            j0, j1, j2, j3, j4, j5 = _inertia(P, pb, S, vl0, vl1, vl2, va0, va1, va2)
            c0, c1, c2 = _cross(va0, va1, va2, j0, j1, j2)
            d0, d1, d2 = _cross(vl0, vl1, vl2, j0, j1, j2)
            e0, e1, e2 = _cross(va0, va1, va2, j3, j4, j5)
            f0 = k0 + c0
            f1 = k1 + c1
            f2 = k2 + c2
            f3 = k3 + d0 + e0
            f4 = k4 + d1 + e1
            f5 = k5 + d2 + e2
        else:
            # (E3): u = a + 1/2 v x w (N4)
            c0, c1, c2 = _cross(va0, va1, va2, wl0, wl1, wl2)
            d0, d1, d2 = _cross(vl0, vl1, vl2, wa0, wa1, wa2)
            e0, e1, e2 = _cross(va0, va1, va2, wa0, wa1, wa2)
            k0, k1, k2, k3, k4, k5 = _inertia(P, pb, S, al0 + 0.5 * (c0 + d0), al1 + 0.5 * (c1 + d1),
                                              al2 + 0.5 * (c2 + d2), aa0 + 0.5 * e0, aa1 + 0.5 * e1,
                                              aa2 + 0.5 * e2)
            # (E4): f = I u + 1/2 (v x* I w + w x* I v) (N5)
            j0, j1, j2, j3, j4, j5 = _inertia(P, pb, S, wl0, wl1, wl2, wa0, wa1, wa2)
            m0, m1, m2, m3, m4, m5 = _inertia(P, pb, S, vl0, vl1, vl2, va0, va1, va2)
            c0, c1, c2 = _cross(va0, va1, va2, j0, j1, j2)
            d0, d1, d2 = _cross(vl0, vl1, vl2, j0, j1, j2)
            e0, e1, e2 = _cross(va0, va1, va2, j3, j4, j5)
            r0, r1, r2 = _cross(wa0, wa1, wa2, m0, m1, m2)
            s0, s1, s2 = _cross(wl0, wl1, wl2, m0, m1, m2)
            t0, t1, t2 = _cross(wa0, wa1, wa2, m3, m4, m5)
            f0 = k0 + 0.5 * (c0 + r0)
            f1 = k1 + 0.5 * (c1 + r1)
            f2 = k2 + 0.5 * (c2 + r2)
            f3 = k3 + 0.5 * (d0 + e0 + s0 + t0)
            f4 = k4 + 0.5 * (d1 + e1 + s1 + t1)
            f5 = k5 + 0.5 * (d2 + e2 + s2 + t2)
        fi = F + 6 * i * S
        _st3(wk, fi, S, f0, f1, f2)
        _st3(wk, fi + 3 * S, S, f3, f4, f5)
    _backward(n, mc, mco, tr, to, out, oo, wk, F, S)


@njit(nrt=False)
def _backward(n, mc, mco, tr, to, out, oo, wk, F, S):
    """(E5): tau_i = a_i . f_i,a, and f_lambda += lXi* f_i (N3), leaves first."""
    for i in range(n - 1, -1, -1):
        b = _jbase(mco, i, S)
        fi = F + 6 * i * S
        f0, f1, f2 = _ld3(wk, fi, S)
        f3, f4, f5 = _ld3(wk, fi + 3 * S, S)
        ax, ay, az = _ld3(mc, b + 13 * S, S)
        out[oo + i * S] = ax * f3 + ay * f4 + az * f5
        par = int(mc[b])
        if par >= 0:
            R = _ldR(tr, to + (11 * i + 2) * S, S)
            p0, p1, p2 = _ld3(mc, b + 10 * S, S)
            g0, g1, g2 = _Rx(R, f0, f1, f2)
            n0, n1, n2 = _Rx(R, f3, f4, f5)
            c0, c1, c2 = _cross(p0, p1, p2, g0, g1, g2)
            fp = F + 6 * par * S
            wk[fp] += g0
            wk[fp + S] += g1
            wk[fp + 2 * S] += g2
            wk[fp + 3 * S] += n0 + c0
            wk[fp + 4 * S] += n1 + c1
            wk[fp + 5 * S] += n2 + c2


@njit(nrt=False)
def ndof_Cv(n, P, po, mc, mco, tr, to, qd, qdo, v, vo, out, oo, wk, wo, S=1):
    """C(q, q') v, the Christoffel-consistent Coriolis matrix times v ((E1)-(E5) without gravity)."""
    _rnea(n, P, po, mc, mco, tr, to, qd, qdo, v, vo, v, vo, bool(0), bool(0), bool(0), out, oo, wk, wo, S)


@njit(nrt=False)
def ndof_CvG(n, P, po, mc, mco, tr, to, qd, qdo, v, vo, out, oo, wk, wo, S=1):
    """C(q, q') v + G(q) ((E1)-(E5) with alpha = 0)."""
    _rnea(n, P, po, mc, mco, tr, to, qd, qdo, v, vo, v, vo, bool(1), bool(0), bool(0), out, oo, wk, wo, S)


@njit(nrt=False)
def ndof_Mv_CvG(n, P, po, mc, mco, tr, to, qd, qdo, beta, bo, alpha, ao, out, oo, wk, wo, S=1):
    """M(q) alpha + C(q, q') beta + G(q), the Slotine-Li form of (E1)-(E5) (equal to Y pi)."""
    _rnea(n, P, po, mc, mco, tr, to, qd, qdo, beta, bo, alpha, ao, bool(1), bool(1), bool(0), out, oo, wk, wo, S)


@njit(nrt=False)
def ndof_id(n, P, po, mc, mco, tr, to, qd, qdo, qdd, qddo, out, oo, wk, wo, S=1):
    """Inverse dynamics tau = M(q) q'' + C(q, q') q' + G(q) (recursive Newton-Euler, beta = q')."""
    _rnea(n, P, po, mc, mco, tr, to, qd, qdo, qd, qdo, qdd, qddo, bool(1), bool(1), bool(1), out, oo, wk, wo, S)


@njit(nrt=False)
def ndof_G(n, P, po, mc, mco, tr, to, out, oo, wk, wo, S=1):
    """G(q): (E1)-(E5) at rest, a_i = iXl a_l from a_0 = (-g, 0) and f_i = (m a_l, h x a_l) (N6)."""
    A = wo + 12 * n * S
    F = wo + 18 * n * S
    g0, g1, g2 = _ld3(mc, mco, S)
    for i in range(n):
        b = _jbase(mco, i, S)
        par = int(mc[b])
        if par < 0:
            l0 = -g0
            l1 = -g1
            l2 = -g2
        else:
            l0, l1, l2 = _ld3(wk, A + 3 * par * S, S)
        R = _ldR(tr, to + (11 * i + 2) * S, S)
        l0, l1, l2 = _RTx(R, l0, l1, l2)
        _st3(wk, A + 3 * i * S, S, l0, l1, l2)
        pb = po + 10 * i * S
        m = P[pb]
        c0, c1, c2 = _cross(P[pb + S], P[pb + 2 * S], P[pb + 3 * S], l0, l1, l2)
        fi = F + 6 * i * S
        _st3(wk, fi, S, m * l0, m * l1, m * l2)
        _st3(wk, fi + 3 * S, S, c0, c1, c2)
    _backward(n, mc, mco, tr, to, out, oo, wk, F, S)


@njit(nrt=False)
def ndof_C(n, P, po, mc, mco, tr, to, qd, qdo, C, co, wk, wo, S=1):
    """The matrix C(q, q') (row-major n x n at C[co:]), column j = C(q, q') e_j by :func:`ndof_Cv`.
    For tests and Property 2; the laws need only products C v."""
    e = wo + 34 * n * S
    col = wo + 35 * n * S
    for k in range(n):
        wk[e + k * S] = 0.0
    for j in range(n):
        wk[e + j * S] = 1.0
        ndof_Cv(n, P, po, mc, mco, tr, to, qd, qdo, wk, e, wk, col, wk, wo, S)
        for r in range(n):
            C[co + (r * n + j) * S] = wk[col + r * S]
        wk[e + j * S] = 0.0


# --------------------------------------------------------------------------
# The Slotine-Li regressor (Y0)-(Y4)
# --------------------------------------------------------------------------
@njit(nrt=False)
def ndof_Y(n, mc, mco, tr, to, qd, qdo, beta, bo, alpha, ao, Y, yo, wk, wo, S=1):
    """Regressor Y(q, q', beta, alpha) (row-major n x 10 n at Y[yo:]) with
    Y pi = M(q) alpha + C(q, q') beta + G(q), by (E1)-(E3) and (Y0)-(Y4)."""
    _forward(n, mc, mco, tr, to, qd, qdo, beta, bo, alpha, ao, bool(1), bool(1), bool(0), wk, wo, S)
    V = wo
    W = wo + 6 * n * S
    A = wo + 12 * n * S
    JS = wo + 36 * n * S                     # S^_j in body i's frame at JS + 6 (i n + j)
    nc = 10 * n
    for k in range(n * nc):
        Y[yo + k * S] = 0.0
    for i in range(n):
        b = _jbase(mco, i, S)
        par = int(mc[b])
        ax, ay, az = _ld3(mc, b + 13 * S, S)
        # (Y0): S^_i = S_i; S^_j = iXl S^_j (N2) for the ancestors j
        o = JS + 6 * (i * n + i) * S
        _st3(wk, o, S, 0.0, 0.0, 0.0)
        _st3(wk, o + 3 * S, S, ax, ay, az)
        if par >= 0:
            R = _ldR(tr, to + (11 * i + 2) * S, S)
            p0, p1, p2 = _ld3(mc, b + 10 * S, S)
            j = par
            while j >= 0:
                src = JS + 6 * (par * n + j) * S
                l0, l1, l2 = _ld3(wk, src, S)
                s0, s1, s2 = _ld3(wk, src + 3 * S, S)
                c0, c1, c2 = _cross(s0, s1, s2, p0, p1, p2)
                l0, l1, l2 = _RTx(R, l0 + c0, l1 + c1, l2 + c2)
                s0, s1, s2 = _RTx(R, s0, s1, s2)
                dst = JS + 6 * (i * n + j) * S
                _st3(wk, dst, S, l0, l1, l2)
                _st3(wk, dst + 3 * S, S, s0, s1, s2)
                j = int(mc[_jbase(mco, j, S)])
        vi = V + 6 * i * S
        wi = W + 6 * i * S
        ai = A + 6 * i * S
        vl0, vl1, vl2 = _ld3(wk, vi, S)
        va0, va1, va2 = _ld3(wk, vi + 3 * S, S)
        wl0, wl1, wl2 = _ld3(wk, wi, S)
        wa0, wa1, wa2 = _ld3(wk, wi + 3 * S, S)
        al0, al1, al2 = _ld3(wk, ai, S)
        aa0, aa1, aa2 = _ld3(wk, ai + 3 * S, S)
        # (E3)
        c0, c1, c2 = _cross(va0, va1, va2, wl0, wl1, wl2)
        d0, d1, d2 = _cross(vl0, vl1, vl2, wa0, wa1, wa2)
        e0, e1, e2 = _cross(va0, va1, va2, wa0, wa1, wa2)
        ul0 = al0 + 0.5 * (c0 + d0)
        ul1 = al1 + 0.5 * (c1 + d1)
        ul2 = al2 + 0.5 * (c2 + d2)
        ua0 = aa0 + 0.5 * e0
        ua1 = aa1 + 0.5 * e1
        ua2 = aa2 + 0.5 * e2
        # (Y2): the mass column (linear part only)
        mf0 = al0 + c0
        mf1 = al1 + c1
        mf2 = al2 + c2
        # (Y3): the three first-moment columns
        vw = va0 * wa0 + va1 * wa1 + va2 * wa2
        # k = x
        h0l0 = 0.5 * (wa0 * va0 + va0 * wa0) - vw
        h0l1 = ua2 + 0.5 * (wa1 * va0 + va1 * wa0)
        h0l2 = -ua1 + 0.5 * (wa2 * va0 + va2 * wa0)
        h0a0 = 0.5 * (wa0 * vl0 + va0 * wl0 - wl0 * va0 - vl0 * wa0)
        h0a1 = -ul2 + 0.5 * (wa1 * vl0 + va1 * wl0 - wl1 * va0 - vl1 * wa0)
        h0a2 = ul1 + 0.5 * (wa2 * vl0 + va2 * wl0 - wl2 * va0 - vl2 * wa0)
        # k = y
        h1l0 = -ua2 + 0.5 * (wa0 * va1 + va0 * wa1)
        h1l1 = 0.5 * (wa1 * va1 + va1 * wa1) - vw
        h1l2 = ua0 + 0.5 * (wa2 * va1 + va2 * wa1)
        h1a0 = ul2 + 0.5 * (wa0 * vl1 + va0 * wl1 - wl0 * va1 - vl0 * wa1)
        h1a1 = 0.5 * (wa1 * vl1 + va1 * wl1 - wl1 * va1 - vl1 * wa1)
        h1a2 = -ul0 + 0.5 * (wa2 * vl1 + va2 * wl1 - wl2 * va1 - vl2 * wa1)
        # k = z
        h2l0 = ua1 + 0.5 * (wa0 * va2 + va0 * wa2)
        h2l1 = -ua0 + 0.5 * (wa1 * va2 + va1 * wa2)
        h2l2 = 0.5 * (wa2 * va2 + va2 * wa2) - vw
        h2a0 = -ul1 + 0.5 * (wa0 * vl2 + va0 * wl2 - wl0 * va2 - vl0 * wa2)
        h2a1 = ul0 + 0.5 * (wa1 * vl2 + va1 * wl2 - wl1 * va2 - vl1 * wa2)
        h2a2 = 0.5 * (wa2 * vl2 + va2 * wl2 - wl2 * va2 - vl2 * wa2)
        # (Y4): the six rotational-inertia columns, f_a = E u_a + 1/2 (v_a x E w_a + w_a x E v_a)
        # E_xx: E x = (x0, 0, 0)
        c0, c1, c2 = _cross(va0, va1, va2, wa0, 0.0, 0.0)
        d0, d1, d2 = _cross(wa0, wa1, wa2, va0, 0.0, 0.0)
        xx0 = ua0 + 0.5 * (c0 + d0)
        xx1 = 0.5 * (c1 + d1)
        xx2 = 0.5 * (c2 + d2)
        # E_xy: E x = (x1, x0, 0)
        c0, c1, c2 = _cross(va0, va1, va2, wa1, wa0, 0.0)
        d0, d1, d2 = _cross(wa0, wa1, wa2, va1, va0, 0.0)
        xy0 = ua1 + 0.5 * (c0 + d0)
        xy1 = ua0 + 0.5 * (c1 + d1)
        xy2 = 0.5 * (c2 + d2)
        # E_yy: E x = (0, x1, 0)
        c0, c1, c2 = _cross(va0, va1, va2, 0.0, wa1, 0.0)
        d0, d1, d2 = _cross(wa0, wa1, wa2, 0.0, va1, 0.0)
        yy0 = 0.5 * (c0 + d0)
        yy1 = ua1 + 0.5 * (c1 + d1)
        yy2 = 0.5 * (c2 + d2)
        # E_xz: E x = (x2, 0, x0)
        c0, c1, c2 = _cross(va0, va1, va2, wa2, 0.0, wa0)
        d0, d1, d2 = _cross(wa0, wa1, wa2, va2, 0.0, va0)
        xz0 = ua2 + 0.5 * (c0 + d0)
        xz1 = 0.5 * (c1 + d1)
        xz2 = ua0 + 0.5 * (c2 + d2)
        # E_yz: E x = (0, x2, x1)
        c0, c1, c2 = _cross(va0, va1, va2, 0.0, wa2, wa1)
        d0, d1, d2 = _cross(wa0, wa1, wa2, 0.0, va2, va1)
        yz0 = 0.5 * (c0 + d0)
        yz1 = ua2 + 0.5 * (c1 + d1)
        yz2 = ua1 + 0.5 * (c2 + d2)
        # E_zz: E x = (0, 0, x2)
        c0, c1, c2 = _cross(va0, va1, va2, 0.0, 0.0, wa2)
        d0, d1, d2 = _cross(wa0, wa1, wa2, 0.0, 0.0, va2)
        zz0 = 0.5 * (c0 + d0)
        zz1 = 0.5 * (c1 + d1)
        zz2 = ua2 + 0.5 * (c2 + d2)
        # (Y1): project on S^_j for j = i and its ancestors
        j = i
        while j >= 0:
            src = JS + 6 * (i * n + j) * S
            l0, l1, l2 = _ld3(wk, src, S)
            s0, s1, s2 = _ld3(wk, src + 3 * S, S)
            y = yo + (j * nc + 10 * i) * S
            Y[y] = l0 * mf0 + l1 * mf1 + l2 * mf2
            Y[y + S] = l0 * h0l0 + l1 * h0l1 + l2 * h0l2 + s0 * h0a0 + s1 * h0a1 + s2 * h0a2
            Y[y + 2 * S] = l0 * h1l0 + l1 * h1l1 + l2 * h1l2 + s0 * h1a0 + s1 * h1a1 + s2 * h1a2
            Y[y + 3 * S] = l0 * h2l0 + l1 * h2l1 + l2 * h2l2 + s0 * h2a0 + s1 * h2a1 + s2 * h2a2
            Y[y + 4 * S] = s0 * xx0 + s1 * xx1 + s2 * xx2
            Y[y + 5 * S] = s0 * xy0 + s1 * xy1 + s2 * xy2
            Y[y + 6 * S] = s0 * yy0 + s1 * yy1 + s2 * yy2
            Y[y + 7 * S] = s0 * xz0 + s1 * xz1 + s2 * xz2
            Y[y + 8 * S] = s0 * yz0 + s1 * yz1 + s2 * yz2
            Y[y + 9 * S] = s0 * zz0 + s1 * zz1 + s2 * zz2
            j = int(mc[_jbase(mco, j, S)])


@njit(nrt=False)
def ndof_potential(n, P, po, mc, mco, tr, to, wk, wo, S=1):
    """Gravity potential U(q) = -sum_i g . (m_i p_i + R_i h_i), p_i and R_i body i's origin and rotation in the
    base frame (forward kinematics x = R_i x_i + p_i down the tree), so that G = dU/dq (energy checks)."""
    g0, g1, g2 = _ld3(mc, mco, S)
    X = wo                                   # per body: R (9) then p (3) in the base frame, 12 per body
    U = 0.0
    for i in range(n):
        b = _jbase(mco, i, S)
        par = int(mc[b])
        R = _ldR(tr, to + (11 * i + 2) * S, S)
        p0, p1, p2 = _ld3(mc, b + 10 * S, S)
        o = X + 12 * i * S
        if par < 0:
            for k in range(9):
                wk[o + k * S] = R[k]
            _st3(wk, o + 9 * S, S, p0, p1, p2)
        else:
            op = X + 12 * par * S
            Rp = _ldR(wk, op, S)
            for r in range(3):
                for c in range(3):
                    wk[o + (3 * r + c) * S] = (Rp[3 * r] * R[c] + Rp[3 * r + 1] * R[3 + c]
                                               + Rp[3 * r + 2] * R[6 + c])
            x0, x1, x2 = _Rx(Rp, p0, p1, p2)
            q0, q1, q2 = _ld3(wk, op + 9 * S, S)
            _st3(wk, o + 9 * S, S, q0 + x0, q1 + x1, q2 + x2)
        Rw = _ldR(wk, o, S)
        pb = po + 10 * i * S
        m = P[pb]
        h0, h1, h2 = _Rx(Rw, P[pb + S], P[pb + 2 * S], P[pb + 3 * S])
        w0, w1, w2 = _ld3(wk, o + 9 * S, S)
        U -= g0 * (m * w0 + h0) + g1 * (m * w1 + h1) + g2 * (m * w2 + h2)
    return U
