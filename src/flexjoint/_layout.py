"""Layouts of the flat arrays that the compiled kernels share (Drake's namedview idea).

The kernels take one flat float64 array per object (plant parameters, law
parameters, work space, state) and named integer offsets into it.  Reading an
array out of a tuple inside a numba kernel costs a reference-count round trip
per access, which dominated the arithmetic (measured: 330 ns against 53 ns
per plant right-hand side); flat arrays with offsets cost nothing.  When the
dimensions are compile-time constants (see WorkLayout), so are the offsets.
"""
from __future__ import annotations

from typing import NamedTuple

from ._jit import njit


class PlantLayout(NamedTuple):
    kind: int
    n: int
    n_par: int
    n_mc: int
    P: int
    mc: int
    J: int
    K: int
    D: int        # joint damping (n): the spring torque is K (theta - q) + D (theta' - q')
    bv: int       # motor viscous friction (n)
    Fc: int       # motor Coulomb friction (n), smoothed as Fc tanh(theta' / vc)
    vc: int       # Coulomb smoothing velocity (n)
    size: int


@njit(nrt=False)
def plant_layout(pp):
    """Offsets of the packed plant: [kind, n, n_par, n_mc | P | mc | J | K | D | bv | Fc | vc]."""
    return plant_layout_dims(pp, int(pp[1]), int(pp[2]), int(pp[3]))


@njit(nrt=False)
def plant_layout_dims(pp, n, n_par, n_mc):
    """plant_layout with the dimensions given (from a work layout, so that they can be compile-time constants)."""
    kind = int(pp[0])
    P = 4
    mc = P + n_par
    J = mc + n_mc
    K = J + n
    D = K + n
    bv = D + n
    Fc = bv + n
    vc = Fc + n
    return PlantLayout(kind, n, n_par, n_mc, P, mc, J, K, D, bv, Fc, vc, vc + n)


class LawLayout(NamedTuple):
    kind: int
    full_state: int
    model_kind: int
    n: int
    n_par: int
    n_mc: int
    fast_gains: int
    reading: int
    regressor: int
    init1: int
    init2: int
    h0dot: int
    mc: int
    J: int
    K: int
    Lam: int
    Ks: int
    Gamma: int
    Gamma_d: int
    a: int
    A1: int
    B1: int
    A2: int
    B2: int
    KP: int
    KD: int
    kp: int
    kv: int
    P_hat0: int
    d_hat0: int
    P_true: int
    size: int


#: header slots of the packed law
LAW_HEADER = ("kind", "full_state", "model_kind", "n", "n_par", "n_mc", "fast_gains", "reading", "regressor",
              "init1", "init2", "h0dot", "lam_c", "m1", "l1", "sigma")
LAW_LAM_C = 12
LAW_M1 = 13
LAW_L1 = 14
LAW_SIGMA = 15
LAW_BLOCKS = ("mc", "J", "K", "Lam", "Ks", "Gamma", "Gamma_d", "a", "A1", "B1", "A2", "B2", "KP", "KD", "kp",
              "kv", "P_hat0", "d_hat0", "P_true")


@njit(nrt=False)
def law_layout(lp):
    """Offsets of the packed law: header (16 slots), then the blocks of LAW_BLOCKS in order."""
    return law_layout_dims(lp, int(lp[3]), int(lp[4]), int(lp[5]))


@njit(nrt=False)
def law_layout_dims(lp, n, n_par, n_mc):
    """law_layout with the dimensions given (from a work layout, so that they can be compile-time constants)."""
    mc = 16
    J = mc + n_mc
    K = J + n
    Lam = K + n
    Ks = Lam + n
    Gamma = Ks + n
    Gamma_d = Gamma + n_par
    a = Gamma_d + 3
    A1 = a + 3
    B1 = A1 + n
    A2 = B1 + n
    B2 = A2 + n
    KP = B2 + n
    KD = KP + n
    kp = KD + n
    kv = kp + n
    P_hat0 = kv + n
    d_hat0 = P_hat0 + n_par
    P_true = d_hat0 + 3
    return LawLayout(int(lp[0]), int(lp[1]), int(lp[2]), n, n_par, n_mc, int(lp[6]), int(lp[7]), int(lp[8]),
                     int(lp[9]), int(lp[10]), int(lp[11]), mc, J, K, Lam, Ks, Gamma, Gamma_d, a, A1, B1, A2, B2,
                     KP, KD, kp, kv, P_hat0, d_hat0, P_true, P_true + n_par)


def law_block_sizes(n: int, n_par: int, n_mc: int) -> dict:
    sizes = {b: n for b in LAW_BLOCKS}
    sizes.update(mc=n_mc, Gamma=n_par, Gamma_d=3, a=3, P_hat0=n_par, d_hat0=3, P_true=n_par)
    return sizes


class WorkLayout(NamedTuple):
    """Work space: the robot's dimensions, then the plant part (depends on n), then the law part.

    The dimensions travel with the layout.  The compiled kernels take the
    dimensions as literal ints (``_jit.call_with_dims``) and build the layout
    from them, so that every dimension and offset is a compile-time constant:
    LLVM unrolls the n-loops and keeps values in registers.
    """

    n: int        # joints
    n_par: int    # identifiable parameters
    n_mc: int     # model constants (g)
    u: int        # control torque (n)
    tau_d: int    # disturbance torque (n)
    meas: int     # measurement handed to the law: q, theta, q', theta' (4n; velocities NaN for output feedback)
    ref: int      # q_d, q_d', q_d'' (3n)
    M: int        # n x n row-major: true inertia (plant)
    L: int        # n x n: Cholesky factor
    pa: int
    pb: int
    pc: int
    pd: int
    Mh: int       # n x n: M_hat
    Mx: int       # n x n: inertia inside K of eq. (33)
    MJ: int       # n x n: M_hat + J
    Y: int        # n x n_par row-major: regressor
    de: int
    qdh: int
    qr_d: int
    qr_dd: int
    alpha: int
    Cqr: int
    Gh: int
    CqG: int
    deta: int
    w1: int
    w2: int
    f: int        # 3
    tp: int       # trig block of the plant (true q), 4n
    tl: int       # trig block of the law (measured q), 4n
    size: int


@njit(nrt=False)
def work_layout(n, n_par, n_mc):
    """Offsets of the work space of a robot with n joints, n_par parameters and n_mc model constants."""
    u = 0
    tau_d = u + n
    meas = tau_d + n
    ref = meas + 4 * n
    M = ref + 3 * n
    L = M + n * n
    pa = L + n * n
    pb = pa + n
    pc = pb + n
    pd = pc + n
    Mh = pd + n
    Mx = Mh + n * n
    MJ = Mx + n * n
    Y = MJ + n * n
    de = Y + n * n_par
    qdh = de + n
    qr_d = qdh + n
    qr_dd = qr_d + n
    alpha = qr_dd + n
    Cqr = alpha + n
    Gh = Cqr + n
    CqG = Gh + n
    deta = CqG + n
    w1 = deta + n
    w2 = w1 + n
    f = w2 + n
    tp = f + 3
    tl = tp + 4 * n
    return WorkLayout(n, n_par, n_mc, u, tau_d, meas, ref, M, L, pa, pb, pc, pd, Mh, Mx, MJ, Y, de, qdh, qr_d,
                      qr_dd, alpha, Cqr, Gh, CqG, deta, w1, w2, f, tp, tl, tl + 4 * n)
