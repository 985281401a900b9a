"""The compiled control laws: RA-OFTC (eqs. 33-41) and the RAC baseline (eqs. 66-69).

One implementation of each law.  ``law_eval`` returns the torque u, the
derivative of the controller's own state and its signals; the simulation
engine integrates that state together with the plant, and the standalone
:class:`flexjoint.controllers.Controller` advances it one sample at a time.

Packed parameters ``lp``: see flexjoint/_layout.py (law_layout).
Controller state  xc = (y1 [n], y2 [n], P_hat [n_par], d_hat [3])
  y1, y2: filter states of (38) on e and (41) on eta (RAC: y1 unused; y2 the
  h0 filter when h0dot = 'filter', unused otherwise).
Signals  sig = (s, eta, h0, u_s, u_f, v1, v2, e, Z, Phi), n each.
  For RAC v1 is the measured e' and v2 the eta' it uses.
Inputs are read from the work space w: the measurement at wl.meas
(q, theta, q', theta'; velocities NaN for output feedback) and the
reference at wl.ref (q_d, q_d', q_d''); u is written to wl.u.
"""
from __future__ import annotations


from .._jit import call_with_dims, njit, py
from .._layout import LAW_L1, LAW_LAM_C, LAW_M1, LAW_SIGMA, law_layout_dims, work_layout
from .._linalg import norm, sign, solve_spd
from ..filters.differential import filter_derivative, filter_initial_state, filter_output
from ..models.rigid import rigid_Cv, rigid_G, rigid_M, rigid_trig, rigid_Y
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


def state_size(n: int, n_par: int) -> int:
    return 2 * n + n_par + 3


def law_eval(lp, xc, xco, dxc, dxo, sig, so, w, wl):
    """Torque u (-> w[wl.u:]), controller-state derivative (-> dxc[dxo:]) and signals (-> sig[so:]).

    Output-feedback laws (RA-OFTC) never read the velocities of the
    measurement; the engine hands them NaN to prove it.  From Python: calls
    :func:`law_kernel` compiled for the dimensions of the work layout ``wl``.
    """
    call_with_dims(law_kernel, lp, xc, xco, dxc, dxo, sig, so, w, int(lp[2]), wl.n, wl.n_par, wl.n_mc)


