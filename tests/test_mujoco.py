"""MuJoCo as a second, independent plant (models/mujoco_model.py, simulation/mujoco_plant.py).

MuJoCo computes M(q), C(q, q') q' + G(q) from bodies by its own algorithms and
integrates eqs. (1)-(3) with its own RK4: agreement with our closed form and
engine is a cross-check of both.  Measured figures: docs/fidelity.md,
"Cross-check against MuJoCo".
"""
import json

import numpy as np
import pytest

from flexjoint import RAC, RAOFTC, FlexibleJointPlant, simulate, two_link
from flexjoint.metrics import rms
from flexjoint.models.mujoco_model import MujocoArm, link_parameters, mjcf
from flexjoint.simulation import Disturbance, DivergenceError
from flexjoint.simulation.mujoco_plant import mujoco_open_loop, simulate_mujoco

#: a second robot: a 0.4 kg payload at the tip (P + m (l1^2, l2^2, l1 l2, l1, l2), scenarios/schema.py),
#: another gravity, unequal joints, joint damping and motor viscous friction
PAYLOAD_P = tuple(np.add((2.90, 0.76, 0.87, 3.04, 0.87), 0.4 * np.array([1.0, 1.0, 1.0, 1.0, 1.0])))


def _plants():
    yield FlexibleJointPlant(two_link(), K=1e4)
    yield FlexibleJointPlant(two_link(P=PAYLOAD_P, g=9.0, J=(0.1, 0.07)), K=(1e4, 3e3), damping=(2.0, 0.5),
                             motor_viscous=(0.3, 0.1))


def test_link_parameters_give_P_back():
    for plant in _plants():
        lp = link_parameters(plant.rigid)
        assert np.allclose(lp.P(), plant.rigid.P, rtol=0, atol=1e-12)
        assert min(lp.m) > 0 and min(lp.I) > 0 and min(lp.lc) > 0
    assert link_parameters(two_link()).l[0] == pytest.approx(1.0, abs=1e-15)     # l1 = p3 / p5


@pytest.mark.parametrize("plant", list(_plants()), ids=["section6", "payload"])
def test_mass_matrix_bias_and_springs_equal_ours(plant, rng):
    """mj_fullM's link block is M(q), qfrc_bias's is C(q, q') q' + G(q), to 1e-8, at random states."""
    arm = MujocoArm(plant)
    n = plant.n
    J, K, D = np.array(plant.J), np.array(plant.K), np.array(plant.damping)
    worst = np.zeros(3)
    for _ in range(50):
        x = np.concatenate([rng.uniform(-np.pi, np.pi, 2 * n), rng.uniform(-20, 20, 2 * n)])
        arm.set_state(x)
        q, th, qd, thd = x[:n], x[n:2 * n], x[2 * n:3 * n], x[3 * n:]
        Mj = arm.M()
        worst[0] = max(worst[0], np.abs(Mj[:n, :n] - plant.rigid.M(q)).max())                   # eq. (1): M(q)
        worst[1] = max(worst[1], np.abs(arm.bias()[:n] - plant.rigid.Cv(q, qd, qd) - plant.rigid.G(q)).max())
        Z = K * (th - q) + D * (thd - qd)                                                        # eq. (3)
        f = np.concatenate([Z, -Z - np.array(plant.motor_viscous) * thd])                       # eqs. (1)-(2)
        worst[2] = max(worst[2], np.abs(arm.passive() - f).max() / max(1.0, np.abs(f).max()))
        # Spong's reduced model: motors decoupled from the links, inertia J, no bias force on them (eq. (2))
        assert np.abs(Mj[:n, n:]).max() == 0.0 and np.abs(Mj[n:, :n]).max() == 0.0
        assert np.allclose(Mj[n:, n:], np.diag(J), rtol=0, atol=1e-15)
        assert np.abs(arm.bias()[n:]).max() == 0.0
    assert worst[0] < 1e-8 and worst[1] < 1e-8 and worst[2] < 1e-12, worst


def test_wrong_links_are_seen(plant, rng):
    """The check discriminates: links that give another P give another M (the test above would fail)."""
    arm = MujocoArm(FlexibleJointPlant(two_link(P=PAYLOAD_P), K=1e4))
    x = np.concatenate([rng.uniform(-1, 1, 4), np.zeros(4)])
    arm.set_state(x)
    assert np.abs(arm.M()[:2, :2] - plant.rigid.M(x[:2])).max() > 0.1


