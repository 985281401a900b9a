"""Any arm, out of the box (docs/controllers.md, 'Design rules' and 'Out of the box'): the laws' default gains
follow from the arm's model, and check, tune, sweep, simulate and compare work on it.

The arms: the packaged two-link (closed form), three-link and Panda; the UR5 and the Kinova (continuous joints)
of example-robot-data, which the project does not package; a 4-DOF arm written here by hand, with a different J
and K on every joint.  Every run is the task of scenarios/task.py (0.2 rad, 0.5 Hz cosines from rest at
mid-range) unless said otherwise.  Cost: the laws' n-DOF engines are the ones the conformance suite compiles
(n is read at run time); the task runs take 0.1-2.5 s each.
"""
from __future__ import annotations

import json
import math
import tomllib
import warnings
from pathlib import Path

import numpy as np
import pytest

from flexjoint import FlexibleJointPlant, simulate
from flexjoint.controllers import RAC, RAOFTC, registry
from flexjoint.controllers.design import OMEGA_S_MAX, SEPARATION, design_point, resolve, unset
from flexjoint.metrics import rms
from flexjoint.scenarios.schema import ScenarioError, build, load, packaged_data, set_path, switch_law
from flexjoint.scenarios.task import AMPLITUDE, RMS_SHARE, task_data

pin = pytest.importorskip("pinocchio")

from flexjoint.models import robots  # noqa: E402
from flexjoint.models.urdf import load_urdf, pinocchio_configuration, pinocchio_model  # noqa: E402

LAWS = registry.names()[:5]          # the five packaged laws (a law registered by another test comes later)

#: a 4-DOF arm written by hand (yaw, pitch, pitch, roll), not planar, off-axis centres of mass and products of
#: inertia; its URDF effort limits are part of the promise
ARM4 = """<?xml version="1.0"?>
<robot name="arm4">
  <link name="base"/>
  <joint name="yaw" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-3.0" upper="3.0" effort="120" velocity="3"/>
  </joint>
  <link name="l1"><inertial><origin xyz="0 0 0.05" rpy="0 0 0"/><mass value="2.5"/>
    <inertia ixx="0.012" ixy="0" ixz="0" iyy="0.012" iyz="0" izz="0.008"/></inertial></link>
  <joint name="shoulder" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0 0.05 0.12" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="-2.0" upper="2.0" effort="120" velocity="3"/>
  </joint>
  <link name="l2"><inertial><origin xyz="0.2 0 0.01" rpy="0 0 0"/><mass value="3.0"/>
    <inertia ixx="0.004" ixy="0.0005" ixz="0" iyy="0.045" iyz="0" izz="0.044"/></inertial></link>
  <joint name="elbow" type="revolute"><parent link="l2"/><child link="l3"/>
    <origin xyz="0.4 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="-2.5" upper="2.5" effort="60" velocity="3"/>
  </joint>
  <link name="l3"><inertial><origin xyz="0.15 0.005 0" rpy="0 0 0"/><mass value="1.4"/>
    <inertia ixx="0.002" ixy="0" ixz="0.0002" iyy="0.012" iyz="0" izz="0.011"/></inertial></link>
  <joint name="wrist" type="revolute"><parent link="l3"/><child link="l4"/>
    <origin xyz="0.3 0 0" rpy="0 0 0"/><axis xyz="1 0 0"/><limit lower="-3.0" upper="3.0" effort="15" velocity="5"/>
  </joint>
  <link name="l4"><inertial><origin xyz="0.04 0.01 0.02" rpy="0 0 0"/><mass value="0.5"/>
    <inertia ixx="0.0006" ixy="0" ixz="0" iyy="0.0008" iyz="0" izz="0.0007"/></inertial></link>
</robot>
"""
ARM4_J = [0.2, 0.15, 0.05, 0.02]
ARM4_K = [1.5e4, 1.0e4, 4.0e3, 2.0e3]
UR5 = "ur_description/urdf/ur5_robot.urdf"
KINOVA = "kinova_description/robots/kinova.urdf"
#: assumed motor data of the example-robot-data arms, a different J and K on every joint
UR5_JK = ([0.3, 0.3, 0.25, 0.1, 0.1, 0.08], [1.2e4, 1.1e4, 1.0e4, 6.0e3, 5.0e3, 4.0e3])
KINOVA_JK = ([0.1, 0.1, 0.08, 0.05, 0.05, 0.04], [8.0e3, 8.0e3, 6.0e3, 3.0e3, 3.0e3, 2.0e3])


def _example(path):
    try:
        return robots.example_robot_urdf(path)
    except ImportError as exc:
        pytest.skip(str(exc))


@pytest.fixture(scope="module")
def arm4(tmp_path_factory):
    f = tmp_path_factory.mktemp("arm4") / "arm4.urdf"
    f.write_text(ARM4)
    return f


def _arms(arm4):
    """name -> (robot, J, K): the packaged arms at their own motor data, the others at the data above."""
    return {"two-link": ("two-link", None, None), "three-link": ("three-link", None, None),
            "panda": ("panda", None, None), "ur5": (str(_example(UR5)), *UR5_JK),
            "kinova": (str(_example(KINOVA)), *KINOVA_JK), "arm4": (str(arm4), ARM4_J, ARM4_K)}