@njit(nrt=False)
def law_kernel(lp, xc, xco, dxc, dxo, sig, so, w, kind_, n_, n_par_, n_mc_):
    """The law (see :func:`law_eval`) for a robot of kind kind_ with n_ joints, n_par_ parameters, n_mc_ constants.

    The engine passes the dimensions as literal ints, so numba compiles this
    kernel for them: unrolled n-loops, constant offsets (measured 1.6 times
    faster than with run-time dimensions).  From Python use :func:`law_eval`.
    """
    wl = work_layout(n_, n_par_, n_mc_)
    ll = law_layout_dims(lp, n_, n_par_, n_mc_)
    n = ll.n
    npar = ll.n_par
    kind = kind_                 # the robot kind (literal): the rigid-body dispatch folds away
    lam_c = lp[LAW_LAM_C]
    l1 = lp[LAW_L1]
    m1 = lp[LAW_M1]
    raoftc = ll.kind == RAOFTC
    # offsets: measurement, reference, controller state, signals
    mq = wl.meas
    mth = wl.meas + n
    mqd = wl.meas + 2 * n
    mthd = wl.meas + 3 * n
    rq = wl.ref
    rqd = wl.ref + n
    rqdd = wl.ref + 2 * n
    y1 = xco
    y2 = xco + n
    Ph = xco + 2 * n
    dh = xco + 2 * n + npar
    S_s, S_eta, S_h0, S_us, S_uf = so, so + n, so + 2 * n, so + 3 * n, so + 4 * n
    S_v1, S_v2, S_e, S_Z, S_Phi = so + 5 * n, so + 6 * n, so + 7 * n, so + 8 * n, so + 9 * n

    for i in range(n):
        sig[S_e + i] = w[rq + i] - w[mq + i]                                 # e = q_d - q
        sig[S_Z + i] = lp[ll.K + i] * (w[mth + i] - w[mq + i])               # eq. (3)
    if raoftc:
        filter_output(n, xc, y1, lp, ll.B1, sig, S_e, sig, S_v1)            # eqs. (21), (38): v1 ~ e'
        for i in range(n):
            w[wl.de + i] = sig[S_v1 + i]
    else:
        for i in range(n):
            w[wl.de + i] = w[rqd + i] - w[mqd + i]                           # RAC: measured e'
            sig[S_v1 + i] = w[wl.de + i]
    for i in range(n):
        de_i = w[wl.de + i]
        lam = lp[ll.Lam + i]
        w[wl.qdh + i] = w[rqd + i] - de_i                                    # q' = q_d' - e'
        w[wl.qr_d + i] = w[rqd + i] + lam * sig[S_e + i]                     # eq. (28)
        w[wl.qr_dd + i] = w[rqdd + i] + lam * de_i                           # eq. (29)
        sig[S_s + i] = de_i + lam * sig[S_e + i]                             # eq. (30)
    f0 = 1.0                                                                 # eq. (23)
    f1 = norm(n, sig, S_e)
    f2 = norm(n, w, wl.de)
    w[wl.f] = f0
    w[wl.f + 1] = f1
    w[wl.f + 2] = f2
    ns = norm(n, sig, S_s)
    dTf = xc[dh] * f0 + xc[dh + 1] * f1 + xc[dh + 2] * f2

    if raoftc:                                                               # eqs. (34), (35)
        M1 = m1 / l1                                                         # m1 = M1 l1
        for i in range(n):
            if ns > l1:
                sig[S_Phi + i] = dTf / m1 * (m1 * sign(sig[S_s + i]))
            else:
                sig[S_Phi + i] = dTf / M1 * (M1 * sig[S_s + i])
    else:
        for i in range(n):
            sig[S_Phi + i] = dTf * sign(sig[S_s + i])                        # eq. (67)

    rigid_trig(kind, w, mq, w, wl.tl)                                        # cos, sin of measured q
    rigid_M(kind, xc, Ph, w, wl.tl, w, wl.Mh)                                # M_hat
    for i in range(n):
        for j in range(n):
            w[wl.MJ + i * n + j] = w[wl.Mh + i * n + j]
        w[wl.MJ + i * n + i] += lp[ll.J + i]                                 # M_hat + J
    rigid_Cv(kind, xc, Ph, w, wl.tl, w, wl.qdh, w, wl.qr_d, w, wl.Cqr)       # C_hat q_r'
    rigid_G(kind, xc, Ph, lp, ll.mc, w, wl.tl, w, wl.Gh)                     # G_hat

    if raoftc:                                                               # eq. (33)
        for i in range(n):
            w[wl.alpha + i] = w[wl.qr_dd + i] + lam_c * sig[S_s + i]        # q_r'' + lambda_c s
        if ll.reading == READING_PAPER:
            rigid_M(kind, lp, ll.P_true, w, wl.tl, w, wl.Mx)                 # K = lc (M + J) - Ks, TRUE M
        else:
            for k in range(n * n):
                w[wl.Mx + k] = w[wl.Mh + k]                                  # K = lc (M_hat + J) - Ks
        for i in range(n):
            acc = w[wl.Cqr + i] + w[wl.Gh + i] + sig[S_Phi + i]
            for j in range(n):
                Kij = lam_c * w[wl.Mx + i * n + j]
                if i == j:
                    Kij += lam_c * lp[ll.J + i] - lp[ll.Ks + i]
                acc += w[wl.MJ + i * n + j] * w[wl.alpha + j] - Kij * sig[S_s + j]
            sig[S_us + i] = acc
    else:                                                                    # eq. (66), M_hat read as M_hat + J
        for i in range(n):
            acc = w[wl.Cqr + i] + w[wl.Gh + i] + lp[ll.Ks + i] * sig[S_s + i] + sig[S_Phi + i]
            for j in range(n):
                acc += w[wl.MJ + i * n + j] * w[wl.qr_dd + j]
            sig[S_us + i] = acc

    rigid_Cv(kind, xc, Ph, w, wl.tl, w, wl.qdh, w, wl.qdh, w, wl.CqG)        # C_hat q'
    for i in range(n):
        w[wl.CqG + i] += w[wl.Gh + i]
    h0_kernel(n, w, wl.Mh, wl.MJ, lp, ll.J, sig, S_us, w, wl.CqG, sig, S_h0,
              wl.w1, wl.w2, wl.L)                                            # eq. (13), mu = 0
    for i in range(n):
        sig[S_eta + i] = sig[S_h0 + i] - sig[S_Z + i]                        # eq. (14)
    if raoftc:
        filter_output(n, xc, y2, lp, ll.B2, sig, S_eta, sig, S_v2)          # eqs. (21), (41): v2 ~ eta'
        for i in range(n):
            w[wl.deta + i] = sig[S_v2 + i]
    elif ll.h0dot == H0DOT_FILTER:
        filter_output(n, xc, y2, lp, ll.B2, sig, S_h0, sig, S_v2)           # v2 ~ h0' by (19)-(21)
        for i in range(n):
            w[wl.deta + i] = sig[S_v2 + i] - lp[ll.K + i] * (w[mthd + i] - w[mqd + i])  # eta' = h0' - Z'
            sig[S_v2 + i] = w[wl.deta + i]
    else:
        for i in range(n):
            w[wl.deta + i] = -lp[ll.K + i] * (w[mthd + i] - w[mqd + i])     # h0' = 0: eta' = -Z'
            sig[S_v2 + i] = w[wl.deta + i]

    if ll.fast_gains == FAST_CONSTANT:                                       # eq. (40) / (69), section-6 gains
        for i in range(n):
            sig[S_uf + i] = lp[ll.KP + i] * sig[S_eta + i] + lp[ll.KD + i] * w[wl.deta + i]
    else:                                                                    # eq. (40), K_P from M_hat(q)
        solve_spd(n, w, wl.Mh, sig, S_eta, w, wl.w1, w, wl.L)                # M_hat^-1 eta
        for i in range(n):
            Jmu = lp[ll.J + i] / lp[ll.K + i]                                # J mu, mu_i = 1 / K_i
            sig[S_uf + i] = (Jmu * lp[ll.kp + i] * sig[S_eta + i] - sig[S_eta + i]
                             - lp[ll.J + i] * w[wl.w1 + i] + Jmu * lp[ll.kv + i] * w[wl.deta + i])
    for i in range(n):
        w[wl.u + i] = sig[S_us + i] + sig[S_uf + i]                          # u = u_s + u_f, eqs. (12), (16)

    # ---- controller-state derivatives
    if raoftc:
        filter_derivative(n, xc, y1, lp, ll.A1, lp, ll.B1, sig, S_e, dxc, dxo)          # eq. (20) for (38)
        filter_derivative(n, xc, y2, lp, ll.A2, lp, ll.B2, sig, S_eta, dxc, dxo + n)    # eq. (20) for (41)
    else:
        for i in range(2 * n):
            dxc[dxo + i] = 0.0
        if ll.h0dot == H0DOT_FILTER:
            filter_derivative(n, xc, y2, lp, ll.A2, lp, ll.B2, sig, S_h0, dxc, dxo + n)  # eq. (20) on h0
    for i in range(n):
        if ll.regressor == REGRESSOR_IMPROVED:
            w[wl.alpha + i] = w[wl.qr_dd + i] + lam_c * sig[S_s + i]         # Y(q, q', q_r', q_r'' + lc s), (31)
        else:
            w[wl.alpha + i] = w[wl.qr_dd + i]                                # Y(q, q', q_r', q_r''), Slotine-Li
    rigid_Y(kind, lp, ll.mc, w, wl.tl, w, wl.qdh, w, wl.qr_d, w, wl.alpha, w, wl.Y)
    o = dxo + 2 * n
    sigma = lp[LAW_SIGMA]
    for j in range(npar):
        YTs = 0.0
        for i in range(n):
            YTs += w[wl.Y + i * npar + j] * sig[S_s + i]                     # Y^T s (erratum of (36))
        if raoftc and ll.reading == READING_PAPER:
            dxc[o + j] = YTs / lp[ll.Gamma + j] + (lp[ll.P_true + j] - xc[Ph + j])           # (36) as printed
        elif raoftc:
            dxc[o + j] = (YTs - sigma * (xc[Ph + j] - lp[ll.P_hat0 + j])) / lp[ll.Gamma + j]  # (36) implementable
        else:
            dxc[o + j] = YTs / lp[ll.Gamma + j]                              # eq. (68)
    o = dxo + 2 * n + npar
    for j in range(3):
        if raoftc and ns > l1:
            dxc[o + j] = (w[wl.f + j] * ns - lp[ll.a + j] * xc[dh + j]) / lp[ll.Gamma_d + j]       # (37), d -> d_hat
        else:
            dxc[o + j] = (w[wl.f + j] * ns * ns - lp[ll.a + j] * xc[dh + j]) / lp[ll.Gamma_d + j]  # (37) / (68)


