"""Spong's composite singular-perturbation control: Spong, Khorasani, Kokotovic (1987), "An integral
manifold approach to the feedback control of flexible joint robots", IEEE J. Robotics and Automation
3(4).  Registered as ``spong-composite``.

u = u_s + u_f: a slow law designed on the rigid (reduced, mu = 0) model, plus a fast law that damps
the joint-spring velocity.  The labels (S1)-(S3) are this project's (docs/controllers.md restates
every equation); the source's own equation numbers could not be checked here and are not quoted.

Singular-perturbation form: z = K (theta - q) the elastic torque, K = 1/eps^2 (eps_i = 1/sqrt(K_i), the
paper's mu_i = eps_i^2 = 1/K_i), fast time tau = t / eps.  At eps = 0 the slow system is the rigid
model (M(q) + J) q'' + C(q, q') q' + G(q) = u_s; the fast (boundary-layer) feedback is on
dz/dtau = eps z' = sqrt(K) (theta' - q'):

    u_s = (M(q) + J) (q_d'' + K_D (q_d' - q') + K_P (q_d - q)) + C(q, q') q' + G(q)     (S1)
    u_f = -K_v eps z' = -K_v sqrt(K) (theta' - q')                                    (S2)
    u = u_s + u_f                                                                      (S3)

(S1) is the computed-torque law on the rigid model with the nominal M, C, G, J (the slow control of
the corrected manifold at order zero: the O(eps) manifold corrections are not added).  With
J theta'' + z = u the boundary layer is d^2 z/dtau^2 = -(J^-1 + M^-1) z - J^-1 K_v dz/dtau + (slow):
K_v sets its damping; the default 0.45 gives zeta ~ 0.7 for J = 0.1 (docs/controllers.md).

Full state: reads q, q', theta' (theta only through the fast law's velocity difference).
No controller state.  Signals (e, u_s, u_f).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba.extending import register_jitable

from .._jit import njit
from .._layout import work_layout
from ..models.rigid import rigid_Cv, rigid_G, rigid_M, rigid_trig
from . import _baseline as bl
from .registry import Law, Reference, register

N_GAINS = 3          # KP_slow, KD_slow, Kv_fast
SIGNALS = ("e", "u_s", "u_f")


@dataclass(frozen=True)
class SpongComposite(bl.BaselineSpec):
    """Composite control (Spong, Khorasani, Kokotovic 1987): rigid computed torque (S1) + fast damping (S2).

    KP_slow, KD_slow: the slow PD gains K_P, K_D of (S1) (1/s^2, 1/s); Kv_fast: the fast damping K_v of
    (S2), in the singular-perturbation scale (u_f = -K_v sqrt(K) (theta' - q')).  Gains left None come from
    the design rule (:func:`design`); ``SpongComposite.textbook()`` has the textbook ones.
    """

    KP_slow: float | tuple | None = None
    KD_slow: float | tuple | None = None
    Kv_fast: float | tuple | None = None

    name = "Composite"
    key = "spong-composite"
    full_state = 1
    _GAINS = ("KP_slow", "KD_slow", "Kv_fast")
    _ALLOW_ZERO = ("Kv_fast",)
    _TEXTBOOK = dict(KP_slow=400.0, KD_slow=40.0, Kv_fast=0.45)

    is_simulation_only = False


@register_jitable
def state_size(n: int, n_par: int) -> int:
    return 0


packed_size = bl.packed_size_for(N_GAINS)


@njit(nrt=False)
def spong_composite_kernel(lp, xc, xco, dxc, dxo, sig, so, w, l, S_, code_, kind_, n_, n_par_, n_mc_):
    """Composite control: u -> w[wl.u:], signals -> sig[so:] (registry kernel contract); (S1)-(S3)."""
    S = S_
    n = n_
    kind = kind_
    wl = work_layout(kind_, n_, n_par_, n_mc_, S, l)
    bo = bl.baseline_layout(n_, n_par_, n_mc_, S, l)
    KP = bo.G
    KD = bo.G + n * S
    KV = bo.G + 2 * n * S
    mq = wl.meas
    mqd = wl.meas + 2 * n * S
    mthd = wl.meas + 3 * n * S
    rq = wl.ref
    rqd = wl.ref + n * S
    rqdd = wl.ref + 2 * n * S
    sb = l + so * S
    S_e, S_us, S_uf = sb, sb + n * S, sb + 2 * n * S

    rigid_trig(kind, n, lp, bo.mc, w, mq, w, wl.tl, S)
    rigid_M(kind, n, lp, bo.P, lp, bo.mc, w, wl.tl, w, wl.Mh, S)                              # nominal M(q)
    rigid_Cv(kind, n, lp, bo.P, lp, bo.mc, w, wl.tl, w, mqd, w, mqd, w, wl.Cqr, S)            # C(q, q') q'
    rigid_G(kind, n, lp, bo.P, lp, bo.mc, w, wl.tl, w, wl.Gh, S)                   # G(q)
    for i in range(n):
        e = w[rq + i * S] - w[mq + i * S]
        sig[S_e + i * S] = e
        w[wl.alpha + i * S] = (w[rqdd + i * S] + lp[KD + i * S] * (w[rqd + i * S] - w[mqd + i * S])
                               + lp[KP + i * S] * e)                                # (S1): q_d'' + K_D e' + K_P e
    for i in range(n):
        acc = w[wl.Cqr + i * S] + w[wl.Gh + i * S]                                   # (S1): C q' + G
        for j in range(n):
            acc += w[wl.Mh + (i * n + j) * S] * w[wl.alpha + j * S]                  # (S1): M alpha
        acc += lp[bo.J + i * S] * w[wl.alpha + i * S]                                # (S1): J alpha
        sig[S_us + i * S] = acc
        sig[S_uf + i * S] = -lp[KV + i * S] * math.sqrt(lp[bo.K + i * S]) * (w[mthd + i * S] - w[mqd + i * S])  # (S2)
        w[wl.u + i * S] = sig[S_us + i * S] + sig[S_uf + i * S]                       # (S3)


def spong_composite_reference(spec, plant, xc, x, model):
    """(S1)-(S3) in plain numpy (registry.Reference)."""
    KP, KD, Kv = (np.asarray(g, float) for g in spec._gains(plant.n))
    J, K = np.asarray(plant.J, float), np.asarray(plant.K, float)
    e = x.q_d - x.q
    a = x.ddq_d + KD * (x.dq_d - x.qdot) + KP * e                                          # (S1)
    u_s = (model.M(x.q) + np.diag(J)) @ a + model.Cv(x.q, x.qdot, x.qdot) + model.G(x.q)   # (S1)
    u_f = -Kv * np.sqrt(K) * (x.thetadot - x.qdot)                                          # (S2)
    return u_s + u_f, np.zeros(0), dict(e=e, u_s=u_s, u_f=u_f)                            # (S3)


def no_state(spec, plant, x, model):
    """No controller state."""
    return np.zeros(0)


#: the boundary layer's damping ratio that K_v sets (docs/controllers.md)
FAST_ZETA = 0.7


def design(spec, d) -> dict:
    """The composite law's design rule (docs/controllers.md, 'Design rules'), d a controllers/design.DesignPoint:

        K_P = omega_s^2,  K_D = 2 omega_s: e'' + K_D e' + K_P e = 0 critically damped at omega_s (DR2)        (DR16)
        K_v,i = 2 FAST_ZETA J_i sqrt(1/J_i + (M^-1)_ii(q0)): the boundary layer
        d^2 z/dtau^2 = -(J^-1 + M^-1) z - J^-1 K_v dz/dtau at damping ratio FAST_ZETA, per joint            (DR17)
    """
    w = d.omega_s
    return dict(KP_slow=w * w, KD_slow=2.0 * w,                                          # (DR16)
                Kv_fast=2.0 * FAST_ZETA * d.J * np.sqrt(1.0 / d.J + d.m_inv))            # (DR17)


#: (DR3a) the largest omega_f,max Ts at which the composite rule was measured to hold in a sampled loop (Euler,
#: zero-order hold, the task of docs/controllers.md): it tracked at 0.37 to 0.92 (the Panda at 1 kHz) and diverged
#: at 1.31 (finger_edu at 5 kHz) and above
SAMPLE_LIMIT = 1.0


LAW = register(Law(
    name="spong-composite", title="Composite", spec=SpongComposite, kernel=spong_composite_kernel,
    state_size=state_size, packed_size=packed_size, signals=SIGNALS, initial_state=bl.no_initial_state,
    writes_trig=True,
    full_state=True, state_blocks=(), freeze=lambda spec: spec, conditions=None, filter_rates=None,
    code=bl.baseline_code, design=design, sample_limit=SAMPLE_LIMIT,
    tuning_space={"controller.gains.KP_slow": (0.05, 20.0), "controller.gains.KD_slow": (0.05, 20.0),
                  "controller.gains.Kv_fast": (0.02, 20.0)},
    reference=Reference(spong_composite_reference, no_state),
    description="Spong's composite control: rigid computed torque on M + J plus fast damping of theta' - q'",
    references="Spong, Khorasani, Kokotovic (1987) IEEE J. Robotics and Automation 3(4); docs/controllers.md"))
