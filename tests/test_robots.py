"""Robots from URDF in the engines: the paper's arm as a URDF against its closed form, the n-DOF jet of
the baselines, energy of the n-DOF plant, full against base parameters, and the stability tools on n joints.

Oracles that share no code with what they check: the closed form of models/two_link.py (written from the
paper's section 6) for the URDF two-link arm; energy conservation (physics) for the n-DOF plant; the
closed-form jet of controllers/_baseline.py for the n-DOF jet.  Pinocchio itself is the oracle of the
kernels (tests/test_ndof.py).
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

pytest.importorskip("pinocchio")

from flexjoint import RAC, RAOFTC, FlexibleJointPlant, simulate, two_link  # noqa: E402
from flexjoint._jit import call_literal, njit  # noqa: E402
from flexjoint._kinds import NDOF, NDOF_BASE, TWO_LINK, trig_size  # noqa: E402
from flexjoint.controllers import _baseline as bl  # noqa: E402
from flexjoint.controllers.specs import CONTROLLERS  # noqa: E402
from flexjoint.metrics import table1_metrics  # noqa: E402
from flexjoint.models.robots import three_link_arm, two_link_arm  # noqa: E402
from flexjoint.simulation import Disturbance, section6_disturbance, section6_reference  # noqa: E402
from flexjoint.simulation.reference import SumOfSines  # noqa: E402

REF = section6_reference()
DIST = section6_disturbance()
CLOSED = FlexibleJointPlant(two_link(), K=1e4)
FROZEN = dict(Gamma=1e300, Gamma_d=1e300)        # adaptation held (registry freeze): P_hat = P throughout


@pytest.fixture(scope="module")
def arm2():
    return two_link_arm()


@pytest.fixture(scope="module")
def urdf_plants(arm2):
    """The section-6 arm from its URDF, with the full (NDOF) and the base (NDOF_BASE) parameters."""
    return {base: FlexibleJointPlant(arm2.rigid_model(J=(0.1, 0.1), base=base), K=1e4) for base in (False, True)}


def test_urdf_model_is_the_closed_form(urdf_plants):
    """M, C, C q', G of the URDF arm's RigidModel (both parameterisations) equal the closed form to 1e-12;
    the regressor reproduces its M alpha + C beta + G with its own P."""
    rng = np.random.default_rng(3)
    cf = CLOSED.rigid
    for base, plant in urdf_plants.items():
        r = plant.rigid
        assert r.kind == (NDOF_BASE if base else NDOF) and r.n_par == (6 if base else 20)
        for _ in range(10):
            q, qd, b, a = (rng.uniform(-3, 3, 2) for _ in range(4))
            assert np.abs(r.M(q) - cf.M(q)).max() < 1e-12
            assert np.abs(r.C(q, qd) - cf.C(q, qd)).max() < 1e-12
            assert np.abs(r.Cv(q, qd, b) - cf.Cv(q, qd, b)).max() < 1e-12
            assert np.abs(r.G(q) - cf.G(q)).max() < 1e-12
            assert np.abs(r.Y(q, qd, b, a) @ np.array(r.P) - cf.Y(q, qd, b, a) @ np.array(cf.P)).max() < 1e-12
            assert abs(r.potential(q) - cf.potential(q)) < 1e-12


@pytest.mark.parametrize("name,kw", [("ra-oftc", dict(reading="implementable", **FROZEN)),
                                     ("ra-oftc", dict(reading="paper", **FROZEN)),
                                     ("rac", FROZEN), ("pd-gravity", {}), ("spong-composite", {}),
                                     ("feedback-linearisation", {})])
def test_urdf_closed_loop_is_the_closed_form(urdf_plants, name, kw):
    """Every law on the URDF arm (base parameters) gives the closed form's trajectory to 1e-10 rad over the
    paper's scenario (1 s: the pulse at 1 s excluded to keep it short).  The adaptive laws run with their
    adaptation held: their parameter vectors differ (5 closed-form parameters against 6 base ones, see
    test_urdf_table1_with_adaptation), everything else of (23)-(41) and (66)-(69) is compared here."""
    from flexjoint.controllers.design import resolve
    # the rule's gains resolved once, on the closed form, as simulate would: the URDF's 1000 Nm effort limits
    # refuse the rules' start from this scenario's start error (RA-OFTC applies 2385 Nm at joint 1 here)
    spec = resolve(CONTROLLERS[name](**kw), CLOSED, x0=CLOSED.rest_state(np.zeros(2)), reference=REF, T=1.0)
    a = simulate(CLOSED, spec, REF, DIST, T=1.0, dt=1e-4)
    b = simulate(urdf_plants[True], spec, REF, DIST, T=1.0, dt=1e-4)
    assert np.abs(a.x[:, :8] - b.x[:, :8]).max() < 1e-10
    assert np.abs(a.u - b.u).max() < 1e-7 * (1.0 + np.abs(a.u).max())


def test_urdf_full_parameters_closed_loop(urdf_plants):
    """The full 20 inertial parameters give the same frozen closed loop as well."""
    spec = RAOFTC.section6(**FROZEN)
    a = simulate(CLOSED, spec, REF, DIST, T=1.0, dt=1e-4)
    b = simulate(urdf_plants[False], spec, REF, DIST, T=1.0, dt=1e-4)
    assert np.abs(a.x[:, :8] - b.x[:, :8]).max() < 1e-10


def test_urdf_table1_with_adaptation(urdf_plants):
    """With adaptation on, the URDF arm adapts its 6 base parameters instead of the closed form's 5 (which
    no URDF reproduces: the closed form's p3 and p5 are independent, a URDF with l1 = 1 m has p3 = p5), so
    the trajectories differ slightly; Table I's tracking figures agree to 0.2 % (measured: RMS(e) 0.007638
    against 0.007638 for RA-OFTC, max torque 661.73 against 661.74 Nm)."""
    a = table1_metrics(simulate(CLOSED, RAOFTC.section6(), REF, DIST, T=3.0, dt=1e-4), REF.peak_amplitude())
    b = table1_metrics(simulate(urdf_plants[True], RAOFTC.section6(), REF, DIST, T=3.0, dt=1e-4), REF.peak_amplitude())
    for k in ("rms[all]", "rms[1]", "rms[2]", "max_torque[1]", "max_torque[2]"):
        assert abs(b[k] - a[k]) <= 2e-3 * abs(a[k]), (k, a[k], b[k])


@njit
def _jet_kernel(kind, n, lp, Po, mco, x, qo, d1o, d2o, d3o, d4o, out, t0o, t1o, t2o, Mo, tb, S):
    """The jet from compiled code, kind and n literal as the engines pass them."""
    bl.inverse_dynamics_jet(kind, n, lp, Po, mco, x, qo, d1o, d2o, d3o, d4o, out, t0o, t1o, t2o, Mo, tb, S)


def _jet(kind, n, P, mc, x5):
    """inverse_dynamics_jet from Python: P then mc packed in lp; q..q'''' in the work array."""
    lp = np.concatenate([P, mc])
    nt = trig_size(kind, n)
    w = np.zeros(5 * n + 3 * n + n * n + nt)
    w[:5 * n] = np.concatenate(x5)
    o = 5 * n
    call_literal(_jet_kernel, (kind, n, lp, 0, len(P), w, 0, n, 2 * n, 3 * n, 4 * n, w, o, o + n,
                                           o + 2 * n, o + 3 * n, o + 3 * n + n * n, 1), (0, 1))
    return w[o:o + n], w[o + n:o + 2 * n], w[o + 2 * n:o + 3 * n], w[o + 3 * n:o + 3 * n + n * n]


def test_ndof_jet_against_the_closed_form(urdf_plants):
    """The baselines' n-DOF jet (five-point differences along the Taylor path) against the two-link closed
    form on the same arm: tau to 1e-12, tau' and tau'' to 1e-7 relative (measured: about 1e-9)."""
    rng = np.random.default_rng(11)
    cf = CLOSED.rigid
    worst = 0.0
    for base in (False, True):
        r = urdf_plants[base].rigid
        for _ in range(20):
            x5 = [rng.uniform(-3, 3, 2), rng.normal(0, 3, 2), rng.normal(0, 30, 2), rng.normal(0, 300, 2),
                  rng.normal(0, 3000, 2)]
            want = _jet(TWO_LINK, 2, np.array(cf.P), np.array(cf.mc), x5)
            got = _jet(r.kind, 2, np.array(r.P), np.array(r.mc), x5)
            assert np.abs(got[0] - want[0]).max() < 1e-12 * (1 + np.abs(want[0]).max())
            assert np.abs(got[3] - want[3]).max() < 1e-12
            for k in (1, 2):
                err = np.abs(got[k] - want[k]).max() / (1 + np.abs(want[k]).max())
                worst = max(worst, err)
    assert worst < 1e-7, worst


def test_ndof_plant_conserves_energy():
    """The 3-link plant alone (u = 0, no damping, no disturbance) conserves its energy: the n-DOF M, C q', G
    and the potential are one mechanics (RK4 at 1e-5 s over 0.5 s: drift below 1e-8 relative)."""
    arm = three_link_arm()
    for base in (False, True):
        plant = FlexibleJointPlant(arm.rigid_model(J=0.1, base=base), K=2e3)
        x = np.concatenate([[0.3, -0.4, 0.5], [0.35, -0.42, 0.47], [0.5, -1.0, 2.0], [0.0, 0.0, 0.0]])
        E0 = plant.energy(x)
        for _ in range(50000):
            x = plant.step(x, np.zeros(3), 1e-5)
        assert abs(plant.energy(x) - E0) < 1e-8 * abs(E0), (plant.energy(x), E0)
        assert np.abs(x[6:9]).max() > 0.1                    # it moved


def test_full_and_base_parameters_give_the_same_run():
    """On the 3-link arm, the full and the base parameterisations give the same plant motion under a law
    without adaptation (spong-composite) to 1e-9 rad."""
    arm = three_link_arm()
    ref = SumOfSines([[0.3]] * 3, [[2.0]] * 3, [[0.0]] * 3, (0.2, -0.3, 0.4))
    runs = []
    for base in (False, True):
        plant = FlexibleJointPlant(arm.rigid_model(J=0.1, base=base), K=1e4)
        runs.append(simulate(plant, CONTROLLERS["spong-composite"](), ref, Disturbance(n=3), T=0.5, dt=1e-4,
                             x0=plant.rest_state(np.array([0.2, -0.3, 0.4]))))
    assert np.abs(runs[0].x[:, :12] - runs[1].x[:, :12]).max() < 1e-9


def test_stability_tools_on_three_joints():
    """The paper's conditions report one line per joint of the 3-link arm, and the Floquet test runs on it."""
    from flexjoint.stability.conditions import paper_conditions
    from flexjoint.stability.floquet import closed_loop_floquet
    arm = three_link_arm()
    plant = FlexibleJointPlant(arm.rigid_model(J=0.1, base=True), K=1e4)
    spec = RAOFTC.section6(Ks=20.0)
    conds = paper_conditions(plant, spec, q0=np.array([0.2, -0.3, 0.4]))
    assert sorted({c.joint for c in conds}) == [1, 2, 3]
    ref = SumOfSines([[0.1]] * 3, [[2 * np.pi * 2.0]] * 3, [[0.0]] * 3, (0.2, -0.3, 0.4))
    res = closed_loop_floquet(plant, spec, ref, settle=3.0, dt=1e-4)
    assert res.multipliers.size == 4 * 3 + 2 * 3            # plant and both filters (P_hat, d_hat frozen)
    # measured: largest |multiplier| 0.347, orbit residual 0.22 after 3 s (the filter states, of size 20-200,
    # settle slowly on this arm: 0.05 after 6 s, with the same multipliers)
    assert res.stable and res.max_modulus < 0.5 and res.orbit_residual < 0.5
