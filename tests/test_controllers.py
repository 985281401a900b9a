"""Control laws: readings, regressor choices, robust and adaptive terms, validation."""
import numpy as np
import pytest

from flexjoint import RAC, RAOFTC, Controller, simulate
from flexjoint.controllers import controller_from_name
from flexjoint.models.singular_perturbation import h0 as h0_python

P = np.array([2.90, 0.76, 0.87, 3.04, 0.87])


def _state(ctrl, rng, P_hat, y_scale=1.0):
    xc = np.zeros_like(ctrl.state)
    n = ctrl.n
    xc[0:n] = rng.normal(size=n) * y_scale
    xc[n:2 * n] = rng.normal(size=n) * y_scale
    xc[2 * n:2 * n + 5] = P_hat
    xc[2 * n + 5:] = np.abs(rng.normal(size=3))
    return xc


def _meas(rng):
    q = rng.uniform(-0.5, 0.5, 2)
    th = q + rng.normal(size=2) * 1e-3
    return q, th


def test_readings_differ_exactly_where_spec_says(plant, ref, rng):
    """docs/fidelity.md, 'Slow law readings': K uses M vs M_hat in (33); (36) has the oracle P - P_hat vs leakage."""
    sigma = 0.3
    cp = Controller(RAOFTC.section6(reading="paper", sigma=sigma), plant, ref)
    ci = Controller(RAOFTC.section6(reading="implementable", sigma=sigma), plant, ref)
    P_hat0 = P.copy()
    for _ in range(20):
        P_hat = P * rng.uniform(0.6, 1.4, 5)
        xc = _state(cp, rng, P_hat)
        q, th = _meas(rng)
        t = rng.uniform(0, 3)
        up, dp, sp = cp.derivative(t, xc, q, th)
        ui, di, si = ci.derivative(t, xc, q, th)
        for name in ("s", "e", "v1", "Phi", "Z"):
            np.testing.assert_array_equal(sp[name], si[name])
        s = sp["s"]
        M = plant.rigid.M(q)
        Mh = plant.rigid.M(q, P_hat)
        # u_s(paper) - u_s(impl) = -(K_paper - K_impl) s = -lambda_c (M - M_hat) s
        np.testing.assert_allclose(sp["u_s"] - si["u_s"], -1.0 * (M - Mh) @ s, rtol=1e-10, atol=1e-10)
        # P_hat'(paper) - P_hat'(impl) = (P - P_hat) + sigma (P_hat - P_hat0) / Gamma
        np.testing.assert_allclose(dp[4:9] - di[4:9], (P - P_hat) + sigma * (P_hat - P_hat0) / 1000.0,
                                   rtol=1e-10, atol=1e-12)
        # the filter on e and d_hat' do not depend on the reading
        np.testing.assert_array_equal(dp[0:2], di[0:2])
        np.testing.assert_array_equal(dp[9:], di[9:])
        assert not np.allclose(up, ui)


