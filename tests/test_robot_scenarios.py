"""Scenarios on URDF robots: plant.robot (packaged names and URDF tables), base parameters, SRDF rotor
inertias, payloads on the last body, the packaged three-link-tracking and panda-flexible scenarios, the
n-joint run figure, and every bad input as one line naming its key."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio")

from flexjoint.models.robots import MOTOR_DEFAULTS, PANDA_FINGERS, THREE_LINK_URDF  # noqa: E402
from flexjoint.scenarios.schema import (ScenarioError, all_packaged, build, load, packaged,  # noqa: E402
                                        packaged_data, payload_pi, robot_scenarios, set_path)

try:
    from flexjoint.models.robots import panda_urdf
    PANDA = panda_urdf()
except ImportError:                                  # pragma: no cover - example-robot-data missing
    PANDA = None
needs_panda = pytest.mark.skipif(PANDA is None, reason="needs example-robot-data")

REF3 = {"kind": "sines", "amplitude": 0.05, "omega": 3.0}


def scen(robot="three-link", T=0.05, **plant):
    return {"plant": {"robot": robot, **plant}, "reference": dict(REF3), "simulation": {"T": T, "dt": 1e-4}}


def problems(data, base_dir=None):
    with pytest.raises(ScenarioError) as ei:
        build(data, base_dir=base_dir)
    return ei.value.problems


def rms_all(r):
    return float(np.sqrt(np.mean(np.sum(r.e ** 2, axis=1))))


# ---- the schema -----------------------------------------------------------------------------------------
def test_packaged_robots_build_with_their_motor_defaults():
    for name, n in (("two-link-urdf", 2), ("three-link", 3)) + ((("panda", 7),) if PANDA else ()):
        ref = dict(REF3) if n != 7 else {"kind": "sines", "amplitude": 0.01, "omega": 1.0,
                                         "offset": [0, -0.785, 0, -2.356, 0, 1.571, 0.785]}
        ini = {"q": ref["offset"]} if n == 7 else {}       # on the reference: the rule's torque check passes
        sc = build({"plant": {"robot": name}, "reference": ref, "initial": ini, "simulation": {"T": 0.05}})
        assert sc.plant.n == n and sc.arm.n == n
        assert sc.plant.J == MOTOR_DEFAULTS[name].J and sc.plant.K == MOTOR_DEFAULTS[name].K
        assert sc.plant.rigid.kind == 2 or len(sc.plant.rigid.P) < 10 * n       # base parameters by default
        assert sc.x0.shape == (4 * n,)
        d = sc.as_dict()["plant"]
        assert "P" not in d and d["robot"] == name          # the dump leaves out the two-link P
        assert build(sc.as_dict()).plant == sc.plant          # and builds the same plant again


def test_two_link_default_is_unchanged():
    sc = build({"reference": dict(REF3)})
    assert sc.plant.rigid.name == "two-link (section 6)" and sc.plant.rigid.P == (2.90, 0.76, 0.87, 3.04, 0.87)
    assert sc.arm is None and "base_parameters" not in sc.as_dict()["plant"]
    assert problems({"plant": {"base_parameters": True}, "reference": dict(REF3)}) == [
        "plant.base_parameters: only for URDF robots; the closed-form 'two-link' arm's five parameters already "
        "are its base parameters"]


def test_urdf_table_relative_path_and_locked_joints(tmp_path):
    sub = tmp_path / "sc"
    (sub / "robots").mkdir(parents=True)
    shutil.copy(THREE_LINK_URDF, sub / "robots" / "arm.urdf")
    f = sub / "s.toml"
    f.write_text('[plant]\nrobot = { urdf = "robots/arm.urdf" }\nJ = [0.1, 0.2, 0.3]\nstiffness = 5000.0\n'
                 '[reference]\nkind = "sines"\namplitude = 0.05\nomega = 3.0\n[simulation]\nT = 0.05\n')
    sc = load(f)
    assert sc.plant.n == 3 and sc.plant.J == (0.1, 0.2, 0.3) and sc.plant.K == (5000.0,) * 3
    lk = build(scen({"urdf": "robots/arm.urdf", "locked": ["joint3"]}), base_dir=sub)
    assert lk.plant.n == 2 and lk.arm.joint_names == ("joint1", "joint2")
    # locking the last joint merges link 3 into link 2: the total mass stays
    assert np.isclose(sum(lk.arm.pi[::10]), sum(sc.arm.pi[::10]))


def test_base_parameters_on_and_off_give_the_same_M():
    full = build(scen(base_parameters=False)).plant.rigid
    base = build(scen(robot={"urdf": str(THREE_LINK_URDF), "base_parameters": True})).plant.rigid
    assert len(full.P) == 30 and len(base.P) < 30
    rng = np.random.default_rng(1)
    for _ in range(3):
        q = rng.uniform(-np.pi, np.pi, 3)
        np.testing.assert_allclose(base.M(q), full.M(q), rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(base.G(q), full.G(q), rtol=1e-10, atol=1e-10)


SRDF = """<?xml version="1.0"?>
<robot name="three_link_planar">
  <rotor_params>
    <joint name="joint1" mass="{i1}" gear_ratio="{r1}"/>
    <joint name="joint2" mass="{i2}" gear_ratio="{r2}"/>
    <joint name="joint3" mass="{i3}" gear_ratio="{r3}"/>
  </rotor_params>