# ---- item 1: gains that follow from the arm ------------------------------------------------------------------
def test_the_rules_on_the_paper_arm_and_what_they_keep():
    """On the paper's arm the rules come out near section 6's and the textbook gains (docs/controllers.md's
    table): K_D 0.0091 / 0.0097 against 0.01, PD+G's K_P = 0.2 K = 2000 and K_D 48.5 against 50, the composite
    law's K_v 0.454 / 0.519 against 0.45, the feedback linearisation's pole 40 = the textbook's.  Gains written
    out are never changed, and the paper scenario writes every one of section 6's (its Table I stays)."""
    sc = build(packaged_data("paper"))
    assert unset(sc.controller) == []                        # nothing left to the rule: Table I as before
    assert (sc.controller.Ks, sc.controller.KD, sc.controller.A1, sc.controller.Gamma) == (80.0, 0.01, 1000.0, 1000.0)
    plant = sc.plant
    q0 = np.zeros(2)
    ra = resolve(RAOFTC(), plant, q0)
    M = plant.rigid.M(q0)
    np.testing.assert_allclose(ra.Ks, 40.0 * (np.diag(M) + 0.1), rtol=1e-12)       # K_s,i = omega_s (M_ii + J_i)
    assert ra.Lambda == 40.0 and ra.KP == 1.0
    np.testing.assert_allclose(ra.KD, [0.009061, 0.009743], rtol=1e-3)
    assert ra.A1 == ra.B1 == ra.A2 == ra.B2 and 1300 < ra.A1 < 1500
    pd = resolve(registry.get("pd-gravity").spec(), plant, q0)
    np.testing.assert_allclose(pd.KP_motor, 2000.0)
    np.testing.assert_allclose(pd.KD_motor, 2 * 0.7 * math.sqrt(1.2e4 * 0.1), rtol=1e-12)
    sp = resolve(registry.get("spong-composite").spec(), plant, q0)
    np.testing.assert_allclose(sp.Kv_fast, [0.4542, 0.5188], rtol=1e-3)
    assert (sp.KP_slow, sp.KD_slow) == (1600.0, 80.0)
    fl = resolve(registry.get("feedback-linearisation").spec(), plant, q0)
    assert (fl.pole, fl.ref_filter) == (40.0, 1000.0)
    mine = resolve(RAOFTC(Ks=55.0, A1=700.0, B1=700.0), plant, q0)                  # given gains stay
    assert mine.Ks == 55.0 and mine.A1 == mine.B1 == 700.0 and mine.A2 == ra.A2 and mine.KD == ra.KD


def test_the_slow_bandwidth_sits_at_its_bounds():
    """omega_s = min(40 rad/s, omega_f,min / 5): the cap on stiff joints, a fifth of the slowest joint's frequency
    on soft ones; the per-joint gains differ with the joints (the Panda's wrist against its shoulder)."""
    arm = robots.three_link_arm()
    for K, capped in ((1e4, True), (300.0, False)):
        plant = FlexibleJointPlant(arm.rigid_model([0.1, 0.06, 0.03]), K=[K, 0.8 * K, 0.5 * K])
        d = design_point(plant, np.full(3, 0.2))
        wf = np.sqrt(np.asarray(plant.K) * (1 / np.asarray(plant.J) + np.diag(np.linalg.inv(d.M))))
        np.testing.assert_allclose(d.omega_f, wf, rtol=1e-12)
        assert d.omega_s == (OMEGA_S_MAX if capped else wf.min() / SEPARATION)
        assert (wf.min() / SEPARATION > OMEGA_S_MAX) == capped
    sc = build(packaged_data("panda-flexible"))
    ks = np.asarray(sc.controller.Ks)
    assert ks.shape == (7,) and ks.max() / ks.min() > 10                             # shoulder vs wrist


def test_a_heavier_arm_gets_gains_that_give_the_same_motion():
    """Every rule is written in physical targets: the 3-link arm with every mass and inertia, J and K three
    times larger is the same system with every torque tripled, so each law at its rule's gains tracks it with
    the same error (to 1e-8 rad) and three times the torque.  A rule with an absolute number in it (section 6's
    K_s = 80) would not."""
    arm = robots.three_link_arm()
    J, K = np.array([0.12, 0.08, 0.05]), np.array([1.2e4, 8e3, 5e3])
    ref = build(task_data("three-link")).reference
    x0 = None
    for name in LAWS:
        out = []
        for c in (1.0, 3.0):
            rig = arm.with_pi(np.asarray(arm.pi) * c).rigid_model(J * c)
            plant = FlexibleJointPlant(rig, K=K * c)
            xs = plant.rest_state(ref(0.0)[0]) if x0 is None else x0
            out.append(simulate(plant, registry.get(name).spec(), ref, T=0.4, dt=5e-5, x0=xs))
        a, b = out
        assert np.abs(a.e).max() > 1e-5                                               # it is a motion
        np.testing.assert_allclose(b.e, a.e, rtol=0, atol=1e-8 + 1e-6 * np.abs(a.e).max())
        np.testing.assert_allclose(b.u, 3.0 * a.u, rtol=1e-6, atol=1e-6 * np.abs(a.u).max())