def test_readings_coincide_when_estimate_is_exact(plant, ref, rng):
    cp = Controller(RAOFTC.section6(reading="paper"), plant, ref)
    ci = Controller(RAOFTC.section6(reading="implementable"), plant, ref)
    xc = _state(cp, rng, P)
    q, th = _meas(rng)
    up, dp, _ = cp.derivative(0.3, xc, q, th)
    ui, di, _ = ci.derivative(0.3, xc, q, th)
    np.testing.assert_allclose(up, ui, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(dp, di, rtol=1e-12, atol=1e-12)


def test_regressor_choice_only_changes_adaptation(plant, ref, rng):
    c_imp = Controller(RAOFTC.section6(regressor="improved"), plant, ref)
    c_std = Controller(RAOFTC.section6(regressor="standard"), plant, ref)
    xc = _state(c_imp, rng, P * 1.1)
    q, th = _meas(rng)
    u1, d1, s1 = c_imp.derivative(0.7, xc, q, th)
    u2, d2, s2 = c_std.derivative(0.7, xc, q, th)
    np.testing.assert_array_equal(u1, u2)
    s = s1["s"]
    # Y(alpha1) - Y(alpha2) = Y_M(alpha1 - alpha2) = Y(q, qd, 0, lambda_c s) minus its gravity columns
    qd_hat = ref(0.7)[1] - s1["v1"]
    dY = plant.rigid.Y(q, qd_hat, np.zeros(2), s) - plant.rigid.Y(q, qd_hat, np.zeros(2), np.zeros(2))
    np.testing.assert_allclose(d1[4:9] - d2[4:9], dY.T @ s / 1000.0, rtol=1e-9, atol=1e-14)


def test_robust_term_saturation_branches(plant, ref, rng):
    """(34)-(35): Phi = d^T f s inside ||s|| <= l1, d^T f sign(s) outside; RAC (67) always sign(s)."""
    c = Controller(RAOFTC.section6(), plant, ref)
    t = 0.0
    qdes, qdes_d, _ = ref(t)
    for scale, inside in ((0.01, True), (5.0, False)):
        # choose y1 so that v1 = y1 + B1 e gives the desired s
        q = qdes - np.array([scale, -scale]) * 0.01
        th = q.copy()
        xc = np.zeros_like(c.state)
        e = qdes - q
        s_target = np.array([scale, -0.5 * scale])
        v1 = s_target - 20.0 * e
        xc[0:2] = v1 - 1000.0 * e
        xc[4:9] = P
        xc[9:] = (0.5, 2.0, 0.1)
        _, dxc, sig = c.derivative(t, xc, q, th)
        np.testing.assert_allclose(sig["s"], s_target, rtol=1e-9)
        f = np.array([1.0, np.linalg.norm(e), np.linalg.norm(v1)])
        dTf = xc[9:] @ f
        ns = np.linalg.norm(s_target)
        assert (ns <= 2.0) == inside
        expect = dTf * s_target if inside else dTf * np.sign(s_target)
        np.testing.assert_allclose(sig["Phi"], expect, rtol=1e-12)
        # (37): f ||s|| outside, f ||s||^2 inside, minus the leakage a d_hat
        gain = ns ** 2 if inside else ns
        np.testing.assert_allclose(dxc[9:], (f * gain - 0.01 * xc[9:]) / 20.0, rtol=1e-12)


def test_rac_robust_term_is_sign(plant, ref, rng):
    c = Controller(RAC.section6(), plant, ref)
    xc = np.zeros_like(c.state)
    xc[4:9] = P
    xc[9:] = (0.5, 2.0, 0.1)
    q, th = _meas(rng)
    qd, thd = rng.normal(size=2), rng.normal(size=2)
    _, dxc, sig = c.derivative(0.2, xc, q, th, qd, thd)
    e = ref(0.2)[0] - q
    de = ref(0.2)[1] - qd
    f = np.array([1.0, np.linalg.norm(e), np.linalg.norm(de)])
    np.testing.assert_allclose(sig["Phi"], (xc[9:] @ f) * np.sign(sig["s"]), rtol=1e-12)
    ns = np.linalg.norm(sig["s"])
    np.testing.assert_allclose(dxc[9:], (f * ns ** 2 - 0.01 * xc[9:]) / 20.0, rtol=1e-12)
    # RAC's eta' is -Z' (h0' = 0) by default
    np.testing.assert_allclose(sig["v2"], -1e4 * (thd - qd), rtol=1e-12)


def test_h0_is_the_slow_manifold_torque(plant, ref, rng):
    """h0 = M (M+J)^-1 u_s + J (M+J)^-1 (C q' + G) at the estimate, eq. (13) at mu = 0."""
    c = Controller(RAOFTC.section6(), plant, ref)
    P_hat = P * 0.9
    xc = _state(c, rng, P_hat)
    q, th = _meas(rng)
    _, _, sig = c.derivative(0.4, xc, q, th)
    qd_hat = ref(0.4)[1] - sig["v1"]
    expect = h0_python(plant.rigid, q, qd_hat, sig["u_s"], P=P_hat)
    np.testing.assert_allclose(sig["h0"], expect, rtol=1e-10)
    np.testing.assert_allclose(sig["eta"], sig["h0"] - sig["Z"], rtol=1e-12)


def test_fast_gains_computed_mode(plant, ref, rng):
    """K_P = J mu k_p - J (J^-1 + M_hat^-1), K_D = J mu k_v (eq. 40)."""
    from flexjoint.models.singular_perturbation import fast_gains_from_kp_kv
    kp, kv = (2e5, 3e5), (400.0, 500.0)
    c = Controller(RAOFTC.section6(fast_gains="computed", kp=kp, kv=kv), plant, ref)
    P_hat = P * 1.05
    xc = _state(c, rng, P_hat)
    q, th = _meas(rng)
    _, _, sig = c.derivative(0.1, xc, q, th)
    KP, KD = fast_gains_from_kp_kv(plant.rigid, q, plant.K, kp, kv, P=P_hat)
    np.testing.assert_allclose(sig["u_f"], KP @ sig["eta"] + KD @ sig["v2"], rtol=1e-10)


def test_both_controllers_keep_errors_bounded(plant, ref, dist):
    for spec in (RAOFTC.section6(), RAOFTC.section6(reading="paper"), RAC.section6()):
        r = simulate(plant, spec, ref, dist, T=3.0, dt=1e-4, record_every=10)
        late = r.t > 0.5
        assert np.all(np.isfinite(r.x))
        assert np.max(np.abs(r.e[late])) < 1e-2, spec
        assert np.max(np.abs(r.u)) < 2e3


def test_output_feedback_beats_rac_on_tracking(plant, ref, dist):
    """The paper's main ordering (RMS of e lower with RA-OFTC) holds under the defaults of docs/fidelity.md."""
    from flexjoint.metrics import rms
    ra = simulate(plant, RAOFTC.section6(), ref, dist, T=3.0, dt=1e-4, record_every=5)
    rb = simulate(plant, RAC.section6(), ref, dist, T=3.0, dt=1e-4, record_every=5)
    assert rms(ra.t, ra.e) < rms(rb.t, rb.e)


@pytest.mark.parametrize("kw,field", [
    (dict(Ks=(80.0, -1.0)), "controller.gains.Ks: must be positive definite, got [80, -1]"),
    (dict(Lambda=0.0), "controller.gains.Lambda"),
    (dict(Gamma=(1.0, 2.0)), "controller.gains.Gamma: needs 5"),
    (dict(reading="exact"), "controller.reading: must be one of"),
    (dict(regressor="fancy"), "controller.regressor"),
    (dict(filter_init="warm"), "controller.filter_init"),
    (dict(A1=-5.0), "controller.gains.A1"),
    (dict(fast_gains="computed"), "controller.gains.kp"),
])
def test_bad_gains_name_the_field(plant, kw, field):
    with pytest.raises(ValueError) as ei:
        RAOFTC.section6(**kw).kernel(plant)
    assert field in str(ei.value)
    assert "\n" not in str(ei.value)


def test_unknown_controller_name():
    with pytest.raises(ValueError, match="unknown controller 'pid'; choose one of"):
        controller_from_name("pid")


def test_full_state_controller_demands_velocities(plant, ref):
    c = Controller(RAC.section6(), plant, ref)
    with pytest.raises(ValueError, match="full-state"):
        c.reset(0.0, np.zeros(2), np.zeros(2))