</robot>
"""


def test_srdf_rotor_inertias(tmp_path):
    (tmp_path / "arm.srdf").write_text(SRDF.format(i1=1e-4, r1=100, i2=2e-5, r2=120, i3=5e-6, r3=50))
    sc = build(scen({"urdf": str(THREE_LINK_URDF), "srdf": "arm.srdf"}), base_dir=tmp_path)
    np.testing.assert_allclose(sc.plant.J, [1e-4 * 100 ** 2, 2e-5 * 120 ** 2, 5e-6 * 50 ** 2], rtol=1e-12)
    (tmp_path / "bad.srdf").write_text(SRDF.format(i1=1e-4, r1=100, i2=2e-5, r2=120, i3=0, r3=50))
    lines = problems(scen({"urdf": str(THREE_LINK_URDF), "srdf": "bad.srdf"}), base_dir=tmp_path)
    assert len(lines) == 1 and lines[0].startswith("plant.robot.srdf: joint 'joint3' gets J")
    lines = problems(scen({"urdf": str(THREE_LINK_URDF), "srdf": "arm.srdf"}, J=0.1), base_dir=tmp_path)
    assert lines == ["plant.J: plant.robot.srdf gives the motor inertias; give one of them"]


@pytest.mark.parametrize("base", [False, True])
def test_payload_on_the_last_body(base):
    m_p, c = 1.5, [0.3, 0.02, -0.01]
    data = scen(base_parameters=base, changes=[{"t": 0.02, "payload": m_p, "payload_offset": c}])
    sc = build(data)
    arm = sc.arm
    # independent check: Pinocchio's own inertia of a point mass at c, in the same parameter order
    point = pin.Inertia(m_p, np.array(c), np.zeros((3, 3))).toDynamicParameters()
    want = np.array(arm.pi)
    want[-10:] += point
    np.testing.assert_allclose(payload_pi(arm.pi, m_p, c), want, rtol=1e-13, atol=1e-15)
    t, changed = sc.plant_changes[0]
    assert t == 0.02
    if base:
        from flexjoint.models.base_params import base_parameters
        np.testing.assert_allclose(changed.rigid.P, base_parameters(arm).reduce(want), rtol=1e-10, atol=1e-12)
    else:
        np.testing.assert_allclose(changed.rigid.P, want, rtol=1e-13, atol=1e-15)
        np.testing.assert_array_equal(changed.rigid.P[:-10], arm.pi[:-10])   # only the last body changes
    q = np.array([0.3, -0.2, 0.5])
    assert changed.rigid.G(q)[0] != pytest.approx(sc.plant.rigid.G(q)[0])


def test_nominal_and_p_hat0_scale_sized_by_n():
    data = scen()
    data["controller"] = {"kind": "ra-oftc", "P_hat0_scale": 0.8, "nominal": {"J": [0.12, 0.1, 0.1],
                                                                              "stiffness": 8000.0},
                          "gains": {"Ks": 20.0}}
    sc = build(data)
    assert sc.nominal.J == (0.12, 0.1, 0.1) and sc.nominal.K == (8000.0,) * 3
    assert sc.nominal.rigid.P == sc.plant.rigid.P
    np.testing.assert_allclose(sc.controller.P_hat0, np.asarray(sc.plant.rigid.P) * 0.8)


BAD_PRISMATIC = """<?xml version="1.0"?>
<robot name="slider">
  <link name="base"/>
  <joint name="slide" type="prismatic">
    <parent link="base"/><child link="l1"/><axis xyz="1 0 0"/>
    <limit lower="-1" upper="1" effort="10" velocity="1"/>
  </joint>
  <link name="l1"><inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>