# ---- item 2: out of the box, on arms never seen ------------------------------------------------------------
def test_every_law_tracks_every_arm_from_its_defaults(arm4):
    """The promise: every registered law with no gain set tracks the 0.2 rad, 0.5 Hz cosine on every joint from
    rest at mid-range with RMS(e) below 1 % of the amplitude, bounded, inside the URDF's effort limits; on the
    packaged arms, the UR5 and the Kinova of example-robot-data and the hand-written 4-DOF arm (the largest,
    measured: 4.7e-4 rad, the feedback linearisation on the Panda)."""
    worst = {}
    for arm, (robot, J, K) in _arms(arm4).items():
        for law in LAWS:
            sc = build(task_data(robot, controller=law, J=J, K=K, name=arm))
            n = sc.plant.n
            assert np.allclose(sc.x0[2 * n:], 0.0) and np.allclose(sc.reference(0.0)[0], sc.x0[:n])   # rest, on q_d
            assert unset(sc.controller) == []
            r = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, **sc.simulate_kwargs())
            e = rms(r.t, r.e)
            assert e < RMS_SHARE * AMPLITUDE, (arm, law, e)
            if sc.arm is not None:
                lim = np.asarray(sc.arm.effort_limit)
                assert np.all(np.abs(r.u).max(axis=0) <= lim), (arm, law, np.abs(r.u).max(axis=0), lim)
            worst[(arm, law)] = e
    assert max(worst.values()) > 1e-5                                              # not a motionless arm


def test_the_adaptive_laws_start_off_the_reference(arm4):
    """(DR4a): RA-OFTC and RAC at their defaults, 0.02 rad below the reference on every joint at t = 0 (inside
    the URDF effort limits), track the two-link, the 3-link and the hand-written arm: bounded, and within 1 % of
    the amplitude after the start transient.  With Gamma sized on the reference alone they diverge or miss the
    bar: the start error drove P_hat by its own size until M_hat + J was singular (measured from 0.03 rad: NaN
    at 14-46 ms on the n-DOF arms, RAC's blow-up at 60 ms on the two-link; from 0.02 rad RA-OFTC on the two-link
    is still 2.4e-3 rad off after 1 s).  0.03 rad is where (DR6a) refuses RA-OFTC on the 4-DOF arm.
    From rest on the reference the rule is (DR4) unchanged, and (DR4a) is continuous in the start error."""
    arms = {"two-link": ("two-link", None, None), "three-link": ("three-link", None, None),
            "arm4": (str(arm4), ARM4_J, ARM4_K)}
    for arm, (robot, J, K) in arms.items():
        for law in ("ra-oftc", "rac"):
            d = task_data(robot, controller=law, J=J, K=K, name=arm, T=1.5)
            on = build(d)
            n = on.plant.n
            d["initial"]["q"] = [q - 0.02 for q in d["initial"]["q"]]
            sc = build(d)
            assert np.allclose(sc.reference(0.0)[0] - sc.x0[:n], 0.02)              # off the reference
            r = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, **sc.simulate_kwargs())
            late = np.abs(r.e[r.t > 1.0]).max()
            assert np.abs(r.e).max() >= 0.02 - 1e-12 and late < RMS_SHARE * AMPLITUDE, (arm, law, late)
            # the rule: adaptation slower than on the reference, on the parameters the start error excites
            g_on, g_off = np.asarray(on.controller.Gamma), np.asarray(sc.controller.Gamma)
            assert np.all(g_off >= g_on * (1 - 1e-12)) and np.max(g_off / g_on) > 10, (arm, law)
        x_on = on.x0
        dp = design_point(on.plant, x_on[:n], reference=on.reference, T=1.5, x0=x_on)
        # on the reference up to rounding (q_d(0) = mid + A sin(pi / 2)): nothing beside (DR4)'s mean
        assert dp.start_excitation.max() < 1e-20 * dp.excitation.max()
        np.testing.assert_array_equal(dp.excitation, np.maximum(dp.excitation, 1e3 * dp.start_excitation))
        x_tiny = x_on.copy()
        x_tiny[:n] -= 1e-9
        tiny = design_point(on.plant, x_tiny[:n], reference=on.reference, T=1.5, x0=x_tiny).start_excitation
        assert 0.0 < tiny.max() < 1e-12 * dp.excitation.max()                          # continuous at 0


