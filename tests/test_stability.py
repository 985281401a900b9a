"""Stability: derived conditions against direct positive-definiteness, Floquet multipliers, `flexjoint check`."""
import os
import subprocess
import sys

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from flexjoint.scenarios.schema import build, load, packaged_data, set_path
from flexjoint.stability import closed_loop_floquet, floquet_multipliers, paper_conditions
from flexjoint.stability.conditions import (P1_matrix, P2_matrix, chi_bound_56, chi_bound_57, chi_bound_62,
                                            theta_matrix)


def _pd(A):
    return bool(np.all(np.linalg.eigvalsh(0.5 * (A + A.T)) > 0))


def test_condition_51_is_theta_positive_definiteness():
    rng = np.random.default_rng(0)
    hits = 0
    for _ in range(400):
        Ks, Lam, A1, B1 = np.exp(rng.uniform(-3, 4, (4, 2)))
        cond = bool(np.all(4 * Ks * (A1 + B1 / Lam) > (B1 / Lam) ** 2))
        assert cond == _pd(theta_matrix(Ks, Lam, A1, B1, np.ones(5), np.full(3, 0.01)))
        hits += cond
    assert 50 < hits < 350          # both outcomes were exercised


def test_conditions_56_57_are_P1_positive_definiteness():
    rng = np.random.default_rng(1)
    seen = set()
    for _ in range(600):
        kp, kv, B2 = np.exp(rng.uniform(-2, 3, 3))
        chi = np.exp(rng.uniform(-3, 2))
        cond = chi < chi_bound_56(kp) and chi < chi_bound_57(kp, kv, B2)
        assert cond == _pd(P1_matrix(kp, kv, B2, chi))
        seen.add(cond)
    assert seen == {True, False}


def test_conditions_61_62_are_P2_positive_definiteness():
    rng = np.random.default_rng(2)
    seen = set()
    for _ in range(600):
        kp, kv, A2 = np.exp(rng.uniform(-2, 4, 3))
        B2 = np.exp(rng.uniform(-1, 4))
        chi = np.exp(rng.uniform(-6, 1))
        cond = B2 > 1 and chi < chi_bound_62(kp, kv, A2, B2)
        assert cond == _pd(P2_matrix(kp, kv, A2, B2, chi))
        seen.add(cond)
    assert seen == {True, False}


def test_P2_is_exactly_minus_V2_dot():
    """-dV2/dtau = Z^T P2 Z along (58) and (41), at random states (V2 / mu of eq. (55))."""
    rng = np.random.default_rng(3)
    for _ in range(20):
        kp, kv, A2, B2, chi = rng.uniform(0.5, 3, 5)
        eta, deta, v2 = rng.normal(size=3)
        dd_eta = -kp * eta - kv * v2                       # (58)
        dv2 = -A2 * v2 + B2 * deta                         # (41)
        Vdot = (deta * dd_eta + kp * eta * deta + kv / B2 * v2 * dv2 + chi * deta ** 2 + chi * eta * dd_eta
                - chi * dv2 * deta - chi * v2 * dd_eta)
        Z = np.array([eta, deta, v2])
        assert -Vdot == pytest.approx(Z @ P2_matrix(kp, kv, A2, B2, chi) @ Z, rel=1e-10, abs=1e-12)


def test_floquet_of_a_linear_periodic_system_with_known_answer():
    """x' = A(t) x, A upper triangular with diagonal (-1 + cos t, -2): multipliers exp(-2 pi), exp(-4 pi)."""
    def period_map(x0):
        f = lambda t, x: np.array([(-1 + np.cos(t)) * x[0] + 3 * np.sin(t) * x[1], -2 * x[1]])  # noqa: E731
        return solve_ivp(f, (0, 2 * np.pi), x0, rtol=1e-12, atol=1e-14).y[:, -1]
    mu = floquet_multipliers(period_map, np.zeros(2), eps=1e-3)
    np.testing.assert_allclose(sorted(np.abs(mu)), sorted([np.exp(-2 * np.pi), np.exp(-4 * np.pi)]), rtol=1e-6)


def test_paper_scenario_is_floquet_stable_and_conditions_hold():
    sc = load("paper")
    conds = paper_conditions(sc.plant, sc.controller, sc.x0[:2])
    assert all(c.passed for c in conds)
    fr = closed_loop_floquet(sc.plant, sc.controller, sc.reference)
    assert fr.stable and fr.max_modulus < 0.2
    assert fr.multipliers.size == 12
    # the period maps in two threads (the RK4 loop releases the GIL) or one: the same monodromy, bit for bit
    one = closed_loop_floquet(sc.plant, sc.controller, sc.reference, workers=1)
    two = closed_loop_floquet(sc.plant, sc.controller, sc.reference, workers=2)
    np.testing.assert_array_equal(one.multipliers, two.multipliers)
    np.testing.assert_array_equal(one.multipliers, fr.multipliers)


def test_diverging_gains_are_flagged_unstable_by_floquet_about_a_settled_orbit():
    """K_P = -1.5 diverges in simulation; linearised about the section-6 steady state, a multiplier leaves the circle."""
    from flexjoint import DivergenceError, simulate
    good = load("paper")
    settled = closed_loop_floquet(good.plant, good.controller, good.reference)
    bad = build(set_path(packaged_data("paper"), "controller.gains.KP", -1.5))
    with pytest.raises(DivergenceError):
        simulate(bad.plant, bad.controller, bad.reference, bad.disturbance, T=1.0, dt=1e-4, x0=bad.x0)
    fr = closed_loop_floquet(bad.plant, bad.controller, bad.reference, x_star=settled.x_star)
    assert not fr.stable
    assert fr.max_modulus > 1.0
    # and the paper's conditions fail too: k_p < 0
    assert not all(c.passed for c in paper_conditions(bad.plant, bad.controller))


def test_conditions_are_conservative_somewhere():
    """K_s = 0.5 fails (51) yet the loop is Floquet stable (the conditions are only sufficient)."""
    sc = build(set_path(packaged_data("paper"), "controller.gains.Ks", 0.5))
    c51 = [c for c in paper_conditions(sc.plant, sc.controller) if c.eq == "(51)"]
    assert not any(c.passed for c in c51)
    assert closed_loop_floquet(sc.plant, sc.controller, sc.reference).stable


def _check(*args):
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.run([sys.executable, "-m", "flexjoint", "check", *args], capture_output=True, text=True,
                          env=env, timeout=300)


def test_cli_check_exit_codes():
    p = _check("paper")
    assert p.returncode == 0, p.stderr
    assert "(51)" in p.stdout and "(61)" in p.stdout and "largest multiplier modulus" in p.stdout
    p = _check("paper", "--set", "controller.gains.B2=0.5", "--no-floquet")
    assert p.returncode == 1 and "FAIL" in p.stdout
    p = _check("paper", "--set", "plant.stiffness=100")
    assert p.returncode == 1 and "UNSTABLE" in p.stdout