@pytest.mark.parametrize("spec,dt", [(RAOFTC.section6(), 5e-5), (RAC.section6(), 2e-5)], ids=["RA-OFTC", "RAC"])
def test_replayed_torque_gives_the_same_q(plant, ref, dist, spec, dt):
    """Our closed loop's torque, recorded at every RK4 step, fed open loop to MuJoCo: the same q to 1e-6 rad.

    The start-up ramp (u moves by hundreds of Nm within the first millisecond) is resolved by the
    integration step; each MuJoCo step holds the step's mean of the spline through the samples (its
    impulse).  Measured: 6.3e-8 rad (RA-OFTC), 6.2e-7 rad (RAC: first order, Phi jumps at ||s|| = l1).
    """
    r = simulate(plant, spec, ref, dist, T=3.0, dt=dt, record_every=1)
    X = mujoco_open_loop(plant, r.t, r.u, r.tau_d, x0=r.x[0, :4 * plant.n])
    dq = np.abs(X[:, :plant.n] - r.q).max()
    assert dq < 1e-6, dq
    assert np.abs(X[:, plant.n:2 * plant.n] - r.theta).max() < 1e-5   # theta: the ramp's first steps (1.6e-6)
    # the bound is not loose: holding each sample (zero-order) instead misses by orders of magnitude more
    Xz = mujoco_open_loop(plant, r.t[:2001], r.u[:2001], r.tau_d[:2001], x0=r.x[0, :4 * plant.n], hold="zoh")
    assert np.abs(Xz[:, :plant.n] - r.q[:2001]).max() > 1e-5


# RA-OFTC's RMS gap was 24 % while Controller.step evaluated the reference inside the sample (issue 12);
# with the sampled-data rule of controllers/discrete.py it is 0.04 %, as RAC's.
CLOSED_LOOP = [RAC.section6(), RAOFTC.section6(reading="implementable"), RAOFTC.section6(reading="paper")]


@pytest.mark.parametrize("spec", CLOSED_LOOP, ids=["RAC", "RA-OFTC-implementable", "RA-OFTC-paper"])
def test_closed_loop_on_mujoco_tracks_as_ours(plant, ref, dist, spec):
    """Controller at 10 kHz, torque held, on MuJoCo: RMS(e) (eq. (71)) within 1 % of simulate()'s.

    And the error trajectories themselves: RMS of their difference within 0.5 % of RMS(e), measured
    0.24 %.  RMS(e) alone is a weak witness: dropping the 3 Nm / 2 Nm pulses moves it by only
    1-1.4 % (the trajectory by 14-21 %), measuring one sample late by 0.1 % (the trajectory by 1.1 %).
    """
    r0 = simulate(plant, spec, ref, dist, T=3.0, dt=1e-4)
    r1 = simulate_mujoco(plant, spec, ref, dist, T=3.0, control_rate=1e4)
    assert r1.t.shape == r0.t.shape and np.allclose(r1.t, r0.t, rtol=0, atol=1e-12)
    a, b = rms(r0.t, r0.e), rms(r1.t, r1.e)
    assert abs(b / a - 1) < 0.01, (a, b)
    assert rms(r0.t, r1.e - r0.e) < 0.005 * a
    assert np.array_equal(r1.tau_d[(r1.t > 1.0) & (r1.t < 2.0)][0], [3.0, 2.0])


def test_simulate_dispatches_to_mujoco_and_keeps_the_result_type(plant, ref, dist):
    r = simulate(plant, RAC.section6(), ref, dist, T=0.02, physics="mujoco", control_rate=1e3, record_every=5)
    r1 = simulate_mujoco(plant, RAC.section6(), ref, dist, T=0.02, control_rate=1e3, record_every=5)
    assert np.array_equal(r.x, r1.x) and np.array_equal(r.u, r1.u)
    assert r.settings["simulation"]["physics"] == "mujoco" and r.settings["simulation"]["dt"] == 1e-4
    assert r.t.size == 41 and r.x.shape[1] == simulate(plant, RAC.section6(), ref, dist, T=0.02, dt=1e-4).x.shape[1]
    # the torque is held over each 1 ms sample: ten MuJoCo steps of 0.1 ms share one u
    held = simulate_mujoco(plant, RAC.section6(), ref, dist, T=0.005, control_rate=1e3)
    assert np.array_equal(held.u[0], held.u[9]) and not np.array_equal(held.u[9], held.u[10])
    # u_applied: the mean of what was held over each recorded interval; within one sample, u itself
    np.testing.assert_allclose(held.u_applied[:-1], held.u[:-1], rtol=1e-14, atol=1e-12)
    two = simulate_mujoco(plant, RAC.section6(), ref, dist, T=0.004, control_rate=1e3, record_every=20)
    np.testing.assert_allclose(two.u_applied[:-1], 0.5 * (held.u[0:40:20] + held.u[10:40:20]), rtol=1e-12,
                               atol=1e-9)
    np.testing.assert_array_equal(two.u_applied[-1], two.u[-1])
    assert set(r.signals) == set(r1.signals) and r.signals["eta"].shape == (41, 2)


