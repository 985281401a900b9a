"""Each law checked term by term against an independent numpy oracle (issue 13, item 4).

The oracle below is written from the paper's equations as docs/fidelity.md reads them
(docs/fidelity.md restates every reading).  It does not import the package's
kernels, layouts or rigid-body code: the two-link M, C, G and regressor Y, the
filters, s, q_r', q_r'', f, Phi, u_s, the adaptation laws, h0, eta and u_f are
all spelled out here.  The package is used only to build the Controller (from
the spec dataclasses, a plant and a SumOfSines reference, whose q_d, q_d', q_d''
values are the oracle's inputs) and is then driven through its pure form
``Controller.derivative(t, xc, q, theta, qdot, thetadot)`` and its ``reset``.

Every option combination is covered (RA-OFTC: reading paper/implementable x
regressor improved/standard x fast gains constant/computed x filter init
bumpless/zero; RAC: regressor standard/improved x h0dot zero/filter), each at
many random states, random controller states (||s|| drawn on both sides of
l1) and random gains and plant parameters; the torque u, every block of
d xc/dt and every signal must agree to 1e-10 relative (per block, to the
block's largest entry; the filter outputs and derivatives, differences of
terms of the size of B xbar, relative to those terms), so that deleting,
scaling or swapping any term of (33)-(41) or (66)-(69) fails.  This was
checked by hand: 91 mutations of laws.py and the helpers it calls (rigid.py,
singular_perturbation.py, differential.py, _linalg.sign), each one caught;
the list is in the commit message that added this file.
"""
from __future__ import annotations

import itertools
import warnings

import numpy as np
import pytest

from flexjoint import RAC, RAOFTC, Controller, FlexibleJointPlant, two_link
from flexjoint.simulation import SumOfSines

N = 2            # the two-link arm of section 6
NPAR = 5
RTOL = 1e-10
N_STATES = 24    # random states per option combination (half with ||s|| <= l1, half outside)
SIGNALS = ("s", "eta", "h0", "u_s", "u_f", "v1", "v2", "e", "Z", "Phi")


# --------------------------------------------------------------------------------------------
# The oracle: the two-link rigid model of section 6 (docs/fidelity.md, 'Plant and section-6 model'), P = (p1..p5), constant g
# --------------------------------------------------------------------------------------------
def o_M(P, q):
    """M = [[p1 + p2 + 2 p3 cos q2, p2 + p3 cos q2], [p2 + p3 cos q2, p2]]."""
    c2 = np.cos(q[1])
    m12 = P[1] + P[2] * c2
    return np.array([[P[0] + P[1] + 2.0 * P[2] * c2, m12], [m12, P[1]]])


def o_C(P, q, qd):
    """C = [[-p3 q2' sin q2, -p3 (q1' + q2') sin q2], [p3 q1' sin q2, 0]]."""
    s2 = np.sin(q[1])
    return np.array([[-P[2] * qd[1] * s2, -P[2] * (qd[0] + qd[1]) * s2], [P[2] * qd[0] * s2, 0.0]])


def o_G(P, g, q):
    """G = [p4 g cos q1 + p5 g cos(q1 + q2), p5 g cos(q1 + q2)]."""
    c12 = np.cos(q[0] + q[1])
    return np.array([P[3] * g * np.cos(q[0]) + P[4] * g * c12, P[4] * g * c12])


def o_Y(g, q, qd, be, al):
    """Regressor of (31): Y(q, q', be, al) P = M al + C(q, q') be + G, rows as in docs/fidelity.md, R8."""
    c2, s2 = np.cos(q[1]), np.sin(q[1])
    g1, g12 = g * np.cos(q[0]), g * np.cos(q[0] + q[1])
    return np.array([
        [al[0], al[0] + al[1], c2 * (2 * al[0] + al[1]) - s2 * (qd[1] * be[0] + (qd[0] + qd[1]) * be[1]), g1, g12],
        [0.0, al[0] + al[1], c2 * al[0] + s2 * qd[0] * be[0], 0.0, g12],
    ])


