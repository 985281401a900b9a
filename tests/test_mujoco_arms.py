"""MuJoCo for any arm: the 3-link arm, the Panda and a UR5 of example-robot-data, built by MuJoCo's own
importer from the same URDF (or an MJCF) that Pinocchio reads for our kernels (models/mujoco_model.py).

MuJoCo computes M(q), C(q, q') q' + G(q) from the file's bodies by its own algorithms and integrates
eqs. (1)-(3) with its own RK4; nothing of ours goes in but the file, J and K.  Figures measured and the
bounds promised: docs/fidelity.md, 'Cross-check against MuJoCo'.  Every plant here has a different J and
K on every joint, joint damping and motor friction; states are random and not symmetric.

Cost: the closed loops compile the MuJoCo loop once per robot and law (about 30-50 s each on 2 shared cores,
cold); our engines' kernels for the 3-link arm and the Panda are those the conformance suite compiles.
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from flexjoint import FlexibleJointPlant, simulate
from flexjoint.metrics import rms
from flexjoint.scenarios.schema import ScenarioError, build, packaged_data, set_path
from flexjoint.simulation.sampled import Sampled, Sensors

pytest.importorskip("pinocchio")
mujoco = pytest.importorskip("mujoco")

from flexjoint.models import robots  # noqa: E402
from flexjoint.models.mujoco_model import MujocoArm, check_same_reading  # noqa: E402
from flexjoint.models.urdf import load_mjcf, load_urdf  # noqa: E402
from flexjoint.simulation.mujoco_plant import mujoco_open_loop, simulate_mujoco  # noqa: E402

UR5 = "ur_description/urdf/ur5_robot.urdf"


def _arm(name):
    try:
        if name == "panda":
            return robots.panda()
        if name == "ur5":
            return load_urdf(robots.example_robot_urdf(UR5))
    except ImportError as exc:                        # example-robot-data (flexjoint[robots]) missing
        pytest.skip(str(exc))
    return robots.three_link_arm()


def _motors(n):
    """A different J (kg m^2) and K (Nm/rad) on every joint, joint damping D and motor friction b_v."""
    i = np.arange(n)
    return dict(J=0.04 + 0.03 * i, K=9.0e3 - 6.0e2 * i, damping=0.2 + 0.05 * i, motor_viscous=0.1 + 0.02 * i)


def _plant(name):
    arm = _arm(name)
    mo = _motors(arm.n)
    return arm, FlexibleJointPlant(arm.rigid_model(mo["J"]), K=mo["K"], damping=mo["damping"],
                                   motor_viscous=mo["motor_viscous"])


@pytest.fixture(scope="module", params=["three-link", "panda", "ur5"])
def arm_plant(request):
    return request.param, *_plant(request.param)


def test_mass_matrix_and_bias_equal_ours(arm_plant):
    """mj_fullM's link block is our M(q), qfrc_bias our C(q, q') q' + G(q), to 1e-8 relative, at random states;
    the motors are decoupled hinges of inertia J (eq. (2)); the tendons are the springs of eq. (3)."""
    name, arm, plant = arm_plant
    mj = MujocoArm(plant)
    n = plant.n
    rng = np.random.default_rng(7 + n)
    J, K, D, bv = (np.array(v) for v in (plant.J, plant.K, plant.damping, plant.motor_viscous))
    worst = np.zeros(3)
    for _ in range(20):
        x = np.concatenate([rng.uniform(-np.pi, np.pi, 2 * n), rng.uniform(-5, 5, 2 * n)])
        mj.set_state(x)
        q, th, qd, thd = x[:n], x[n:2 * n], x[2 * n:3 * n], x[3 * n:]
        M, Mo = mj.M(), plant.rigid.M(q)
        bo = plant.rigid.Cv(q, qd, qd) + plant.rigid.G(q)
        worst[0] = max(worst[0], np.abs(M[:n, :n] - Mo).max() / np.abs(Mo).max())              # eq. (1): M(q)
        worst[1] = max(worst[1], np.abs(mj.bias()[:n] - bo).max() / np.abs(bo).max())       # C q' + G
        Z = K * (th - q) + D * (thd - qd)                                                     # eq. (3)
        f = np.concatenate([Z, -Z - bv * thd])                                                # eqs. (1)-(2)
        worst[2] = max(worst[2], np.abs(mj.passive() - f).max() / np.abs(f).max())
        assert np.abs(M[:n, n:]).max() == 0.0 and np.abs(mj.bias()[n:]).max() == 0.0
        np.testing.assert_allclose(np.diag(M[n:, n:]), J, rtol=0, atol=1e-15)
    assert worst[0] < 1e-8 and worst[1] < 1e-8 and worst[2] < 1e-12, (name, worst)


def test_the_importer_gets_the_help_it_needs(arm_plant):
    """What MuJoCo would read from the URDF unaided is not our robot: the Panda's joint damping 0.003, the
    limits (a constraint force at the range's ends), the fingers as moving bodies.  The model has none of it."""
    name, arm, plant = arm_plant
    m = MujocoArm(plant).model
    n = plant.n
    assert m.nv == 2 * n and m.nu == n and m.ntendon == n and m.neq == 0
    assert not np.any(m.jnt_limited) and np.all(m.dof_frictionloss == 0)
    links = MujocoArm(plant).link_dofs
    assert np.all(np.asarray(m.dof_damping)[links] == 0) and np.all(m.dof_armature[links] == 0)
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    assert m.opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    np.testing.assert_array_equal(m.opt.gravity, arm.gravity)
    if name == "panda":                                   # the locked fingers are welded into link 7
        assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "panda_finger_joint1") == -1
    assert check_same_reading(arm) < 1e-13               # Pinocchio's reading and MuJoCo's, links alone


