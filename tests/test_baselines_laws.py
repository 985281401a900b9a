"""The baseline laws (issue 13, item 5) checked term by term, then in closed loop.

pd-gravity (controllers/pd_gravity.py), spong-composite (spong_composite.py) and
feedback-linearisation (feedback_linearisation.py): each law's torque, controller-state
derivative and signals against an independent numpy evaluation written from the equations
that docs/controllers.md restates ((T1)-(P3), (S1)-(S3), (F1)-(F6)), at random states, plants,
gains and references, to 1e-10 relative.  The oracle takes M, C, G of the two-link arm from
tests/test_law_terms.py (itself checked against the regressor, Property 2 and the potential
there) and the time derivatives of the inverse dynamics from truncated Taylor series (jets)
of those same expressions: it shares no code with the package's kernels.  Then each law
tracks the paper scenario, the regulation forms reach the set point, and a bad gain gives a
one-line error.
"""
from __future__ import annotations

import numpy as np
import pytest

from flexjoint import Controller, FlexibleJointPlant, two_link
from flexjoint.controllers.feedback_linearisation import FeedbackLinearisation
from flexjoint.controllers.pd_gravity import PDGravity
from flexjoint.controllers.spong_composite import SpongComposite
from flexjoint.simulation import SumOfSines

from test_law_terms import _P, o_C, o_G, o_M

N = 2
RTOL = 1e-10


# --------------------------------------------------------------------------------------------
# Jets: truncated Taylor series c0 + c1 t + c2 t^2 (the time derivatives are c1 and 2 c2)
# --------------------------------------------------------------------------------------------
class Jet:
    def __init__(self, c):
        self.c = np.asarray(c, float)

    def __add__(self, o):
        return Jet(self.c + (o.c if isinstance(o, Jet) else np.array([o, 0.0, 0.0])))

    __radd__ = __add__

    def __neg__(self):
        return Jet(-self.c)

    def __sub__(self, o):
        return self + (-o)

    def __mul__(self, o):
        if not isinstance(o, Jet):
            return Jet(self.c * o)
        a, b = self.c, o.c
        return Jet([a[0] * b[0], a[0] * b[1] + a[1] * b[0], a[0] * b[2] + a[1] * b[1] + a[2] * b[0]])

    __rmul__ = __mul__


def j_sin(x):
    a0, a1, a2 = x.c
    return Jet([np.sin(a0), np.cos(a0) * a1, np.cos(a0) * a2 - 0.5 * np.sin(a0) * a1 ** 2])


def j_cos(x):
    a0, a1, a2 = x.c
    return Jet([np.cos(a0), -np.sin(a0) * a1, -np.sin(a0) * a2 - 0.5 * np.cos(a0) * a1 ** 2])


def traj(q, d1, d2, d3, d4):
    """Jets of q, q', q'' of a trajectory with derivatives q, ..., q''''."""
    qs = [Jet([q[i], d1[i], d2[i] / 2]) for i in range(N)]
    qds = [Jet([d1[i], d2[i], d3[i] / 2]) for i in range(N)]
    qdds = [Jet([d2[i], d3[i], d4[i] / 2]) for i in range(N)]
    return qs, qds, qdds


def tau_jet(P, g, q, d1, d2, d3, d4):
    """tau = M(q) q'' + C(q, q') q' + G(q) and tau', tau'' along the trajectory: the expressions of
    test_law_terms.o_M, o_C, o_G written over jets."""
    (q1, q2), (b1, b2), (a1, a2) = traj(q, d1, d2, d3, d4)
    c2, s2 = j_cos(q2), j_sin(q2)
    m11 = P[0] + P[1] + 2.0 * P[2] * c2
    m12 = P[1] + P[2] * c2
    C = [[-P[2] * b2 * s2, -P[2] * (b1 + b2) * s2], [P[2] * b1 * s2, 0.0 * b1]]
    c12, c1 = j_cos(q1 + q2), j_cos(q1)
    G = [P[3] * g * c1 + P[4] * g * c12, P[4] * g * c12]
    t0 = m11 * a1 + m12 * a2 + C[0][0] * b1 + C[0][1] * b2 + G[0]
    t1 = m12 * a1 + P[1] * a2 + C[1][0] * b1 + C[1][1] * b2 + G[1]
    out = np.array([t0.c, t1.c])
    return out[:, 0], out[:, 1], 2.0 * out[:, 2]


