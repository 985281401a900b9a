"""Exact feedback linearisation of the reduced flexible-joint model: Spong (1987), "Modeling and control
of elastic joint robots", ASME J. Dynamic Systems, Measurement, and Control 109.  Registered as
``feedback-linearisation``.

The labels (F1)-(F6) are this project's (docs/controllers.md restates every equation); the source's
own equation numbers could not be checked here and are not quoted.

Spong's reduced model  M(q) q'' + C(q, q') q' + G(q) = K (theta - q),  J theta'' + K (theta - q) = u
has relative degree 4 from u to q.  With tau(t) = M(q) q'' + C(q, q') q' + G(q) = K (theta - q) (the
link equation) and its derivatives along the motion (analytic, controllers/_baseline.py):

    q''  = M^-1 (K (theta - q) - C(q, q') q' - G(q))                                    (F1)
    q''' = M^-1 (K (theta' - q') - [tau' at q''' = 0])          (tau' = M q''' + M' q'' + (C q')' + G')   (F2)
    tau'' = M q'''' + 2 M' q''' + M'' q'' + (C q')'' + G''  = K (theta'' - q'')                      (F3)
    u = J theta'' + K (theta - q),  theta'' = q'' + K^-1 tau''(q'''' = v)                             (F4)

so that q'''' = v exactly (with the exact model), and the outer loop is a linear 4th-order tracking law

    v = q_d'''' + k3 (q_d''' - q''') + k2 (q_d'' - q'') + k1 (q_d' - q') + k0 (q_d - q)           (F5)

with the gains of the pole placement (s + p)^4: k3 = 4 p, k2 = 6 p^2, k1 = 4 p^3, k0 = p^4 (the
error's four poles at -p, per joint; ``pole`` = p in rad/s)                                       (F6)

q_d''' and q_d'''' come from q_d'' by the reference filter of _baseline.py (the engines hand a law
q_d, q_d', q_d'' only): ``reference_derivatives = "filter"`` (rate ``ref_filter``), or ``neglect``.

Full state: reads q, theta, q', theta'; q'' and q''' are computed from them with the (nominal) model,
(F1), (F2).  Built from the exact model it is the ideal-knowledge reference (up to the reference
filter's lag); from a nominal model (scenario controller.nominal) it shows the sensitivity.
State xc = (z3, z4): the reference filter.  Signals (e, q_dd, q_ddd, v).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._jit import njit
from .._layout import work_layout
from .._linalg import solve_spd
from ..models.rigid import rigid_trig
from . import _baseline as bl
from .pd_gravity import REF_DERIVATIVES, reference_filter_initial
from ._baseline import JET_RTOL
from .registry import Law, Reference, register

N_GAINS = 2          # pole, ref_filter
SIGNALS = ("e", "q_dd", "q_ddd", "v")


@dataclass(frozen=True)
class FeedbackLinearisation(bl.BaselineSpec):
    """Exact feedback linearisation of Spong's reduced model (Spong 1987), outer loop (F5), (F6).

    pole: p (rad/s), the four error poles at -p per joint.  reference_derivatives, ref_filter: how
    q_d''' and q_d'''' are obtained.  Gains left None come from the design rule (:func:`design`);
    ``FeedbackLinearisation.textbook()`` has the textbook ones.
    """

    pole: float | tuple | None = None
    ref_filter: float | tuple | None = None
    reference_derivatives: str = "filter"

    name = "FL"
    key = "feedback-linearisation"
    full_state = 1
    _GAINS = ("pole", "ref_filter")
    _TEXTBOOK = dict(pole=40.0, ref_filter=1000.0)
    _OPTIONS = (("reference_derivatives", REF_DERIVATIVES),)

    is_simulation_only = False


state_size = bl.reference_filter_state_size      # z3, z4 of the reference filter
packed_size = bl.packed_size_for(N_GAINS)


@njit(nrt=False)
def feedback_linearisation_kernel(lp, xc, xco, dxc, dxo, sig, so, w, l, S_, code_, kind_, n_, n_par_, n_mc_):
    """Feedback linearisation: u -> w[wl.u:], d(z3, z4)/dt -> dxc[dxo:], signals -> sig[so:]
    (registry kernel contract); (F1)-(F6) of the module docstring."""
    S = S_
    n = n_
    kind = kind_
    wl = work_layout(kind_, n_, n_par_, n_mc_, S, l)
    bo = bl.baseline_layout(n_, n_par_, n_mc_, S, l)
    neglect = bl.option(lp, l, S, code_, 0)
    PO = bo.G
    RF = bo.G + n * S
    mq = wl.meas
    mth = wl.meas + n * S
    mqd = wl.meas + 2 * n * S
    mthd = wl.meas + 3 * n * S
    rq = wl.ref
    rqd = wl.ref + n * S
    rqdd = wl.ref + 2 * n * S
    sb = l + so * S
    S_e, S_qdd, S_qddd, S_v = sb, sb + n * S, sb + 2 * n * S, sb + 3 * n * S

    rigid_trig(kind, n, lp, bo.mc, w, mq, w, wl.tl, S)        # the measured q's trig block: the engine's plant reads it (plant_kernel)
    bl.reference_filter(n, lp, RF, xc, l + xco * S, dxc, l + dxo * S, w, rqdd, wl.qr_d, wl.qr_dd,
                        neglect, S)                                                  # q_d''', q_d''''
    for i in range(n):
        w[wl.alpha + i * S] = 0.0
    # (F1): tau at q'' = 0 is C q' + G; q'' = M^-1 (K (theta - q) - C q' - G)
    bl.inverse_dynamics_jet(kind, n, lp, bo.P, bo.mc, w, mq, mqd, wl.alpha, wl.alpha, wl.alpha,
                            w, wl.Cqr, wl.Gh, wl.CqG, wl.Mh, wl.tp, S)
    for i in range(n):
        w[wl.w1 + i * S] = lp[bo.K + i * S] * (w[mth + i * S] - w[mq + i * S]) - w[wl.Cqr + i * S]
    solve_spd(n, w, wl.Mh, w, wl.w1, w, wl.qdh, w, wl.L, S)                          # (F1): q'' -> qdh
    # (F2): tau' at q''' = 0 is M' q'' + (C q')' + G'; q''' = M^-1 (K (theta' - q') - that)
    bl.inverse_dynamics_jet(kind, n, lp, bo.P, bo.mc, w, mq, mqd, wl.qdh, wl.alpha, wl.alpha,
                            w, wl.Cqr, wl.Gh, wl.CqG, wl.Mh, wl.tp, S)
    for i in range(n):
        w[wl.w1 + i * S] = lp[bo.K + i * S] * (w[mthd + i * S] - w[mqd + i * S]) - w[wl.Gh + i * S]
    solve_spd(n, w, wl.Mh, w, wl.w1, w, wl.de, w, wl.L, S)                           # (F2): q''' -> de
    # (F5), (F6): the outer loop
    for i in range(n):
        p = lp[PO + i * S]
        k3 = 4.0 * p                                                                  # (F6)
        k2 = 6.0 * p * p
        k1 = 4.0 * p * p * p
        k0 = p * p * p * p
        e = w[rq + i * S] - w[mq + i * S]
        v = (w[wl.qr_dd + i * S] + k3 * (w[wl.qr_d + i * S] - w[wl.de + i * S])
             + k2 * (w[rqdd + i * S] - w[wl.qdh + i * S])
             + k1 * (w[rqd + i * S] - w[mqd + i * S])
             + k0 * e)                                                                # (F5)
        w[wl.deta + i * S] = v
        sig[S_e + i * S] = e
        sig[S_qdd + i * S] = w[wl.qdh + i * S]
        sig[S_qddd + i * S] = w[wl.de + i * S]
        sig[S_v + i * S] = v
    # (F3): tau'' with q'''' = v
    bl.inverse_dynamics_jet(kind, n, lp, bo.P, bo.mc, w, mq, mqd, wl.qdh, wl.de, wl.deta,
                            w, wl.Cqr, wl.Gh, wl.CqG, wl.Mh, wl.tp, S)
    for i in range(n):
        Ki = lp[bo.K + i * S]
        thdd = w[wl.qdh + i * S] + w[wl.CqG + i * S] / Ki                               # (F4): theta''
        w[wl.u + i * S] = lp[bo.J + i * S] * thdd + Ki * (w[mth + i * S] - w[mq + i * S])   # (F4)


def feedback_linearisation_reference(spec, plant, xc, x, model):
    """(F1)-(F6) in plain numpy (registry.Reference), q_d''' and q_d'''' from the reference filter of (P3)."""
    p, a = (np.asarray(g, float) for g in spec._gains(plant.n))
    J, K = np.asarray(plant.J, float), np.asarray(plant.K, float)
    n = plant.n
    z3, z4 = xc[:n], xc[n:2 * n]
    v3 = a * (x.ddq_d - z3)                                                # q_d''' by the filter
    v4 = a * (v3 - z4)                                                     # q_d''''
    d3, d4 = (np.zeros(n), np.zeros(n)) if spec.reference_derivatives == "neglect" else (v3, v4)
    q, qd, zero = x.q, x.qdot, np.zeros(n)
    M = model.M(q)
    qdd = np.linalg.solve(M, K * (x.theta - q) - model.inverse_dynamics(q, qd, zero))   # (F1)
    dtau0 = model.jet(q, qd, qdd, zero, zero)[1]                                         # (F2): tau' at q''' = 0
    qddd = np.linalg.solve(M, K * (x.thetadot - qd) - dtau0)                             # (F2)
    k3, k2, k1, k0 = 4 * p, 6 * p ** 2, 4 * p ** 3, p ** 4                               # (F6)
    e = x.q_d - q
    v = d4 + k3 * (d3 - qddd) + k2 * (x.ddq_d - qdd) + k1 * (x.dq_d - qd) + k0 * e    # (F5)
    ddtau = model.jet(q, qd, qdd, qddd, v)[2]                                            # (F3), q'''' = v
    u = J * (qdd + ddtau / K) + K * (x.theta - q)                                        # (F4)
    return u, np.concatenate([v3, v4]), dict(e=e, q_dd=qdd, q_ddd=qddd, v=v)