def test_replayed_torque_gives_the_same_q(arm_plant):
    """A torque held over each step (gravity hold plus sines), through our plant (RK4, FlexibleJointPlant.step)
    and open loop through MuJoCo (mujoco_open_loop, hold='zoh'), 1 s at h = 1e-4 s: q the same to 1e-6 rad.

    And the bound discriminates: MuJoCo with J 1 % larger on one joint misses it."""
    name, arm, plant = arm_plant
    n, h, steps = plant.n, 1e-4, 10_000
    rng = np.random.default_rng(n)
    q0 = rng.uniform(-0.6, 0.6, n)
    x = plant.rest_state(q0)                                     # at rest, held against gravity
    x0 = x.copy()
    G = plant.rigid.G(q0)
    amp, w = 1.0 + 0.2 * np.abs(G), rng.uniform(3.0, 9.0, n)
    t = np.arange(steps + 1) * h
    u = G[None, :] + amp[None, :] * np.sin(w[None, :] * t[:, None])
    X = np.zeros((steps + 1, 4 * n))
    X[0] = x
    for k in range(steps):
        x = plant.step(x, u[k], h)
        X[k + 1] = x
    Xm = mujoco_open_loop(plant, t, u, x0=x0, hold="zoh")
    dq = np.abs(Xm[:, :n] - X[:, :n]).max()
    assert np.abs(X[:, :n] - q0).max() > 0.02, "the arm should move"
    assert dq < 1e-6, (name, dq)
    assert np.abs(Xm[:, n:2 * n] - X[:, n:2 * n]).max() < 1e-6
    J = list(plant.J)
    J[n // 2] *= 1.01
    Xw = mujoco_open_loop(FlexibleJointPlant(arm.rigid_model(J), K=plant.K, damping=plant.damping,
                                             motor_viscous=plant.motor_viscous), t, u, x0=x0, hold="zoh")
    assert np.abs(Xw[:, :n] - X[:, :n]).max() > 1e-5


# ---- the closed loop: our laws on MuJoCo's plant -------------------------------------------------------------
SCENARIO = {"three-link": "three-link-tracking", "panda": "panda-flexible"}
LAWS = ("ra-oftc", "spong-composite")
T_LOOP = 0.5


def _scenario(name, law, record_every=1):
    d = packaged_data(SCENARIO[name])
    n = 3 if name == "three-link" else 7
    mo = _motors(n)
    d = set_path(d, "plant.J", [float(v) for v in mo["J"] * (3.0 if name == "panda" else 2.0)])
    d = set_path(d, "plant.stiffness", [float(v) for v in mo["K"] + 2e3])
    # the gains the figures of docs/fidelity.md were measured with, written out: section 6's with K_s = 20
    # (RA-OFTC), the textbook ones (the composite law); the 1 kHz loop needs RA-OFTC's filters at A Ts <= 1
    gains = (dict(Lambda=20.0, Ks=20.0, Gamma=1000.0, Gamma_d=20.0, KP=1.0, KD=0.01, A1=1000.0, B1=1000.0,
                  A2=1000.0, B2=1000.0) if law == "ra-oftc" else dict(KP_slow=400.0, KD_slow=40.0, Kv_fast=0.45))
    d = set_path(d, "controller", {"kind": law, "gains": gains})
    d = set_path(d, "simulation.record_every", record_every)
    d = set_path(d, "simulation.T", T_LOOP)
    return build(d)


@pytest.mark.parametrize("name,law", [(a, b) for a in SCENARIO for b in LAWS])
def test_closed_loop_on_mujoco_is_our_closed_loop(name, law):
    """Our law at 10 kHz and 1 kHz, torque held, on MuJoCo and on our plant with the same sampled law (the
    Sampled engine): the same q to 1e-9 rad and the same RMS(e) (eq. (71)) to 1e-9 relative (measured: 6e-15 rad,
    2e-12); at 10 kHz RMS(e) within 1 % of our continuous loop's (measured 0.4-0.85 %: the zero-order hold's
    half sample of delay, the same on our plant; at 1 kHz it is 5.5-8.4 %, docs/fidelity.md); the first record
    is the initial state (plant and controller) exactly."""
    sc = _scenario(name, law)
    kw = sc.simulate_kwargs()
    r0 = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, **kw)
    a = rms(r0.t, r0.e)
    mk = {k: kw[k] for k in ("T", "x0", "record_every")}
    for rate in (1e4, 1e3):
        rm = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, physics="mujoco", control_rate=rate,
                      **mk)
        rs = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance,
                      **dict(kw, sampled=Sampled(rate=rate, sensors=Sensors(ideal_velocity=True))))
        assert rm.t.shape == rs.t.shape and np.allclose(rm.t, rs.t, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(rm.x[0], r0.x[0])                    # x0 and the controller's reset
        dq = np.abs(rm.q - rs.q).max()
        e_s = np.array([sc.reference(t)[0] for t in rs.t]) - rs.q           # q_d(t), not the sample's held q_d
        b, c = rms(rm.t, rm.e), rms(rs.t, e_s)
        assert dq < 1e-9 and abs(b / c - 1) < 1e-9, (rate, dq, b, c)
        if rate == 1e4:
            assert abs(b / a - 1) < 0.01, (a, b)
        assert np.abs(rm.q - rm.q[0]).max() > 1e-2                         # it moved


def test_cli_runs_a_urdf_robot_on_mujoco(tmp_path):
    from flexjoint.cli.main import main
    out = tmp_path / "mj"
    rc = main(["run", "three-link-tracking", "--out", str(out), "--plant", "mujoco", "--set", "simulation.T=0.05"])
    assert rc == 0
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["simulation"]["physics"] == "mujoco" and doc["simulation"]["control_rate"] == 1e4


# ---- MJCF in ------------------------------------------------------------------------------------------------
def three_link_mjcf(extra_body: str = "", compiler: str = "", joint: str = "") -> str:
    """The packaged 3-link arm as an MJCF file, as a user might write it: degrees, an Euler-angle frame that is
    the identity, joint damping and armature by default class, capsule geoms (no mass), an actuator and a
    sensor (none of which is part of the rigid model)."""
    l, m, r = robots.THREE_LINK_LENGTHS, robots.THREE_LINK_MASSES, robots.THREE_LINK_RADIUS
    body = []
    for i in range(3):
        ixx = m[i] * r * r / 2.0
        iyy = m[i] * (3.0 * r * r + l[i] * l[i]) / 12.0
        pos = 0.0 if i == 0 else l[i - 1]
        body.append(f'<body name="link{i + 1}" pos="{pos!r} 0 0" euler="0 0 0">'
                    f'<joint name="joint{i + 1}" type="hinge" axis="0 -1 0" range="-180 180" {joint}/>'
                    f'<inertial pos="{l[i] / 2.0!r} 0 0" mass="{m[i]!r}" diaginertia="{ixx!r} {iyy!r} {iyy!r}"/>'
                    f'<geom type="capsule" fromto="0 0 0 {l[i]!r} 0 0" size="0.03" mass="0"/>')
    return (f'<mujoco model="three_link_mjcf"><compiler angle="degree" {compiler}/>'
            '<default><joint damping="0.7" armature="0.02"/></default><worldbody>'
            + "".join(body) + extra_body + "</body>" * 3 +
            '</worldbody><actuator><motor joint="joint1"/></actuator>'
            '<sensor><jointpos joint="joint2"/></sensor></mujoco>')


@pytest.fixture(scope="module")
def mjcf_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("mjcf") / "three_link.xml"
    p.write_text(three_link_mjcf())
    return p


def test_mjcf_is_read_as_the_urdf_is(mjcf_file):
    """Pinocchio's reading of the MJCF (buildModelFromMJCF) is the URDF's arm; MuJoCo's reading of the same
    file gives our M and C q' + G to 1e-8 (its damping, armature, actuator and sensor dropped)."""
    a, b = load_mjcf(mjcf_file), robots.three_link_arm()
    assert a.source[0] == "mjcf" and a.joint_names == b.joint_names and a.parents == b.parents
    for f in ("pi", "rotations", "translations", "axes", "gravity"):
        np.testing.assert_allclose(np.array(getattr(a, f), float), np.array(getattr(b, f), float), rtol=0,
                                   atol=1e-14, err_msg=f)
    mo = _motors(3)
    plant = FlexibleJointPlant(a.rigid_model(mo["J"]), K=mo["K"])
    mj = MujocoArm(plant)
    rng = np.random.default_rng(5)
    for _ in range(10):
        x = np.concatenate([rng.uniform(-3, 3, 6), rng.uniform(-5, 5, 6)])
        mj.set_state(x)
        q, qd = x[:3], x[6:9]
        Mo, bo = plant.rigid.M(q), plant.rigid.Cv(q, qd, qd) + plant.rigid.G(q)
        assert np.abs(mj.M()[:3, :3] - Mo).max() < 1e-8 * np.abs(Mo).max()
        assert np.abs(mj.bias()[:3] - bo).max() < 1e-8 * np.abs(bo).max()
    assert mj.model.nu == 3 and mj.model.nsensor == 0 and np.all(mj.model.dof_damping[mj.link_dofs] == 0)


def _mjcf_scenario(path, **plant):
    d = set_path(packaged_data("three-link-tracking"), "plant.robot", {"mjcf": str(path)})
    for k, v in plant.items():
        d = set_path(d, f"plant.{k}", v)
    return set_path(d, "simulation.T", 0.05)


def _mjcf_toml(path, out: Path, plant_lines: str = "") -> Path:
    """The packaged three-link-tracking scenario file with plant.robot = {mjcf = path}, T = 0.05 s."""
    from importlib import resources
    text = (resources.files("flexjoint.scenarios") / "files" / "three-link-tracking.toml").read_text()
    text = text.replace('robot = "three-link"', f'robot = {{ mjcf = "{path}" }}\n{plant_lines}')
    out.write_text(text.replace("T = 3.0", "T = 0.05"))
    return out


def test_mjcf_scenario_runs_on_both_plants(mjcf_file, tmp_path):
    """plant.robot = {mjcf = ...} with J and K per joint: the same run as the URDF's on our engine, and on
    MuJoCo through the CLI."""
    from flexjoint.cli.main import main
    d = _mjcf_scenario(mjcf_file, J=[0.05, 0.08, 0.11], stiffness=[9e3, 7e3, 5e3])
    sc = build(d)
    du = set_path(set_path(dict(d), "plant.robot", "three-link"), "plant.J", [0.05, 0.08, 0.11])
    su = build(du)
    assert sc.plant.J == (0.05, 0.08, 0.11) and sc.plant.K == (9e3, 7e3, 5e3)
    ra = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, **sc.simulate_kwargs())
    rb = simulate(su.plant, su.controller, su.reference, su.disturbance, **su.simulate_kwargs())
    np.testing.assert_allclose(ra.x, rb.x, rtol=0, atol=1e-12)
    f = _mjcf_toml(mjcf_file, tmp_path / "mjcf.toml", "J = [0.05, 0.08, 0.11]\nstiffness = [9e3, 7e3, 5e3]")
    assert main(["run", str(f), "--out", str(tmp_path / "out"), "--plant", "mujoco"]) == 0