@pytest.mark.parametrize("kw,needle", [
    (dict(physics="bullet"), "physics: must be 'ours' or 'mujoco'"),
    (dict(control_rate=1e3), "control_rate: only for physics='mujoco'"),
    (dict(physics="mujoco", control_rate=-5.0), "control_rate: must be a positive"),
    (dict(physics="mujoco", control_rate=1e3, dt=3e-4), "simulation.dt: the MuJoCo timestep must divide"),
    (dict(physics="mujoco", control_rate=1e3, dt=2e-3), "simulation.dt: the MuJoCo timestep must be in"),
    (dict(physics="mujoco", control_rate=333.0), "simulation.T: must be a whole number of samples"),
    (dict(physics="mujoco", x0=[0.0, 0.0]), "simulation.x0: needs 8 entries"),
    (dict(physics="mujoco", plant_changes=((0.01, None),)), "plant.changes"),
])
def test_bad_input_is_one_line_naming_the_argument(plant, ref, kw, needle):
    with pytest.raises(ValueError) as exc:
        simulate(plant, RAC.section6(), ref, None, T=0.02, **kw)
    assert needle in str(exc.value) and "\n" not in str(exc.value)


def test_model_refusals(ref):
    with pytest.raises(ValueError, match="plant.motor_coulomb: MuJoCo has no smooth Coulomb"):
        mjcf(FlexibleJointPlant(two_link(), K=1e4, motor_coulomb=0.5))
    with pytest.raises(ValueError, match="plant.P: no two rigid links"):
        link_parameters(two_link(P=(0.5, 0.76, 0.87, 3.04, 0.87)))
    with pytest.raises(ValueError, match="timestep: must be a positive"):
        mjcf(FlexibleJointPlant(two_link(), K=1e4), timestep=0.0)


def test_blow_up_raises_divergence_error(plant, ref):
    with pytest.raises(DivergenceError) as exc:
        simulate_mujoco(plant, RAC.section6(), ref, Disturbance(n=2), T=0.01, control_rate=1e3, blowup=1.0)
    assert exc.value.result is not None and exc.value.t == pytest.approx(1e-3)


def test_cli_run_on_mujoco(tmp_path):
    from flexjoint.cli.main import main
    out = tmp_path / "mj"
    rc = main(["run", "paper", "--out", str(out), "--plant", "mujoco", "--control-rate", "2000",
               "--set", "simulation.T=0.02"])
    assert rc == 0
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["simulation"]["physics"] == "mujoco" and doc["simulation"]["control_rate"] == 2000.0
    assert main(["run", "paper", "--out", str(tmp_path / "x"), "--control-rate", "2000"]) == 2