#: the reference filter's rate in units of the pole (1000 1/s at p = 40)
REF_FILTER_RATIO = 25.0


def design(spec, d) -> dict:
    """The feedback linearisation's design rule (docs/controllers.md, 'Design rules'), d a
    controllers/design.DesignPoint:

        p = omega_s (DR2): the four error poles at the slow bandwidth, a fifth of the slowest joint frequency  (DR18)
        ref_filter = REF_FILTER_RATIO p, within the sample rate (DR3)                                          (DR19)
    """
    p = d.omega_s                                                                     # (DR18)
    return dict(pole=p, ref_filter=float(d.filter_rate(REF_FILTER_RATIO * p)))        # (DR19)


LAW = register(Law(
    name="feedback-linearisation", title="FL", spec=FeedbackLinearisation, kernel=feedback_linearisation_kernel,
    writes_trig=True, state_size=state_size, packed_size=packed_size, signals=SIGNALS,
    initial_state=bl.reference_filter_initial_state, full_state=True,
    state_blocks=(("z3", lambda n, n_par: n), ("z4", lambda n, n_par: n)), freeze=lambda spec: spec,
    conditions=None, filter_rates=bl.reference_filter_rates(1), code=bl.baseline_code, design=design,
    tuning_space={"controller.gains.pole": (0.2, 5.0), "controller.gains.ref_filter": (0.1, 5.0)},
    reference=Reference(feedback_linearisation_reference, reference_filter_initial,
                        variants=({"reference_derivatives": "neglect"},),
                        rtol=JET_RTOL),
    description="exact feedback linearisation of Spong's reduced model, linear 4th-order outer loop",
    references="Spong (1987) ASME J. Dyn. Sys. Meas. Control 109; docs/controllers.md"))