def test_ra_oftc_starts_at_rest_on_a_moving_reference_inside_the_effort_limits(arm4):
    """(F9a) RA-OFTC's default filter start, `rest`: an arm at rest on a reference that moves at t = 0 (sines from
    their zero, q_d'(0) = 0.31, 0.25, 0.19, 0.16 rad/s) starts with v1(0) = q_d'(0), the e'(0) of an arm at rest,
    and every |u| stays inside the hand-written arm's effort limits (120, 120, 60, 15 Nm): peaks of 51, 25, 6.5,
    1.0 Nm.  The bumpless start (v1(0) = 0) passed the same effort check and applied 470, 433 and 130 Nm on
    joints 1-3, K_D v2 while v1 climbed to e'(0)."""
    d = task_data(str(arm4), controller="ra-oftc", J=ARM4_J, K=ARM4_K, name="arm4", T=0.3)
    d["reference"].update(phase=0.0, amplitude=[0.1, 0.08, 0.06, 0.05])
    d["initial"]["q"] = d["reference"]["offset"]                                  # at rest on q_d(0)
    peaks, starts = {}, {}
    for init in ("rest", "bumpless"):
        d["controller"]["filter_init"] = init
        sc = build(d)
        dq_d0 = sc.reference(0.0)[1]
        assert np.allclose(dq_d0, np.pi * np.array([0.1, 0.08, 0.06, 0.05])) and not np.any(sc.x0[8:12])
        r = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, **sc.simulate_kwargs())
        lim = np.asarray(sc.arm.effort_limit)
        peaks[init], starts[init] = np.abs(r.u).max(axis=0) / lim, r.signals["v1"][0]
        if init == "rest":
            np.testing.assert_allclose(r.signals["v1"][0], dq_d0, rtol=1e-12)           # v1(0) = q_d'(0) - 0
            np.testing.assert_allclose(r.xc[0][:4], dq_d0, rtol=1e-12)                  # y1(0) = v1(0) - B1 e(0), e(0) = 0
            assert np.abs(r.e[r.t > 0.2]).max() < RMS_SHARE * AMPLITUDE
    assert np.all(peaks["rest"] <= 0.9), peaks                                       # inside the check's 90 %
    assert np.all(starts["bumpless"] == 0.0) and peaks["bumpless"].max() > 3.0, peaks   # the spike it avoids


def test_a_run_past_the_effort_limits_is_reported_in_one_line(arm4, tmp_path):
    """What the effort check does not predict is reported after the run: RA-OFTC on the hand-written arm moving
    at 0.5 rad/s at t = 0 (its position-only filters take the arm to be at rest, F9a) passes the check and
    applies 916 Nm at the 120 Nm shoulder; `flexjoint run` then warns in one line naming the joint, the peak and
    the ratio, and still writes its files.  From rest on the same task there is no warning."""
    from flexjoint.cli.main import main
    from flexjoint.scenarios.run import effort_excess, load_scenario
    from flexjoint.stability.tuning import dump_toml
    d = task_data(str(arm4), controller="ra-oftc", J=ARM4_J, K=ARM4_K, name="arm4", T=0.05)
    for qdot, out in ((0.0, "rest"), (0.5, "moving")):
        d["initial"]["qdot"] = qdot
        f = tmp_path / f"{out}.toml"
        f.write_text(dump_toml(d))
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            assert main(["run", str(f), "--out", str(tmp_path / out)]) == 0
        lines = [str(w.message) for w in caught if "effort limit" in str(w.message)]
        assert (tmp_path / out / "signals.npz").is_file()
        if qdot == 0.0:
            assert lines == [], lines
            continue
        assert len(lines) == 1 and "\n" not in lines[0] and lines[0].startswith("the run applied "), lines
        sc = load_scenario(str(f))
        r = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, **sc.simulate_kwargs())
        peak = np.abs(r.u).max(axis=0) / np.asarray(sc.arm.effort_limit)
        j = int(np.argmax(peak))
        assert peak[j] > 5 and f"joint '{sc.arm.joint_names[j]}'" in lines[0] and f"{peak[j]:.3g} times" in lines[0]
        assert effort_excess(sc, r) in lines[0]
        r.u[:] = 0.0                                                     # inside every limit: nothing to say
        assert effort_excess(sc, r) is None


def test_off_the_reference_every_law_stays_inside_the_effort_limits_or_is_refused(arm4):
    """The rules' effort check at a start off the reference: each law at its defaults, 0.03 and 0.05 rad below
    the task on every joint or on the wrist alone of the hand-written arm (effort limits 120, 120, 60, 15 Nm),
    either is refused in one line naming the joint or runs with every |u| inside its joint's limit.  PD+G's answer to the start error is
    its motor PD, |K_P e(0) + K_D e'(0)| (DR14a): with the slow loop's estimate on M's diagonal (the rule before)
    it passed the check at 0.05 rad on every joint and applied 1.23 and 1.33 times the shoulder's and the
    wrist's limits; on the wrist alone it still would (20 Nm at 15).  The adaptive laws' own answer is (DR6a)'s:
    with the rule before, RA-OFTC applied 150.5 Nm at the yaw joint (120 Nm) from 0.05 rad."""
    refused = {}
    offsets = {"0.03 all": [0.03] * 4, "0.05 all": [0.05] * 4, "0.05 wrist": [0, 0, 0, 0.05],
               "0.03 wrist": [0, 0, 0, 0.03]}
    for what, off in offsets.items():
        for law in LAWS:
            d = task_data(str(arm4), controller=law, J=ARM4_J, K=ARM4_K, name="arm4", T=1.0)
            d["initial"]["q"] = [q - o for q, o in zip(d["initial"]["q"], off)]
            try:
                sc = build(d)
            except ScenarioError as exc:
                msg = str(exc)
                assert "\n" not in msg and "URDF effort limit" in msg and "joint '" in msg, msg
                refused[(what, law)] = msg
                continue
            r = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, **sc.simulate_kwargs())
            lim = np.asarray(sc.arm.effort_limit)
            assert np.all(np.abs(r.u).max(axis=0) <= lim), (what, law, np.abs(r.u).max(axis=0), lim)
    # the wrist (K_P = 400 Nm/rad, 15 Nm): PD+G's motor PD answers 0.05 rad with 20 Nm, the slow loop's (DR6) 2
    assert "joint 'wrist'" in refused[("0.05 wrist", "pd-gravity")]
    assert ("0.03 wrist", "pd-gravity") not in refused and ("0.03 all", "pd-gravity") not in refused