def o_tau(P, g, q, qd, qdd):
    return o_M(P, q) @ qdd + o_C(P, q, qd) @ qd + o_G(P, g, q)


def test_jet_oracle_against_finite_differences():
    """The jet oracle's tau equals M q'' + C q' + G, and its derivatives the derivatives of tau(q(t))."""
    rng = np.random.default_rng(5)
    for _ in range(10):
        P, g = _P(rng), rng.uniform(5, 15)
        d = [rng.normal(size=N) * s for s in (1, 3, 10, 30, 100)]
        t0, t1, t2 = tau_jet(P, g, *d)
        np.testing.assert_allclose(t0, o_tau(P, g, d[0], d[1], d[2]), rtol=1e-13, atol=1e-12)

        def path(h, k=0):
            q = d[0] + d[1] * h + d[2] * h ** 2 / 2 + d[3] * h ** 3 / 6 + d[4] * h ** 4 / 24
            qd = d[1] + d[2] * h + d[3] * h ** 2 / 2 + d[4] * h ** 3 / 6
            qdd = d[2] + d[3] * h + d[4] * h ** 2 / 2
            return o_tau(P, g, q, qd, qdd)
        h = 1e-4
        np.testing.assert_allclose(t1, (path(h) - path(-h)) / (2 * h), rtol=1e-6, atol=1e-5)
        np.testing.assert_allclose(t2, (path(h) - 2 * path(0) + path(-h)) / h ** 2, rtol=1e-4, atol=1e-3)


# --------------------------------------------------------------------------------------------
# The oracles, from the equations of docs/controllers.md
# --------------------------------------------------------------------------------------------
def ref_derivs(p, xc, qd_dd, neglect):
    """The reference filter: v3 = a (q_d'' - z3), v4 = a (v3 - z4); d(z3, z4)/dt = (v3, v4)."""
    a = p["ref_filter"]
    v3 = a * (qd_dd - xc[:N])
    v4 = a * (v3 - xc[N:])
    dxc = np.concatenate([v3, v4])
    return (np.zeros(N), np.zeros(N), dxc) if neglect else (v3, v4, dxc)


def oracle_pd(p, opt, xc, q, theta, qdot, thetadot, qd, qd_d, qd_dd):
    P, g, J, K = p["P"], p["g"], p["J"], p["K"]
    KP, KD = p["KP"], p["KD"]
    v3, v4, dxc = ref_derivs(p, xc, qd_dd, opt["reference_derivatives"] == "neglect")
    e = qd - q
    if opt["mode"] == "regulation":
        Gd = o_G(P, g, qd)
        theta_d = qd + Gd / K                                         # (T1)
        u_pd = KP * (theta_d - theta) - KD * thetadot                 # (T2)
        q_bar = qd
        comp = Gd                                                     # (T2)
        if opt["compensation"] == "online":
            q_bar = theta - Gd / K                                    # (D1): the biased motor position
            for _ in range(opt["iterations"]):
                q_bar = theta - o_G(P, g, q_bar) / K                  # (D2)
            comp = o_G(P, g, q_bar)                                   # (D1)
        u_ff = comp
    else:
        t0, t1, t2 = tau_jet(P, g, qd, qd_d, qd_dd, v3, v4)
        theta_d, theta_dd, theta_ddd = qd + t0 / K, qd_d + t1 / K, qd_dd + t2 / K   # (P1)
        u_pd = KP * (theta_d - theta) + KD * (theta_dd - thetadot)                   # (P2)
        u_ff = J * theta_ddd + K * (theta_d - qd)                                    # (P2)
        q_bar = qd
    sig = dict(e=e, theta_d=theta_d, q_bar=q_bar, u_pd=u_pd, u_ff=u_ff)
    return u_pd + u_ff, dxc, sig


def oracle_composite(p, opt, xc, q, theta, qdot, thetadot, qd, qd_d, qd_dd):
    P, g, J, K = p["P"], p["g"], p["J"], p["K"]
    e = qd - q
    alpha = qd_dd + p["KD"] * (qd_d - qdot) + p["KP"] * e
    u_s = (o_M(P, q) + np.diag(J)) @ alpha + o_C(P, q, qdot) @ qdot + o_G(P, g, q)    # (S1)
    u_f = -p["Kv"] * np.sqrt(K) * (thetadot - qdot)                                  # (S2)
    return u_s + u_f, np.zeros(0), dict(e=e, u_s=u_s, u_f=u_f)                       # (S3)


