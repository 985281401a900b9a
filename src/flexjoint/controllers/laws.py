"""The compiled control laws: RA-OFTC (eqs. 33-41) and the RAC baseline (eqs. 66-69).

One implementation of each law.  ``law_eval`` returns the torque u, the
derivative of the controller's own state and its signals; the simulation
engine integrates that state together with the plant, and the standalone
:class:`flexjoint.controllers.Controller` advances it one sample at a time.

Controller state  xc = (y1 [n], y2 [n], P_hat [n_par], d_hat [3])
  y1, y2: filter states of (38) on e and (41) on eta (RAC: y1 unused; y2 the
  h0 filter when h0dot = 'filter', unused otherwise).
Signals  sig = (s, eta, h0, u_s, u_f, v1, v2, e, Z, Phi), n each.
  For RAC v1 is the measured e' and v2 the eta' it uses.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np
from .._jit import njit

from .._linalg import norm, sign, solve_spd
from ..filters.differential import filter_derivative, filter_initial_state, filter_output
from ..models.rigid import rigid_Cv, rigid_G, rigid_M, rigid_Y
from ..models.singular_perturbation import h0_kernel

# law kinds
RAOFTC = 0
RAC = 1
# readings of eqs. (33) and (36) (SPEC section 4)
READING_PAPER = 0
READING_IMPLEMENTABLE = 1
# regressor choices for (36)
REGRESSOR_IMPROVED = 0
REGRESSOR_STANDARD = 1
# fast gains (SPEC section 5)
FAST_CONSTANT = 0
FAST_COMPUTED = 1
# eta' of RAC (SPEC section 6): h0' taken as zero, or h0 differentiated by a filter (19)-(21)
H0DOT_ZERO = 0
H0DOT_FILTER = 1

SIGNALS = ("s", "eta", "h0", "u_s", "u_f", "v1", "v2", "e", "Z", "Phi")
N_SIGNALS = len(SIGNALS)


class LawKernel(NamedTuple):
    """Flat, numba-friendly parameters of one control law (built by the spec classes)."""

    kind: int
    full_state: int
    model_kind: int
    n: int
    n_par: int
    mc: np.ndarray        # model constants of the nominal model (g)
    J: np.ndarray         # motor inertias (known)
    K: np.ndarray         # joint stiffnesses (known; Z = K (theta - q) from positions)
    Lam: np.ndarray       # Lambda (diag)
    Ks: np.ndarray        # K_s (diag)
    lam_c: float          # lambda_c
    m1: float             # m_1 of (34)-(35)
    l1: float             # l_1 of (34)-(35)
    Gamma: np.ndarray     # Gamma (diag, n_par)
    Gamma_d: np.ndarray   # Gamma_d (diag, 3)
    a: np.ndarray         # leakage a of (37) (diag, 3)
    A1: np.ndarray
    B1: np.ndarray
    A2: np.ndarray
    B2: np.ndarray
    KP: np.ndarray        # constant fast gains of section 6 (diag)
    KD: np.ndarray
    kp: np.ndarray        # k_p, k_v of (39)-(40) for computed gains
    kv: np.ndarray
    fast_gains: int
    reading: int
    regressor: int
    sigma: float          # leakage of the implementable (36)
    P_hat0: np.ndarray
    d_hat0: np.ndarray
    P_true: np.ndarray    # oracle of the `paper` reading only
    init1: int            # filter initialisations (SPEC section 3)
    init2: int
    h0dot: int


def state_size(n: int, n_par: int) -> int:
    return 2 * n + n_par + 3


@njit
def law_eval(lk, xc, q, th, qd, thd, qdes, qdes_d, qdes_dd, u, dxc, sig, ws):
    """Torque u, controller-state derivative dxc and signals sig at one instant.

    Output-feedback laws (RA-OFTC) never read ``qd`` / ``thd``; the engine hands
    them NaN to prove it.
    """
    n = lk.n
    npar = lk.n_par
    y1 = xc[0:n]
    y2 = xc[n:2 * n]
    Ph = xc[2 * n:2 * n + npar]
    dh = xc[2 * n + npar:2 * n + npar + 3]
    s = sig[0:n]
    eta = sig[n:2 * n]
    h0 = sig[2 * n:3 * n]
    us = sig[3 * n:4 * n]
    uf = sig[4 * n:5 * n]
    v1 = sig[5 * n:6 * n]
    v2 = sig[6 * n:7 * n]
    e = sig[7 * n:8 * n]
    Z = sig[8 * n:9 * n]
    Phi = sig[9 * n:10 * n]
    raoftc = lk.kind == RAOFTC
    de = ws.de
    qdh = ws.qdh
    qr_d = ws.qr_d
    qr_dd = ws.qr_dd

    for i in range(n):
        e[i] = qdes[i] - q[i]                                   # e = q_d - q
        Z[i] = lk.K[i] * (th[i] - q[i])                         # eq. (3)
    if raoftc:
        filter_output(y1, lk.B1, e, v1)                         # eqs. (21), (38): v1 ~ e'
        for i in range(n):
            de[i] = v1[i]
    else:
        for i in range(n):
            de[i] = qdes_d[i] - qd[i]                           # RAC: measured e'
            v1[i] = de[i]
    for i in range(n):
        qdh[i] = qdes_d[i] - de[i]                              # q' = q_d' - e'
        qr_d[i] = qdes_d[i] + lk.Lam[i] * e[i]                  # eq. (28)
        qr_dd[i] = qdes_dd[i] + lk.Lam[i] * de[i]               # eq. (29)
        s[i] = de[i] + lk.Lam[i] * e[i]                         # eq. (30)
    f = ws.ftmp
    f[0] = 1.0                                                  # eq. (23)
    f[1] = norm(e)
    f[2] = norm(de)
    ns = norm(s)
    dTf = dh[0] * f[0] + dh[1] * f[1] + dh[2] * f[2]

    if raoftc:                                                  # eqs. (34), (35)
        M1 = lk.m1 / lk.l1                                      # m1 = M1 l1
        if ns > lk.l1:
            for i in range(n):
                Phi[i] = dTf / lk.m1 * (lk.m1 * sign(s[i]))
        else:
            for i in range(n):
                Phi[i] = dTf / M1 * (M1 * s[i])
    else:
        for i in range(n):
            Phi[i] = dTf * sign(s[i])                           # eq. (67)

    Mh = ws.Mh
    MJ = ws.MJ
    rigid_M(lk.model_kind, Ph, q, Mh)                           # M_hat
    for i in range(n):
        for j in range(n):
            MJ[i, j] = Mh[i, j]
        MJ[i, i] += lk.J[i]                                     # M_hat + J
    rigid_Cv(lk.model_kind, Ph, q, qdh, qr_d, ws.Cqr)           # C_hat q_r'
    rigid_G(lk.model_kind, Ph, lk.mc, q, ws.Gh)                 # G_hat
    alpha = ws.alpha
    for i in range(n):
        alpha[i] = qr_dd[i] + lk.lam_c * s[i] if raoftc else qr_dd[i]

    if raoftc:                                                  # eq. (33)
        Mx = ws.Mx
        if lk.reading == READING_PAPER:
            rigid_M(lk.model_kind, lk.P_true, q, Mx)            # K = lc (M + J) - Ks, TRUE M
        else:
            for i in range(n):
                for j in range(n):
                    Mx[i, j] = Mh[i, j]                         # K = lc (M_hat + J) - Ks
        for i in range(n):
            acc = ws.Cqr[i] + ws.Gh[i] + Phi[i]
            for j in range(n):
                Kij = lk.lam_c * (Mx[i, j] + (lk.J[i] if i == j else 0.0)) - (lk.Ks[i] if i == j else 0.0)
                acc += MJ[i, j] * alpha[j] - Kij * s[j]
            us[i] = acc
    else:                                                       # eq. (66), M_hat read as M_hat + J
        for i in range(n):
            acc = ws.Cqr[i] + ws.Gh[i] + lk.Ks[i] * s[i] + Phi[i]
            for j in range(n):
                acc += MJ[i, j] * qr_dd[j]
            us[i] = acc

    CqG = ws.CqG
    rigid_Cv(lk.model_kind, Ph, q, qdh, qdh, CqG)               # C_hat q'
    for i in range(n):
        CqG[i] += ws.Gh[i]
    h0_kernel(Mh, MJ, lk.J, us, CqG, h0, ws.w1, ws.w2, ws.L)    # eq. (13), mu = 0
    for i in range(n):
        eta[i] = h0[i] - Z[i]                                   # eq. (14)
    deta = ws.deta
    if raoftc:
        filter_output(y2, lk.B2, eta, v2)                       # eqs. (21), (41): v2 ~ eta'
        for i in range(n):
            deta[i] = v2[i]
    elif lk.h0dot == H0DOT_FILTER:
        filter_output(y2, lk.B2, h0, v2)                        # v2 ~ h0' by (19)-(21)
        for i in range(n):
            deta[i] = v2[i] - lk.K[i] * (thd[i] - qd[i])        # eta' = h0' - Z'
            v2[i] = deta[i]
    else:
        for i in range(n):
            deta[i] = -lk.K[i] * (thd[i] - qd[i])               # h0' = 0: eta' = -Z'
            v2[i] = deta[i]

    if lk.fast_gains == FAST_CONSTANT:                          # eq. (40) / (69), section-6 gains
        for i in range(n):
            uf[i] = lk.KP[i] * eta[i] + lk.KD[i] * deta[i]
    else:                                                       # eq. (40), K_P from M_hat(q)
        solve_spd(Mh, eta, ws.w1, ws.L)                         # M_hat^-1 eta
        for i in range(n):
            mu_i = 1.0 / lk.K[i]
            uf[i] = (lk.J[i] * mu_i * lk.kp[i] * eta[i] - eta[i] - lk.J[i] * ws.w1[i]
                     + lk.J[i] * mu_i * lk.kv[i] * deta[i])
    for i in range(n):
        u[i] = us[i] + uf[i]                                    # eq. (12): u = u_s + u_f

    # ---- controller-state derivatives
    if raoftc:
        filter_derivative(y1, lk.A1, lk.B1, e, dxc[0:n])        # eq. (20) for (38)
        filter_derivative(y2, lk.A2, lk.B2, eta, dxc[n:2 * n])  # eq. (20) for (41)
    else:
        for i in range(n):
            dxc[i] = 0.0
            dxc[n + i] = 0.0
        if lk.h0dot == H0DOT_FILTER:
            filter_derivative(y2, lk.A2, lk.B2, h0, dxc[n:2 * n])  # eq. (20) on h0
    if lk.regressor == REGRESSOR_IMPROVED:
        for i in range(n):
            alpha[i] = qr_dd[i] + lk.lam_c * s[i]               # Y(q, q', q_r', q_r'' + lc s), eq. (31)
    else:
        for i in range(n):
            alpha[i] = qr_dd[i]                                 # Y(q, q', q_r', q_r''), eq. (6)
    Y = ws.Y
    rigid_Y(lk.model_kind, lk.mc, q, qdh, qr_d, alpha, Y)
    o = 2 * n
    for j in range(npar):
        YTs = 0.0
        for i in range(n):
            YTs += Y[i, j] * s[i]                               # Y^T s (erratum of (36))
        if raoftc and lk.reading == READING_PAPER:
            dxc[o + j] = YTs / lk.Gamma[j] + (lk.P_true[j] - Ph[j])       # eq. (36) as printed (oracle)
        elif raoftc:
            dxc[o + j] = (YTs - lk.sigma * (Ph[j] - lk.P_hat0[j])) / lk.Gamma[j]  # (36) implementable
        else:
            dxc[o + j] = YTs / lk.Gamma[j]                      # eq. (68)
    o = 2 * n + npar
    for j in range(3):
        if raoftc and ns > lk.l1:
            dxc[o + j] = (f[j] * ns - lk.a[j] * dh[j]) / lk.Gamma_d[j]    # eq. (37), d -> d_hat erratum
        else:
            dxc[o + j] = (f[j] * ns * ns - lk.a[j] * dh[j]) / lk.Gamma_d[j]  # eq. (37) / (68)


@njit
def law_initial_state(lk, q, th, qd, thd, qdes, qdes_d, qdes_dd, xc, u, dxc, sig, ws):
    """Controller state at the first measurement (SPEC section 3's filter initialisations).

    y1 from e(0); P_hat(0), d_hat(0) from the parameters; then eta(0) is
    evaluated (it does not depend on y2) and y2 set from it.
    """
    n = lk.n
    npar = lk.n_par
    for i in range(n):
        sig[i] = qdes[i] - q[i]
    filter_initial_state(lk.init1, lk.B1, sig[0:n], xc[0:n])
    for i in range(n):
        xc[n + i] = 0.0
    for j in range(npar):
        xc[2 * n + j] = lk.P_hat0[j]
    for j in range(3):
        xc[2 * n + npar + j] = lk.d_hat0[j]
    law_eval(lk, xc, q, th, qd, thd, qdes, qdes_d, qdes_dd, u, dxc, sig, ws)
    if lk.kind == RAOFTC:
        eta0 = sig[n:2 * n].copy()
        filter_initial_state(lk.init2, lk.B2, eta0, xc[n:2 * n])
    else:
        for i in range(n):
            xc[i] = 0.0                                         # RAC has no link filter
        h00 = sig[2 * n:3 * n].copy()
        filter_initial_state(lk.init2, lk.B2, h00, xc[n:2 * n])  # h0 filter (h0dot = 'filter' only)
        if lk.h0dot != H0DOT_FILTER:
            for i in range(n):
                xc[n + i] = 0.0