def test_a_sampled_controller_too_slow_for_the_arm_is_refused():
    """(DR3a): at simulation.control_rate = 1 kHz the Panda's fastest joint (omega_f = 918 rad/s, omega_f Ts =
    0.92) is beyond what RA-OFTC's and RAC's rules were measured to hold (0.6 and 0.8): both are refused in one
    line that names the joint and the lowest rate (1529 and 1147 Hz), where before they diverged (measured: at
    0.08 and 0.10 s).  At a rate above it that the plant's step divides (2000 and 1250 Hz) both track; the composite law (its bound 1.0) and
    PD+G (none) run at 1 kHz, and so does RAC on the 3-link arm (omega_f Ts = 0.65), where RA-OFTC (its bound
    0.6: it diverged on the xArm7 at 0.654) is refused and tracks at 1250 Hz (0.52)."""
    def task(robot, law, rate):
        d = task_data(robot, controller=law, T=1.5)
        d["simulation"].update(control_rate=rate, dt=1e-4)
        return d
    for law, (lo, hi), fits in (("ra-oftc", (1500, 1600), 2000.0), ("rac", (1100, 1250), 1250.0)):
        with pytest.raises(ScenarioError) as exc:
            build(task("panda", law, 1000.0))
        msg = str(exc.value)
        assert "\n" not in msg and "simulation.control_rate = 1000 Hz" in msg and "joint 'panda_joint" in msg, msg
        low = float(msg.split("at least ")[1].split(" Hz")[0])
        assert lo < low < hi, msg
        sc = build(task("panda", law, fits))
        r = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, **sc.simulate_kwargs())
        assert np.abs(r.e[r.t > 1.0]).max() < RMS_SHARE * AMPLITUDE, law
    for robot, law in (("panda", "spong-composite"), ("panda", "pd-gravity"), ("three-link", "rac")):
        sc = build(task(robot, law, 1000.0))
        r = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, **sc.simulate_kwargs())
        assert np.abs(r.e[r.t > 1.0]).max() < RMS_SHARE * AMPLITUDE, (robot, law)
    with pytest.raises(ScenarioError) as exc:
        build(task("three-link", "ra-oftc", 1000.0))
    msg = str(exc.value)
    assert "omega_f Ts = 0.65, above the 0.6 " in msg and 1000 < float(msg.split("at least ")[1].split(" Hz")[0]) < 1250
    sc = build(task("three-link", "ra-oftc", 1250.0))
    r = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, **sc.simulate_kwargs())
    assert np.abs(r.e[r.t > 1.0]).max() < RMS_SHARE * AMPLITUDE


def test_flexjoint_run_with_only_the_law_named(arm4, tmp_path, capsys):
    """`flexjoint run TASK --set 'controller={kind="..."}'`: the law's own defaults, no gain set, on the
    hand-written arm from a scenario file with a relative URDF path."""
    from flexjoint.cli.main import main
    from flexjoint.stability.tuning import dump_toml
    (tmp_path / "robots").mkdir()
    (tmp_path / "robots" / "arm4.urdf").write_text(ARM4)
    d = task_data(str(arm4), J=ARM4_J, K=ARM4_K, T=1.0)
    d["plant"]["robot"] = {"urdf": "robots/arm4.urdf"}
    (tmp_path / "task.toml").write_text(dump_toml(d))
    for law in ("rac", "feedback-linearisation"):
        out = tmp_path / law
        assert main(["run", str(tmp_path / "task.toml"), "--set", f'controller={{kind="{law}"}}', "--out",
                     str(out)]) == 0
        doc = json.loads((out / "metrics.json").read_text())
        assert doc["metrics"]["rms[all]"] < RMS_SHARE * AMPLITUDE
        assert doc["controller"]["controller"] == registry.get(law).spec.name
        assert all(v is None for v in doc["scenario"]["controller"].get("gains", {}).values())   # none given