def test_the_rules_design_for_the_mujoco_loops_rate(tmp_path, capsys):
    """The MuJoCo loop samples the law at control_rate (default 10 kHz), so the design rules see that rate (DR3,
    DR3a) from Python and from `flexjoint run --plant mujoco`: at 1 kHz the Panda's fastest joint (omega_f Ts =
    0.90) is refused in one line for RA-OFTC, naming the setting, as our sampled loop refuses it; with the rules
    blind to the rate, the xArm7's RA-OFTC diverged in the MuJoCo loop at 0.7 ms (its filters above the rate)."""
    pytest.importorskip("pinocchio")
    from flexjoint.cli.main import main
    from flexjoint.scenarios.run import load_scenario
    sc = load_scenario("panda-flexible", {"controller": {"kind": "ra-oftc"}, "simulation.T": 0.01})
    unset = RAOFTC()
    with pytest.raises(ValueError, match=r"at control_rate = 1000 Hz: omega_f Ts = 0\.90, above the 0\.6 ") as exc:
        simulate(sc.plant, unset, sc.reference, None, T=0.01, dt=1e-4, x0=sc.x0, physics="mujoco", control_rate=1000.0)
    assert "\n" not in str(exc.value)
    out = tmp_path / "o"
    assert main(["run", "panda-flexible", "--plant", "mujoco", "--control-rate", "1000", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "at --control-rate (the MuJoCo loop's) = 1000 Hz" in err[0] and not out.exists(), err
    # a rate the arm allows: the filters are designed within it (DR3: A <= control_rate), from Python and the CLI
    from flexjoint.scenarios.schema import build, packaged_data
    cont = build(packaged_data("panda-flexible")).controller
    at_rate = build(packaged_data("panda-flexible"), control_rate=2000.0).controller
    assert min(np.atleast_1d(cont.A1)) > 2000.0 and max(np.atleast_1d(at_rate.A1)) == 2000.0


def test_a_plain_callable_reference_runs_as_the_bound_one(plant, ref):
    r1 = simulate_mujoco(plant, RAC.section6(), ref, None, T=0.01, control_rate=1e3)
    r2 = simulate_mujoco(plant, RAC.section6(), lambda t: ref(t), None, T=0.01, control_rate=1e3)
    assert np.array_equal(r1.x, r2.x) and np.array_equal(r1.q_d, r2.q_d)


@pytest.mark.parametrize("callable_ref", [False, True], ids=["bound", "callable"])
def test_the_run_in_chunks_is_the_run_in_one(plant, ref, dist, monkeypatch, callable_ref):
    """The compiled loop sees the run a chunk of samples at a time (simulation/mujoco_plant.py, CHUNK): chunks of
    7 samples, records every 3 MuJoCo steps (so that records straddle the chunks), a plain callable reference
    (evaluated in Python per chunk): bit for bit the run in one chunk."""
    import flexjoint.simulation.mujoco_plant as mp
    reference = (lambda t: ref(t)) if callable_ref else ref
    for every, rows, t_end in ((3, 167, 0.0498), (5, 101, 0.05)):      # 500 steps: the record at T when 5 | 500
        monkeypatch.setattr(mp, "CHUNK", 20_000)
        one = simulate_mujoco(plant, RAC.section6(), reference, dist, T=0.05, control_rate=1e3, record_every=every)
        monkeypatch.setattr(mp, "CHUNK", 7)
        many = simulate_mujoco(plant, RAC.section6(), reference, dist, T=0.05, control_rate=1e3, record_every=every)
        for a, b in ((one.t, many.t), (one.x, many.x), (one.u, many.u), (one.q_d, many.q_d),
                     (one.tau_d, many.tau_d), (one.signals["s"], many.signals["s"])):
            np.testing.assert_array_equal(a, b)
        assert one.t.size == rows and one.t[-1] == pytest.approx(t_end, abs=1e-12)


def test_long_runs_show_progress(plant, ref, capsys):
    simulate_mujoco(plant, RAC.section6(), ref, None, T=0.01, control_rate=1e3, progress=True)
    assert "MuJoCo" in capsys.readouterr().err
    simulate_mujoco(plant, RAC.section6(), ref, None, T=0.01, control_rate=1e3)       # short: no bar by default
    assert capsys.readouterr().err == ""


def test_the_size_guard_counts_the_run_before_anything_is_built(plant, ref, monkeypatch):
    """3000 s at 10 kHz records 3e7 rows of 47 floats (11 GB): refused in one line, before MuJoCo's model is
    built; with every 1000th step recorded it passes the guard."""
    import flexjoint.models.mujoco_model as mm
    from flexjoint.simulation.limits import SizeError, check_run
    from flexjoint.simulation.mujoco_plant import mujoco_record_floats

    def no_model(*a, **k):
        raise AssertionError("the model was built before the guard")
    monkeypatch.setattr(mm, "MujocoArm", no_model)
    with pytest.raises(SizeError) as exc:
        simulate(plant, RAC.section6(), ref, None, T=3000.0, physics="mujoco", control_rate=1e4)
    assert str(exc.value).startswith("simulation.T: T = 3000 s at dt = 0.0001 s") and "\n" not in str(exc.value)
    assert mujoco_record_floats(2, 2 * 2 + 5 + 3, 10) == 1 + 8 + 12 + 8 + 20
    check_run(3000.0, 1e-4, floats_per_record=mujoco_record_floats(2, 12, 10), record_every=1000)


def test_disable_jit_runs_the_same_loop(plant, ref, dist, tmp_path):
    """NUMBA_DISABLE_JIT=1: the loop runs as Python, MuJoCo's mj_step called through ctypes; bit for bit the
    compiled run."""
    import os
    import subprocess
    import sys
    code = ("import sys, numpy as np, numba\n"
            "from flexjoint import RAC, FlexibleJointPlant, two_link, section6_reference, section6_disturbance\n"
            "from flexjoint.simulation.mujoco_plant import simulate_mujoco\n"
            "assert numba.config.DISABLE_JIT\n"
            "r = simulate_mujoco(FlexibleJointPlant(two_link(), K=1e4), RAC.section6(), section6_reference(), "
            "section6_disturbance(), T=0.01, control_rate=1e3, record_every=5)\n"
            "np.save(sys.argv[1], np.concatenate([r.x.ravel(), r.u.ravel(), r.q_d.ravel()]))\n")
    out = tmp_path / "nojit.npy"
    proc = subprocess.run([sys.executable, "-c", code, str(out)], env=dict(os.environ, NUMBA_DISABLE_JIT="1"),
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    r = simulate_mujoco(plant, RAC.section6(), ref, dist, T=0.01, control_rate=1e3, record_every=5)
    np.testing.assert_array_equal(np.load(out), np.concatenate([r.x.ravel(), r.u.ravel(), r.q_d.ravel()]))