#: a cube 0.6 x 0.1 x 0.1 m as a mesh (OBJ): MuJoCo computes a mesh's inertia, Pinocchio's MJCF reader does not
CUBE_OBJ = ("v 0 -0.05 -0.05\nv 0.6 -0.05 -0.05\nv 0.6 0.05 -0.05\nv 0 0.05 -0.05\nv 0 -0.05 0.05\n"
            "v 0.6 -0.05 0.05\nv 0.6 0.05 0.05\nv 0 0.05 0.05\nf 1 3 2\nf 1 4 3\nf 5 6 7\nf 5 7 8\nf 1 2 6\n"
            "f 1 6 5\nf 2 3 7\nf 2 7 6\nf 3 4 8\nf 3 8 7\nf 4 1 5\nf 4 5 8\n")
BAD_MJCF = {
    "not-xml": ("<mujoco><worldbody><body", "plant.robot.mjcf: bad.xml is not a readable MJCF"),
    "ball": (three_link_mjcf(joint='type="ball"').replace('type="hinge" axis="0 -1 0" range="-180 180" ', ""),
             "plant.robot.mjcf: joint 'joint1' is a"),
    "ref": (three_link_mjcf(joint='ref="10"'), "plant.robot.mjcf: joint 'joint1' has ref = 10"),
    "mesh-inertia": (three_link_mjcf(extra_body='<body name="tool" pos="0.6 0 0"><joint name="joint4" axis="0 1 0"/>'
                                                '<geom type="mesh" mesh="cube" density="1000"/></body>')
                     .replace("<worldbody>", '<asset><mesh name="cube" file="cube.obj"/></asset><worldbody>'),
                     "plant.robot.mjcf: MuJoCo and Pinocchio read bad.xml differently"),
}


