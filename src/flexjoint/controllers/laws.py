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

from numba.extending import register_jitable

from .._jit import call_kernel, njit, py
from .._layout import law_layout_dims, work_layout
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


@register_jitable
def state_size(n: int, n_par: int) -> int:
    """Entries of the controller state (y1, y2, P_hat, d_hat); plain Python from Python, inlined in compiled code."""
    return 2 * n + n_par + 3


def law_eval(lp, xc, xco, dxc, dxo, sig, so, w, wl):
    """Torque u (-> w[wl.u:]), controller-state derivative (-> dxc[dxo:]) and signals (-> sig[so:]).

    Output-feedback laws (RA-OFTC) never read the velocities of the
    measurement; the engine hands them NaN to prove it.  From Python: calls
    :func:`law_kernel` compiled for the dimensions of the work layout ``wl``.
    """
    call_kernel(law_kernel, lp, xc, xco, dxc, dxo, sig, so, w, 0, 1, 0, int(lp[2]), wl.n, wl.n_par, wl.n_mc)


@njit(nrt=False)
def law_kernel(lp, xc, xco, dxc, dxo, sig, so, w, l, S_, code_, kind_, n_, n_par_, n_mc_):
    """The law (see :func:`law_eval`) for a robot of kind kind_ with n_ joints, n_par_ parameters, n_mc_ constants.

    The engine passes the dimensions as literal ints, so numba compiles this
    kernel for them: unrolled n-loops, constant offsets (measured 1.6 times
    faster than with run-time dimensions).  From Python use :func:`law_eval`.
    Lanes (flexjoint/_layout.py): entry k of every array at l + k S_, xco, dxo
    and so counted in rows; a single run has l = 0, S_ = 1.  code_: the law's
    switches as a literal (_layout.law_code), or 0 to read them from lp.
    """
    S = S_
    wl = work_layout(n_, n_par_, n_mc_, S, l)
    ll = law_layout_dims(lp, n_, n_par_, n_mc_, S, l, code_)
    n = ll.n
    npar = ll.n_par
    kind = kind_                 # the robot kind (literal): the rigid-body dispatch folds away
    lam_c = lp[ll.lam_c]
    l1 = lp[ll.l1]
    m1 = lp[ll.m1]
    raoftc = ll.kind == RAOFTC
    # offsets: measurement, reference, controller state, signals
    mq = wl.meas
    mth = wl.meas + n * S
    mqd = wl.meas + 2 * n * S
    mthd = wl.meas + 3 * n * S
    rq = wl.ref
    rqd = wl.ref + n * S
    rqdd = wl.ref + 2 * n * S
    y1 = l + xco * S
    y2 = y1 + n * S
    Ph = y1 + 2 * n * S
    dh = y1 + (2 * n + npar) * S
    dxb = l + dxo * S
    sb = l + so * S
    S_s, S_eta, S_h0, S_us, S_uf = sb, sb + n * S, sb + 2 * n * S, sb + 3 * n * S, sb + 4 * n * S
    S_v1, S_v2, S_e, S_Z, S_Phi = sb + 5 * n * S, sb + 6 * n * S, sb + 7 * n * S, sb + 8 * n * S, sb + 9 * n * S

    for i in range(n):
        sig[S_e + i * S] = w[rq + i * S] - w[mq + i * S]                                 # e = q_d - q
        sig[S_Z + i * S] = lp[ll.K + i * S] * (w[mth + i * S] - w[mq + i * S])               # eq. (3)
    if raoftc:
        filter_output(n, xc, y1, lp, ll.B1, sig, S_e, sig, S_v1, S)            # eqs. (21), (38): v1 ~ e'
        for i in range(n):
            w[wl.de + i * S] = sig[S_v1 + i * S]
    else:
        for i in range(n):
            w[wl.de + i * S] = w[rqd + i * S] - w[mqd + i * S]                           # RAC: measured e'
            sig[S_v1 + i * S] = w[wl.de + i * S]
    for i in range(n):
        de_i = w[wl.de + i * S]
        lam = lp[ll.Lam + i * S]
        w[wl.qdh + i * S] = w[rqd + i * S] - de_i                                    # q' = q_d' - e'
        w[wl.qr_d + i * S] = w[rqd + i * S] + lam * sig[S_e + i * S]                     # eq. (28)
        w[wl.qr_dd + i * S] = w[rqdd + i * S] + lam * de_i                           # eq. (29)
        sig[S_s + i * S] = de_i + lam * sig[S_e + i * S]                             # eq. (30)
    f0 = 1.0                                                                 # eq. (23)
    f1 = norm(n, sig, S_e, S)
    f2 = norm(n, w, wl.de, S)
    w[wl.f] = f0
    w[wl.f + S] = f1
    w[wl.f + 2 * S] = f2
    ns = norm(n, sig, S_s, S)
    dTf = xc[dh] * f0 + xc[dh + S] * f1 + xc[dh + 2 * S] * f2

    if raoftc:                                                               # eqs. (34), (35)
        M1 = m1 / l1                                                         # m1 = M1 l1
        for i in range(n):                                   # both, then one store: a select in the lanes
            s_i = sig[S_s + i * S]
            outside = dTf / m1 * (m1 * sign(s_i))                            # ||s|| > l1
            inside = dTf / M1 * (M1 * s_i)
            sig[S_Phi + i * S] = outside if ns > l1 else inside
    else:
        for i in range(n):
            sig[S_Phi + i * S] = dTf * sign(sig[S_s + i * S])                        # eq. (67)

    rigid_trig(kind, w, mq, w, wl.tl, S)                                        # cos, sin of measured q
    rigid_M(kind, xc, Ph, w, wl.tl, w, wl.Mh, S)                                # M_hat
    for i in range(n):
        for j in range(n):
            w[wl.MJ + (i * n + j) * S] = w[wl.Mh + (i * n + j) * S]
        w[wl.MJ + (i * n + i) * S] += lp[ll.J + i * S]                                 # M_hat + J
    rigid_Cv(kind, xc, Ph, w, wl.tl, w, wl.qdh, w, wl.qr_d, w, wl.Cqr, S)       # C_hat q_r'
    rigid_G(kind, xc, Ph, lp, ll.mc, w, wl.tl, w, wl.Gh, S)                     # G_hat

    if raoftc:                                                               # eq. (33)
        for i in range(n):
            w[wl.alpha + i * S] = w[wl.qr_dd + i * S] + lam_c * sig[S_s + i * S]        # q_r'' + lambda_c s
        if ll.reading == READING_PAPER:
            rigid_M(kind, lp, ll.P_true, w, wl.tl, w, wl.Mx, S)                 # K = lc (M + J) - Ks, TRUE M
        else:
            for k in range(n * n):
                w[wl.Mx + k * S] = w[wl.Mh + k * S]                                  # K = lc (M_hat + J) - Ks
        for i in range(n):
            acc = w[wl.Cqr + i * S] + w[wl.Gh + i * S] + sig[S_Phi + i * S]
            for j in range(n):
                Kij = lam_c * w[wl.Mx + (i * n + j) * S]
                if i == j:
                    Kij += lam_c * lp[ll.J + i * S] - lp[ll.Ks + i * S]
                acc += w[wl.MJ + (i * n + j) * S] * w[wl.alpha + j * S] - Kij * sig[S_s + j * S]
            sig[S_us + i * S] = acc
    else:                                                                    # eq. (66), M_hat read as M_hat + J
        for i in range(n):
            acc = w[wl.Cqr + i * S] + w[wl.Gh + i * S] + lp[ll.Ks + i * S] * sig[S_s + i * S] + sig[S_Phi + i * S]
            for j in range(n):
                acc += w[wl.MJ + (i * n + j) * S] * w[wl.qr_dd + j * S]
            sig[S_us + i * S] = acc

    rigid_Cv(kind, xc, Ph, w, wl.tl, w, wl.qdh, w, wl.qdh, w, wl.CqG, S)        # C_hat q'
    for i in range(n):
        w[wl.CqG + i * S] += w[wl.Gh + i * S]
    h0_kernel(n, w, wl.Mh, wl.MJ, lp, ll.J, sig, S_us, w, wl.CqG, sig, S_h0,
              wl.w1, wl.w2, wl.L, S)                                            # eq. (13), mu = 0
    for i in range(n):
        sig[S_eta + i * S] = sig[S_h0 + i * S] - sig[S_Z + i * S]                        # eq. (14)
    if raoftc:
        filter_output(n, xc, y2, lp, ll.B2, sig, S_eta, sig, S_v2, S)          # eqs. (21), (41): v2 ~ eta'
        for i in range(n):
            w[wl.deta + i * S] = sig[S_v2 + i * S]
    elif ll.h0dot == H0DOT_FILTER:
        filter_output(n, xc, y2, lp, ll.B2, sig, S_h0, sig, S_v2, S)           # v2 ~ h0' by (19)-(21)
        for i in range(n):
            w[wl.deta + i * S] = sig[S_v2 + i * S] - lp[ll.K + i * S] * (w[mthd + i * S] - w[mqd + i * S])  # eta' = h0' - Z'
            sig[S_v2 + i * S] = w[wl.deta + i * S]
    else:
        for i in range(n):
            w[wl.deta + i * S] = -lp[ll.K + i * S] * (w[mthd + i * S] - w[mqd + i * S])     # h0' = 0: eta' = -Z'
            sig[S_v2 + i * S] = w[wl.deta + i * S]

    if ll.fast_gains == FAST_CONSTANT:                                       # eq. (40) / (69), section-6 gains
        for i in range(n):
            sig[S_uf + i * S] = lp[ll.KP + i * S] * sig[S_eta + i * S] + lp[ll.KD + i * S] * w[wl.deta + i * S]
    else:                                                                    # eq. (40), K_P from M_hat(q)
        solve_spd(n, w, wl.Mh, sig, S_eta, w, wl.w1, w, wl.L, S)                # M_hat^-1 eta
        for i in range(n):
            Jmu = lp[ll.J + i * S] / lp[ll.K + i * S]                                # J mu, mu_i = 1 / K_i
            sig[S_uf + i * S] = (Jmu * lp[ll.kp + i * S] * sig[S_eta + i * S] - sig[S_eta + i * S]
                             - lp[ll.J + i * S] * w[wl.w1 + i * S] + Jmu * lp[ll.kv + i * S] * w[wl.deta + i * S])
    for i in range(n):
        w[wl.u + i * S] = sig[S_us + i * S] + sig[S_uf + i * S]                          # u = u_s + u_f, eqs. (12), (16)

    # ---- controller-state derivatives
    if raoftc:
        filter_derivative(n, xc, y1, lp, ll.A1, lp, ll.B1, sig, S_e, dxc, dxb, S)          # eq. (20) for (38)
        filter_derivative(n, xc, y2, lp, ll.A2, lp, ll.B2, sig, S_eta, dxc, dxb + n * S, S)    # eq. (20) for (41)
    else:
        for i in range(2 * n):
            dxc[dxb + i * S] = 0.0
        if ll.h0dot == H0DOT_FILTER:
            filter_derivative(n, xc, y2, lp, ll.A2, lp, ll.B2, sig, S_h0, dxc, dxb + n * S, S)  # eq. (20) on h0
    for i in range(n):
        if ll.regressor == REGRESSOR_IMPROVED:
            w[wl.alpha + i * S] = w[wl.qr_dd + i * S] + lam_c * sig[S_s + i * S]         # Y(q, q', q_r', q_r'' + lc s), (31)
        else:
            w[wl.alpha + i * S] = w[wl.qr_dd + i * S]                                # Y(q, q', q_r', q_r''), Slotine-Li
    rigid_Y(kind, lp, ll.mc, w, wl.tl, w, wl.qdh, w, wl.qr_d, w, wl.alpha, w, wl.Y, S)
    o = dxb + 2 * n * S
    sigma = lp[ll.sigma]
    for j in range(npar):
        YTs = 0.0
        for i in range(n):
            YTs += w[wl.Y + (i * npar + j) * S] * sig[S_s + i * S]                     # Y^T s (erratum of (36))
        if raoftc and ll.reading == READING_PAPER:
            dxc[o + j * S] = YTs / lp[ll.Gamma + j * S] + (lp[ll.P_true + j * S] - xc[Ph + j * S])           # (36) as printed
        elif raoftc:
            dxc[o + j * S] = (YTs - sigma * (xc[Ph + j * S] - lp[ll.P_hat0 + j * S])) / lp[ll.Gamma + j * S]  # (36) implementable
        else:
            dxc[o + j * S] = YTs / lp[ll.Gamma + j * S]                              # eq. (68)
    o = dxb + (2 * n + npar) * S
    for j in range(3):
        fns = w[wl.f + j * S] * ns if raoftc and ns > l1 else w[wl.f + j * S] * ns * ns               # (37) / (68)
        dxc[o + j * S] = (fns - lp[ll.a + j * S] * xc[dh + j * S]) / lp[ll.Gamma_d + j * S]              # d -> d_hat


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