def o_sign(x):
    """sign(.) printed under (35): 1, 0, -1."""
    return np.where(x > 0, 1.0, np.where(x < 0, -1.0, 0.0))


def o_h0(Mh, J, u_s, CqG):
    """(13) at mu = 0: h0 = M (M + J)^-1 u_s + J (M + J)^-1 (C q' + G), at the estimates."""
    MJ = Mh + np.diag(J)
    return Mh @ np.linalg.solve(MJ, u_s) + J * np.linalg.solve(MJ, CqG)


def oracle_raoftc(p, opt, xc, q, theta, qd, qd_d, qd_dd):
    """RA-OFTC, eqs. (23), (28)-(41), readings of docs/fidelity.md, 'Filter readings' to 'Fast law readings'."""
    y1, y2 = xc[:N], xc[N:2 * N]
    Ph, dh = xc[2 * N:2 * N + NPAR], xc[2 * N + NPAR:]
    J, K, g = p["J"], p["K"], p["g"]
    e = qd - q
    Z = K * (theta - q)                                   # (3)
    v1 = y1 + p["B1"] * e                                 # (21), (38): v1 ~ e'
    qdh = qd_d - v1                                       # the estimated velocity (F6)
    qr_d = qd_d + p["Lambda"] * e                         # (28)
    qr_dd = qd_dd + p["Lambda"] * v1                      # (29)
    s = v1 + p["Lambda"] * e                              # (30)
    f = np.array([1.0, np.linalg.norm(e), np.linalg.norm(v1)])   # (23)
    ns = np.linalg.norm(s)
    dTf = dh @ f
    outside = ns > p["l1"]
    # (34)-(35): (1/m1) dTf m1 sign(s) outside, (1/M1) dTf M1 s inside
    Phi = dTf * o_sign(s) if outside else dTf * s
    Mh, Gh = o_M(Ph, q), o_G(Ph, g, q)
    Ch = o_C(Ph, q, qdh)
    MJh = Mh + np.diag(J)
    lc = p["lambda_c"]
    Mk = o_M(p["P"], q) if opt["reading"] == "paper" else Mh      # true M as printed, M_hat implementable
    Kmat = lc * (Mk + np.diag(J)) - np.diag(p["Ks"])
    u_s = MJh @ (qr_dd + lc * s) + Ch @ qr_d + Gh - Kmat @ s + Phi          # (33)
    h0 = o_h0(Mh, J, u_s, Ch @ qdh + Gh)                  # (13)
    eta = h0 - Z                                          # (14)
    v2 = y2 + p["B2"] * eta                               # (21), (41): v2 ~ eta'
    if opt["fast_gains"] == "constant":
        u_f = p["KP"] * eta + p["KD"] * v2                # (40), section-6 gains
    else:                                                 # (40): K_P = J mu k_p - J (J^-1 + M_hat^-1), K_D = J mu k_v
        Jmu = J / K                                       # mu_i = 1 / K_i (F1)
        KP = np.diag(Jmu * p["kp"]) - np.diag(J) @ (np.linalg.inv(np.diag(J)) + np.linalg.inv(Mh))
        KD = np.diag(Jmu * p["kv"])
        u_f = KP @ eta + KD @ v2
    u = u_s + u_f                                         # (12)
    dy1 = -p["A1"] * y1 - p["A1"] * p["B1"] * e           # (20) for (38)
    dy2 = -p["A2"] * y2 - p["A2"] * p["B2"] * eta         # (20) for (41)
    al = qr_dd + lc * s if opt["regressor"] == "improved" else qr_dd
    YTs = o_Y(g, q, qdh, qr_d, al).T @ s                  # Y^T s (erratum of (36))
    if opt["reading"] == "paper":
        dPh = (YTs + p["Gamma"] * (p["P"] - Ph)) / p["Gamma"]         # (36) as printed (oracle P)
    else:
        dPh = (YTs - p["sigma"] * (Ph - p["P_hat0"])) / p["Gamma"]    # (36) implementable
    fn = f * ns if outside else f * ns ** 2
    ddh = (fn - p["a"] * dh) / p["Gamma_d"]               # (37), d_hat in the first branch (erratum)
    sig = dict(s=s, eta=eta, h0=h0, u_s=u_s, u_f=u_f, v1=v1, v2=v2, e=e, Z=Z, Phi=Phi)
    # the filters' outputs and derivatives are differences of terms of the size of B xbar (zero at a
    # bumpless start): their rounding is relative to those terms
    floor = {"sig.v1": np.max(np.abs(y1)), "sig.v2": np.max(np.abs(y2)),
             "dxc.y1": np.max(np.abs(p["A1"] * y1)), "dxc.y2": np.max(np.abs(p["A2"] * y2))}
    return u, dict(y1=dy1, y2=dy2, P_hat=dPh, d_hat=ddh), sig, floor