def test_a_reference_beyond_the_effort_limits_is_refused_before_running(arm4, tmp_path, capsys):
    """Where the rule cannot keep max |u| inside the URDF's effort limits (here a 3 rad/s cosine on the wrist
    limited to 15 Nm, driven through a 5 kg m^2 motor) it refuses in one line naming the joint and the keys to
    change, exit 2, nothing written; gains written out are the user's choice and are not checked."""
    from flexjoint.cli.main import main
    from flexjoint.stability.tuning import dump_toml
    d = task_data(str(arm4), J=[0.2, 0.15, 0.05, 5.0], K=ARM4_K, T=0.5)
    d = set_path(d, "reference.omega", 4.0)
    with pytest.raises(ScenarioError) as exc:
        build(d)
    line = exc.value.problems
    assert len(line) == 1 and "'wrist'" in line[0] and "15 Nm" in line[0] and "reference.amplitude" in line[0]
    f = tmp_path / "fast.toml"
    f.write_text(dump_toml(d))
    capsys.readouterr()
    assert main(["run", str(f), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("flexjoint: error: controller: RA-OFTC's design rule")
    assert not (tmp_path / "out").exists()
    sc = build(set_path(d, "controller.gains", {"Ks": 5.0, "Lambda": 20.0, "KP": 1.0, "KD": 0.01, "A1": 1e3,
                                                "B1": 1e3, "A2": 1e3, "B2": 1e3, "Gamma": 1e3, "Gamma_d": 20.0}))
    assert unset(sc.controller) == []


def test_joints_too_soft_for_the_task_are_said_in_one_line(arm4):
    """Joints so soft that the rules' bandwidth falls below six times the reference's frequency: the build
    warns in one line (the laws miss the 1 % bar there, docs/controllers.md); a stiff arm does not."""
    import warnings
    with pytest.warns(UserWarning, match=r"joint 1's fast frequency .* allows a slow-loop bandwidth of 8.7 rad/s"):
        build(task_data(str(arm4), J=ARM4_J, K=300.0, T=0.2))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        build(task_data(str(arm4), J=ARM4_J, K=ARM4_K, T=0.2))


# ---- item 3: check ----------------------------------------------------------------------------------------
#: the Panda's 2 s period makes its Floquet test 43 runs of 2 s: here its reference runs 4 times faster (0.5 s)
FASTER = {"panda-flexible": ["reference.omega=12.566370614359172"]}


@pytest.mark.parametrize("name", ["paper", "soft-joints", "quintic-move", "three-link-tracking", "panda-flexible"])
def test_check_of_every_packaged_scenario_agrees_with_its_simulation(name, capsys):
    """`flexjoint check` starts from the scenario's own state: its verdict (exit 0: stable) agrees with the
    scenario's own run (bounded); the Panda's check used to settle from q = 0 and report it unstable."""
    from flexjoint.cli.main import _load_with_overrides, main
    from flexjoint.simulation import DivergenceError
    sets = FASTER.get(name, [])
    sc = _load_with_overrides(name, sets)
    try:
        simulate(sc.plant, sc.controller, sc.reference, sc.disturbance,
                 **dict(sc.simulate_kwargs(), record_every=10 ** 9))
        bounded = True
    except DivergenceError:
        bounded = False
    rc = main(["check", name] + [a for x in sets for a in ("--set", x)])
    out = capsys.readouterr().out
    assert (rc == 0) == bounded, out
    assert "from the scenario's initial state" in out


def test_check_runs_the_floquet_test_for_a_law_without_conditions(capsys):
    from flexjoint.cli.main import main
    rc = main(["check", "paper", "--controller", "pd-gravity"])
    cap = capsys.readouterr()
    assert rc == 0, cap.out + cap.err
    assert "PD+G has none, so the Floquet test decides" in cap.out
    assert "Floquet test (period 0.2 s" in cap.out and "-> stable" in cap.out
    assert "dropped RA-OFTC's own" in cap.err                                   # the switch, in one line


# ---- item 4: tune -----------------------------------------------------------------------------------------
def test_tune_from_diverging_gains_on_a_relative_urdf(tmp_path, capsys):
    """`flexjoint tune` keeps the scenario's folder (a relative URDF path), starts from gains that diverge (they
    cost, they do not stop it), spends the budget it is given, shows progress, and its tuned.toml runs as
    written from another folder."""
    from flexjoint.cli.main import main
    from flexjoint.stability.tuning import dump_toml
    sub = tmp_path / "sc"
    (sub / "robots").mkdir(parents=True)
    (sub / "robots" / "arm.urdf").write_text(robots.THREE_LINK_URDF.read_text())
    d = task_data("three-link", T=1.0)
    d = set_path(d, "reference.omega", 2 * math.pi)                     # period 1 s: a cheaper Floquet test
    d["plant"]["robot"] = {"urdf": "robots/arm.urdf"}
    d["controller"] = {"kind": "ra-oftc", "gains": {"Ks": 80.0, "Lambda": 20.0, "KP": 1.0, "KD": 0.01,
                                                    "A1": 1e3, "B1": 1e3, "A2": 1e3, "B2": 1e3}}
    (sub / "s.toml").write_text(dump_toml(d))
    out = tmp_path / "tuned"
    assert main(["tune", str(sub / "s.toml"), "--out", str(out), "--budget", "11", "--popsize", "5"]) == 0
    cap = capsys.readouterr()
    assert "tune ra-oftc" in cap.err and "11/11" in cap.err                        # the progress bar, in runs
    assert "after 11 evaluations" in cap.out
    ba = (out / "before_after.md").read_text()
    assert "| diverged | at t = " in ba                                          # the start diverges: a cost
    hist = json.loads((out / "history.json").read_text())
    assert hist["evaluations"] == 11 and hist["start_cost"] >= 1e3 > hist["cost"]
    tuned = load(out / "tuned.toml")                                            # runs as written
    assert Path(tuned.model.plant.robot.urdf).is_absolute()
    r = simulate(tuned.plant, tuned.controller, tuned.reference, tuned.disturbance, **tuned.simulate_kwargs())
    assert rms(r.t, r.e) < RMS_SHARE * AMPLITUDE


@pytest.mark.parametrize("law", LAWS[1:])
def test_tune_works_for_every_law_on_an_arm(law):
    """Each law tuned on the 3-link arm's task: factors on its own rule's gains, gains that pass the Floquet
    test, never worse than the rule it starts from, the same budget of evaluations for every law."""
    from flexjoint.stability.tuning import tune
    d = set_path(task_data("three-link", controller=law, T=1.0), "reference.omega", 2 * math.pi)
    res = tune(d, budget=6, popsize=5, seed=3, progress=False)
    assert res.evaluations == 6 and res.relative
    assert res.floquet < 0.9 and res.cost <= res.start_cost
    own = {f"controller.gains.{k}" for k in (f.name for f in __import__("dataclasses").fields(registry.get(law).spec))}
    assert all(all(k in own for k in key.split("|")) for key in res.gains)


# ---- item 5: gains stay with their law --------------------------------------------------------------------
@pytest.fixture
def clash_law(tmp_path):
    """docs/extending.md's worked example, registered here: a motor PD whose gains are named like RA-OFTC's
    (KP, KD).  Taken out of the registry again afterwards, so that no other test sees it."""
    import importlib.util
    import sys
    text = (Path(__file__).resolve().parents[1] / "docs" / "extending.md").read_text()
    i = text.index("# motor_pd.py:")
    (tmp_path / "motor_pd.py").write_text(text[i:text.index("```", i)])
    fresh = "motor-pd" not in registry.names()
    if fresh:
        spec = importlib.util.spec_from_file_location("motor_pd", tmp_path / "motor_pd.py")
        mod = importlib.util.module_from_spec(spec)
        sys.modules["motor_pd"] = mod
        spec.loader.exec_module(mod)
    yield registry.get("motor-pd")
    if fresh:
        law = registry._BY_NAME.pop("motor-pd")
        registry._BY_ID.pop(law.id, None)
        sys.modules.pop("motor_pd", None)


def test_a_law_only_ever_gets_its_own_gains(clash_law, tmp_path, capsys):
    """docs/extending.md's motor PD, whose gains are named like RA-OFTC's (KP, KD), gets its own defaults in a
    sweep, check, tune, compare and the conformance suite's scenario, never RA-OFTC's KP = 1, KD = 0.01; RAC
    keeps the gains it shares with RA-OFTC by definition (section 6); --set controller.kind switches the law
    and says so in one line."""
    from flexjoint.cli.main import _load_with_overrides, main
    from flexjoint.studies.compare import points, scenario
    from flexjoint.studies.sweep import SweepSpec, _for_controller, iter_points, run_sweep
    law = clash_law
    paper = set_path(packaged_data("paper"), "simulation.T", 0.2)
    data, kept, dropped = switch_law(paper, "motor-pd")
    assert kept == [] and "gains.KP" in dropped and "gains.KD" in dropped and "reading" in dropped
    assert build(data).controller == law.spec()                                 # the conformance suite's path
    assert build(_for_controller(paper, "motor-pd")).controller == law.spec()
    rac = build(switch_law(paper, "rac")[0]).controller                          # shared by definition
    assert (rac.Ks, rac.KP, rac.KD) == (80.0, 1.0, 0.01)
    spec = SweepSpec(paper, None, grid={"plant.stiffness": [1e4]}, controllers=["motor-pd"], name="clash")
    (pt,) = list(iter_points(spec))
    assert build(pt["data"]).controller == law.spec()
    df = run_sweep(spec, tmp_path / "s.parquet", progress=False)
    sc = build(pt["data"])
    r = simulate(sc.plant, law.spec(), sc.reference, sc.disturbance, **sc.simulate_kwargs())
    assert df["rms[all]"].iloc[0] == pytest.approx(rms(r.t, r.e), rel=1e-6)
    assert build(points(["motor-pd"], [scenario("paper")], T=0.2)[0]["data"]).controller == law.spec()
    for cmd in ("check", "tune"):                                               # --controller of check and tune
        assert _load_with_overrides("paper", [], "motor-pd").controller == law.spec()
    capsys.readouterr()
    sc = _load_with_overrides("paper", ["controller.kind=motor-pd", "controller.gains.KP=300.0"])
    assert sc.controller == law.spec(KP=300.0)                                   # a gain set with it stays
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "controller.kind = 'motor-pd'" in err[0] and "dropped RA-OFTC's own" in err[0]
    assert main(["run", "paper", "--set", "controller.kind=rac", "--set", "simulation.T=0.05", "--out",
                 str(tmp_path / "rac")]) == 0
    err = capsys.readouterr().err
    assert "RAC replaces RA-OFTC" in err and "kept the gains both laws share" in err


# ---- item 6: sweeps over the robot ------------------------------------------------------------------------
def test_a_sweep_over_the_robot_splits_itself(tmp_path):
    from flexjoint.studies.sweep import SweepSpec, run_sweep
    base = set_path(task_data("three-link", controller="spong-composite", T=0.3), "initial.q", 0.2)
    base = set_path(base, "reference.offset", 0.0)
    spec = SweepSpec(base, None, grid={"plant.robot": ["two-link", "three-link", "two-link-urdf"]}, name="robots")
    df = run_sweep(spec, tmp_path / "r.parquet", progress=False)
    assert len(df) == 3 and (df["error"] == "").all() and not df["diverged"].any()
    assert df["rms[3]"].notna().sum() == 1 and df["rms[2]"].notna().all()
    two = df.set_index("param:plant.robot")
    assert two.loc["two-link", "rms[all]"] == pytest.approx(two.loc["two-link-urdf", "rms[all]"], rel=1e-3)


# ---- item 7: continuous joints ----------------------------------------------------------------------------
def test_continuous_joints_are_unbounded_revolute_joints_as_pinocchio_reads_them():
    """The Kinova arm of example-robot-data has three continuous joints (Pinocchio's RUBZ, configuration
    (cos q, sin q)): read as unbounded revolute joints, its M, C q' + G, C and G equal Pinocchio's at the
    mapped configuration to 1e-13 relative at random angles beyond +-pi."""
    f = _example(KINOVA)
    arm = load_urdf(f)
    model = pinocchio_model(f)
    kinds = [model.joints[j].shortname() for j in range(1, model.njoints)]
    assert kinds.count("JointModelRUBZ") == 3 and arm.n == 6 and model.nq == 9
    cont = [i for i, k in enumerate(kinds) if k == "JointModelRUBZ"]
    assert all(arm.lower[i] == -np.inf and arm.upper[i] == np.inf for i in cont)
    assert arm.lower[1] == pytest.approx(0.820304748437) and arm.effort_limit[1] == 80.0
    data = model.createData()
    rng = np.random.default_rng(20)
    worst = 0.0
    for _ in range(12):
        q, qd = rng.uniform(-5.0, 5.0, 6), rng.uniform(-3.0, 3.0, 6)
        qp = pinocchio_configuration(model, q)
        assert qp.shape == (9,)
        M = pin.crba(model, data, qp)
        M = np.triu(M) + np.triu(M, 1).T
        for ours, theirs in ((arm.M(q), M), (arm.G(q), pin.computeGeneralizedGravity(model, data, qp)),
                             (arm.Cv(q, qd, qd) + arm.G(q), pin.nonLinearEffects(model, data, qp, qd)),
                             (arm.C(q, qd), pin.computeCoriolisMatrix(model, data, qp, qd))):
            worst = max(worst, float(np.abs(ours - theirs).max() / np.abs(theirs).max()))
    assert worst < 1e-13, worst


# ---- item 8: simulate any robot ---------------------------------------------------------------------------
def test_simulate_runs_any_robot(arm4, tmp_path, capsys):
    from flexjoint.cli.main import main
    for robot, n in (("three-link", 3), (str(arm4), 4)):
        out = tmp_path / Path(robot).stem
        assert main(["simulate", "--robot", robot, "--controller", "spong-composite", "--T", "0.5",
                     "--out", str(out)]) == 0
        assert {f.name for f in out.iterdir()} == {"signals.csv", "signals.npz", "metrics.json"}
        doc = json.loads((out / "metrics.json").read_text())
        assert f"rms[{n}]" in doc["metrics"] and f"rms[{n + 1}]" not in doc["metrics"]
        assert doc["metrics"]["rms[all]"] < RMS_SHARE * AMPLITUDE
    capsys.readouterr()
    assert main(["simulate", "--robot", "nowhere.urdf", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nowhere.urdf" in err[0] and not (tmp_path / "x").exists()


# ---- item 9: compare across arms --------------------------------------------------------------------------
def test_compare_across_arms_at_the_rules_and_after_tuning(tmp_path, capsys):
    from flexjoint.cli.main import main
    out = tmp_path / "cmp"
    rc = main(["compare", "--robots", "two-link,three-link", "--controllers", "pd-gravity,spong-composite",
               "--T", "1", "--tune-budget", "6", "--tune-popsize", "5", "--out", str(out), "--quiet"])
    assert rc == 0
    md = (out / "league.md").read_text()
    assert "every law at its design rule's gains" in md and "## Overall after tuning: 6 evaluations" in md
    assert "| three-link | PD+G |" in md                                     # rule and tuned, side by side
    import pandas as pd
    lg = pd.read_csv(out / "league.csv")
    assert set(lg["gains"]) == {"rule", "tuned"} and len(lg) == 8
    assert set(lg["scenario"]) == {"two-link", "three-link"} and not lg["diverged"].any()
    tuned = pd.read_parquet(out / "tuned.parquet")
    assert (tuned["evaluations"] == 6).all()
    page = (out / "compare.html").read_text()
    assert "At the design rule's gains" in page and "After tuning: 6 evaluations per (law, arm)" in page
    assert page.count("<img ") >= 2 * (4 + 2) and "http" not in page.replace("http-equiv", "")
    assert main(["compare", "--robots", "two-link", "--scenarios", "paper", "--out", str(tmp_path / "x")]) == 2
    assert not (tmp_path / "x").exists()
