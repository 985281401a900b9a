"""Tests of the link model (M, C, G, regressor Y, potential) and Spong's flexible-joint plant.

Everything here is computed independently of the package's kernels where it
can be: finite differences, closed forms of the two-link arm, a hand-written
RK4 loop and scipy's solve_ivp for the rigid limit.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from flexjoint.models import FlexibleJointPlant, two_link
from flexjoint.models.singular_perturbation import slow_qdd

N_POINTS = 50


@pytest.fixture(scope="module")
def model():
    return two_link()


def _random_points(seed, n=N_POINTS):
    """(q, qd, beta, alpha) tuples over a wide range of angles and rates."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield (rng.uniform(-np.pi, np.pi, 2), rng.uniform(-5, 5, 2),
               rng.uniform(-5, 5, 2), rng.uniform(-50, 50, 2))


def _rk4(f, x0, T, dt):
    """Fixed-step RK4 for x' = f(t, x); returns (times, states)."""
    N = int(round(T / dt))
    h = T / N
    x = np.array(x0, float)
    ts = [0.0]
    xs = [x.copy()]
    for j in range(N):
        t = j * h
        k1 = f(t, x)
        k2 = f(t + h / 2, x + h / 2 * k1)
        k3 = f(t + h / 2, x + h / 2 * k2)
        k4 = f(t + h, x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        ts.append((j + 1) * h)
        xs.append(x.copy())
    return np.array(ts), np.array(xs)


# --------------------------------------------------------------------------
# Regressor (Property 3, eqs. (31)-(32))
# --------------------------------------------------------------------------
def test_regressor_matches_M_C_G_at_true_P(model):
    P = np.asarray(model.P)
    for q, qd, beta, alpha in _random_points(1):
        lhs = model.Y(q, qd, beta, alpha) @ P
        rhs = model.M(q) @ alpha + model.Cv(q, qd, beta) + model.G(q)
        np.testing.assert_allclose(lhs, rhs, rtol=0, atol=1e-12 * max(1.0, np.abs(rhs).max()))


def test_regressor_is_linear_in_any_P(model):
    rng = np.random.default_rng(2)
    for q, qd, beta, alpha in _random_points(3):
        P = rng.uniform(-3, 3, 5)
        Y = model.Y(q, qd, beta, alpha)                # Y does not depend on P
        rhs = model.M(q, P=P) @ alpha + model.Cv(q, qd, beta, P=P) + model.G(q, P=P)
        np.testing.assert_allclose(Y @ P, rhs, rtol=0, atol=1e-12 * max(1.0, np.abs(rhs).max()))
    # and M, C, G do use the P they are given (a kernel ignoring P would pass the first test only)
    q = np.array([0.4, -1.1])
    assert not np.allclose(model.M(q, P=2 * np.asarray(model.P)), model.M(q))
    assert not np.allclose(model.G(q, P=2 * np.asarray(model.P)), model.G(q))


def test_C_matrix_and_Cv_agree(model):
    for q, qd, beta, _ in _random_points(4):
        np.testing.assert_allclose(model.C(q, qd) @ beta, model.Cv(q, qd, beta), rtol=0, atol=1e-12)


# --------------------------------------------------------------------------
# Property 2: M' - 2C skew-symmetric
# --------------------------------------------------------------------------
def _Mdot(model, q, qd, h=1e-5):
    """dM/dt along q' by a central difference of M(q + q' h)."""
    return (model.M(q + qd * h) - model.M(q - qd * h)) / (2 * h)


def test_property2_Mdot_minus_2C_is_skew(model):
    rng = np.random.default_rng(5)
    for q, qd, _, _ in _random_points(6):
        N = _Mdot(model, q, qd) - 2 * model.C(q, qd)
        np.testing.assert_allclose(N + N.T, 0.0, atol=1e-8)
        for _ in range(3):
            x = rng.normal(size=2)
            assert abs(x @ N @ x) < 1e-8 * (1 + x @ x)


def test_property2_check_discriminates(model):
    """The skew test rejects a C that gives the same C q' but is not the Christoffel form.

    C2 = p3 sin q2 [[-2 q2', -q2'], [q1', 0]] satisfies C2 q' = C q', but M' - 2 C2 has a
    nonzero diagonal; so the check above really tests the matrix C, not only C q'.
    """
    q, qd = np.array([0.3, 0.7]), np.array([1.2, -0.4])
    p3, s2 = model.P[2], np.sin(q[1])
    C2 = p3 * s2 * np.array([[-2 * qd[1], -qd[1]], [qd[0], 0.0]])
    np.testing.assert_allclose(C2 @ qd, model.C(q, qd) @ qd, atol=1e-12)
    N_wrong = _Mdot(model, q, qd) - 2 * C2
    assert np.abs(N_wrong + N_wrong.T).max() > 0.1


# --------------------------------------------------------------------------
# Property 1: M symmetric positive definite
# --------------------------------------------------------------------------
def test_property1_M_symmetric_positive_definite(model):
    p1, p2, p3 = model.P[:3]
    rng = np.random.default_rng(7)
    for q in rng.uniform(-np.pi, np.pi, (N_POINTS, 2)):
        M = model.M(q)
        np.testing.assert_array_equal(M, M.T)
        assert np.linalg.eigvalsh(M).min() > 0
        # closed form: det M = p1 p2 - p3^2 cos^2 q2 >= p1 p2 - p3^2 > 0
        assert np.linalg.det(M) == pytest.approx(p1 * p2 - p3 ** 2 * np.cos(q[1]) ** 2, rel=1e-12)


# --------------------------------------------------------------------------
# G = dU/dq
# --------------------------------------------------------------------------
def test_gravity_is_gradient_of_potential(model):
    rng = np.random.default_rng(8)
    h = 1e-6
    for q in rng.uniform(-np.pi, np.pi, (N_POINTS, 2)):
        grad = np.array([(model.potential(q + h * e) - model.potential(q - h * e)) / (2 * h)
                         for e in np.eye(2)])
        np.testing.assert_allclose(grad, model.G(q), rtol=0, atol=1e-7)


# --------------------------------------------------------------------------
# Plant: energy conservation with u = 0, w = 0
# --------------------------------------------------------------------------
def _energy_drift(plant, x0, dt, T=0.2):
    E0 = plant.energy(x0)
    u = np.zeros(plant.n)
    _, xs = _rk4(lambda t, x: plant.rhs(x, u), x0, T, dt)
    return max(abs(plant.energy(x) - E0) for x in xs) / abs(E0)


def test_plant_energy_is_conserved_and_rk4_drift_shrinks():
    plant = FlexibleJointPlant(two_link(), K=1e4)
    q = np.array([0.3, -0.2])
    x0 = np.concatenate([q, q + 0.01, np.zeros(4)])        # off equilibrium: springs loaded
    assert plant.rhs(x0, np.zeros(2))[4:].any()            # the state really moves
    d1 = _energy_drift(plant, x0, 1e-4)
    d2 = _energy_drift(plant, x0, 5e-5)
    assert d1 < 1e-6
    # RK4 on an oscillator loses |R(i w h)|^2 = 1 - (w h)^6 / 72 per step, i.e. a drift
    # ~ h^5 per unit time (observed ratio ~ 32); anything >= 2^3 is high order.
    assert d1 / d2 > 8


def test_plant_rhs_matches_equations():
    """q'' = M^-1 (K (theta - q) + tau_d - C q' - G), theta'' = J^-1 (u - K (theta - q))."""
    model = two_link()
    plant = FlexibleJointPlant(model, K=(3000.0, 5000.0))
    rng = np.random.default_rng(9)
    for _ in range(10):
        x = rng.uniform(-1, 1, 8)
        u, tau = rng.uniform(-10, 10, 2), rng.uniform(-5, 5, 2)
        q, th, qd, thd = x[:2], x[2:4], x[4:6], x[6:]
        Z = np.array([3000.0, 5000.0]) * (th - q)
        qdd = np.linalg.solve(model.M(q), Z + tau - model.Cv(q, qd, qd) - model.G(q))
        thdd = (u - Z) / np.asarray(model.J)
        np.testing.assert_allclose(plant.rhs(x, u, tau), np.concatenate([qd, thd, qdd, thdd]),
                                   rtol=1e-12, atol=1e-9)


# --------------------------------------------------------------------------
# Rigid limit: k -> infinity gives the slow model (9)
# --------------------------------------------------------------------------
def test_rigid_limit_as_stiffness_grows():
    model = two_link()
    q0 = np.zeros(2)
    G0 = model.G(q0)
    T = 0.5

    def u(t):
        return G0 + 0.5 * np.sin(5 * t)

    def rigid(t, z):                                        # (M + J) q'' + C q' + G = u
        return np.concatenate([z[2:], slow_qdd(model, z[:2], z[2:], u(t))])

    sol = solve_ivp(rigid, (0, T), np.zeros(4), method="DOP853", rtol=1e-10, atol=1e-12, dense_output=True)
    assert sol.success
    diffs = []
    # step sizes: the fast mode is ~ sqrt(k (J^-1 + M^-1)) <= 1200 rad/s at k = 1e5;
    # w h <= 0.06 everywhere, and halving dt at k = 1e5 changes the result by < 1e-14 rad.
    for k, dt in ((1e3, 2e-4), (1e4, 1e-4), (1e5, 5e-5)):
        plant = FlexibleJointPlant(model, K=k)
        x0 = plant.rest_state(q0)
        np.testing.assert_allclose(plant.rhs(x0, u(0.0)), 0.0, atol=1e-9)   # at rest on the slow manifold
        ts, xs = _rk4(lambda t, x: plant.rhs(x, u(t)), x0, T, dt)
        diffs.append(np.abs(xs[:, :2] - sol.sol(ts)[:2].T).max())
    # the rigid motion itself is not tiny, so the comparison is meaningful
    assert np.abs(sol.y[:2]).max() > 1e-2
    assert diffs[0] > diffs[1] > diffs[2]
    assert diffs[0] / diffs[1] > 5 and diffs[1] / diffs[2] > 5        # O(1/k): observed ratio ~ 10
    assert diffs[2] < 1e-5                                          # observed 6.7e-7 rad


# --------------------------------------------------------------------------
# Validation
# --------------------------------------------------------------------------
@pytest.mark.parametrize("K", [-100.0, 0.0, (1e4, -1.0), float("nan"), float("inf")])
def test_bad_stiffness_value_raises(K):
    with pytest.raises(ValueError, match=r"plant\.stiffness"):
        FlexibleJointPlant(two_link(), K=K)


@pytest.mark.parametrize("K", [(1e4, 1e4, 1e4), (), (1e4, 1e4, 1e4, 1e4)])
def test_wrong_number_of_stiffness_entries_raises(K):
    with pytest.raises(ValueError, match=r"plant\.stiffness"):
        FlexibleJointPlant(two_link(), K=K)


def test_good_stiffness_forms_accepted():
    assert FlexibleJointPlant(two_link(), K=1e4).K == (1e4, 1e4)
    assert FlexibleJointPlant(two_link(), K=(1e3, 2e3)).K == (1e3, 2e3)
    assert FlexibleJointPlant(two_link(), K=(1e3, 2e3)).mu == pytest.approx(1e-3)
