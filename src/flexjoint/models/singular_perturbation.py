"""Singular perturbation split of section 3: mu, h0, eta, slow model (9), fast models (15), (17).

The compiled :func:`h0_kernel` is what the controllers call; the Python
functions around it serve tests, docs and users who want to plot the split.
"""
from __future__ import annotations

import numpy as np
from .._jit import njit

from .._linalg import solve_spd


@njit(nrt=False, ir_inline=True)   # one call site per engine: inlined (flexjoint/_jit.py)
def h0_kernel(n, w, Mo, MJo, J, Jo, us, uso, CqG, co, out, oo, w1o, w2o, Lo, S=1):
    """Desired elastic torque on the slow manifold, eq. (13) with mu = 0 (docs/fidelity.md, 'Singular perturbation split').

    h0 = M (M + J)^-1 u_s + J (M + J)^-1 (C q' + G), with M at w[Mo:], M + J at
    w[MJo:], u_s at us[uso:], C q' + G at CqG[co:]; result into out[oo:].
    w[w1o:], w[w2o:], w[Lo:] are work space.  Entry k at offset + k S (see flexjoint/_linalg.py).
    """
    solve_spd(n, w, MJo, us, uso, w, w1o, w, Lo, S)
    solve_spd(n, w, MJo, CqG, co, w, w2o, w, Lo, S)
    for i in range(n):
        acc = J[Jo + i * S] * w[w2o + i * S]
        for j in range(n):
            acc += w[Mo + (i * n + j) * S] * w[w1o + j * S]
        out[oo + i * S] = acc


def mu(K) -> np.ndarray:
    """Perturbation parameter per joint, mu_i = 1/K_i; eqs. (4) and (8) with K = k I give mu = 1/k.

    Per joint, as the control law uses it (controllers/laws.py), so that unequal
    stiffnesses are treated the same way everywhere.
    """
    return 1.0 / np.asarray(K, float)


def h0(model, q, qd, u_s, J=None, P=None) -> np.ndarray:
    """Desired elastic torque h0(q, q', u_s) of eq. (13) at mu = 0, for ``model`` at P."""
    J = np.asarray(model.J if J is None else J, float)
    M = model.M(q, P)
    MJ = M + np.diag(J)
    CqG = model.Cv(q, qd, qd, P) + model.G(q, P)
    return M @ np.linalg.solve(MJ, np.asarray(u_s, float)) + J * np.linalg.solve(MJ, CqG)


def eta(h0_value, Z) -> np.ndarray:
    """Elastic torque error eta = h0 - Z, eq. (14)."""
    return np.asarray(h0_value, float) - np.asarray(Z, float)


def slow_qdd(model, q, qd, u_s, J=None, w=None, P=None) -> np.ndarray:
    """Slow subsystem (9) / (26): q'' = (M + J)^-1 (u_s - C q' - G - w)."""
    J = np.asarray(model.J if J is None else J, float)
    w = np.zeros(model.n) if w is None else np.asarray(w, float)
    MJ = model.M(q, P) + np.diag(J)
    return np.linalg.solve(MJ, np.asarray(u_s, float) - model.Cv(q, qd, qd, P) - model.G(q, P) - w)


def fast_eta_dd(model, q, eta_value, u_f, K, J=None, P=None) -> np.ndarray:
    """Fast subsystem (15): eta'' = mu^-1 ( -(J^-1 + M^-1) eta - J^-1 u_f ), mu = diag(mu_i)."""
    J = np.asarray(model.J if J is None else J, float)
    A = np.diag(1.0 / J) + np.linalg.inv(model.M(q, P))
    return (-(A @ np.asarray(eta_value, float)) - np.asarray(u_f, float) / J) / mu(np.broadcast_to(K, (model.n,)))


def fast_Z_dd(model, q, Z, u_f_star, K, J=None, P=None) -> np.ndarray:
    """Reshaped fast subsystem (17): Z'' = mu^-1 ( -(J^-1 + M^-1) Z - J^-1 u_f* )."""
    return fast_eta_dd(model, q, Z, u_f_star, K, J, P)


def fast_gains_from_kp_kv(model, q, K, kp, kv, J=None, P=None):
    """K_P = J mu k_p - J (J^-1 + M^-1), K_D = J mu k_v of eq. (40), at M(q; P) (pass P = P_hat for the law's)."""
    J = np.asarray(model.J if J is None else J, float)
    m = mu(np.broadcast_to(K, (model.n,)))
    KP = np.diag(J * m * np.asarray(kp, float)) - np.eye(model.n) - np.diag(J) @ np.linalg.inv(model.M(q, P))
    KD = np.diag(J * m * np.asarray(kv, float))
    return KP, KD