def oracle_rac(p, opt, xc, q, theta, qdot, thetadot, qd, qd_d, qd_dd):
    """RAC, eqs. (66)-(69) with the readings of docs/fidelity.md, 'RAC readings' (M_hat read as M_hat + J; full state)."""
    y2 = xc[N:2 * N]
    Ph, dh = xc[2 * N:2 * N + NPAR], xc[2 * N + NPAR:]
    J, K, g = p["J"], p["K"], p["g"]
    e = qd - q
    de = qd_d - qdot                                      # measured e'
    Z = K * (theta - q)
    qr_d = qd_d + p["Lambda"] * e
    qr_dd = qd_dd + p["Lambda"] * de
    s = de + p["Lambda"] * e
    f = np.array([1.0, np.linalg.norm(e), np.linalg.norm(de)])
    ns = np.linalg.norm(s)
    Phi = (dh @ f) * o_sign(s)                            # (67)
    Mh, Gh = o_M(Ph, q), o_G(Ph, g, q)
    Ch = o_C(Ph, q, qdot)
    u_s = (Mh + np.diag(J)) @ qr_dd + Ch @ qr_d + Gh + p["Ks"] * s + Phi    # (66)
    h0 = o_h0(Mh, J, u_s, Ch @ qdot + Gh)                 # (13)
    eta = h0 - Z
    Zd = K * (thetadot - qdot)                            # Z' from the measured velocities
    if opt["h0dot"] == "filter":
        B = A = p["h0_filter"]
        deta = (y2 + B * h0) - Zd                         # h0' by (19)-(21), eta' = h0' - Z'
        dy2 = -A * y2 - A * B * h0
    else:
        deta = -Zd                                        # h0' = 0
        dy2 = np.zeros(N)
    u_f = p["KP"] * eta + p["KD"] * deta                  # (69)
    u = u_s + u_f
    al = qr_dd + p["lambda_c"] * s if opt["regressor"] == "improved" else qr_dd
    dPh = o_Y(g, q, qdot, qr_d, al).T @ s / p["Gamma"]    # (68)
    ddh = (f * ns ** 2 - p["a"] * dh) / p["Gamma_d"]      # (68)
    sig = dict(s=s, eta=eta, h0=h0, u_s=u_s, u_f=u_f, v1=de, v2=deta, e=e, Z=Z, Phi=Phi)
    floor = {}
    if opt["h0dot"] == "filter":
        floor = {"sig.v2": np.max(np.abs(y2)) + np.max(np.abs(Zd)), "dxc.y2": np.max(np.abs(p["h0_filter"] * y2))}
    return u, dict(y1=np.zeros(N), y2=dy2, P_hat=dPh, d_hat=ddh), sig, floor


# --------------------------------------------------------------------------------------------
# Random cases
# --------------------------------------------------------------------------------------------
def _P(rng, base=None):
    """A parameter vector with M positive definite (p1 p2 > p3^2) and a margin."""
    while True:
        if base is None:
            P = np.array([rng.uniform(2, 4), rng.uniform(0.5, 1.2), rng.uniform(0.3, 0.9),
                          rng.uniform(1, 4), rng.uniform(0.3, 1.5)])
        else:
            P = base * rng.uniform(0.7, 1.3, NPAR)
        if P[0] * P[1] > 1.5 * P[2] ** 2:
            return P