def oracle_fl(p, opt, xc, q, theta, qdot, thetadot, qd, qd_d, qd_dd):
    P, g, J, K = p["P"], p["g"], p["J"], p["K"]
    v3, v4, dxc = ref_derivs(p, xc, qd_dd, opt["reference_derivatives"] == "neglect")
    M = o_M(P, q)
    z = np.zeros(N)
    q2 = np.linalg.solve(M, K * (theta - q) - o_C(P, q, qdot) @ qdot - o_G(P, g, q))      # (F1)
    r1 = tau_jet(P, g, q, qdot, q2, z, z)[1]                                              # tau' at q''' = 0
    q3 = np.linalg.solve(M, K * (thetadot - qdot) - r1)                                   # (F2)
    pp = p["pole"]
    k3, k2, k1, k0 = 4 * pp, 6 * pp ** 2, 4 * pp ** 3, pp ** 4                            # (F6)
    e = qd - q
    v = v4 + k3 * (v3 - q3) + k2 * (qd_dd - q2) + k1 * (qd_d - qdot) + k0 * e             # (F5)
    t2 = tau_jet(P, g, q, qdot, q2, q3, v)[2]                                             # (F3)
    u = J * (q2 + t2 / K) + K * (theta - q)                                               # (F4)
    return u, dxc, dict(e=e, q_dd=q2, q_ddd=q3, v=v)


# --------------------------------------------------------------------------------------------
# Random cases
# --------------------------------------------------------------------------------------------
PD_OPTIONS = [dict(mode="regulation", compensation="constant", reference_derivatives="filter", iterations=3),
              dict(mode="regulation", compensation="online", reference_derivatives="filter", iterations=0),
              dict(mode="regulation", compensation="online", reference_derivatives="filter", iterations=4),
              dict(mode="tracking", compensation="constant", reference_derivatives="filter", iterations=3),
              dict(mode="tracking", compensation="constant", reference_derivatives="neglect", iterations=3)]
FL_OPTIONS = [dict(reference_derivatives="filter"), dict(reference_derivatives="neglect")]
CASES = [("pd", o) for o in PD_OPTIONS] + [("composite", {})] + [("fl", o) for o in FL_OPTIONS]
ORACLES = {"pd": oracle_pd, "composite": oracle_composite, "fl": oracle_fl}


def draw_case(rng, law, opt):
    u = rng.uniform
    p = dict(P=_P(rng), g=u(5, 15), J=u(0.05, 0.3, N), K=u(2e3, 3e4, N))
    plant = FlexibleJointPlant(two_link(P=tuple(p["P"]), g=p["g"], J=tuple(p["J"])), K=tuple(p["K"]))
    if law == "pd":
        p.update(KP=u(100, 5000, N), KD=u(1, 100, N), ref_filter=u(200, 3000, N))
        spec = PDGravity.textbook(KP_motor=tuple(p["KP"]), KD_motor=tuple(p["KD"]), ref_filter=tuple(p["ref_filter"]), **opt)
    elif law == "composite":
        p.update(KP=u(50, 2000, N), KD=u(5, 100, N), Kv=u(0.05, 2, N))
        spec = SpongComposite.textbook(KP_slow=tuple(p["KP"]), KD_slow=tuple(p["KD"]), Kv_fast=tuple(p["Kv"]))
    else:
        p.update(pole=u(5, 80, N), ref_filter=u(200, 3000, N))
        spec = FeedbackLinearisation.textbook(pole=tuple(p["pole"]), ref_filter=tuple(p["ref_filter"]), **opt)
    ref = SumOfSines(amplitude=u(0.1, 0.5, (N, 2)), omega=u(3, 12, (N, 2)), phase=u(0, 2 * np.pi, (N, 2)),
                     offset=u(-1, 1, N))
    return Controller(spec, plant, ref), p, ref


def draw_state(rng, p, ref, nc):
    t = rng.uniform(0, 10)
    r = ref(t)
    q = r[0] - rng.uniform(-0.3, 0.3, N)
    theta = q + rng.uniform(-60, 60, N) / p["K"]
    qdot = r[1] + rng.uniform(-2, 2, N)
    thetadot = qdot + rng.uniform(-0.5, 0.5, N)
    xc = np.concatenate([r[2] + rng.uniform(-5, 5, N), rng.uniform(-200, 200, N)])[:nc]
    return t, xc, q, theta, qdot, thetadot, r


