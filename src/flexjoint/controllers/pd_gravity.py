"""Motor-side PD with gravity compensation: Tomei (1991), De Luca, Siciliano, Zollo (2005), and the
tracking form built on the rigid inverse dynamics.  Registered as ``pd-gravity``.

References (docs/controllers.md, 'PD with gravity compensation', restates every equation with its label):

- P. Tomei, "A simple PD controller for robots with elastic joints", IEEE Trans. Automatic Control
  36(10), 1991: constant compensation at the set point, labels (T1), (T2).
- A. De Luca, B. Siciliano, L. Zollo, "PD control with on-line gravity compensation for robots with
  elastic joints: theory and experiments", Automatica 41, 2005: gravity evaluated at a biased motor
  position, label (D1), refined towards the quasi-static link position, (D2).
- The tracking form the field uses (e.g. the feed-forward of Spong 1987's inverse dynamics): (P1)-(P3).

The equation labels are this project's (docs/controllers.md): the sources' own equation numbers could
not be checked here and are not quoted.

Measures theta and theta' only (motor side: the law never reads q or q' except for the signal e); it
differentiates nothing.  full_state = True because it reads the measured theta'.

mode = "regulation" (q_d constant; q_d', q_d'' unused):
    theta_d = q_d + K^-1 G(q_d)                                          (T1)
    u = K_P (theta_d - theta) - K_D theta' + G(q_d)                       (T2)   compensation = "constant"
    u = K_P (theta_d - theta) - K_D theta' + G(q_bar)                     (D1)   compensation = "online"
        q_bar_0 = theta - K^-1 G(q_d);  q_bar_(k+1) = theta - K^-1 G(q_bar_k), k < iterations   (D2)
mode = "tracking":
    tau_d = M(q_d) q_d'' + C(q_d, q_d') q_d' + G(q_d)  and tau_d', tau_d'' (analytic, _baseline.py)
    theta_d = q_d + K^-1 tau_d,  theta_d' = q_d' + K^-1 tau_d',  theta_d'' = q_d'' + K^-1 tau_d''   (P1)
    u = J theta_d'' + K (theta_d - q_d) + K_P (theta_d - theta) + K_D (theta_d' - theta')           (P2)
    q_d''' and q_d'''' (in tau_d', tau_d''): from q_d'' by the reference filter of _baseline.py
    (reference_derivatives = "filter", rate ref_filter) or neglected ("neglect")                     (P3)

State xc = (z3, z4): the reference filter (used by the tracking form only).
Signals (e, theta_d, q_bar, u_pd, u_ff): e = q_d - q, theta_d, the link position at which gravity is
compensated (q_d, or q_bar online), the PD part and the rest of u.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._jit import njit
from .._layout import work_layout
from ..models.rigid import rigid_trig
from . import _baseline as bl
from ._baseline import JET_RTOL
from .registry import Law, Reference, register

COMPENSATIONS = {"constant": 0, "online": 1}
MODES = {"regulation": 0, "tracking": 1}
REF_DERIVATIVES = {"filter": 0, "neglect": 1}
N_GAINS = 3          # KP_motor, KD_motor, ref_filter
SIGNALS = ("e", "theta_d", "q_bar", "u_pd", "u_ff")


@dataclass(frozen=True)
class PDGravity(bl.BaselineSpec):
    """Motor PD + gravity compensation (Tomei 1991; De Luca, Siciliano, Zollo 2005); tracking form (P1)-(P3).

    KP_motor, KD_motor: the motor-side PD gains K_P, K_D (Nm/rad, Nm s/rad; a number for every joint or one per joint).
    compensation: ``constant`` G(q_d) (T2) or ``online`` G(q_bar(theta)) (D1), (D2) (regulation only).
    mode: ``regulation`` (T1)-(D2) or ``tracking`` (P1)-(P3).  iterations: fixed-point steps (D2).
    Gains left None come from the design rule (:func:`design`); ``PDGravity.textbook()`` has the textbook ones.
    reference_derivatives, ref_filter: how q_d''', q_d'''' are obtained in the tracking form (P3).
    """

    KP_motor: float | tuple | None = None
    KD_motor: float | tuple | None = None
    ref_filter: float | tuple | None = None
    compensation: str = "constant"
    mode: str = "tracking"
    reference_derivatives: str = "filter"
    iterations: int = 3

    name = "PD+G"
    key = "pd-gravity"
    full_state = 1
    _GAINS = ("KP_motor", "KD_motor", "ref_filter")
    _TEXTBOOK = dict(KP_motor=2000.0, KD_motor=50.0, ref_filter=1000.0)
    _OPTIONS = (("compensation", COMPENSATIONS), ("mode", MODES), ("reference_derivatives", REF_DERIVATIVES))

    def _extra(self, n):
        it = bl._positive_int("controller.iterations", self.iterations)
        if self.compensation == "online" and self.mode == "tracking":
            raise ValueError("controller.compensation: 'online' is a regulation law (De Luca, Siciliano, Zollo "
                             "2005); use mode = 'regulation', or compensation = 'constant' for tracking")
        return [it]

    is_simulation_only = False


state_size = bl.reference_filter_state_size      # z3, z4 of the reference filter
packed_size = bl.packed_size_for(N_GAINS)


@njit(nrt=False)
def pd_gravity_kernel(lp, xc, xco, dxc, dxo, sig, so, w, l, S_, code_, kind_, n_, n_par_, n_mc_):
    """PD + gravity compensation: u -> w[wl.u:], d(z3, z4)/dt -> dxc[dxo:], signals -> sig[so:]
    (registry kernel contract).  Equations (T1)-(P3) of the module docstring."""
    S = S_
    n = n_
    kind = kind_
    wl = work_layout(kind_, n_, n_par_, n_mc_, S, l)
    bo = bl.baseline_layout(n_, n_par_, n_mc_, S, l)
    comp = bl.option(lp, l, S, code_, 0)
    mode = bl.option(lp, l, S, code_, 1)
    neglect = bl.option(lp, l, S, code_, 2)
    iters = bl.option(lp, l, S, code_, 3)
    KP = bo.G
    KD = bo.G + n * S
    RF = bo.G + 2 * n * S
    mq = wl.meas
    mth = wl.meas + n * S
    mthd = wl.meas + 3 * n * S
    rq = wl.ref
    rqd = wl.ref + n * S
    rqdd = wl.ref + 2 * n * S
    sb = l + so * S
    S_e, S_thd, S_qb, S_pd, S_ff = sb, sb + n * S, sb + 2 * n * S, sb + 3 * n * S, sb + 4 * n * S

    rigid_trig(kind, n, lp, bo.mc, w, mq, w, wl.tl, S)        # the measured q's trig block: the engine's plant reads it (plant_kernel)
    bl.reference_filter(n, lp, RF, xc, l + xco * S, dxc, l + dxo * S, w, rqdd, wl.qr_d, wl.qr_dd,
                        neglect, S)                                                  # (P3)
    for i in range(n):
        sig[S_e + i * S] = w[rq + i * S] - w[mq + i * S]                             # e = q_d - q (signal)
        w[wl.alpha + i * S] = 0.0
    if mode == 0:
        # G(q_d): the inverse dynamics at rest
        bl.inverse_dynamics_jet(kind, n, lp, bo.P, bo.mc, w, rq, wl.alpha, wl.alpha, wl.alpha, wl.alpha,
                                w, wl.Gh, wl.de, wl.deta, wl.Mx, wl.tp, S)
        for i in range(n):
            thd = w[rq + i * S] + w[wl.Gh + i * S] / lp[bo.K + i * S]                  # Tomei (1991), (T1)
            sig[S_thd + i * S] = thd
            sig[S_pd + i * S] = lp[KP + i * S] * (thd - w[mth + i * S]) - lp[KD + i * S] * w[mthd + i * S]  # (T2)
            sig[S_qb + i * S] = w[rq + i * S]
            w[wl.Cqr + i * S] = w[wl.Gh + i * S]                                       # G(q_d), (T2)
        if comp == 1:
            for i in range(n):
                w[wl.w1 + i * S] = w[mth + i * S] - w[wl.Gh + i * S] / lp[bo.K + i * S]   # De Luca et al., (D1)
            for k in range(iters):
                bl.inverse_dynamics_jet(kind, n, lp, bo.P, bo.mc, w, wl.w1, wl.alpha, wl.alpha, wl.alpha,
                                        wl.alpha, w, wl.w2, wl.de, wl.deta, wl.Mx, wl.tp, S)
                for i in range(n):
                    w[wl.w1 + i * S] = w[mth + i * S] - w[wl.w2 + i * S] / lp[bo.K + i * S]  # (D2)
            bl.inverse_dynamics_jet(kind, n, lp, bo.P, bo.mc, w, wl.w1, wl.alpha, wl.alpha, wl.alpha,
                                    wl.alpha, w, wl.Cqr, wl.de, wl.deta, wl.Mx, wl.tp, S)       # G(q_bar), (D1)
            for i in range(n):
                sig[S_qb + i * S] = w[wl.w1 + i * S]
        for i in range(n):
            sig[S_ff + i * S] = w[wl.Cqr + i * S]
    else:
        bl.inverse_dynamics_jet(kind, n, lp, bo.P, bo.mc, w, rq, rqd, rqdd, wl.qr_d, wl.qr_dd,
                                w, wl.Cqr, wl.Gh, wl.CqG, wl.Mh, wl.tp, S)                    # tau_d, tau_d', tau_d''
        for i in range(n):
            Ki = lp[bo.K + i * S]
            thd = w[rq + i * S] + w[wl.Cqr + i * S] / Ki                               # (P1)
            thd_d = w[rqd + i * S] + w[wl.Gh + i * S] / Ki                             # (P1)
            thd_dd = w[rqdd + i * S] + w[wl.CqG + i * S] / Ki                          # (P1)
            sig[S_thd + i * S] = thd
            sig[S_qb + i * S] = w[rq + i * S]
            sig[S_pd + i * S] = (lp[KP + i * S] * (thd - w[mth + i * S])
                                 + lp[KD + i * S] * (thd_d - w[mthd + i * S]))          # (P2), PD part
            sig[S_ff + i * S] = lp[bo.J + i * S] * thd_dd + Ki * (thd - w[rq + i * S])  # (P2), J theta_d'' + K (theta_d - q_d)
    for i in range(n):
        w[wl.u + i * S] = sig[S_pd + i * S] + sig[S_ff + i * S]                       # (T2), (D1), (P2)


def pd_gravity_reference(spec, plant, xc, x, model):
    """(T1)-(P3) in plain numpy (registry.Reference); the measured theta' and the reference filter's state."""
    KP, KD, a = (np.asarray(g, float) for g in spec._gains(plant.n))
    J, K = np.asarray(plant.J, float), np.asarray(plant.K, float)
    n = plant.n
    z3, z4 = xc[:n], xc[n:2 * n]
    v3 = a * (x.ddq_d - z3)                                               # (P3): q_d''' by the filter
    v4 = a * (v3 - z4)                                                    # (P3): q_d''''
    d3, d4 = (np.zeros(n), np.zeros(n)) if spec.reference_derivatives == "neglect" else (v3, v4)
    e = x.q_d - x.q
    q_bar = x.q_d
    if spec.mode == "regulation":
        G_d = model.G(x.q_d)
        theta_d = x.q_d + G_d / K                                         # (T1)
        u_pd = KP * (theta_d - x.theta) - KD * x.thetadot                 # (T2)
        if spec.compensation == "online":
            q_bar = x.theta - G_d / K                                     # (D1): q_bar_0
            for _ in range(spec.iterations):
                q_bar = x.theta - model.G(q_bar) / K                      # (D2)
        u_ff = model.G(q_bar)                                             # (T2), (D1)
    else:
        tau, dtau, ddtau = model.jet(x.q_d, x.dq_d, x.ddq_d, d3, d4)     # tau_d, tau_d', tau_d''
        theta_d = x.q_d + tau / K                                         # (P1)
        dtheta_d = x.dq_d + dtau / K
        ddtheta_d = x.ddq_d + ddtau / K
        u_pd = KP * (theta_d - x.theta) + KD * (dtheta_d - x.thetadot)    # (P2), the PD part
        u_ff = J * ddtheta_d + K * (theta_d - x.q_d)                      # (P2), J theta_d'' + K (theta_d - q_d)
    sig = dict(e=e, theta_d=theta_d, q_bar=q_bar, u_pd=u_pd, u_ff=u_ff)
    return u_pd + u_ff, np.concatenate([v3, v4]), sig


def reference_filter_initial(spec, plant, x, model):
    """z3(0) = q_d''(0), z4(0) = 0: the reference filter at rest, (P3)."""
    return np.concatenate([np.asarray(x.ddq_d, float), np.zeros(plant.n)])


#: the motor loop's stiffness K_P as a fraction of the joint's K, and its damping ratio (docs/controllers.md)
KP_FRACTION = 0.2
MOTOR_ZETA = 0.7
#: the reference filter's rate in units of the slow bandwidth omega_s: 25 omega_s (1000 1/s at omega_s = 40)
REF_FILTER_RATIO = 25.0


def design(spec, d) -> dict:
    """PD+G's design rule (docs/controllers.md, 'Design rules'), d a controllers/design.DesignPoint.  The motor
    loop with the link locked, J theta'' + K_D theta' + (K + K_P) theta, per joint:

        K_P,i = KP_FRACTION K_i;  K_D,i = 2 MOTOR_ZETA sqrt((K_i + K_P,i) J_i)                               (DR14)
        ref_filter = REF_FILTER_RATIO omega_s (DR2), within the sample rate (DR3)                               (DR15)
    """
    KP = KP_FRACTION * d.K                                                            # (DR14)
    return dict(KP_motor=KP, KD_motor=2.0 * MOTOR_ZETA * np.sqrt((d.K + KP) * d.J),
                ref_filter=float(d.filter_rate(REF_FILTER_RATIO * d.omega_s)))        # (DR15)


def start_torque(spec, d) -> np.ndarray:
    """PD+G's answer to a start error, for the rule's effort check: the motor PD on theta_d - theta, which follows
    the link's error e(0) within the motor loop's time (the link has not moved yet),
    |K_P,i e_i(0) + K_D,i e_i'(0)| (DR14a).  (DR6)'s slow-loop estimate is 10 times lower for this law: measured
    on the UR3 of example-robot-data 0.05 rad off its task, 8.7 Nm predicted at a wrist joint against 99.9 Nm
    applied, 1.85 times the 54 Nm limit."""
    e, de = d.start_error()
    return np.abs(np.asarray(spec.KP_motor, float) * e + np.asarray(spec.KD_motor, float) * de)    # (DR14a)


LAW = register(Law(
    name="pd-gravity", title="PD+G", spec=PDGravity, kernel=pd_gravity_kernel, writes_trig=True, state_size=state_size,
    packed_size=packed_size, signals=SIGNALS, initial_state=bl.reference_filter_initial_state, full_state=True,
    state_blocks=(("z3", lambda n, n_par: n), ("z4", lambda n, n_par: n)), freeze=lambda spec: spec,
    conditions=None, filter_rates=bl.reference_filter_rates(2), code=bl.baseline_code, design=design,
    start_torque=start_torque,
    tuning_space={"controller.gains.KP_motor": (0.05, 20.0), "controller.gains.KD_motor": (0.05, 20.0)},
    reference=Reference(pd_gravity_reference, reference_filter_initial, variants=(
        {"mode": "regulation"}, {"mode": "regulation", "compensation": "online", "iterations": 4},
        {"reference_derivatives": "neglect"}), rtol=JET_RTOL),
    description="motor-side PD with gravity compensation (constant or on-line), regulation or tracking",
    references="Tomei (1991) IEEE TAC 36(10); De Luca, Siciliano, Zollo (2005) Automatica 41; docs/controllers.md"))