def draw_case(rng, law, opt):
    """Random plant, gains and reference; returns (Controller, parameter dict, reference)."""
    u = rng.uniform
    p = dict(P=_P(rng), g=u(5, 15), J=u(0.05, 0.3, N), K=u(2e3, 3e4, N),
             Lambda=u(5, 40, N), Ks=u(20, 150, N), Gamma=u(100, 3000, NPAR), Gamma_d=u(5, 50, 3),
             a=u(1e-3, 0.1, 3), KP=u(0.2, 3, N), KD=u(1e-3, 0.05, N), d_hat0=u(0, 3, 3),
             lambda_c=u(0.3, 3))
    p["P_hat0"] = _P(rng, p["P"])
    plant = FlexibleJointPlant(two_link(P=tuple(p["P"]), g=p["g"], J=tuple(p["J"])), K=tuple(p["K"]))
    common = dict(Lambda=tuple(p["Lambda"]), Ks=tuple(p["Ks"]), Gamma=tuple(p["Gamma"]),
                  Gamma_d=tuple(p["Gamma_d"]), a=tuple(p["a"]), KP=tuple(p["KP"]), KD=tuple(p["KD"]),
                  P_hat0=tuple(p["P_hat0"]), d_hat0=tuple(p["d_hat0"]))
    if law == "raoftc":
        p.update(m1=u(0.5, 3), l1=u(0.5, 3), A1=u(200, 3000, N), B1=u(200, 3000, N), A2=u(200, 3000, N),
                 B2=u(200, 3000, N), kp=u(1e4, 1e6, N), kv=u(100, 1e4, N), sigma=u(0.01, 2))
        spec = RAOFTC.section6(**common, lambda_c=p["lambda_c"], m1=p["m1"], l1=p["l1"],
                      A1=tuple(p["A1"]), B1=tuple(p["B1"]), A2=tuple(p["A2"]), B2=tuple(p["B2"]),
                      kp=tuple(p["kp"]), kv=tuple(p["kv"]), sigma=p["sigma"], **opt)
    else:
        p.update(h0_filter=u(200, 3000, N))
        spec = RAC.section6(**common, lambda_c=p["lambda_c"], h0_filter=tuple(p["h0_filter"]), **opt)
    # q_d, q_d', q_d'' of a few rad/s and tens of rad/s^2 at a random time: two sines per joint
    ref = SumOfSines(amplitude=u(0.1, 0.5, (N, 2)), omega=u(3, 12, (N, 2)), phase=u(0, 2 * np.pi, (N, 2)),
                     offset=u(-1, 1, N))
    return Controller(spec, plant, ref), p, ref


def draw_measurement(rng, p, ref):
    """A time, and a measurement around the reference there: e of tenths of a rad, Z of tens of Nm."""
    t = rng.uniform(0, 10)
    r = ref(t)                                            # the inputs q_d, q_d', q_d'' (values only)
    e = rng.uniform(-0.3, 0.3, N)
    q = r[0] - e
    theta = q + rng.uniform(-60, 60, N) / p["K"]
    return t, q, theta, r


def s_target(rng, l1, inside):
    d = rng.normal(size=N)
    d /= np.linalg.norm(d)
    return d * (rng.uniform(0.05, 0.95) if inside else rng.uniform(1.05, 3.0)) * l1


def draw_raoftc_state(rng, p, opt, ref, inside):
    t, q, theta, r = draw_measurement(rng, p, ref)
    e = r[0] - q
    s = s_target(rng, p["l1"], inside)
    y1 = (s - p["Lambda"] * e) - p["B1"] * e               # so that v1 = y1 + B1 e gives this s
    xc = np.concatenate([y1, np.zeros(N), _P(rng, p["P"]), rng.uniform(0, 5, 3)])
    eta = oracle_raoftc(p, opt, xc, q, theta, *r)[2]["eta"]  # eta does not depend on y2
    xc[N:2 * N] = rng.uniform(-300, 300, N) - p["B2"] * eta  # v2 of a few hundred
    return t, xc, q, theta, None, None, r


