"""Realism: sampled-data control, sensors, actuators, friction; every option off equals the printed model."""
import math

import numpy as np
import pytest

from flexjoint import FlexibleJointPlant, simulate, two_link
from flexjoint._layout import work_layout
from flexjoint.scenarios.schema import ScenarioError, build, load, packaged_data, set_path
from flexjoint.simulation.sampled import Actuators, Sampled, Sensors, measure
from flexjoint.studies.sweep import _for_controller

T = 0.6


def test_options_off_equal_the_continuous_engine():
    d = packaged_data("paper")
    for k, v in (("plant.damping", 0.0), ("plant.motor_viscous", 0.0), ("plant.motor_coulomb", 0.0)):
        d = set_path(d, k, v)
    a, b = load("paper"), build(d)
    ra = simulate(a.plant, a.controller, a.reference, a.disturbance, **{**a.simulate_kwargs(), "T": T})
    rb = simulate(b.plant, b.controller, b.reference, b.disturbance, **{**b.simulate_kwargs(), "T": T})
    np.testing.assert_array_equal(ra.x, rb.x)
    assert b.sampled is None


def test_sampled_loop_approaches_the_continuous_one_as_the_rate_grows():
    sc = load("paper")
    cont = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, T=T, dt=5e-5, x0=sc.x0)
    errs = []
    for rate in (2500, 5000, 10000, 20000):
        r = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, T=T, dt=5e-5, x0=sc.x0,
                     sampled=Sampled(rate))
        errs.append(np.max(np.abs(r.q - cont.q)))
    assert all(a > b for a, b in zip(errs, errs[1:]))
    ratios = [a / b for a, b in zip(errs, errs[1:])]
    assert all(1.5 < q < 2.6 for q in ratios), ratios          # first order in Ts (zero-order hold)
    assert errs[-1] < 5e-4


def test_one_sample_delay_changes_the_loop():
    sc = load("paper")
    a = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, T=T, dt=1e-4, x0=sc.x0, sampled=Sampled(5000))
    b = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, T=T, dt=1e-4, x0=sc.x0,
                 sampled=Sampled(5000, delay=True))
    assert np.max(np.abs(a.u - b.u)) > 1.0


def _measure(sens, x, noise_row, full_state=1, Ts=1e-3, prev=None):
    n = 2
    wl = work_layout(0, n, 5, 1)
    w = np.zeros(wl.size)
    prev = np.zeros(4 * n) if prev is None else prev
    measure(full_state, n, np.asarray(x, float), sens.pack(n), np.asarray(noise_row, float), Ts, prev, w, wl)
    return w[wl.meas:wl.meas + 4 * n].copy()


def test_quantisation_noise_and_bias_have_the_statistics_they_claim():
    rng = np.random.default_rng(0)
    counts = 2 ** 12
    step = 2 * math.pi / counts
    sens = Sensors(counts_link=counts, counts_motor=counts)
    errs = []
    for _ in range(4000):
        x = np.concatenate([rng.uniform(-1, 1, 4), np.zeros(4)])
        m = _measure(sens, x, np.zeros(4))
        errs.append(m[:4] - x[:4])
        assert np.allclose(np.round(m[:4] / step), m[:4] / step)        # on the encoder grid
    errs = np.concatenate(errs)
    assert np.max(np.abs(errs)) <= step / 2 + 1e-15
    assert abs(np.mean(errs)) < 0.02 * step
    assert np.std(errs) == pytest.approx(step / math.sqrt(12), rel=0.03)
    sens = Sensors(noise_link=1e-3, noise_motor=2e-3, bias_link=(0.01, -0.02))
    draws = rng.standard_normal((20000, 4))
    ms = np.array([_measure(sens, np.zeros(8), d)[:4] for d in draws[:4000]])
    np.testing.assert_allclose(ms.mean(axis=0), [0.01, -0.02, 0.0, 0.0], atol=2e-4)
    np.testing.assert_allclose(ms.std(axis=0), [1e-3, 1e-3, 2e-3, 2e-3], rtol=0.05)