def law_initial_state(lp, xc, dxc, sig, w, wl):
    """Controller state at the first measurement (in w[wl.meas:]); SPEC section 3's filter starts.

    Plain Python around the compiled law_eval and filter kernels: it runs once per
    run, and compiling it would optimise the whole law a second time.

    y1 from e(0); P_hat(0), d_hat(0) from the parameters; then eta(0) (which does
    not depend on y2) is evaluated and y2 set from it (RAC: from h0(0)).
    """
    ll = py(law_layout_dims)(lp, int(lp[3]), int(lp[4]), int(lp[5]))
    n = ll.n
    npar = ll.n_par
    for i in range(n):
        sig[i] = w[wl.ref + i] - w[wl.meas + i]
    py(filter_initial_state)(n, ll.init1, lp, ll.B1, sig, 0, xc, 0)
    for i in range(n):
        xc[n + i] = 0.0
    for j in range(npar):
        xc[2 * n + j] = lp[ll.P_hat0 + j]
    for j in range(3):
        xc[2 * n + npar + j] = lp[ll.d_hat0 + j]
    law_eval(lp, xc, 0, dxc, 0, sig, 0, w, wl)
    if ll.kind == RAOFTC:
        py(filter_initial_state)(n, ll.init2, lp, ll.B2, sig, n, xc, n)         # on eta(0)
    else:
        for i in range(n):
            xc[i] = 0.0                                                      # RAC has no link filter
        if ll.h0dot == H0DOT_FILTER:
            py(filter_initial_state)(n, ll.init2, lp, ll.B2, sig, 2 * n, xc, n)  # on h0(0)
