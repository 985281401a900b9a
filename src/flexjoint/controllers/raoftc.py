"""RA-OFTC, the paper's robust adaptive output-feedback tracking controller, eqs. (33)-(41).

Positions only: e' and eta' come from the approximate differential filters
(38), (41) (eqs. (19)-(21)); the law never reads a velocity (the engine hands
it NaN to prove it).  Two readings of (33) and (36) (docs/fidelity.md,
section 3): ``implementable`` (default) and ``paper`` (as printed, with the
TRUE M and P: simulation only).  Registered as ``ra-oftc``.

State xc = (y1, y2, P_hat, d_hat); signals (s, eta, h0, u_s, u_f, v1, v2, e, Z, Phi);
packed layout: controllers/adaptive.py.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from .._jit import njit, py
from .._layout import work_layout
from .._linalg import sign
from ..filters.differential import INIT_BUMPLESS, INIT_CODES, filter_derivative, filter_initial_state, filter_output
from ..models.rigid import rigid_M
from . import adaptive as ad
from .adaptive import (FAST_CONSTANT, FAST_GAINS, READING_PAPER, READINGS, REGRESSOR_IMPROVED, REGRESSORS,
                       AdaptiveSpec, _choice, _vec, law_layout_dims)
from .registry import Law, Reference, register


#: section 6's filter rates (19)-(21): A1 = B1 = A2 = B2 = 1000 I
SECTION6_FILTERS = dict(A1=1000.0, B1=1000.0, A2=1000.0, B2=1000.0)


#: (DR3a) RA-OFTC's own bound on omega_f,max Ts, below RAC's (adaptive.SAMPLE_LIMIT): on example-robot-data's
#: xArm7 (K = 2e4, J = 0.05, the task's sines) RA-OFTC diverged in the sampled loop at 0.654, 0.692 and 0.756
#: (18.5, 17.5 and 16 kHz; RAC tracked at 0.756) and tracked at 0.630 and 0.605 (19.2 and 20 kHz)
SAMPLE_LIMIT = 0.6

#: the law's filter starts (docs/fidelity.md, R7 and F9a): the filters' own two, and ``rest``, bumpless from the
#: e'(0) of an arm at rest (v1(0) = q_d'(0): q'(0) = 0), v2(0) = 0
INIT_REST = 2
FILTER_INITS = {**INIT_CODES, "rest": INIT_REST}


@dataclass(frozen=True)
class RAOFTC(AdaptiveSpec):
    """Robust adaptive output-feedback tracking controller, eqs. (33)-(41).

    reading: ``implementable`` (default: K = lc (M_hat + J) - Ks in (33), leakage
    sigma in (36)) or ``paper`` (as printed: TRUE M in K and the oracle Gamma P_tilde
    in (36); simulation only). regressor: ``improved`` Y(q_r'' + lc s) or ``standard``
    Y(q_r'') in (36).  fast_gains: ``constant`` K_P, K_D (section 6) or ``computed``
    from k_p, k_v and M_hat(q) by (40).  Gains left None come from the design rule (:func:`design`);
    ``RAOFTC.section6()`` has section 6's.
    """

    lambda_c: float = 1.0
    m1: float = math.pi / 2
    l1: float = 2.0
    A1: float | tuple | None = None
    B1: float | tuple | None = None
    A2: float | tuple | None = None
    B2: float | tuple | None = None
    kp: float | tuple | None = None
    kv: float | tuple | None = None
    fast_gains: str = "constant"
    reading: str = "implementable"
    regressor: str = "improved"
    sigma: float = 0.0
    filter_init: str = "rest"

    name = "RA-OFTC"
    key = "ra-oftc"
    full_state = 0

    @classmethod
    def section6(cls, **kw) -> "RAOFTC":
        """Section 6's gains (the paper scenario's: K_s = 80, Lambda = 20, K_P = 1, K_D = 0.01, A = B = 1000,
        Gamma = 1000, Gamma_d = 20), the bumpless filter start of the paper run (docs/fidelity.md, R7), with ``kw``
        replacing any field."""
        return cls(**{**ad.SECTION6, **SECTION6_FILTERS, "kp": 0.0, "kv": 0.0, "filter_init": "bumpless", **kw})

    def __post_init__(self):
        if self.fast_gains != "computed":          # the constant gains (40) read K_P, K_D only: k_p, k_v unused
            for f in ("kp", "kv"):
                if getattr(self, f) is None:
                    object.__setattr__(self, f, 0.0)
        for a, b, label in ((self.A1, self.B1, "A1/B1"), (self.A2, self.B2, "A2/B2")):
            if a is None or b is None:
                continue               # set by the design rule (A = B)
            try:
                differ = not np.allclose(np.asarray(a, float), np.asarray(b, float))
            except (TypeError, ValueError):
                continue           # malformed values are reported by kernel() with the field's name
            if differ:
                warnings.warn(f"controller.gains.{label}: A != B, so the filter output is B/A times the "
                              "derivative at low frequency, not the derivative (docs/fidelity.md, 'Filter readings')",
                              stacklevel=3)

    def _specific(self, n, n_par):
        p = "controller.gains"
        for label, v in (("lambda_c", self.lambda_c), ("m1", self.m1), ("l1", self.l1)):
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{p}.{label}: must be positive, got {v}")
        if not (np.isfinite(self.sigma) and self.sigma >= 0):
            raise ValueError(f"controller.sigma: must be >= 0, got {self.sigma}")
        fast = _choice("controller.fast_gains", self.fast_gains, FAST_GAINS)
        kp = _vec(f"{p}.kp", self.kp, n, allow_zero=fast == FAST_CONSTANT)
        kv = _vec(f"{p}.kv", self.kv, n, allow_zero=fast == FAST_CONSTANT)
        A1, B1 = _vec(f"{p}.A1", self.A1, n), _vec(f"{p}.B1", self.B1, n)
        A2, B2 = _vec(f"{p}.A2", self.A2, n), _vec(f"{p}.B2", self.B2, n)
        init = _choice("controller.filter_init", self.filter_init, FILTER_INITS)
        return dict(
            lam_c=float(self.lambda_c), m1=float(self.m1), l1=float(self.l1),
            A1=A1, B1=B1, A2=A2, B2=B2, kp=kp, kv=kv, fast_gains=fast,
            reading=_choice("controller.reading", self.reading, READINGS),
            regressor=_choice("controller.regressor", self.regressor, REGRESSORS),
            sigma=float(self.sigma), init1=init, init2=init, h0dot=ad.H0DOT_ZERO,
        )

    @property
    def is_simulation_only(self) -> bool:
        """True for the ``paper`` reading: it needs the TRUE M and P (an oracle)."""
        return self.reading == "paper"


@njit(nrt=False)
def raoftc_kernel(lp, xc, xco, dxc, dxo, sig, so, w, l, S_, code_, kind_, n_, n_par_, n_mc_):
    """RA-OFTC: torque u (-> w[wl.u:]), controller-state derivative (-> dxc[dxo:]) and signals (-> sig[so:]).

    The registry's kernel contract (registry.py): lanes (entry k at l + k S_; xco,
    dxo and so counted in rows), code_ the law's switches as a literal (or 0: read
    them from lp), (kind_, n_, n_par_, n_mc_) the robot's kind and dimensions as
    literal ints.  Reads the measured q, theta and the reference (q_d, q_d', q_d'').
    """
    S = S_
    wl = work_layout(kind_, n_, n_par_, n_mc_, S, l)
    ll = law_layout_dims(lp, n_, n_par_, n_mc_, S, l, code_)
    n = ll.n
    npar = ll.n_par
    kind = kind_                 # the robot kind (literal): the rigid-body dispatch folds away
    lam_c = lp[ll.lam_c]
    l1 = lp[ll.l1]
    m1 = lp[ll.m1]
    y1, y2, Ph, dh, dxb = ad.state_offsets(n, npar, l, xco, dxo, S)
    S_s, S_eta, S_h0, S_us, S_uf, S_v1, S_v2, S_e, S_Z, S_Phi = ad.signal_offsets(n, l, so, S)

    ad.errors(n, lp, ll, w, wl, sig, S_e, S_Z, S)                                   # e, Z (3)
    filter_output(n, xc, y1, lp, ll.B1, sig, S_e, sig, S_v1, S)                     # eqs. (21), (38): v1 ~ e'
    for i in range(n):
        w[wl.de + i * S] = sig[S_v1 + i * S]
    ns, dTf = ad.sliding(n, lp, ll, w, wl, sig, S_s, S_e, dh, xc, S)                # (28)-(30), (23)

    M1 = m1 / l1                                                                    # eqs. (34), (35); m1 = M1 l1
    for i in range(n):                                   # both, then one store: a select in the lanes
        s_i = sig[S_s + i * S]
        outside = dTf / m1 * (m1 * sign(s_i))                                       # ||s|| > l1
        inside = dTf / M1 * (M1 * s_i)
        sig[S_Phi + i * S] = outside if ns > l1 else inside

    ad.certainty_terms(kind, n, lp, ll, xc, Ph, w, wl, S)                           # M_hat, M_hat + J, C_hat q_r', G_hat
    for i in range(n):                                                              # eq. (33)
        w[wl.alpha + i * S] = w[wl.qr_dd + i * S] + lam_c * sig[S_s + i * S]        # q_r'' + lambda_c s
    if ll.reading == READING_PAPER:
        rigid_M(kind, n, lp, ll.P_true, lp, ll.mc, w, wl.tl, w, wl.Mx, S)                         # K = lc (M + J) - Ks, TRUE M
    else:
        for k in range(n * n):
            w[wl.Mx + k * S] = w[wl.Mh + k * S]                                     # K = lc (M_hat + J) - Ks
    for i in range(n):
        acc = w[wl.Cqr + i * S] + w[wl.Gh + i * S] + sig[S_Phi + i * S]
        for j in range(n):
            Kij = lam_c * w[wl.Mx + (i * n + j) * S]
            if i == j:
                Kij += lam_c * lp[ll.J + i * S] - lp[ll.Ks + i * S]
            acc += w[wl.MJ + (i * n + j) * S] * w[wl.alpha + j * S] - Kij * sig[S_s + j * S]
        sig[S_us + i * S] = acc

    ad.elastic_error(kind, n, lp, ll, xc, Ph, w, wl, sig, S_us, S_h0, S_eta, S_Z, S)   # h0 (13), eta (14)
    filter_output(n, xc, y2, lp, ll.B2, sig, S_eta, sig, S_v2, S)                   # eqs. (21), (41): v2 ~ eta'
    for i in range(n):
        w[wl.deta + i * S] = sig[S_v2 + i * S]
    ad.fast_torque(n, lp, ll, w, wl, sig, S_uf, S_us, S_eta, S)                     # (40); u = u_s + u_f

    # ---- controller-state derivatives
    filter_derivative(n, xc, y1, lp, ll.A1, lp, ll.B1, sig, S_e, dxc, dxb, S)             # eq. (20) for (38)
    filter_derivative(n, xc, y2, lp, ll.A2, lp, ll.B2, sig, S_eta, dxc, dxb + n * S, S)   # eq. (20) for (41)
    ad.regressor(kind, n, lp, ll, w, wl, sig, S_s, lam_c, S)                              # Y of (31)
    o = dxb + 2 * n * S
    sigma = lp[ll.sigma]
    for j in range(npar):
        YTs = 0.0
        for i in range(n):
            YTs += w[wl.Y + (i * npar + j) * S] * sig[S_s + i * S]                         # Y^T s (erratum of (36))
        if ll.reading == READING_PAPER:
            dxc[o + j * S] = YTs / lp[ll.Gamma + j * S] + (lp[ll.P_true + j * S] - xc[Ph + j * S])           # (36) as printed
        else:
            dxc[o + j * S] = (YTs - sigma * (xc[Ph + j * S] - lp[ll.P_hat0 + j * S])) / lp[ll.Gamma + j * S]  # (36) implementable
    o = dxb + (2 * n + npar) * S
    for j in range(3):
        fns = w[wl.f + j * S] * ns if ns > l1 else w[wl.f + j * S] * ns * ns                            # (37)
        dxc[o + j * S] = (fns - lp[ll.a + j * S] * xc[dh + j * S]) / lp[ll.Gamma_d + j * S]              # d -> d_hat


def raoftc_initial_state(lp, xc, w, wl):
    """Controller state at the first measurement (in w[wl.meas:]); the filter starts of docs/fidelity.md (F9).

    Plain Python around the compiled kernel: y1 from e(0); P_hat(0), d_hat(0) from
    the parameters; then eta(0) (which does not depend on y2) is evaluated and y2
    set from it.
    """
    from .laws import law_eval
    n, npar = int(lp[3]), int(lp[4])
    ll = py(law_layout_dims)(lp, n, npar, int(lp[5]))
    sig = np.zeros(ad.N_SIGNALS * n)
    for i in range(n):
        sig[i] = w[wl.ref + i] - w[wl.meas + i]
    rest = ll.init1 == INIT_REST
    py(filter_initial_state)(n, INIT_BUMPLESS if rest else ll.init1, lp, ll.B1, sig, 0, xc, 0)
    if rest:                                           # v1(0) = e'(0) of an arm at rest: q_d'(0) - 0 (F9a)
        for i in range(n):
            xc[i] += w[wl.ref + n + i]
    for i in range(n):
        xc[n + i] = 0.0
    for j in range(npar):
        xc[2 * n + j] = lp[ll.P_hat0 + j]
    for j in range(3):
        xc[2 * n + npar + j] = lp[ll.d_hat0 + j]
    law_eval(lp, xc, 0, np.zeros_like(xc), 0, sig, 0, w, wl)
    py(filter_initial_state)(n, INIT_BUMPLESS if rest else ll.init2, lp, ll.B2, sig, n, xc, n)   # on eta(0)


def raoftc_reference(spec, plant, xc, x, model):
    """Eqs. (33)-(41) in plain numpy (registry.Reference): u, d xc/dt and the signals at the state xc and the
    point x (measured q, theta; q_d, q_d', q_d''), with the rigid model in numpy (``model``)."""
    g = ad.reference_parameters(spec, plant)
    n, n_par = plant.n, plant.rigid.n_par
    y1, y2, P_hat, d_hat = ad.reference_blocks(xc, n, n_par)
    Lam, J, K = g["Lam"], g["J"], g["K"]
    q = x.q
    e = x.q_d - q                                                       # tracking error
    Z = K * (x.theta - q)                                               # eq. (3)
    v1 = y1 + g["B1"] * e                                               # eqs. (21), (38): v1 ~ e'
    qdot_hat = x.dq_d - v1                                              # q' = q_d' - e'
    qr_d = x.dq_d + Lam * e                                             # eq. (28)
    qr_dd = x.ddq_d + Lam * v1                                          # eq. (29)
    s = v1 + Lam * e                                                    # eq. (30)
    f = np.array([1.0, np.linalg.norm(e), np.linalg.norm(v1)])          # eq. (23)
    ns = np.linalg.norm(s)
    l1 = g["l1"]
    Phi = d_hat @ f * (np.sign(s) if ns > l1 else s)                    # eqs. (34), (35): m1, M1 cancel
    M_hat = model.M(q, P_hat)
    MJ = M_hat + np.diag(J)
    C_qr = model.Cv(q, qdot_hat, qr_d, P_hat)
    G_hat = model.G(q, P_hat)
    lam_c = g["lam_c"]
    alpha = qr_dd + lam_c * s
    M_K = model.M(q) if g["reading"] == ad.READING_PAPER else M_hat    # TRUE M in K (paper) or M_hat
    Kc = lam_c * (M_K + np.diag(J)) - np.diag(g["Ks"])                  # K of eq. (33)
    u_s = MJ @ alpha - Kc @ s + C_qr + G_hat + Phi                      # eq. (33)
    h0 = ad.reference_h0(M_hat, J, u_s, model.Cv(q, qdot_hat, qdot_hat, P_hat) + G_hat)   # eq. (13), mu = 0
    eta = h0 - Z                                                        # eq. (14)
    v2 = y2 + g["B2"] * eta                                             # eqs. (21), (41): v2 ~ eta'
    if g["fast_gains"] == ad.FAST_CONSTANT:
        u_f = g["KP"] * eta + g["KD"] * v2                              # eq. (40), section-6 gains
    else:
        Jmu = J / K                                                     # J mu, mu_i = 1 / K_i
        u_f = Jmu * g["kp"] * eta - eta - J * np.linalg.solve(M_hat, eta) + Jmu * g["kv"] * v2   # eq. (40)
    u = u_s + u_f                                                       # eqs. (12), (16)
    dy1 = -g["A1"] * y1 - g["A1"] * g["B1"] * e                         # eq. (20) for (38)
    dy2 = -g["A2"] * y2 - g["A2"] * g["B2"] * eta                       # eq. (20) for (41)
    Y = model.Y(q, qdot_hat, qr_d, alpha if g["regressor"] == REGRESSOR_IMPROVED else qr_dd)   # (31)
    if g["reading"] == ad.READING_PAPER:
        dP = Y.T @ s / g["Gamma"] + (np.asarray(plant.rigid.P, float) - P_hat)          # (36) as printed
    else:
        dP = (Y.T @ s - g["sigma"] * (P_hat - g["P_hat0"])) / g["Gamma"]                # (36) implementable
    dd = ((f * ns if ns > l1 else f * ns * ns) - g["a"] * d_hat) / g["Gamma_d"]          # (37)
    sig = dict(s=s, eta=eta, h0=h0, u_s=u_s, u_f=u_f, v1=v1, v2=v2, e=e, Z=Z, Phi=Phi)
    return u, np.concatenate([dy1, dy2, dP, dd]), sig


def raoftc_reference_initial_state(spec, plant, x, model):
    """y1(0) from e(0), P_hat(0), d_hat(0), then y2(0) from eta(0): the filter starts of docs/fidelity.md (F9)."""
    g = ad.reference_parameters(spec, plant)
    n, n_par = plant.n, plant.rigid.n_par
    bumpless = spec.filter_init in ("bumpless", "rest")             # y(0) = v(0) - B xbar(0); else y(0) = 0
    e = x.q_d - x.q
    v1 = x.dq_d if spec.filter_init == "rest" else np.zeros(n)     # rest: v1(0) = q_d'(0) - q'(0), q'(0) = 0
    xc = np.concatenate([v1 - g["B1"] * e if bumpless else np.zeros(n), np.zeros(n), g["P_hat0"], g["d_hat0"]])
    eta = raoftc_reference(spec, plant, xc, x, model)[2]["eta"]
    xc[n:2 * n] = -g["B2"] * eta if bumpless else 0.0
    return xc


def _conditions(plant, spec, q0):
    from ..stability.conditions import raoftc_conditions
    return raoftc_conditions(plant, spec, q0)


def design(spec, d) -> dict:
    """RA-OFTC's design rule (docs/controllers.md, 'Design rules'), d a controllers/design.DesignPoint:
    the slow law of (28)-(37) by adaptive.slow_design (DR7)-(DR9), the fast law (40) by
    adaptive.fast_design (DR10)-(DR12) at the given K_P (default 1, section 6's), and the filters (19)-(21)
    by adaptive.filter_design (DR13): A1 = B1 = A2 = B2 = 3 omega_n,max of (DR10), within the sample rate
    (DR3), so that v1 ~ e' and v2 ~ eta' of (38), (41) follow the fastest closed fast loop with a phase lag
    of 18 degrees."""
    KP = ad.FAST_KP if spec.KP is None else float(np.max(np.atleast_1d(spec.KP)))
    g = ad.slow_design(d)
    g.update(ad.fast_design(d, KP))
    A = ad.filter_design(d, KP)
    g.update(A1=A, B1=A, A2=A, B2=A)                                               # (DR13)
    if spec.fast_gains != "computed":
        g.update(kp=0.0, kv=0.0)                 # the constant gains (40) read K_P, K_D only
    return g


LAW = register(Law(
    name="ra-oftc", title="RA-OFTC", spec=RAOFTC, kernel=raoftc_kernel, writes_trig=True, state_size=ad.state_size,
    packed_size=ad.packed_size, signals=ad.SIGNALS, initial_state=raoftc_initial_state, full_state=False,
    state_blocks=ad.STATE_BLOCKS, freeze=ad.freeze, conditions=_conditions, design=design,
    start_torque=ad.start_torque, sample_limit=SAMPLE_LIMIT,
    tuning_space={**{k: v for k, v in list(ad.TUNING_SPACE.items())[:4]},
                  "controller.gains.A1|controller.gains.B1|controller.gains.A2|controller.gains.B2": (0.05, 5.0),
                  **{k: v for k, v in list(ad.TUNING_SPACE.items())[4:]}}, filter_rates=ad.filter_rates, code=ad.law_code,
    reference=Reference(raoftc_reference, raoftc_reference_initial_state, variants=(
        {"reading": "paper"}, {"regressor": "standard", "sigma": 0.5}, {"filter_init": "zero"},
        {"filter_init": "bumpless"}, {"fast_gains": "computed", "kp": 300.0, "kv": 30.0})),
    description="the paper's robust adaptive output-feedback tracking controller, positions only",
    references="eqs. (33)-(41) of the paper; docs/fidelity.md"))