</robot>
"""


def test_bad_inputs_one_line_each(tmp_path):
    (tmp_path / "slider.urdf").write_text(BAD_PRISMATIC)
    cases = [
        (scen({"urdf": "nope.urdf"}), "plant.robot.urdf: no such file '" + str(tmp_path / "nope.urdf") + "'"),
        (scen({"urdf": "slider.urdf"}), "plant.robot.urdf: joint 'slide' is a prismatic joint"),
        (scen(J=[0.1, 0.1]), "plant.J: needs 1 or 3 entries, got [0.1, 0.1]"),
        (scen("four-link"), "plant.robot: must be one of two-link, two-link-urdf, three-link, panda or a table"),
        (scen(stiffness=[1e4, -1.0, 1e4]), "plant.stiffness: must be positive"),
        (scen(P=[1.0, 2.0]), "plant.P: not for a URDF robot; the URDF gives the inertial parameters"),
        (scen({"urdf": str(THREE_LINK_URDF), "locked": ["elbow"]}), "plant.robot.locked: no joint named 'elbow'"),
        (scen({"urdf": str(THREE_LINK_URDF), "colour": "red"}), "plant.robot.colour: unknown key; allowed here: "
                                                               "base_parameters, gravity, locked, mjcf, srdf, urdf"),
        (scen(changes=[{"t": 1.0, "P": [1.0]}]), "plant.changes[0].P: not for a URDF robot"),
        (scen(changes=[{"t": 1.0, "payload": 1.0, "link_lengths": [1.0, 1.0]}]),
         "plant.changes[0].link_lengths: only for the closed-form 'two-link' arm"),
        (scen(changes=[{"t": 1.0, "payload": 1.0, "payload_offset": [0.0, 1.0]}]),
         "plant.changes[0].payload_offset: needs 1 or 3 entries"),
        (scen(changes=[{"t": 1.0, "payload": -1.0}]), "plant.changes[0].payload: must be >= 0 kg, got -1"),
        ({**scen(), "controller": {"nominal": {"P": [1.0]}}}, "controller.nominal.P: not for a URDF robot"),
        (scen(base_parameters=True, robot={"urdf": str(THREE_LINK_URDF), "base_parameters": False}),
         "plant.base_parameters: differs from plant.robot.base_parameters"),
    ]
    if PANDA is not None:
        cases.append((scen({"urdf": str(PANDA)}), "plant.robot.urdf: joint 'panda_finger_joint1' is a prismatic"))
    for data, start in cases:
        lines = problems(data, base_dir=tmp_path)
        assert len(lines) == 1, lines
        assert lines[0].startswith(start), (lines[0], start)


def test_bad_input_from_the_cli_exits_2_and_writes_nothing(tmp_path, capsys):
    from flexjoint.cli.main import main
    f = tmp_path / "bad.toml"
    f.write_text('[plant]\nrobot = { urdf = "missing.urdf" }\n[reference]\nkind = "sines"\namplitude = 0.1\n'
                 'omega = 1.0\n')
    out = tmp_path / "out"
    assert main(["run", str(f), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"flexjoint: error: plant.robot.urdf: no such file '{tmp_path / 'missing.urdf'}'"]
    assert not out.exists()
    assert main(["run", "three-link-tracking", "--out", str(out), "--set", "plant.J=[0.1, 0.1]"]) == 2
    assert capsys.readouterr().err.strip() == ("flexjoint: error: plant.J: needs 1 or 3 entries, got [0.1, 0.1]")
    assert not out.exists()


# ---- the packaged scenarios -----------------------------------------------------------------------------
def test_packaged_robot_scenarios_are_listed_apart(capsys):
    assert robot_scenarios() == ["panda-flexible", "three-link-tracking"]
    assert not set(robot_scenarios()) & set(packaged())              # packaged(): the two-link arm's
    assert set(all_packaged()) == set(packaged()) | set(robot_scenarios())
    assert load("three-link-tracking").plant.n == 3
    from flexjoint.cli.main import main
    assert main(["scenarios"]) == 0
    listed = [ln.split()[0] for ln in capsys.readouterr().out.splitlines()]
    assert listed == packaged() + robot_scenarios()


@pytest.mark.parametrize("name", ["three-link-tracking", pytest.param("panda-flexible", marks=needs_panda)])
def test_reference_within_the_urdf_limits(name):
    sc = build(packaged_data(name))
    lo, hi = np.array(sc.arm.lower), np.array(sc.arm.upper)
    margin = 0.25                                  # rad, at least, from every limit over the whole run
    for t in np.linspace(0.0, sc.model.simulation.T, 601):
        qd = sc.reference(t)[0]
        assert np.all(qd >= lo + margin) and np.all(qd <= hi - margin), (t, qd)
    assert np.all(sc.x0[:sc.plant.n] >= lo + margin) and np.all(sc.x0[:sc.plant.n] <= hi - margin)
    np.testing.assert_allclose(sc.reference(0.0)[0], sc.x0[:sc.plant.n], atol=1e-12)  # starts on the reference


def test_three_link_tracking_tracks():
    from flexjoint import simulate
    sc = build(packaged_data("three-link-tracking"))
    r = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, **sc.simulate_kwargs())
    # measured: RMS(e) 7.9e-5 rad, max |u| 72.3 Nm (joint 1), at the design rule's gains; section 6's diverge
    assert rms_all(r) < 1.6e-4
    assert float(np.abs(r.u).max()) < 100.0
    from flexjoint import RAOFTC
    from flexjoint.simulation.result import DivergenceError
    sc = build(set_path(packaged_data("three-link-tracking"), "simulation.T", 0.5))
    with pytest.raises(DivergenceError):
        simulate(sc.plant, RAOFTC.section6(), sc.reference, sc.disturbance, **sc.simulate_kwargs())


@needs_panda
def test_flexjoint_run_panda_flexible(tmp_path, capsys):
    """The one full-length Panda run: exit 0, metrics per joint, RMS(e) within 2x of the measured value,
    one error panel and one torque panel per joint."""
    from PIL import Image

    from flexjoint.cli.main import main
    out = tmp_path / "panda"
    assert main(["run", "panda-flexible", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    for i in range(1, 8):
        assert f"rms[{i}]" in printed and f"max_torque[{i}]" in printed and f"adjusting_time[{i}]" in printed
    m = json.loads((out / "metrics.json").read_text())["metrics"]
    # measured: RMS(e) 5.1e-5 rad (the design rule's gains); max |u| 21.7 Nm (joint 4), under the effort limits
    assert m["rms[all]"] < 1.0e-4
    effort = [87.0] * 4 + [12.0] * 3
    assert all(m[f"max_torque[{i + 1}]"] < effort[i] for i in range(7))
    png = Image.open(out / "run.png")
    assert png.info["flexjoint-panels"] == "e:7 u:7"


def test_joint_grid_figure_has_one_panel_per_joint():
    from types import SimpleNamespace

    import matplotlib.pyplot as plt

    from flexjoint.report.figures import joint_grid_figure
    for n in (3, 7):
        t = np.linspace(0, 1, 50)
        r = SimpleNamespace(n=n, t=t, e=np.outer(t, np.arange(n)), u=np.outer(t, np.ones(n)))
        fig = joint_grid_figure(r, "x", [f"j{i}" for i in range(n)])
        titles = [ax.get_title() for ax in fig.axes]
        assert len(fig.axes) == 2 * n
        assert sum(s.startswith("tracking error") for s in titles) == n
        assert sum(s.startswith("torque") for s in titles) == n
        plt.close(fig)