@pytest.mark.parametrize("case", sorted(BAD_MJCF))
def test_bad_mjcf_is_one_line_exit_2_nothing_written(case, tmp_path, capsys):
    """An MJCF Pinocchio cannot read, with a joint that is not a hinge or whose q = 0 is not the file's pose,
    or that MuJoCo reads otherwise (a mesh's inertia): one line naming plant.robot.mjcf, exit 2, nothing
    written."""
    from flexjoint.cli.main import main
    text, needle = BAD_MJCF[case]
    (tmp_path / "bad.xml").write_text(text)
    (tmp_path / "cube.obj").write_text(CUBE_OBJ)
    f = _mjcf_toml(tmp_path / "bad.xml", tmp_path / "s.toml")
    out = tmp_path / "out"
    assert main(["run", str(f), "--out", str(out), "--plant", "mujoco"]) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and needle in err[0], err
    assert not out.exists()


@pytest.mark.parametrize("robot,plant,needle", [
    ({"mjcf": "a.xml", "urdf": "b.urdf"}, {}, "give one robot file"),
    ({"locked": []}, {}, "give one robot file"),
    ({"mjcf": "m.xml", "srdf": "r.srdf"}, {}, "srdf: rotor parameters are read onto a URDF"),
    ({"mjcf": "m.xml"}, {"J": [0.1, 0.2]}, "plant.J: needs 1 or 3 entries"),
    ({"mjcf": "nope.xml"}, {}, "plant.robot.mjcf: no such file"),
])
def test_bad_robot_tables(robot, plant, needle, mjcf_file):
    robot = {k: (str(mjcf_file) if v == "m.xml" else v) for k, v in robot.items()}
    d = set_path(packaged_data("three-link-tracking"), "plant.robot", robot)
    for k, v in plant.items():
        d = set_path(d, f"plant.{k}", v)
    with pytest.raises(ScenarioError) as exc:
        build(d)
    assert len(exc.value.problems) == 1 and needle in exc.value.problems[0], exc.value.problems


def test_mujoco_refuses_a_model_it_cannot_rebuild(tmp_path):
    """A rigid model not read from a file, or whose file changed since, is refused in one line."""
    arm = robots.three_link_arm()
    pi = np.array(arm.pi)
    pi[0] *= 1.1
    plant = FlexibleJointPlant(arm.with_pi(pi).rigid_model(0.1), K=1e4)
    with pytest.raises(ValueError, match="plant.robot: MuJoCo builds a robot from its URDF or MJCF file"):
        MujocoArm(plant)
    f = tmp_path / "arm.urdf"
    f.write_text(robots.THREE_LINK_URDF.read_text())
    plant = FlexibleJointPlant(load_urdf(f).rigid_model(0.1), K=1e4)
    f.write_text(f.read_text().replace('mass value="2.0"', 'mass value="2.5"'))
    with pytest.raises(ValueError, match="plant.robot.urdf: arm.urdf changed since the robot was read") as exc:
        MujocoArm(plant)
    assert "\n" not in str(exc.value)