def draw_rac_state(rng, p, opt, ref, inside):
    t, q, theta, r = draw_measurement(rng, p, ref)
    e = r[0] - q
    s = s_target(rng, 2.0, inside)                         # no boundary layer in RAC: any scale
    qdot = r[1] - (s - p["Lambda"] * e)                    # e' = q_d' - q'
    thetadot = qdot + rng.uniform(-0.05, 0.05, N)
    xc = np.concatenate([rng.normal(size=N) * 100, np.zeros(N), _P(rng, p["P"]), rng.uniform(0, 5, 3)])
    h0 = oracle_rac(p, opt, xc, q, theta, qdot, thetadot, *r)[2]["h0"]
    xc[N:2 * N] = rng.uniform(-300, 300, N) - p["h0_filter"] * h0 if opt["h0dot"] == "filter" \
        else rng.normal(size=N) * 100                      # y1 (and y2 with h0' = 0) must be ignored
    return t, xc, q, theta, qdot, thetadot, r


def blocks(dxc):
    return dict(y1=dxc[:N], y2=dxc[N:2 * N], P_hat=dxc[2 * N:2 * N + NPAR], d_hat=dxc[2 * N + NPAR:])


def rel_err(got, want, floor=0.0):
    got, want = np.asarray(got, float), np.asarray(want, float)
    scale = max(np.max(np.abs(want)), floor)
    diff = np.max(np.abs(got - want))
    return 0.0 if diff == 0 else diff / (scale if scale > 0 else 1e-300)


WORST: dict = {}   # largest disagreement seen per quantity (for reports: run the tests, then read it)


def compare(label, got, want, worst=WORST):
    """got: (u, dxc blocks, signals), want: the same and floors; every block to RTOL relative to its largest entry."""
    (u, dx, sg), (u0, dx0, sg0, floor) = got, want
    pairs = [("u", u, u0)] + [(f"dxc.{k}", dx[k], dx0[k]) for k in dx0] + [(f"sig.{k}", sg[k], sg0[k]) for k in SIGNALS]
    for name, a, b in pairs:
        err = rel_err(a, b, floor.get(name, 0.0))
        worst[name] = max(worst.get(name, 0.0), err)
        assert err <= RTOL, f"{label}: {name} differs by {err:.3g} relative\n  code   {a}\n  oracle {b}"


def evaluate(ctrl, t, xc, q, theta, qdot=None, thetadot=None):
    u, dxc, sig = ctrl.derivative(t, xc, q, theta, qdot, thetadot)
    return u, blocks(dxc), sig


RAOFTC_OPTIONS = [dict(reading=a, regressor=b, fast_gains=c, filter_init=d) for a, b, c, d in itertools.product(
    ("paper", "implementable"), ("improved", "standard"), ("constant", "computed"), ("bumpless", "zero"))]
RAC_OPTIONS = [dict(regressor=a, h0dot=b) for a, b in itertools.product(("standard", "improved"), ("zero", "filter"))]


def _id(opt):
    return "-".join(opt.values())


def _build(rng, law, opt):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")                    # A != B on purpose: the filters' A and B must not mix
        return draw_case(rng, law, opt)


# --------------------------------------------------------------------------------------------
# The oracle checks itself against the equations it is written from
# --------------------------------------------------------------------------------------------
def test_oracle_regressor_and_property2():
    rng = np.random.default_rng(1)
    for _ in range(20):
        P, g = _P(rng), rng.uniform(5, 15)
        q, qd, be, al = (rng.normal(size=N) * 2 for _ in range(4))
        # (31): Y P = M al + C be + G, at any P (linearity)
        np.testing.assert_allclose(o_Y(g, q, qd, be, al) @ P, o_M(P, q) @ al + o_C(P, q, qd) @ be + o_G(P, g, q),
                                   rtol=1e-13, atol=1e-12)
        # Property 2 (5): M' - 2C skew, M' by a central difference along q'
        h = 1e-6
        Md = (o_M(P, q + h * qd) - o_M(P, q - h * qd)) / (2 * h)
        Nm = Md - 2 * o_C(P, q, qd)
        np.testing.assert_allclose(Nm + Nm.T, 0.0, atol=1e-7)
        # G is the gradient of the potential p4 g sin q1 + p5 g sin(q1 + q2)
        U = lambda x: P[3] * g * np.sin(x[0]) + P[4] * g * np.sin(x[0] + x[1])  # noqa: E731
        grad = [(U(q + h * np.eye(N)[i]) - U(q - h * np.eye(N)[i])) / (2 * h) for i in range(N)]
        np.testing.assert_allclose(o_G(P, g, q), grad, rtol=1e-7, atol=1e-7)