def test_full_state_law_never_reads_the_true_velocity():
    """The measurement depends on the angles only: changing the true velocities changes nothing."""
    sens = Sensors(counts_link=2 ** 16, counts_motor=2 ** 16)
    x = np.array([0.1, -0.2, 0.1005, -0.199, 0.0, 0.0, 0.0, 0.0])
    prev = np.concatenate([[0.0999, -0.2001, 0.1004, -0.1991], np.zeros(4)])
    a = _measure(sens, x, np.zeros(4), prev=prev.copy())
    x2 = x.copy()
    x2[4:] = [5.0, -3.0, 100.0, 7.0]
    b = _measure(sens, x2, np.zeros(4), prev=prev.copy())
    np.testing.assert_array_equal(a, b)
    # the velocities it does get are the backward differences of the measured angles
    np.testing.assert_allclose(a[4:], (a[:4] - prev[:4]) / 1e-3)
    assert np.all(np.isnan(_measure(sens, x, np.zeros(4), full_state=0)[4:]))   # output feedback: none


def test_saturation_and_rate_limit_are_never_exceeded():
    sc = load("paper")
    acts = Actuators(torque_limit=(150.0, 90.0), rate_limit=2e5)
    r = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, T=T, dt=1e-4, x0=sc.x0,
                 sampled=Sampled(5000, actuators=acts))
    assert np.all(np.abs(r.u[:, 0]) <= 150.0 + 1e-12) and np.all(np.abs(r.u[:, 1]) <= 90.0 + 1e-12)
    assert np.isclose(np.abs(r.u[:, 0]).max(), 150.0)               # the limit was active
    du = np.abs(np.diff(r.u, axis=0)) / 1e-4
    assert du.max() <= 2e5 * 2 + 1e-6                                # per sample (2 plant steps), within 2e5 Ts


def test_rac_with_encoders_runs_on_differentiated_angles():
    rac = build(_for_controller(packaged_data("paper"), "rac"))
    r = simulate(rac.plant, rac.controller, rac.reference, rac.disturbance, T=T, dt=1e-4, x0=rac.x0,
                 sampled=Sampled(5000, sensors=Sensors(counts_link=2 ** 16, counts_motor=2 ** 16)))
    assert np.all(np.isfinite(r.x))


def test_friction_and_damping_dissipate_energy():
    plant = FlexibleJointPlant(two_link(), K=1e4, damping=2.0, motor_viscous=0.5, motor_coulomb=0.3)
    x = np.array([0.3, -0.2, 0.31, -0.19, 0.5, -0.5, 1.0, 0.0])
    E = [plant.energy(x)]
    for _ in range(400):
        x = plant.step(x, np.zeros(2), 1e-4)
        E.append(plant.energy(x))
    assert np.all(np.diff(E) < 1e-9) and E[-1] < 0.99 * E[0]
    with pytest.raises(ValueError, match="plant.damping"):
        FlexibleJointPlant(two_link(), K=1e4, damping=-1.0)


def test_scenario_realism_options_and_their_errors():
    d = set_path(packaged_data("paper"), "sensors", {"counts_link": 4096})
    with pytest.raises(ScenarioError, match="simulation.control_rate: sensors, actuators, delay and discretisation need"):
        build(d)
    d = set_path(d, "simulation.control_rate", 3000.0)
    with pytest.raises(ScenarioError, match="must be a whole number of plant steps"):
        build(d)
    d = set_path(d, "simulation.control_rate", 5000.0)
    sc = build(d)
    assert sc.sampled.rate == 5000.0 and sc.sampled.sensors.counts_link == 4096
    with pytest.raises(ScenarioError, match="sensors.counts_link: must be at least 2"):
        build(set_path(d, "sensors.counts_link", 1))
    assert sc.sampled.discretisation == "euler"
    assert build(set_path(d, "simulation.discretisation", "zoh")).sampled.discretisation == "zoh"
    with pytest.raises(ScenarioError, match="simulation.discretisation"):
        build(set_path(d, "simulation.discretisation", "trapezoid"))


