"""Automatic step size: RK4 stability boundary from the closed loop's eigenvalues, accuracy, refusal."""
import numpy as np
import pytest

from flexjoint import RAC, RAOFTC, FlexibleJointPlant, simulate, two_link
from flexjoint.simulation.stepsize import choose_dt, closed_loop_jacobian, rk4_stability_radius


def test_rk4_stability_radius_known_values():
    assert rk4_stability_radius(np.pi) == pytest.approx(2.785293563, rel=1e-8)
    assert rk4_stability_radius(np.pi / 2 + 1e-12) == pytest.approx(2 * np.sqrt(2), rel=1e-6)


def test_rk4_stability_radius_vectorised_equals_one_ray_at_a_time():
    phis = np.array([np.pi, 3.0, 2.5, 2.0, -2.0, np.pi / 2 + 1e-9])
    rays = rk4_stability_radius(phis)
    assert rays.shape == phis.shape
    np.testing.assert_allclose(rays, [rk4_stability_radius(float(p)) for p in phis], rtol=1e-13)
    for phi, r in zip(phis, rays):          # |R| = 1 on the boundary, < 1 just inside it
        z = r * np.exp(1j * phi)
        R = lambda z: abs(1 + z + z ** 2 / 2 + z ** 3 / 6 + z ** 4 / 24)  # noqa: E731
        assert R(z) == pytest.approx(1.0, abs=1e-9)
        assert R(0.99 * z) < 1.0


def _spectral_radius_rk4(J, h):
    Z = h * J
    I = np.eye(J.shape[0])
    R = I + Z + Z @ Z / 2 + Z @ Z @ Z / 6 + Z @ Z @ Z @ Z / 24
    return np.max(np.abs(np.linalg.eigvals(R)))


@pytest.mark.parametrize("k", [100.0, 1e4, 1e5])
@pytest.mark.parametrize("spec", [RAOFTC.section6(), RAC.section6()], ids=["raoftc", "rac"])
def test_boundary_is_where_the_linearised_rk4_map_stops_contracting(ref, dist, k, spec):
    plant = FlexibleJointPlant(two_link(), K=k)
    c = choose_dt(plant, spec, ref, dist)
    assert 0 < c.dt <= 0.5 * c.dt_stable
    J, _ = closed_loop_jacobian(plant, spec, ref, dist)
    lam = np.linalg.eigvals(J)
    if np.any(lam.real > 1e-6):
        # K = 100: the loop itself is unstable at the start (it diverges, as docs/reproduction.md says);
        # the boundary still bounds every decaying mode
        stable = lam[lam.real < 0]
        assert np.all(rk4_amplification_ok(stable, 0.999 * c.dt_stable))
        return
    assert _spectral_radius_rk4(J, 0.999 * c.dt_stable) <= 1.0 + 1e-9
    assert _spectral_radius_rk4(J, 1.01 * c.dt_stable) > 1.0


def rk4_amplification_ok(lam, h):
    z = lam * h
    return np.abs(1 + z + z ** 2 / 2 + z ** 3 / 6 + z ** 4 / 24) <= 1 + 1e-9


@pytest.mark.parametrize("k", [100.0, 1e4, 1e5])
def test_user_dt_beyond_the_boundary_is_refused(ref, dist, k):
    plant = FlexibleJointPlant(two_link(), K=k)
    c = choose_dt(plant, RAOFTC.section6(), ref, dist)
    with pytest.raises(ValueError) as ei:
        simulate(plant, RAOFTC.section6(), ref, dist, T=0.1, dt=1.05 * c.dt_stable)
    msg = str(ei.value)
    assert msg.startswith("simulation.dt:") and "stability boundary" in msg
    assert f"use dt <= {c.dt_stable:.3g} s" in msg
    assert "\n" not in msg


@pytest.mark.parametrize("k, dt_ref", [(1e4, 1e-5), (1e5, 5e-6)])
def test_auto_dt_meets_the_accuracy_target(ref, dist, k, dt_ref):
    plant = FlexibleJointPlant(two_link(), K=k)
    fine = simulate(plant, RAOFTC.section6(), ref, dist, T=1.2, dt=dt_ref, record_every=2)
    auto = simulate(plant, RAOFTC.section6(), ref, dist, T=1.2)
    assert auto.settings["simulation"]["dt"] == pytest.approx(choose_dt(plant, RAOFTC.section6(), ref, dist, T=1.2).dt)
    from scipy.interpolate import CubicSpline
    err = np.max(np.abs(auto.q - CubicSpline(fine.t, fine.q, axis=0)(auto.t)))   # at the run's own times
    assert err < 1e-6
    # and it is not absurdly small: fewer steps than the fine reference by an order of magnitude
    assert auto.settings["simulation"]["steps"] * 10 < fine.settings["simulation"]["steps"]


def test_absurd_gain_makes_the_default_step_unstable_and_is_refused(ref, dist):
    plant = FlexibleJointPlant(two_link(), K=1e4)
    with pytest.raises(ValueError, match=r"simulation.dt: 0.0001 s is beyond RK4's stability boundary"):
        simulate(plant, RAOFTC.section6(Ks=1e9), ref, dist, T=0.1, dt=1e-4)


def test_frozen_time_eigenvalues_at_the_start_are_those_of_the_step_size_check(ref, dist):
    """stability.floquet.frozen_time_eigenvalues at t = 0 linearises the run's first state, which is the
    state (rest, controller reset) that the step-size check linearises: the two spectra agree."""
    from flexjoint.stability.floquet import frozen_time_eigenvalues
    plant = FlexibleJointPlant(two_link(), K=1e4)
    spec = RAOFTC.section6()
    (t0, lam), *_ = frozen_time_eigenvalues(plant, spec, ref, dist, T=0.05, dt=1e-4, times=[0.0, 0.05])
    J, _ = closed_loop_jacobian(plant, spec, ref, dist)
    assert t0 == 0.0
    np.testing.assert_allclose(np.sort_complex(lam), np.sort_complex(np.linalg.eigvals(J)), rtol=1e-9, atol=1e-6)