def rel(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    d = np.max(np.abs(a - b)) if a.size else 0.0
    return 0.0 if d == 0 else d / max(np.max(np.abs(b)), 1e-300)


WORST: dict = {}


def _id(case):
    return case[0] + ("-" + "-".join(str(v) for v in case[1].values()) if case[1] else "")


@pytest.mark.parametrize("case", CASES, ids=[_id(c) for c in CASES])
def test_law_matches_oracle(case):
    law, opt = case
    rng = np.random.default_rng(700 + CASES.index(case))
    for c in range(2):
        ctrl, p, ref = draw_case(rng, law, opt)
        nc = ctrl.state.size
        for k in range(12):
            t, xc, q, theta, qdot, thetadot, r = draw_state(rng, p, ref, nc)
            u, dxc, sig = ctrl.derivative(t, xc, q, theta, qdot, thetadot)
            u0, dxc0, sig0 = ORACLES[law](p, opt, xc, q, theta, qdot, thetadot, *r)
            pairs = [("u", u, u0), ("dxc", dxc, dxc0)] + [(f"sig.{k2}", sig[k2], sig0[k2]) for k2 in sig0]
            assert set(sig) == set(sig0)
            for name, a, b in pairs:
                err = rel(a, b)
                WORST[(law, name)] = max(WORST.get((law, name), 0.0), err)
                assert err <= RTOL, f"{_id(case)} case {c} state {k}: {name} differs by {err:.3g}\n  {a}\n  {b}"


# --------------------------------------------------------------------------------------------
# Closed loop: the paper scenario, regulation, the nominal model, bad gains
# --------------------------------------------------------------------------------------------
LAWS = ("pd-gravity", "spong-composite", "feedback-linearisation")
#: measured on the paper scenario with the textbook gains (docs/controllers.md), rounded up by about 20 %:
#: RMS(e) over [0, 3] s and max |e| before the disturbance, on [0.5, 1) s
TRACKING_BOUNDS = {"pd-gravity": (0.015, 0.014), "spong-composite": (0.011, 0.0045),
                   "feedback-linearisation": (0.036, 0.001)}


def _paper(name):
    """The paper scenario run by ``name`` with its textbook gains (docs/controllers.md's figures)."""
    from dataclasses import replace

    from flexjoint.controllers.registry import get
    from flexjoint.scenarios.paper import PaperScenario
    sc = PaperScenario().scenario(name)
    return replace(sc, controller=get(name).spec.textbook()) if name in LAWS else sc


def _run(sc, spec=None, ref=None, dist="paper", T=3.0, nominal=None):
    from flexjoint.simulation.simulate import simulate
    return simulate(sc.plant, spec or sc.controller, ref or sc.reference,
                    sc.disturbance if dist == "paper" else dist, T=T, x0=sc.x0, nominal=nominal)


@pytest.mark.parametrize("name", LAWS)
def test_tracks_the_paper_scenario(name):
    sc = _paper(name)
    r = _run(sc)
    rms = float(np.sqrt(np.mean(np.sum(r.e ** 2, axis=1))))
    before = float(np.abs(r.e[(r.t >= 0.5) & (r.t < 1.0)]).max())
    amp = np.abs(sc.reference(0.0)[0]).max()
    bound_rms, bound_before = TRACKING_BOUNDS[name]
    assert rms < bound_rms, f"{name}: RMS(e) = {rms:.4g}"
    assert before < bound_before < amp, f"{name}: max |e| on [0.5, 1) s = {before:.4g}"
    assert np.all(np.isfinite(r.u)) and np.abs(r.u).max() < 400.0


def _set_point(q_d):
    return SumOfSines(amplitude=np.zeros((N, 1)), omega=np.ones((N, 1)), phase=np.zeros((N, 1)),
                      offset=np.asarray(q_d, float))


@pytest.mark.parametrize("spec", [PDGravity.textbook(mode="regulation", compensation="constant"),
                                  PDGravity.textbook(mode="regulation", compensation="online", iterations=0),
                                  PDGravity.textbook(mode="regulation", compensation="online", iterations=3),
                                  SpongComposite.textbook(), FeedbackLinearisation.textbook()], ids=lambda s: s.settings()["controller"]
                         + "-" + str(getattr(s, "compensation", "")) + str(getattr(s, "iterations", "")))
def test_regulation_reaches_the_set_point(spec):
    """From rest at q = 0 to q_d = (0.6, -0.4) rad, no disturbance: e and theta' vanish."""
    sc = _paper(spec.key)
    r = _run(sc, spec, _set_point([0.6, -0.4]), dist=None, T=5.0)
    assert np.abs(r.e[-1]).max() < 1e-5, r.e[-1]
    assert np.abs(r.thetadot[-1]).max() < 1e-4, r.thetadot[-1]
    # the motor rests at theta_d = q_d + K^-1 G(q_d) (Tomei's (T1)): the spring holds the link against gravity
    P, g, K = np.array(sc.plant.rigid.P), sc.plant.rigid.mc[0], np.array(sc.plant.K)
    np.testing.assert_allclose(r.theta[-1], np.array([0.6, -0.4]) + o_G(P, g, np.array([0.6, -0.4])) / K, atol=1e-5)


def test_feedback_linearisation_nominal_model_sensitivity():
    """Built from the exact model FL is the ideal-knowledge reference; from a 20 % heavier nominal model
    its error grows (the sensitivity the law shows), yet stays bounded."""
    from dataclasses import replace
    sc = _paper("feedback-linearisation")
    exact = _run(sc, dist=None)
    P = tuple(1.2 * np.asarray(sc.plant.rigid.P))
    nominal = replace(sc.plant, rigid=two_link(P=P, g=sc.plant.rigid.mc[0], J=sc.plant.J))
    wrong = _run(sc, dist=None, nominal=nominal)
    e_exact = np.abs(exact.e[exact.t >= 0.5]).max()
    e_wrong = np.abs(wrong.e[wrong.t >= 0.5]).max()
    assert e_exact < 1e-3 and 3 * e_exact < e_wrong < 0.05, (e_exact, e_wrong)


BAD = [(PDGravity, dict(KP_motor=-1.0), "controller.gains.KP_motor"),
       (PDGravity, dict(KD_motor=(1.0, 2.0, 3.0)), "controller.gains.KD_motor"),
       (PDGravity, dict(ref_filter=float("nan")), "controller.gains.ref_filter"),
       (PDGravity, dict(mode="servo"), "controller.mode"),
       (PDGravity, dict(compensation="online", mode="tracking"), "controller.compensation"),
       (PDGravity, dict(iterations=-1), "controller.iterations"),
       (SpongComposite, dict(KP_slow=0.0), "controller.gains.KP_slow"),
       (SpongComposite, dict(Kv_fast=-0.1), "controller.gains.Kv_fast"),
       (FeedbackLinearisation, dict(pole=-5.0), "controller.gains.pole"),
       (FeedbackLinearisation, dict(reference_derivatives="exact"), "controller.reference_derivatives")]


@pytest.mark.parametrize("cls, kw, label", BAD, ids=[b[2] for b in BAD])
def test_bad_parameter_gives_one_line_error(cls, kw, label):
    plant = FlexibleJointPlant(two_link(), K=(1e4, 1e4))
    with pytest.raises(ValueError) as exc:
        cls(**kw).kernel(plant)
    msg = str(exc.value)
    assert msg.startswith(label + ":") and "\n" not in msg, msg


def test_scenario_keys_reach_the_laws():
    """[controller.gains] keys are the dataclass fields, string options sit at controller.<option>; a bad
    gain or option in a scenario is one line naming it."""
    from flexjoint.scenarios.paper import PaperScenario
    from flexjoint.scenarios.schema import ScenarioError, build, set_path
    d = PaperScenario().data("pd-gravity")
    d = set_path(set_path(d, "controller.mode", "regulation"), "controller.compensation", "online")
    d = set_path(d, "controller.gains.KP_motor", 750.0)
    spec = build(d).controller
    assert (spec.mode, spec.compensation, spec.KP_motor) == ("regulation", "online", 750.0)
    for key, value, label in (("controller.gains.KP_motor", -3.0, "controller.gains.KP_motor"),
                              ("controller.mode", "servo", "controller.mode"),
                              ("controller.mode", 3, "controller.mode"),
                              ("controller.gains.Lambda", 20.0, "controller.gains.Lambda")):
        with pytest.raises(ScenarioError) as exc:
            build(set_path(d, key, value))
        lines = str(exc.value).splitlines()
        assert len(lines) == 1 and lines[0].startswith(label), lines