def test_nominal_model_error_is_what_the_law_believes():
    """controller.nominal changes the law's J, K, P (model error); the plant is untouched."""
    d = set_path(packaged_data("paper"), "controller.nominal", {"J": [0.12, 0.12], "stiffness": 8000.0})
    sc = build(d)
    assert sc.nominal.J == (0.12, 0.12) and sc.nominal.K == (8000.0, 8000.0)
    assert sc.plant.J == (0.1, 0.1) and sc.plant.K == (1e4, 1e4)
    a = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, **{**sc.simulate_kwargs(), "T": T})
    ref = load("paper")
    b = simulate(ref.plant, ref.controller, ref.reference, ref.disturbance, **{**ref.simulate_kwargs(), "T": T})
    assert np.max(np.abs(a.u - b.u)) > 1.0
    assert np.all(np.isfinite(a.x))


def test_output_feedback_study_point_is_seeded():
    from flexjoint.studies.output_feedback import run_point
    a = run_point("ra-oftc", False, 5000.0, 2.0 ** 16, 1e-4, seed=3, T=0.8)
    b = run_point("ra-oftc", False, 5000.0, 2.0 ** 16, 1e-4, seed=3, T=0.8)
    c = run_point("ra-oftc", False, 5000.0, 2.0 ** 16, 1e-4, seed=4, T=0.8)
    assert a == b
    assert a["hf_u"] != c["hf_u"]


@pytest.mark.parametrize("law", ["ra-oftc", "rac"])
def test_sampled_realism_loop_meets_one_microradian_at_its_step(law):
    """The sampled engine's RK4 steps land on every sample instant, where the held torque, the noisy
    measurement and the torque limit change, so a limit that holds for a share of the samples and motor
    friction leave its error at its step (1e-4 s) below 1e-6 rad: against the same loop at a sixteenth of the
    step (the same samples and the same noise draws), compared at the sample instants.  (With quantising
    encoders the loop is not continuous in the state: benchmarks/kinks.py shows that a 1e-12 rad change of q(0)
    can move it by tens of counts, so no integrator error is measured there.)"""
    d = packaged_data("paper")
    d = set_path(d, "controller", {"kind": law})
    for k, v in (("plant.motor_viscous", [0.05, 0.03]), ("plant.motor_coulomb", [0.5, 0.3]),
                 ("simulation.control_rate", 1000.0), ("simulation.T", T), ("sensors.noise_link", 1e-5),
                 ("sensors.noise_motor", 2e-5)):
        d = set_path(d, k, v)
    free = build(d)
    r0 = simulate(free.plant, free.controller, free.reference, free.disturbance, **free.simulate_kwargs())
    limit = [float(v) for v in np.quantile(np.abs(r0.u), 0.97, axis=0)]
    sc = build(set_path(d, "actuators.torque_limit", limit))
    kw = sc.simulate_kwargs()
    dt = kw["dt"]
    assert dt == 1e-4
    r = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, **{**kw, "record_every": 10})
    ref = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, **{**kw, "dt": dt / 16,
                                                                           "record_every": 160})
    np.testing.assert_allclose(r.t, ref.t, rtol=0, atol=1e-12)
    held = np.mean((np.abs(r.u) >= np.asarray(limit) * (1 - 1e-12)).any(axis=1))
    assert 0.01 < held < 0.2, held                      # the limit acts, for a share of the samples
    assert np.all(np.abs(r.u) <= np.asarray(limit) * (1 + 1e-12))
    assert np.max(np.abs(r.q - ref.q)) < 1e-6
    assert np.max(np.abs(r.q - r0.q[::10])) > 1e-5     # and it changes the motion


def test_a_sampled_scenario_without_dt_is_told_a_step_that_fits():
    """simulation.control_rate without simulation.dt: one line that names a plant step dividing 1 / control_rate
    (at most 1e-4 s), printed so that it is accepted as written (3 kHz: 8.33333333333e-05, four steps a sample)."""
    d = packaged_data("paper")
    d["simulation"].pop("dt", None)
    for rate, steps in ((3000.0, 4), (16000.0, 1), (1000.0, 10)):
        d = set_path(d, "simulation.control_rate", rate)
        with pytest.raises(ScenarioError) as exc:
            build(d)
        msg = str(exc.value)
        assert "\n" not in msg and msg.startswith("simulation.dt: sampled-data control needs the plant step set"), msg
        assert msg.endswith(f"(1 / control_rate / {steps})"), msg
        dt = float(msg.split("simulation.dt = ")[1].split(" ")[0])
        assert dt <= 1e-4 and build(set_path(d, "simulation.dt", dt)).model.simulation.dt == dt
