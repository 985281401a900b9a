"""RAC, the robust adaptive baseline of section 6, eqs. (66)-(69) (the paper's ref. [23]).

Full state: reads q' and theta' exactly.  M_hat in (66) is read as M_hat + J
(as for the slow subsystem (9)).  h0dot: ``zero`` (default, docs/fidelity.md
section 3): eta' = -K (theta' - q'); ``filter``: h0' from a differential filter
(19)-(21) of bandwidth ``h0_filter``.  Registered as ``rac``.

State xc = (y1, y2, P_hat, d_hat) as RA-OFTC's (y1 unused, y2 the h0 filter when
h0dot = 'filter'); signals as RA-OFTC's, v1 the measured e' and v2 the eta' it uses.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._jit import njit, py
from .._layout import work_layout
from .._linalg import sign
from ..filters.differential import filter_derivative, filter_initial_state, filter_output
from . import adaptive as ad
from .adaptive import H0DOT, H0DOT_FILTER, REGRESSORS, AdaptiveSpec, _choice, _vec, law_layout_dims
from .registry import Law, Reference, register


@dataclass(frozen=True)
class RAC(AdaptiveSpec):
    """Robust adaptive baseline of section 6, eqs. (66)-(69) (the paper's ref. [23]).

    Full-state: reads q' and theta' exactly.  M_hat in (66) is read as M_hat + J
    (as for the slow subsystem (9)).  h0dot: ``zero`` (default): eta' = -K (theta' - q');
    ``filter``: h0' from a differential filter (19)-(21) of bandwidth ``h0_filter``
    (the continuous-time form of a backward difference; docs/fidelity.md, 'RAC readings').  Gains left None
    come from the design rule (:func:`design`); ``RAC.section6()`` has section 6's.
    """

    regressor: str = "standard"
    h0dot: str = "zero"
    h0_filter: float | tuple | None = None
    lambda_c: float = 1.0            # only used by regressor="improved"

    @classmethod
    def section6(cls, **kw) -> "RAC":
        """Section 6's gains, the same as RA-OFTC's ('same value for the same parameters'), and h0_filter =
        1000 1/s, with ``kw`` replacing any field."""
        return cls(**{**ad.SECTION6, "h0_filter": 1000.0, **kw})

    name = "RAC"
    key = "rac"
    full_state = 1

    def _specific(self, n, n_par):
        one = np.ones(n)
        hf = _vec("controller.h0_filter", self.h0_filter, n)
        if not (np.isfinite(self.lambda_c) and self.lambda_c > 0):
            raise ValueError(f"controller.gains.lambda_c: must be positive, got {self.lambda_c}")
        return dict(
            lam_c=float(self.lambda_c), m1=1.0, l1=1.0, A1=one, B1=one, A2=hf, B2=hf,
            kp=np.zeros(n), kv=np.zeros(n),
            fast_gains=ad.FAST_CONSTANT, reading=ad.READING_IMPLEMENTABLE,
            regressor=_choice("controller.regressor", self.regressor, REGRESSORS),
            sigma=0.0, init1=0, init2=0, h0dot=_choice("controller.h0dot", self.h0dot, H0DOT),
        )

    is_simulation_only = False


@njit(nrt=False)
def rac_kernel(lp, xc, xco, dxc, dxo, sig, so, w, l, S_, code_, kind_, n_, n_par_, n_mc_):
    """RAC: torque u (-> w[wl.u:]), controller-state derivative (-> dxc[dxo:]) and signals (-> sig[so:]).

    The registry's kernel contract (registry.py, as raoftc.raoftc_kernel).  Reads the
    measured q, theta, q' and theta'.
    """
    S = S_
    wl = work_layout(kind_, n_, n_par_, n_mc_, S, l)
    ll = law_layout_dims(lp, n_, n_par_, n_mc_, S, l, code_)
    n = ll.n
    npar = ll.n_par
    kind = kind_
    lam_c = lp[ll.lam_c]
    mqd = wl.meas + 2 * n * S
    mthd = wl.meas + 3 * n * S
    rqd = wl.ref + n * S
    y1, y2, Ph, dh, dxb = ad.state_offsets(n, npar, l, xco, dxo, S)
    S_s, S_eta, S_h0, S_us, S_uf, S_v1, S_v2, S_e, S_Z, S_Phi = ad.signal_offsets(n, l, so, S)

    ad.errors(n, lp, ll, w, wl, sig, S_e, S_Z, S)                                   # e, Z (3)
    for i in range(n):
        w[wl.de + i * S] = w[rqd + i * S] - w[mqd + i * S]                          # measured e'
        sig[S_v1 + i * S] = w[wl.de + i * S]
    ns, dTf = ad.sliding(n, lp, ll, w, wl, sig, S_s, S_e, dh, xc, S)                # (28)-(30), (23)
    for i in range(n):
        sig[S_Phi + i * S] = dTf * sign(sig[S_s + i * S])                           # eq. (67)

    ad.certainty_terms(kind, n, lp, ll, xc, Ph, w, wl, S)                           # M_hat, M_hat + J, C_hat q_r', G_hat
    for i in range(n):                                                              # eq. (66), M_hat read as M_hat + J
        acc = w[wl.Cqr + i * S] + w[wl.Gh + i * S] + lp[ll.Ks + i * S] * sig[S_s + i * S] + sig[S_Phi + i * S]
        for j in range(n):
            acc += w[wl.MJ + (i * n + j) * S] * w[wl.qr_dd + j * S]
        sig[S_us + i * S] = acc

    ad.elastic_error(kind, n, lp, ll, xc, Ph, w, wl, sig, S_us, S_h0, S_eta, S_Z, S)   # h0 (13), eta (14)
    if ll.h0dot == H0DOT_FILTER:
        filter_output(n, xc, y2, lp, ll.B2, sig, S_h0, sig, S_v2, S)               # v2 ~ h0' by (19)-(21)
        for i in range(n):
            w[wl.deta + i * S] = sig[S_v2 + i * S] - lp[ll.K + i * S] * (w[mthd + i * S] - w[mqd + i * S])  # eta' = h0' - Z'
            sig[S_v2 + i * S] = w[wl.deta + i * S]
    else:
        for i in range(n):
            w[wl.deta + i * S] = -lp[ll.K + i * S] * (w[mthd + i * S] - w[mqd + i * S])     # h0' = 0: eta' = -Z'
            sig[S_v2 + i * S] = w[wl.deta + i * S]
    ad.fast_torque(n, lp, ll, w, wl, sig, S_uf, S_us, S_eta, S)                     # (69); u = u_s + u_f

    # ---- controller-state derivatives
    for i in range(2 * n):
        dxc[dxb + i * S] = 0.0
    if ll.h0dot == H0DOT_FILTER:
        filter_derivative(n, xc, y2, lp, ll.A2, lp, ll.B2, sig, S_h0, dxc, dxb + n * S, S)  # eq. (20) on h0
    ad.regressor(kind, n, lp, ll, w, wl, sig, S_s, lam_c, S)                        # Y
    o = dxb + 2 * n * S
    for j in range(npar):
        YTs = 0.0
        for i in range(n):
            YTs += w[wl.Y + (i * npar + j) * S] * sig[S_s + i * S]                   # Y^T s
        dxc[o + j * S] = YTs / lp[ll.Gamma + j * S]                                  # eq. (68)
    o = dxb + (2 * n + npar) * S
    for j in range(3):
        fns = w[wl.f + j * S] * ns * ns                                              # (68)
        dxc[o + j * S] = (fns - lp[ll.a + j * S] * xc[dh + j * S]) / lp[ll.Gamma_d + j * S]       # d -> d_hat


def rac_initial_state(lp, xc, w, wl):
    """Controller state at the first measurement: P_hat(0), d_hat(0); y1 = 0 (unused); y2 from h0(0)
    when h0dot = 'filter' (bumpless), else 0."""
    from .laws import law_eval
    n, npar = int(lp[3]), int(lp[4])
    ll = py(law_layout_dims)(lp, n, npar, int(lp[5]))
    sig = np.zeros(ad.N_SIGNALS * n)
    xc[:2 * n] = 0.0
    for j in range(npar):
        xc[2 * n + j] = lp[ll.P_hat0 + j]
    for j in range(3):
        xc[2 * n + npar + j] = lp[ll.d_hat0 + j]
    law_eval(lp, xc, 0, np.zeros_like(xc), 0, sig, 0, w, wl)
    if ll.h0dot == H0DOT_FILTER:
        py(filter_initial_state)(n, ll.init2, lp, ll.B2, sig, 2 * n, xc, n)     # on h0(0)


def rac_reference(spec, plant, xc, x, model):
    """Eqs. (66)-(69) in plain numpy (registry.Reference), with the measured q' and theta'."""
    g = ad.reference_parameters(spec, plant)
    n, n_par = plant.n, plant.rigid.n_par
    y1, y2, P_hat, d_hat = ad.reference_blocks(xc, n, n_par)
    Lam, J, K = g["Lam"], g["J"], g["K"]
    q, qdot = x.q, x.qdot
    e = x.q_d - q
    de = x.dq_d - qdot                                                  # the measured e'
    Z = K * (x.theta - q)                                               # eq. (3)
    qr_d = x.dq_d + Lam * e                                             # eq. (28)
    qr_dd = x.ddq_d + Lam * de                                          # eq. (29)
    s = de + Lam * e                                                    # eq. (30)
    f = np.array([1.0, np.linalg.norm(e), np.linalg.norm(de)])          # eq. (23)
    ns = np.linalg.norm(s)
    Phi = d_hat @ f * np.sign(s)                                        # eq. (67)
    M_hat = model.M(q, P_hat)
    G_hat = model.G(q, P_hat)
    u_s = (M_hat + np.diag(J)) @ qr_dd + model.Cv(q, qdot, qr_d, P_hat) + G_hat + g["Ks"] * s + Phi  # (66), M_hat + J
    h0 = ad.reference_h0(M_hat, J, u_s, model.Cv(q, qdot, qdot, P_hat) + G_hat)   # eq. (13), mu = 0
    eta = h0 - Z                                                        # eq. (14)
    dZ = K * (x.thetadot - qdot)                                        # Z'
    dy2 = np.zeros(n)
    if g["h0dot"] == H0DOT_FILTER:
        deta = y2 + g["B2"] * h0 - dZ                                   # eta' = h0' - Z', h0' by (19)-(21)
        dy2 = -g["A2"] * y2 - g["A2"] * g["B2"] * h0                    # eq. (20) on h0
    else:
        deta = -dZ                                                      # h0' = 0
    u_f = g["KP"] * eta + g["KD"] * deta                                # eq. (69)
    u = u_s + u_f
    alpha = qr_dd + g["lam_c"] * s if g["regressor"] == ad.REGRESSOR_IMPROVED else qr_dd
    Y = model.Y(q, qdot, qr_d, alpha)
    dP = Y.T @ s / g["Gamma"]                                           # eq. (68)
    dd = (f * ns * ns - g["a"] * d_hat) / g["Gamma_d"]                  # eq. (68)
    sig = dict(s=s, eta=eta, h0=h0, u_s=u_s, u_f=u_f, v1=de, v2=deta, e=e, Z=Z, Phi=Phi)
    return u, np.concatenate([np.zeros(n), dy2, dP, dd]), sig


def rac_reference_initial_state(spec, plant, x, model):
    """P_hat(0), d_hat(0); y1 = 0 (unused); y2(0) = -B2 h0(0) with h0dot = 'filter' (bumpless), else 0."""
    g = ad.reference_parameters(spec, plant)
    n = plant.n
    xc = np.concatenate([np.zeros(2 * n), g["P_hat0"], g["d_hat0"]])
    if g["h0dot"] == H0DOT_FILTER:
        xc[n:2 * n] = -g["B2"] * rac_reference(spec, plant, xc, x, model)[2]["h0"]
    return xc


def _rac_rates(lp):
    """Only y2 is a filter state, and only with h0dot = 'filter' (rate h0_filter)."""
    r = ad.filter_rates(lp)
    n = int(lp[3])
    r[:n] = 0.0
    if int(lp[11]) != H0DOT_FILTER:
        r[n:2 * n] = 0.0
    return r


def _conditions(plant, spec, q0):
    from ..stability.conditions import rac_conditions
    return rac_conditions(plant, spec, q0)


def design(spec, d) -> dict:
    """RAC's design rule (docs/controllers.md, 'Design rules'), d a controllers/design.DesignPoint: RA-OFTC's
    slow and fast rules (adaptive.slow_design, adaptive.fast_design: RAC has the same slow subsystem and the
    same fast loop (69), with measured velocities), and h0_filter = RA-OFTC's filter rate (DR13)."""
    KP = ad.FAST_KP if spec.KP is None else float(np.max(np.atleast_1d(spec.KP)))
    g = ad.slow_design(d)
    f = ad.fast_design(d, KP)
    g.update(KP=f["KP"], KD=f["KD"], h0_filter=ad.filter_design(d, KP))
    return g


LAW = register(Law(
    name="rac", title="RAC", spec=RAC, kernel=rac_kernel, writes_trig=True, state_size=ad.state_size,
    packed_size=ad.packed_size, signals=ad.SIGNALS, initial_state=rac_initial_state, full_state=True,
    state_blocks=ad.STATE_BLOCKS, freeze=ad.freeze, conditions=_conditions, design=design,
    start_torque=ad.start_torque, sample_limit=ad.SAMPLE_LIMIT,
    tuning_space=dict(ad.TUNING_SPACE), filter_rates=_rac_rates, code=ad.law_code,
    reference=Reference(rac_reference, rac_reference_initial_state, variants=(
        {"h0dot": "filter"}, {"regressor": "improved"})),
    description="the paper's full-state robust adaptive baseline",
    references="eqs. (66)-(69) of the paper; docs/fidelity.md"))