# --------------------------------------------------------------------------------------------
# The laws, term by term
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("opt", RAOFTC_OPTIONS, ids=_id)
def test_raoftc_matches_oracle(opt):
    rng = np.random.default_rng(100 + RAOFTC_OPTIONS.index(opt))
    for case in range(2):                                  # two random plants, gain sets and references
        ctrl, p, ref = _build(rng, "raoftc", opt)
        for k in range(N_STATES // 2):
            inside = k % 2 == 0
            t, xc, q, theta, _, _, r = draw_raoftc_state(rng, p, opt, ref, inside)
            got = evaluate(ctrl, t, xc, q, theta)
            want = oracle_raoftc(p, opt, xc, q, theta, *r)
            assert (np.linalg.norm(want[2]["s"]) > p["l1"]) != inside
            compare(f"RA-OFTC {_id(opt)} case {case} state {k}", got, want)


@pytest.mark.parametrize("opt", RAC_OPTIONS, ids=_id)
def test_rac_matches_oracle(opt):
    rng = np.random.default_rng(200 + RAC_OPTIONS.index(opt))
    for case in range(2):
        ctrl, p, ref = _build(rng, "rac", opt)
        for k in range(N_STATES // 2):
            t, xc, q, theta, qdot, thetadot, r = draw_rac_state(rng, p, opt, ref, k % 2 == 0)
            got = evaluate(ctrl, t, xc, q, theta, qdot, thetadot)
            want = oracle_rac(p, opt, xc, q, theta, qdot, thetadot, *r)
            compare(f"RAC {_id(opt)} case {case} state {k}", got, want)


@pytest.mark.parametrize("opt", RAOFTC_OPTIONS[::3] + RAOFTC_OPTIONS[1:2], ids=_id)
def test_raoftc_boundary_and_sign_zero(opt):
    """||s|| = l1 exactly takes the inside branch of (34)/(37); sign(0) = 0 under (35)."""
    rng = np.random.default_rng(300 + RAOFTC_OPTIONS.index(opt))
    ctrl, p, ref = _build(rng, "raoftc", opt)
    for s in (np.array([p["l1"], 0.0]), np.array([0.0, -p["l1"]]), np.array([0.0, 1.5 * p["l1"]])):
        t, _, theta, r = draw_measurement(rng, p, ref)
        q = r[0].copy()                                    # e = 0 exactly, so s = v1 = y1
        theta = q + rng.uniform(-60, 60, N) / p["K"]
        xc = np.concatenate([s, rng.normal(size=N) * 100, _P(rng, p["P"]), rng.uniform(0.5, 5, 3)])
        got = evaluate(ctrl, t, xc, q, theta)
        want = oracle_raoftc(p, opt, xc, q, theta, *r)
        np.testing.assert_array_equal(got[2]["s"], s)
        compare(f"RA-OFTC {_id(opt)} s = {s}", got, want)


@pytest.mark.parametrize("opt", RAC_OPTIONS, ids=_id)
def test_rac_sign_zero(opt):
    rng = np.random.default_rng(400 + RAC_OPTIONS.index(opt))
    ctrl, p, ref = _build(rng, "rac", opt)
    t, _, _, r = draw_measurement(rng, p, ref)
    q = r[0].copy()
    theta = q + rng.uniform(-60, 60, N) / p["K"]
    qdot = r[1] - np.array([0.0, 0.7])                     # s = e' = (0, 0.7)
    thetadot = qdot + 0.01
    xc = np.concatenate([np.zeros(N), rng.normal(size=N) * 100, _P(rng, p["P"]), rng.uniform(0.5, 5, 3)])
    got = evaluate(ctrl, t, xc, q, theta, qdot, thetadot)
    assert got[2]["s"][0] == 0.0 and got[2]["Phi"][0] == 0.0
    compare(f"RAC {_id(opt)} s1 = 0", got, oracle_rac(p, opt, xc, q, theta, qdot, thetadot, *r))


# --------------------------------------------------------------------------------------------
# Initial controller state (docs/fidelity.md, 'Filter readings', F9, F10)
# --------------------------------------------------------------------------------------------
def oracle_initial_raoftc(p, opt, q, theta, r):
    e0 = r[0] - q
    y1 = -p["B1"] * e0 if opt["filter_init"] == "bumpless" else np.zeros(N)
    xc = np.concatenate([y1, np.zeros(N), p["P_hat0"], p["d_hat0"]])
    eta0 = oracle_raoftc(p, opt, xc, q, theta, *r)[2]["eta"]
    xc[N:2 * N] = -p["B2"] * eta0 if opt["filter_init"] == "bumpless" else 0.0
    return xc


def oracle_initial_rac(p, opt, q, theta, qdot, thetadot, r):
    xc = np.concatenate([np.zeros(2 * N), p["P_hat0"], p["d_hat0"]])
    if opt["h0dot"] == "filter":                            # bumpless: the h0' estimate starts at 0
        xc[N:2 * N] = -p["h0_filter"] * oracle_rac(p, opt, xc, q, theta, qdot, thetadot, *r)[2]["h0"]
    return xc


def _check_reset(ctrl, u, xc0, got, want, label):
    for k, v in blocks(xc0).items():
        assert rel_err(blocks(ctrl.state)[k], v) <= RTOL, (label, k, ctrl.state, xc0)
    compare(label, got, want)
    np.testing.assert_allclose(u, got[0], rtol=1e-13, atol=0)        # reset returns the torque at its state
    for k in SIGNALS:
        np.testing.assert_allclose(ctrl.signals[k], got[2][k], rtol=1e-13, atol=1e-13 * np.max(np.abs(got[2][k])))


@pytest.mark.parametrize("opt", RAOFTC_OPTIONS, ids=_id)
def test_raoftc_initial_state(opt):
    rng = np.random.default_rng(500 + RAOFTC_OPTIONS.index(opt))
    ctrl, p, ref = _build(rng, "raoftc", opt)
    t, q, theta, r = draw_measurement(rng, p, ref)
    u = ctrl.reset(t, q, theta)
    xc0 = oracle_initial_raoftc(p, opt, q, theta, r)
    got = evaluate(ctrl, t, np.array(ctrl.state), q, theta)
    _check_reset(ctrl, u, xc0, got, oracle_raoftc(p, opt, xc0, q, theta, *r), f"RA-OFTC {_id(opt)} reset")
    if opt["filter_init"] == "bumpless":                    # v(0) = 0
        assert np.max(np.abs(got[2]["v1"])) <= 1e-12 * np.max(np.abs(xc0[:N]))
        assert np.max(np.abs(got[2]["v2"])) <= 1e-12 * np.max(np.abs(xc0[N:2 * N]))


@pytest.mark.parametrize("opt", RAC_OPTIONS, ids=_id)
def test_rac_initial_state(opt):
    rng = np.random.default_rng(600 + RAC_OPTIONS.index(opt))
    ctrl, p, ref = _build(rng, "rac", opt)
    t, q, theta, r = draw_measurement(rng, p, ref)
    qdot, thetadot = rng.normal(size=N), rng.normal(size=N)
    u = ctrl.reset(t, q, theta, qdot, thetadot)
    xc0 = oracle_initial_rac(p, opt, q, theta, qdot, thetadot, r)
    got = evaluate(ctrl, t, np.array(ctrl.state), q, theta, qdot, thetadot)
    _check_reset(ctrl, u, xc0, got, oracle_rac(p, opt, xc0, q, theta, qdot, thetadot, *r), f"RAC {_id(opt)} reset")
