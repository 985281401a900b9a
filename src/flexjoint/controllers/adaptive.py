"""What the two robust adaptive laws share: RA-OFTC (raoftc.py, eqs. 33-41) and RAC (rac.py, eqs. 66-69).

Both are a slow law on the rigid model (a sliding variable s, the certainty-
equivalence terms M_hat, C_hat, G_hat, an adaptive estimate P_hat and a robust
term Phi with adaptive bounds d_hat) plus a fast law on the elastic-torque
error eta = h0 - Z.  This module holds their packed layout (one layout for
both), the parameter dataclass fields they share, and the compiled building
blocks that both kernels call (each with its equation numbers).  It asks no
question about which law it serves: each law's module composes the blocks.

Controller state  xc = (y1 [n], y2 [n], P_hat [n_par], d_hat [3]).
Signals  sig = (s, eta, h0, u_s, u_f, v1, v2, e, Z, Phi), n each.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import NamedTuple

import numpy as np
from numba.extending import register_jitable

from .._jit import njit
from .._layout import work_layout
from .._linalg import norm, solve_spd
from ..models.rigid import rigid_Cv, rigid_G, rigid_M, rigid_trig, rigid_Y
from ..models.singular_perturbation import h0_kernel
from .registry import law_id

# readings of eqs. (33) and (36) (docs/fidelity.md, 'Slow law readings')
READING_PAPER = 0
READING_IMPLEMENTABLE = 1
# regressor choices for (36)
REGRESSOR_IMPROVED = 0
REGRESSOR_STANDARD = 1
# fast gains (docs/fidelity.md, 'Fast law readings')
FAST_CONSTANT = 0
FAST_COMPUTED = 1
# eta' of RAC: h0' taken as zero, or h0 differentiated by a filter (19)-(21)
H0DOT_ZERO = 0
H0DOT_FILTER = 1

READINGS = {"paper": READING_PAPER, "implementable": READING_IMPLEMENTABLE}
REGRESSORS = {"improved": REGRESSOR_IMPROVED, "standard": REGRESSOR_STANDARD}
FAST_GAINS = {"constant": FAST_CONSTANT, "computed": FAST_COMPUTED}
H0DOT = {"zero": H0DOT_ZERO, "filter": H0DOT_FILTER}

SIGNALS = ("s", "eta", "h0", "u_s", "u_f", "v1", "v2", "e", "Z", "Phi")
N_SIGNALS = len(SIGNALS)
STATE_BLOCKS = (("y1", lambda n, n_par: n), ("y2", lambda n, n_par: n), ("P_hat", lambda n, n_par: n_par),
                ("d_hat", lambda n, n_par: 3))


@register_jitable
def state_size(n: int, n_par: int) -> int:
    """Entries of the controller state (y1, y2, P_hat, d_hat); plain Python from Python, inlined in compiled code."""
    return 2 * n + n_par + 3


# ---------------------------------------------------------------------------------------------------------
# Packed parameters: header (16 slots), then the blocks of LAW_BLOCKS in order
# ---------------------------------------------------------------------------------------------------------
class LawLayout(NamedTuple):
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
    lam_c: int    # offsets of the scalar gains lambda_c, m1, l1, sigma (header slots 12-15)
    m1: int
    l1: int
    sigma: int
    size: int


#: header slots of the packed law (slot 0: the law's registry id; 0-5 are every law's, see registry.py)
LAW_HEADER = ("law", "full_state", "model_kind", "n", "n_par", "n_mc", "fast_gains", "reading", "regressor",
              "init1", "init2", "h0dot", "lam_c", "m1", "l1", "sigma")
LAW_LAM_C = 12
LAW_M1 = 13
LAW_L1 = 14
LAW_SIGMA = 15
LAW_BLOCKS = ("mc", "J", "K", "Lam", "Ks", "Gamma", "Gamma_d", "a", "A1", "B1", "A2", "B2", "KP", "KD", "kp",
              "kv", "P_hat0", "d_hat0", "P_true")

#: the laws' own structural bits (registry contract: from 256 up), compiled in as part of the lanes' code
CODE_GIVEN = 1                # (the engine's bit, _layout.CODE_GIVEN: the code is given)
CODE_FAST_COMPUTED = 256
CODE_READING_IMPL = 512
CODE_REGRESSOR_STD = 1024
CODE_H0DOT_FILTER = 2048


def law_code(lp) -> int:
    """The switches of packed law ``lp`` that decide its control flow, as bits (registry.Law.code)."""
    return (CODE_FAST_COMPUTED * int(lp[6]) | CODE_READING_IMPL * int(lp[7]) | CODE_REGRESSOR_STD * int(lp[8])
            | CODE_H0DOT_FILTER * int(lp[11]))


@register_jitable
def packed_size(n: int, n_par: int, n_mc: int) -> int:
    """Entries of the packed law: 16 header slots, 12 blocks of n, 3 of n_par, n_mc constants, 3 x 3."""
    return 16 + n_mc + 12 * n + 3 * n_par + 9


@njit(nrt=False)
def law_layout_dims(lp, n, n_par, n_mc, S=1, l=0, code=0):
    """Offsets of the packed law for the dimensions given (compile-time constants in the kernels).

    Offsets l + row S (lanes, flexjoint/_layout.py).  The switches (fast_gains,
    reading, regressor, h0dot) come from ``code`` when it has CODE_GIVEN set
    (the lanes', a literal), else from the header.
    """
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
    if code & CODE_GIVEN:
        fast = 1 if code & CODE_FAST_COMPUTED else 0
        reading = 1 if code & CODE_READING_IMPL else 0
        regressor = 1 if code & CODE_REGRESSOR_STD else 0
        h0dot = 1 if code & CODE_H0DOT_FILTER else 0
    else:
        fast = int(lp[l + 6 * S])
        reading = int(lp[l + 7 * S])
        regressor = int(lp[l + 8 * S])
        h0dot = int(lp[l + 11 * S])
    return LawLayout(int(lp[l + S]), int(lp[l + 2 * S]), n, n_par, n_mc, fast, reading, regressor,
                     int(lp[l + 9 * S]), int(lp[l + 10 * S]), h0dot, l + mc * S, l + J * S, l + K * S, l + Lam * S,
                     l + Ks * S, l + Gamma * S, l + Gamma_d * S, l + a * S, l + A1 * S, l + B1 * S, l + A2 * S,
                     l + B2 * S, l + KP * S, l + KD * S, l + kp * S, l + kv * S, l + P_hat0 * S, l + d_hat0 * S,
                     l + P_true * S, l + LAW_LAM_C * S, l + LAW_M1 * S, l + LAW_L1 * S, l + LAW_SIGMA * S,
                     P_true + n_par)


def law_block_sizes(n: int, n_par: int, n_mc: int) -> dict:
    sizes = {b: n for b in LAW_BLOCKS}
    sizes.update(mc=n_mc, Gamma=n_par, Gamma_d=3, a=3, P_hat0=n_par, d_hat0=3, P_true=n_par)
    return sizes


def unpack_law(lp) -> dict:
    """Named view of a packed adaptive law (header values and blocks)."""
    lp = np.asarray(lp, float)
    n, n_par, n_mc = int(lp[3]), int(lp[4]), int(lp[5])
    out = {h: lp[i] for i, h in enumerate(LAW_HEADER)}
    o = len(LAW_HEADER)
    for b, size in law_block_sizes(n, n_par, n_mc).items():
        out[b] = lp[o:o + size]
        o += size
    return out


def filter_rates(lp) -> np.ndarray:
    """Rates of the controller state for the sampled-data rules: A1 for y1, A2 for y2, 0 for P_hat, d_hat."""
    d = unpack_law(lp)
    n, n_par = int(lp[3]), int(lp[4])
    return np.concatenate([d["A1"], d["A2"], np.zeros(n_par + 3)])


# ---------------------------------------------------------------------------------------------------------
# Parameters shared by both laws
# ---------------------------------------------------------------------------------------------------------
def _fmt(arr) -> str:
    return "[" + ", ".join(f"{v:g}" for v in np.atleast_1d(arr)) + "]"


def _vec(label, value, size, positive=True, allow_zero=False):
    """``value`` (a scalar for every entry, or ``size`` entries) checked: a float, or an array of ``size``."""
    if type(value) is float or type(value) is int:       # the common case, without numpy's overhead (batches)
        v = float(value)
        if math.isfinite(v) and (not positive or v > 0 or (allow_zero and v == 0)):
            return v
    arr = np.broadcast_to(np.asarray(value, float), (size,)) if np.ndim(value) == 0 else np.asarray(value, float)
    if arr.shape != (size,):
        raise ValueError(f"{label}: needs {size} diagonal entries, got {_fmt(np.asarray(value, float))}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{label}: must be finite, got {_fmt(arr)}")
    if positive and not allow_zero and np.any(arr <= 0):
        raise ValueError(f"{label}: must be positive definite, got {_fmt(arr)}")
    if positive and allow_zero and np.any(arr < 0):
        raise ValueError(f"{label}: must be positive semi-definite, got {_fmt(arr)}")
    return arr.copy()


def _choice(label, value, table):
    if value not in table:
        raise ValueError(f"{label}: must be one of {sorted(table)}, got {value!r}")
    return table[value]


def spec_settings(spec) -> dict:
    """Every field of a law's parameter dataclass, as plain data (for the JSON of a run)."""
    out = {"controller": spec.name}
    for f in fields(spec):
        v = getattr(spec, f.name)
        out[f.name] = v.tolist() if isinstance(v, np.ndarray) else v
    return out


#: section 6's gains, the same for both laws ('same value for the same parameters'): the paper scenario's, and
#: RAOFTC.section6() / RAC.section6()
SECTION6 = dict(Lambda=20.0, Ks=80.0, Gamma=1000.0, Gamma_d=20.0, KP=1.0, KD=0.01)


@dataclass(frozen=True)
class AdaptiveSpec:
    """Fields shared by both laws (section 6: 'same value for the same parameters').  A gain left None is set
    by the law's design rule for the arm it is given (:func:`slow_design`, :func:`fast_design`;
    docs/controllers.md, 'Design rules'); section 6's values are ``section6()``."""

    Lambda: float | tuple | None = None
    Ks: float | tuple | None = None
    Gamma: float | tuple | None = None
    Gamma_d: float | tuple | None = None
    a: float | tuple = 0.01          # leakage of (37)/(68): not given by the paper; our default 0.01 I
    KP: float | tuple | None = None
    KD: float | tuple | None = None
    P_hat0: tuple | None = None      # None: the plant's P (our default P_hat(0) = P)
    d_hat0: float | tuple = 0.0      # not given by the paper; ours: 0

    name = "law"
    key = ""                         # the registry name (set by each law's module)
    full_state = 0

    def validate(self, n: int, n_par: int) -> None:
        """Raise ValueError naming the field for any bad value (a gain left to the design rule is not checked)."""
        from .design import unset
        if unset(self):
            from dataclasses import replace
            return replace(self, **{k: 1.0 for k in unset(self)}).validate(n, n_par)
        self._common(n, n_par)
        self._specific(n, n_par)

    def _common(self, n, n_par):
        p = "controller.gains"
        d = {}
        d["Lam"] = _vec(f"{p}.Lambda", self.Lambda, n)
        d["Ks"] = _vec(f"{p}.Ks", self.Ks, n)
        d["Gamma"] = _vec(f"{p}.Gamma", self.Gamma, n_par)
        d["Gamma_d"] = _vec(f"{p}.Gamma_d", self.Gamma_d, 3)
        d["a"] = _vec(f"{p}.a", self.a, 3, allow_zero=True)
        d["KP"] = _vec(f"{p}.KP", self.KP, n, positive=False)
        d["KD"] = _vec(f"{p}.KD", self.KD, n, allow_zero=True)
        d["d_hat0"] = _vec("controller.d_hat0", self.d_hat0, 3, allow_zero=True)
        if self.P_hat0 is not None:
            d["P_hat0"] = _vec("controller.P_hat0", self.P_hat0, n_par, positive=False)
        return d

    def _specific(self, n, n_par) -> dict:
        raise NotImplementedError

    def kernel(self, plant) -> np.ndarray:
        """Packed parameters for ``plant`` (a FlexibleJointPlant: the nominal model known to the law); gains left
        None are set first by the law's design rule at q = 0 (controllers/design.py).

        Layout: :func:`law_layout_dims`; read it back with :func:`unpack_law`.
        """
        from .design import resolve, unset
        if unset(self):
            return resolve(self, plant).kernel(plant)
        rig = plant.rigid
        n, n_par = rig.n, rig.n_par
        d = self._common(n, n_par)
        P_true = np.asarray(rig.P, float)
        P_hat0 = d.get("P_hat0", P_true.copy())
        vals = dict(
            law=law_id(self.key), full_state=self.full_state, model_kind=rig.kind, n=n, n_par=n_par,
            n_mc=len(rig.mc), mc=np.asarray(rig.mc, float), J=np.asarray(plant.J, float),
            K=np.asarray(plant.K, float), Lam=d["Lam"], Ks=d["Ks"], Gamma=d["Gamma"], Gamma_d=d["Gamma_d"],
            a=d["a"], KP=d["KP"], KD=d["KD"], P_hat0=P_hat0, d_hat0=d["d_hat0"], P_true=P_true,
        )
        vals.update(self._specific(n, n_par))
        sizes = law_block_sizes(n, n_par, len(rig.mc))
        lp = np.empty(len(LAW_HEADER) + sum(sizes.values()))
        lp[:len(LAW_HEADER)] = [vals[h] for h in LAW_HEADER]
        o = len(LAW_HEADER)
        for b in LAW_BLOCKS:
            lp[o:o + sizes[b]] = vals[b]          # a float fills the block; an array must have its size
            o += sizes[b]
        return lp

    def settings(self) -> dict:
        """Every field, as plain data (for the JSON of a run)."""
        return spec_settings(self)


# ---------------------------------------------------------------------------------------------------------
# Compiled building blocks (entry k of every array at offset + k S: lanes, flexjoint/_layout.py)
# ---------------------------------------------------------------------------------------------------------
@njit(nrt=False, ir_inline=True)
def state_offsets(n, npar, l, xco, dxo, S):
    """Offsets of y1, y2, P_hat, d_hat in xc (state at row xco) and of the derivative's first row (dxo)."""
    y1 = l + xco * S
    return y1, y1 + n * S, y1 + 2 * n * S, y1 + (2 * n + npar) * S, l + dxo * S


@njit(nrt=False, ir_inline=True)
def signal_offsets(n, l, so, S):
    """Offsets of the ten signals (s, eta, h0, u_s, u_f, v1, v2, e, Z, Phi) from row so."""
    sb = l + so * S
    return (sb, sb + n * S, sb + 2 * n * S, sb + 3 * n * S, sb + 4 * n * S, sb + 5 * n * S, sb + 6 * n * S,
            sb + 7 * n * S, sb + 8 * n * S, sb + 9 * n * S)


@njit(nrt=False, ir_inline=True)
def errors(n, lp, ll, w, wl, sig, S_e, S_Z, S):
    """e = q_d - q and Z = K (theta - q), eq. (3), from the measurement."""
    mq = wl.meas
    mth = wl.meas + n * S
    rq = wl.ref
    for i in range(n):
        sig[S_e + i * S] = w[rq + i * S] - w[mq + i * S]                                 # e = q_d - q
        sig[S_Z + i * S] = lp[ll.K + i * S] * (w[mth + i * S] - w[mq + i * S])           # eq. (3)


@njit(nrt=False, ir_inline=True)
def sliding(n, lp, ll, w, wl, sig, S_s, S_e, dh, xc, S):
    """q', q_r', q_r'' and s from e and the e' estimate in w[wl.de:], eqs. (28)-(30); f of (23).

    Returns ||s|| and d_hat^T f."""
    rqd = wl.ref + n * S
    rqdd = wl.ref + 2 * n * S
    for i in range(n):
        de_i = w[wl.de + i * S]
        lam = lp[ll.Lam + i * S]
        w[wl.qdh + i * S] = w[rqd + i * S] - de_i                                    # q' = q_d' - e'
        w[wl.qr_d + i * S] = w[rqd + i * S] + lam * sig[S_e + i * S]                 # eq. (28)
        w[wl.qr_dd + i * S] = w[rqdd + i * S] + lam * de_i                           # eq. (29)
        sig[S_s + i * S] = de_i + lam * sig[S_e + i * S]                             # eq. (30)
    f0 = 1.0                                                                         # eq. (23)
    f1 = norm(n, sig, S_e, S)
    f2 = norm(n, w, wl.de, S)
    w[wl.f] = f0
    w[wl.f + S] = f1
    w[wl.f + 2 * S] = f2
    ns = norm(n, sig, S_s, S)
    dTf = xc[dh] * f0 + xc[dh + S] * f1 + xc[dh + 2 * S] * f2
    return ns, dTf


@njit(nrt=False, ir_inline=True)
def certainty_terms(kind, n, lp, ll, xc, Ph, w, wl, S):
    """M_hat, M_hat + J, C_hat q_r' and G_hat at the measured q (the estimate P_hat at xc[Ph:])."""
    rigid_trig(kind, n, lp, ll.mc, w, wl.meas, w, wl.tl, S)                                   # cos, sin of measured q
    rigid_M(kind, n, xc, Ph, lp, ll.mc, w, wl.tl, w, wl.Mh, S)                                # M_hat
    for i in range(n):
        for j in range(n):
            w[wl.MJ + (i * n + j) * S] = w[wl.Mh + (i * n + j) * S]
        w[wl.MJ + (i * n + i) * S] += lp[ll.J + i * S]                          # M_hat + J
    rigid_Cv(kind, n, xc, Ph, lp, ll.mc, w, wl.tl, w, wl.qdh, w, wl.qr_d, w, wl.Cqr, S)       # C_hat q_r'
    rigid_G(kind, n, xc, Ph, lp, ll.mc, w, wl.tl, w, wl.Gh, S)                     # G_hat


@njit(nrt=False, ir_inline=True)
def elastic_error(kind, n, lp, ll, xc, Ph, w, wl, sig, S_us, S_h0, S_eta, S_Z, S):
    """h0 of eq. (13) (mu = 0) from u_s and C_hat q' + G_hat, and eta = h0 - Z, eq. (14)."""
    rigid_Cv(kind, n, xc, Ph, lp, ll.mc, w, wl.tl, w, wl.qdh, w, wl.qdh, w, wl.CqG, S)        # C_hat q'
    for i in range(n):
        w[wl.CqG + i * S] += w[wl.Gh + i * S]
    h0_kernel(n, w, wl.Mh, wl.MJ, lp, ll.J, sig, S_us, w, wl.CqG, sig, S_h0,
              wl.w1, wl.w2, wl.L, S)                                            # eq. (13), mu = 0
    for i in range(n):
        sig[S_eta + i * S] = sig[S_h0 + i * S] - sig[S_Z + i * S]               # eq. (14)


@njit(nrt=False, ir_inline=True)
def fast_torque(n, lp, ll, w, wl, sig, S_uf, S_us, S_eta, S):
    """u_f of eq. (40) (constant gains, section 6, as (69); or computed from k_p, k_v and M_hat(q)), and
    u = u_s + u_f, eqs. (12), (16).  eta' is read from w[wl.deta:]."""
    if ll.fast_gains == FAST_CONSTANT:                                       # eq. (40) / (69), section-6 gains
        for i in range(n):
            sig[S_uf + i * S] = lp[ll.KP + i * S] * sig[S_eta + i * S] + lp[ll.KD + i * S] * w[wl.deta + i * S]
    else:                                                                    # eq. (40), K_P from M_hat(q)
        solve_spd(n, w, wl.Mh, sig, S_eta, w, wl.w1, w, wl.L, S)            # M_hat^-1 eta
        for i in range(n):
            Jmu = lp[ll.J + i * S] / lp[ll.K + i * S]                        # J mu, mu_i = 1 / K_i
            sig[S_uf + i * S] = (Jmu * lp[ll.kp + i * S] * sig[S_eta + i * S] - sig[S_eta + i * S]
                                 - lp[ll.J + i * S] * w[wl.w1 + i * S] + Jmu * lp[ll.kv + i * S] * w[wl.deta + i * S])
    for i in range(n):
        w[wl.u + i * S] = sig[S_us + i * S] + sig[S_uf + i * S]             # u = u_s + u_f, eqs. (12), (16)


@njit(nrt=False, ir_inline=True)
def regressor(kind, n, lp, ll, w, wl, sig, S_s, lam_c, S):
    """Y(q, q', q_r', alpha) -> w[wl.Y:], with alpha = q_r'' + lambda_c s (improved, (31)) or q_r''."""
    for i in range(n):
        if ll.regressor == REGRESSOR_IMPROVED:
            w[wl.alpha + i * S] = w[wl.qr_dd + i * S] + lam_c * sig[S_s + i * S]     # Y(q, q', q_r', q_r'' + lc s), (31)
        else:
            w[wl.alpha + i * S] = w[wl.qr_dd + i * S]                                # Y(q, q', q_r', q_r''), Slotine-Li
    rigid_Y(kind, n, lp, ll.mc, w, wl.tl, w, wl.qdh, w, wl.qr_d, w, wl.alpha, w, wl.Y, S)


def freeze(spec):
    """The law with its adaptation held constant (Gamma, Gamma_d -> 1e300): the Floquet test's periodic system."""
    from dataclasses import replace
    return replace(spec, Gamma=1e300, Gamma_d=1e300)


# ---------------------------------------------------------------------------------------------------------
# The design rule of both laws (docs/controllers.md, 'Design rules'); d is a controllers/design.DesignPoint
# ---------------------------------------------------------------------------------------------------------
#: damping ratio of the fast subsystem (58) that K_D sets (section 6's K_D = 0.01 is zeta = 1.1 on its arm)
FAST_ZETA = 1.0
#: K_P of (40) / (69) with constant gains: section 6's, dimensionless (u_f = K_P eta, eta a torque)
FAST_KP = 1.0
#: the filters (19)-(21) run FILTER_RATIO times above the fastest closed fast loop
FILTER_RATIO = 3.0
#: the adaptation's frequencies together stay below omega_s / ADAPT_RATIO
ADAPT_RATIO = 3.0
#: section 6's Gamma_d K_s (20 x 80): the robust bounds d_hat adapt as fast, relative to the slow gain
GAMMA_D_KS = 1600.0


def slow_design(d) -> dict:
    """Lambda, K_s, Gamma, Gamma_d for the slow law of (28)-(37) / (66)-(68):

    Lambda = omega_s;  K_s,i = omega_s (M_ii(q0) + J_i), so that (M + J) s' = -K_s s decays at omega_s    (DR7)
    Gamma_j = r y_j^2 / (omega_s / ADAPT_RATIO)^2, y_j the motion's excitation of parameter j              (DR8)
    (the trace of (M + J)^-1 Y Gamma^-1 Y^T, the adaptation's squared frequencies summed, is then
    (omega_s / ADAPT_RATIO)^2; a parameter the motion does not excite gets 1e-3 of the largest Gamma)
    Gamma_d = GAMMA_D_KS / min_i K_s,i (section 6's product)                                             (DR9)
    """
    ws = d.omega_s
    Ks = ws * (d.m + d.J)                                                            # (DR7)
    y2 = d.excitation
    r = y2.size
    G = r * y2 / (ws / ADAPT_RATIO) ** 2                                             # (DR8)
    G = np.maximum(G, 1e-3 * float(G.max())) if float(G.max()) > 0 else np.full(r, 1.0)
    return dict(Lambda=ws, Ks=Ks, Gamma=G, Gamma_d=GAMMA_D_KS / float(Ks.min()))     # (DR9)


def fast_omega(d, KP: float = FAST_KP) -> np.ndarray:
    """omega_n,i = sqrt(K_i / J_i (1 + K_P) + K_i (M^-1)_ii): the fast subsystem (15) with u_f = K_P eta (DR10)."""
    return np.sqrt(np.maximum(d.K / d.J * (1.0 + KP) + d.K * d.m_inv, d.K * d.m_inv))   # K_P < -1: the link's own


def fast_design(d, KP: float = FAST_KP) -> dict:
    """K_P, K_D of (40) / (69), constant gains: from mu eta'' = -(J^-1 + M^-1) eta - J^-1 (K_P eta + K_D eta'),
    K_D,i = 2 zeta omega_n,i J_i / K_i (damping ratio FAST_ZETA at omega_n of (DR10))                      (DR11)
    and k_p, k_v of the computed form (40) that give the same fast loop at q0:
    k_p = (K_P + 1 + J (M^-1)_ii) / (J mu),  k_v = K_D / (J mu),  mu = 1 / K                             (DR12)"""
    wn = fast_omega(d, KP)
    KD = 2.0 * FAST_ZETA * wn * d.J / d.K                                            # (DR11)
    Jmu = d.J / d.K
    return dict(KP=KP, KD=KD, kp=(KP + 1.0 + d.J * d.m_inv) / Jmu, kv=KD / Jmu)       # (DR12)


#: (DR3a) the largest omega_f,max Ts at which RA-OFTC's and RAC's rules were measured to hold in a sampled loop
#: (Euler, zero-order hold, the task of docs/controllers.md, 2 s): they tracked at 0.35 to 0.73 (the two-link,
#: the 3-link and the UR3, finger_edu and Panda at rates from 1 to 10 kHz) and diverged at 0.92 (the Panda at
#: 1 kHz), 1.31 and above
SAMPLE_LIMIT = 0.8


def start_torque(spec, d) -> np.ndarray:
    """RA-OFTC's and RAC's answer to a start error, for the rule's effort check (DR6a).  u_s of (33) / (66)
    answers it through K_s s(0), s(0) = e'(0) + Lambda e(0), and through (M_hat + J) q_r'' with
    q_r'' = q_d'' + Lambda e'(0) of (29); at t = 0 the elastic torque is still the rest state's, so
    eta(0) = h0 - Z of (13)-(14) carries M (M + J)^-1 of that answer and u_f = K_P eta of (40) adds it again:
        v = K_s s(0) + (M + J) Lambda e'(0),   |v + K_P M (M + J)^-1 v|                                  (DR6a)
    (M at q0).  Measured from rest 0.03 rad off the task, per joint, applied against predicted: 771.7, 173.4,
    18.9 Nm against 790, 177, 19.5 on the 3-link arm; RAC on the paper scenario's start (0.016 rad and
    0.87 rad/s off) 958 Nm at joint 1 at t = 0, predicted 1216 with t = 0's feedforward.  RA-OFTC's filter start
    after a start velocity error spikes above it (docs/controllers.md, 'Design rules')."""
    n = d.n
    KP, Ks, Lam = (np.broadcast_to(np.asarray(v, float), (n,)) for v in (spec.KP, spec.Ks, spec.Lambda))
    e, de = d.start_error()
    MJ = d.M + np.diag(d.J)
    v = Ks * (de + Lam * e) + MJ @ (Lam * de)                                          # K_s s(0), (33); (29)
    return np.abs(v + KP * (d.M @ np.linalg.solve(MJ, v)))                             # (DR6a)


def filter_design(d, KP: float = FAST_KP) -> float:
    """A = B of the filters (19)-(21): FILTER_RATIO times the fastest omega_n of (DR10), within the sample rate
    (DR3) (DR13)."""
    return float(d.filter_rate(FILTER_RATIO * float(fast_omega(d, KP).max())))        # (DR13)


#: gains searched by `flexjoint tune`, as factors on the design rule's gains (one space fits every arm; the
#: section-6 gains lie inside on the paper's arm)
TUNING_SPACE = {"controller.gains.Ks": (0.1, 10.0), "controller.gains.Lambda": (0.2, 5.0),
                "controller.gains.KP": (0.1, 10.0), "controller.gains.KD": (0.1, 10.0),
                "controller.gains.Gamma": (0.01, 100.0), "controller.gains.Gamma_d": (0.01, 100.0)}



# ---------------------------------------------------------------------------------------------------------
# The references (registry.Reference): the equations in plain numpy, for the conformance checker
# ---------------------------------------------------------------------------------------------------------
def reference_parameters(spec, plant) -> dict:
    """The law's parameters for ``plant`` as numpy arrays (per joint: n; Gamma: n_par; Gamma_d, a, d_hat0: 3),
    with the plant's nominal P, J, K (the checked values of spec._common and spec._specific)."""
    rig = plant.rigid
    n, n_par = rig.n, rig.n_par
    d = spec._common(n, n_par)
    d.update(spec._specific(n, n_par))
    sizes = {"Gamma": n_par, "Gamma_d": 3, "a": 3, "d_hat0": 3, "P_hat0": n_par}
    sizes.update((k, n) for k in ("Lam", "Ks", "KP", "KD", "A1", "B1", "A2", "B2", "kp", "kv"))
    out = {k: np.broadcast_to(np.asarray(v, float), (sizes[k],)).copy() if k in sizes else v for k, v in d.items()}
    out.setdefault("P_hat0", np.asarray(rig.P, float).copy())
    out.update(P=np.asarray(rig.P, float), J=np.asarray(plant.J, float), K=np.asarray(plant.K, float))
    return out


def reference_blocks(xc, n, n_par):
    """y1, y2, P_hat, d_hat of the controller state (views)."""
    return xc[:n], xc[n:2 * n], xc[2 * n:2 * n + n_par], xc[2 * n + n_par:2 * n + n_par + 3]


def reference_h0(M_hat, J, u_s, CqG):
    """h0 = M_hat (M_hat + J)^-1 u_s + J (M_hat + J)^-1 (C_hat q' + G_hat), eq. (13) with mu = 0."""
    MJ = M_hat + np.diag(J)
    return M_hat @ np.linalg.solve(MJ, u_s) + J * np.linalg.solve(MJ, CqG)
