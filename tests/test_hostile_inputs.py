"""Hostile inputs, round two, and a newcomer's first hour: impossible robots refused at load in one line that
names the link or the joint (and nothing of Pinocchio's C++ on stderr), a failed call that leaves every object
bit-identical to a twin that never saw it, strict types, strict JSON, Ctrl-C as one line and exit 130, a
refusal before any work for runs too large, and the command line's help and "did you mean".

Cheap by design: the URDF checks run before any compilation, the Controller checks reuse the compiled
RA-OFTC step of the paper's arm, the CLI checks are refused before anything runs."""
from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from flexjoint import RAC, RAOFTC, Controller, FlexibleJointPlant, SimResult, simulate, two_link
from flexjoint.cli.main import build_parser, main
from flexjoint.scenarios.schema import ScenarioError, build, packaged_data, set_path
from flexjoint.simulation import section6_reference

PLANT = FlexibleJointPlant(two_link(), K=1e4)
REF = section6_reference()


@pytest.fixture(autouse=True)
def _in_tmp(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)


def cli(capsys, *args):
    try:
        rc = main([str(a) for a in args])
    except SystemExit as exc:
        rc = exc.code
    out, err = capsys.readouterr()
    shown = [ln.split("\r")[-1] for ln in err.split("\n")]      # what a terminal shows: a bar redraws with \r
    return rc, out, [ln for ln in shown if ln.strip()]


# ---- URDF robots: refused at load, one line naming the link or joint ----------------------------------------
URDF = """<?xml version="1.0"?>
<robot name="r">
  <link name="base"/>
  <joint name="j1" type="{jt}">
    <parent link="base"/><child link="l1"/>
    <origin xyz="{oxyz}" rpy="0 0 0"/>
    <axis xyz="{axis}"/>
    <limit lower="{lo}" upper="3" effort="100" velocity="{vel}"/>
  </joint>
  <link name="l1">
    <inertial>
      <origin xyz="0.5 0 0" rpy="0 0 0"/>
      <mass value="{m}"/>
      <inertia ixx="{ixx}" ixy="{ixy}" ixz="0" iyy="{iyy}" iyz="0" izz="{izz}"/>
    </inertial>
  </link>
</robot>
"""


def urdf_text(jt="revolute", oxyz="0 0 0", axis="0 -1 0", m="1.0", ixx="0.1", ixy="0", iyy="0.1", izz="0.1",
              lo="-3", vel="10"):
    return URDF.format(jt=jt, oxyz=oxyz, axis=axis, m=m, ixx=ixx, ixy=ixy, iyy=iyy, izz=izz, lo=lo, vel=vel)


BAD_URDFS = [
    (dict(ixx="-0.1"), r"link 'l1': the inertia tensor is not positive definite"),
    (dict(ixy="0.5"), r"link 'l1': the inertia tensor is not positive definite"),
    (dict(ixx="0.01", iyy="0.01", izz="0.1"), r"link 'l1': the inertia tensor breaks the triangle inequality"),
    (dict(m="0"), r"link 'l1': mass 0 with a non-zero inertia"),
    (dict(m="0", ixx="0", iyy="0", izz="0"), r"joint 'j1' moves no inertia"),
    (dict(m="-1"), r"link 'l1': mass -1 kg is negative"),
    (dict(m="nan"), r"link 'l1', <mass>: value=\"nan\" is not finite"),
    (dict(axis="0 0 0"), r"joint 'j1': the axis xyz=\"0 0 0\" is zero"),
    (dict(axis="nan 0 1"), r"joint 'j1', <axis>: xyz=\"nan 0 1\" is not finite"),
    (dict(oxyz="nan 0 0"), r"joint 'j1', <origin>: xyz=\"nan 0 0\" is not finite"),
    (dict(lo="5"), r"joint 'j1': limit lower = 5 is above upper = 3"),
    (dict(vel="-1"), r"joint 'j1': limit velocity = -1 is negative"),
    (dict(jt="planar"), r"joint 'j1' is a planar joint \(URDF type=\"planar\"\)"),
    (dict(jt="prismatic"), r"joint 'j1' is a prismatic joint \(URDF type=\"prismatic\"\)"),
    (dict(jt="hinge"), r"joint 'j1': type='hinge' is not a URDF joint type"),
    (dict(jt="fixed"), r"the robot has no joint that moves \(every joint is fixed\)"),
]
MALFORMED = [(b"", "r.urdf is empty"), (b"hello world", "r.urdf is not well-formed XML"),
             (bytes(range(256)), "r.urdf is not well-formed XML"),
             (urdf_text().encode()[:200], "r.urdf is not well-formed XML"),
             (b"<?xml version='1.0'?><model/>", "the root element is <model>, a URDF's is <robot>")]


def _robot_scenario(tmp_path, text: bytes) -> Path:
    (tmp_path / "r.urdf").write_bytes(text)
    f = tmp_path / "s.toml"
    f.write_text('[plant]\nrobot = { urdf = "r.urdf" }\n[reference]\nkind = "sines"\namplitude = 0.1\n'
                 'omega = 1.0\n[simulation]\nT = 0.05\n')
    return f


@pytest.mark.parametrize("edit, needle", BAD_URDFS + [(text, re.escape(n)) for text, n in MALFORMED])
def test_impossible_or_malformed_urdf_is_one_line_and_no_cpp_output(tmp_path, capfd, edit, needle):
    pytest.importorskip("pinocchio")
    text = urdf_text(**edit).encode() if isinstance(edit, dict) else edit
    f = _robot_scenario(tmp_path, text)
    rc = main(["run", str(f), "--out", str(tmp_path / "out")])
    out, err = capfd.readouterr()                        # file descriptors: Pinocchio's C++ would show here
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 2 and len(lines) == 1, err
    assert lines[0].startswith("flexjoint: error: plant.robot.urdf: ") and re.search(needle, lines[0]), lines
    assert not (tmp_path / "out").exists()


def test_a_good_urdf_loads_and_the_python_api_refuses_the_same(tmp_path):
    pytest.importorskip("pinocchio")
    from flexjoint.models.urdf import load_urdf
    (tmp_path / "ok.urdf").write_text(urdf_text())
    assert load_urdf(tmp_path / "ok.urdf").n == 1
    (tmp_path / "bad.urdf").write_text(urdf_text(m="-2"))
    with pytest.raises(ValueError, match=r"^urdf: bad.urdf: link 'l1': mass -2 kg is negative"):
        load_urdf(tmp_path / "bad.urdf")


# ---- scenarios: the right line only, every problem at once ------------------------------------------------
@pytest.mark.parametrize("robot, needle", [
    ({"urdf": "nope.urdf"}, "plant.robot.urdf: no such file"),
    ({"urdf": "THREE", "locked": ["elbow"]}, "plant.robot.locked: no joint named 'elbow'"),
])
def test_a_robot_problem_is_the_only_line(tmp_path, robot, needle):
    pytest.importorskip("pinocchio")
    from flexjoint.models.robots import THREE_LINK_URDF
    data = packaged_data("three-link-tracking")              # its vectors have 3 entries
    robot = {k: (str(THREE_LINK_URDF) if v == "THREE" else v) for k, v in robot.items()}
    data = set_path(set_path(data, "plant.robot", robot), "initial.q", [0.1, 0.0, 0.0])
    with pytest.raises(ScenarioError) as ei:
        build(data, base_dir=tmp_path)
    assert len(ei.value.problems) == 1 and ei.value.problems[0].startswith(needle), ei.value.problems


def test_a_missing_extra_is_one_line_with_an_install_that_works_in_a_checkout(monkeypatch):
    import sys
    from flexjoint.scenarios import schema
    monkeypatch.setitem(sys.modules, "pinocchio", None)        # import pinocchio now raises ImportError
    schema._load_arm.cache_clear()
    schema._packaged_arm.cache_clear()
    data = set_path(packaged_data("three-link-tracking"), "initial.q", [0.1, 0.0, 0.0])
    with pytest.raises(ScenarioError) as ei:
        build(data)
    assert len(ei.value.problems) == 1, ei.value.problems
    assert "pip install -e '.[robots]'" in ei.value.problems[0]
    schema._packaged_arm.cache_clear()


def test_every_problem_of_a_file_at_once_across_the_stages():
    d = set_path(set_path(packaged_data("paper"), "plant.stiffnes", 3.0), "controller.gains.Ks", [80, -1])
    d = set_path(d, "simulation.T", "3")
    with pytest.raises(ScenarioError) as ei:
        build(d)
    p = ei.value.problems
    assert len(p) == 3, p
    assert p[0].startswith("plant.stiffnes: unknown key") and p[1].startswith("simulation.T: input should be")
    assert p[2] == "controller.gains.Ks: must be positive definite, got [80, -1]"
    # a removed key's own consequences are not reported twice; a missing required key stops after the types
    d = set_path(packaged_data("paper"), "plant.P", [float("nan"), 0.76, 0.87, 3.04, 0.87])
    with pytest.raises(ScenarioError) as ei:
        build(d)
    assert ei.value.problems == ["plant.P[0]: must be a finite number, got nan"]


def test_a_spring_too_soft_to_hold_the_arm_is_refused_at_load(capsys, tmp_path):
    rc, out, err = cli(capsys, "run", "paper", "--set", "plant.stiffness=1e-300", "--out", tmp_path / "x")
    assert rc == 2 and len(err) == 1, err
    assert err[0].startswith("flexjoint: error: plant.stiffness: 1e-300 Nm/rad cannot hold the arm against gravity")
    assert not (tmp_path / "x").exists()
    with pytest.raises(ValueError, match="^plant.stiffness: 1e-300 Nm/rad cannot hold"):
        FlexibleJointPlant(two_link(), K=1e-300).rest_state(np.zeros(2))


# ---- simulate(): strict argument types, before anything runs ----------------------------------------------
@pytest.mark.parametrize("kw, name", [
    (dict(control_rate="1000"), "control_rate"), (dict(control_rate=True), "control_rate"),
    (dict(dt="1e-4"), "dt"), (dict(T="0.1"), "T"), (dict(T=1 + 2j), "T"), (dict(record_every="5"), "record_every"),
    (dict(rtol="1e-6"), "rtol"), (dict(physics=3), "physics"),
])
def test_simulate_refuses_wrong_types_naming_the_argument(kw, name):
    with pytest.raises(TypeError, match=f"^{name}: must be") as ei:
        simulate(PLANT, RAOFTC.section6(), REF, None, **{"T": 0.1, **kw})
    assert isinstance(ei.value, ValueError)                   # the CLI's one line catches it too


@pytest.mark.parametrize("args, name", [
    ((None, RAOFTC.section6(), REF), "plant"), ((PLANT, "ra-oftc", REF), "controller"), ((PLANT, RAOFTC.section6(), None), "reference"),
])
def test_simulate_refuses_wrong_objects(args, name):
    with pytest.raises(ValueError, match=f"^{name}: "):
        simulate(*args, T=0.1)


# ---- Controller: checked first, never poisoned ------------------------------------------------------------
def fresh(spec=None, reference=REF):
    c = Controller(spec or RAOFTC.section6(reading="implementable"), PLANT, reference)
    x = PLANT.rest_state(np.zeros(2))
    kw = dict(q_d=REF(0.0)[0], q_d_dot=REF(0.0)[1], q_d_ddot=REF(0.0)[2]) if reference is None else {}
    c.reset(0.0, x[:2], x[2:4], **kw)
    return c, x


def snapshot(c):
    return c.state.copy(), c.u, {k: v.copy() for k, v in c.signals.items()}, c.t


def same(c, snap):
    np.testing.assert_array_equal(c.state, snap[0])
    np.testing.assert_array_equal(c.u, snap[1])
    for k in snap[2]:
        np.testing.assert_array_equal(c.signals[k], snap[2][k])
    assert c.t == snap[3]


def twin_agrees(c, twin, t, x, **kw):
    """The next valid call returns what the twin that never saw the bad calls returns."""
    q = x[:2] + 1e-4
    a = c.step(t, q, x[2:4], 1e-4, **kw).copy()
    b = twin.step(t, q, x[2:4], 1e-4, **kw).copy()
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(c.state, twin.state)


def test_bad_out_is_checked_first_and_names_out():
    c, x = fresh()
    twin, _ = fresh()
    ro = np.zeros(2)
    ro.flags.writeable = False
    for out in (np.zeros(3), np.zeros((2, 1)), ro, np.zeros(2, dtype=int), np.zeros(2, dtype=np.float32), [0.0, 0.0]):
        snap = snapshot(c)
        with pytest.raises(ValueError, match="^out: must be a writable float64 array of shape \\(2,\\)"):
            c.step(0.0, x[:2], x[2:4], 1e-4, out=out)
        same(c, snap)
    twin_agrees(c, twin, 0.0, x)                              # t = 0 was not consumed by the refused calls
    out = np.zeros(2)
    assert c.step(1e-4, x[:2], x[2:4], 1e-4, out=out) is out


def test_absurd_finite_inputs_are_refused_and_the_state_never_poisoned():
    c, x = fresh()
    twin, _ = fresh()
    for kw, name in ((dict(q=np.array([1e150, 0.0])), "q"), (dict(theta=np.array([0.0, -1e7])), "theta")):
        snap = snapshot(c)
        args = {**dict(t=0.0, q=x[:2], theta=x[2:4], dt=1e-4), **kw}
        with pytest.raises(ValueError, match=f"^{name}: must be within \\+-1e\\+06"):
            c.step(**args)
        same(c, snap)
    online, _ = fresh(reference=None)
    twin_online, _ = fresh(reference=None)
    qd, qdd, qddd = REF(0.0)
    with pytest.raises(ValueError, match="^q_d: must be within"):
        online.step(0.0, x[:2], x[2:4], 1e-4, q_d=np.array([1e300, 0.0]), q_d_dot=qdd, q_d_ddot=qddd)
    twin_agrees(online, twin_online, 0.0, x, q_d=qd, q_d_dot=qdd, q_d_ddot=qddd)
    # a sample whose torque is not finite (an estimate set near overflow) is undone, not kept
    big = c.state.copy()
    big[4:9] = 1e307
    c.set_state(big)
    twin.set_state(big)
    snap = snapshot(c)
    with pytest.raises(ValueError, match="^(dt|q|theta): the law's torque or state is not finite"):
        c.step(0.0, x[:2] + 0.5, x[2:4], 1e-4)
    same(c, snap)
    ok = c.state.copy()
    ok[4:9] = PLANT.rigid.P
    c.set_state(ok)
    twin.set_state(ok)
    twin_agrees(c, twin, 0.0, x)


def test_dt_beyond_the_stable_period_is_refused_with_the_limit():
    c, x = fresh()
    for dt in (1.0, 0.1, 2.5e-3):
        snap = snapshot(c)
        with pytest.raises(ValueError, match=r"^dt: .* beyond the stability limit of the law's filters under the "
                                             r"euler rule \(2 ms = 2 / A, A = 1000 1/s\).*1.51 ms"):
            c.step(0.0, x[:2], x[2:4], dt)
        same(c, snap)
    c.step(0.0, x[:2], x[2:4], 1e-3)                          # 1 kHz is fine


def test_one_timing_rule_and_one_reference_rule():
    c, x = fresh()
    twin, _ = fresh()
    for cc in (c, twin):
        cc.step(0.0, x[:2], x[2:4], 1e-3)
    snap = snapshot(c)
    for t in (2e-3, 5e-4, 1.5e-3):                            # the last step held its torque over [0, 1 ms)
        with pytest.raises(ValueError, match=r"^t: the last step held its torque over \[0.0, 0.001\) s"):
            c.step(t, x[:2], x[2:4], 1e-3)
        same(c, snap)
    with pytest.raises(ValueError, match="^q_d: this Controller follows its bound reference"):
        c.step(1e-3, x[:2], x[2:4], 1e-3, q_d=np.zeros(2), q_d_dot=np.zeros(2), q_d_ddot=np.zeros(2))
    with pytest.raises(ValueError, match="^q_d_ddot: this Controller follows its bound reference"):
        c.step(1e-3, x[:2], x[2:4], 1e-3, q_d_ddot=np.zeros(2))
    same(c, snap)
    twin_agrees(c, twin, 1e-3, x)
    with pytest.raises(ValueError, match="^q_d: this Controller follows its bound reference"):
        c.derivative(0.0, c.state, x[:2], x[2:4], q_d=np.zeros(2), q_d_dot=np.zeros(2), q_d_ddot=np.zeros(2))


@pytest.mark.parametrize("kw, name", [
    (dict(t="0.1"), "t"), (dict(dt="1e-4"), "dt"), (dict(dt=True), "dt"), (dict(t=1j), "t"),
    (dict(q=np.array([1 + 1j, 0.0])), "q"), (dict(q=["0", "0"]), "q"), (dict(theta=[None, 0.0]), "theta"),
])
def test_controller_arguments_of_the_wrong_type(kw, name):
    c, x = fresh()
    snap = snapshot(c)
    args = {**dict(t=0.0, q=x[:2], theta=x[2:4], dt=1e-4), **kw}
    with pytest.raises(TypeError, match=f"^{name}: must be") as ei:
        c.step(**args)
    assert isinstance(ei.value, ValueError)
    same(c, snap)


def test_complex_online_reference_is_refused():
    c, x = fresh(reference=None)
    qd, qdd, qddd = REF(0.0)
    with pytest.raises(TypeError, match="^q_d: must be 2 real numbers"):
        c.step(0.0, x[:2], x[2:4], 1e-4, q_d=qd + 1j, q_d_dot=qdd, q_d_ddot=qddd)


@pytest.mark.parametrize("args, name", [((RAOFTC.section6(), None), "plant"), ((RAOFTC.section6(), "two-link"), "plant"),
                                        (("ra-oftc", PLANT), "controller"), ((RAC.section6(), PLANT, 3.0), "reference")])
def test_controller_constructor_names_the_argument(args, name):
    with pytest.raises(ValueError, match=f"^{name}: "):
        Controller(*args)


# ---- results: strict JSON, a short repr, documented exports ------------------------------------------------
def _tiny_result(settings):
    n, R = 2, 3
    return SimResult(np.arange(R) * 0.1, np.zeros((R, 8 + 4 + 5 + 3)), np.zeros((R, n)), np.zeros((R, n)),
                     np.zeros((R, n)), {"s": np.zeros((R, n))}, n, 5, "RA-OFTC", settings, "ra-oftc")


def test_signals_npz_settings_are_strict_json(tmp_path):
    r = _tiny_result({"actuators": {"torque_limit": math.inf, "rate_limit": [math.inf, 1.0]}, "x": math.nan})
    r.to_npz(tmp_path / "s.npz")
    d = np.load(tmp_path / "s.npz")
    doc = json.loads(str(d["settings"]), parse_constant=lambda c: pytest.fail(f"bare {c}"))
    assert doc["actuators"] == {"torque_limit": None, "rate_limit": [None, 1.0]}
    assert SimResult.from_npz(tmp_path / "s.npz").settings["x"] is None


def test_result_repr_is_one_short_line_and_the_exports_are_documented():
    r = _tiny_result({})
    text = repr(r)
    assert "\n" not in text and len(text) < 200 and "RA-OFTC" in text and "3 samples" in text
    assert str(r) == text
    for m in (SimResult.to_pandas, SimResult.to_csv, SimResult.to_npz, SimResult.columns):
        assert m.__doc__ and len(m.__doc__.split()) > 8
    assert list(r.columns())[:3] == ["t", "q[1]", "q[2]"]    # joints count from 1, as the metrics (rms[1])


def test_top_level_names_a_newcomer_reaches_for():
    import flexjoint
    for name in ("Sampled", "Sensors", "Actuators", "PDGravity", "SpongComposite", "FeedbackLinearisation",
                 "run_scenario", "load_scenario", "__version__"):
        assert hasattr(flexjoint, name), name
    assert flexjoint.load_scenario("paper", {"plant.stiffness": 3000.0}).plant.K == (3000.0, 3000.0)
    with pytest.raises(ValueError, match="^scenario: no such file or packaged scenario 'papr'"):
        flexjoint.run_scenario("papr")


# ---- the command line --------------------------------------------------------------------------------------
def test_version(capsys):
    import flexjoint
    rc, out, err = cli(capsys, "--version")
    assert rc == 0 and out.strip() == f"flexjoint {flexjoint.__version__}"


@pytest.mark.parametrize("args, hint", [
    (("run", "paper", "--stiffnes", "3000", "--out", "X"), "did you mean --set plant.stiffness=VALUE?"),
    (("paper", "--stifness", "3000"), "did you mean --stiffness?"),
    (("sweep", "paper", "--chunks", "3"), "did you mean --chunk?"),
    (("check", "paper", "--no-floqet"), "did you mean --no-floquet?"),
    (("run", "paper", "--contrl-rate", "10", "--out", "X"), "did you mean --control-rate?"),
])
def test_a_misspelled_flag_gets_did_you_mean(capsys, tmp_path, args, hint):
    rc, out, err = cli(capsys, *args)
    assert rc == 2 and len(err) == 1 and hint in err[0], err
    assert not any(tmp_path.iterdir())


def test_every_option_has_a_help_text_and_defaults_are_stated():
    p = build_parser()
    sub = next(a for a in p._actions if a.__class__.__name__ == "_SubParsersAction")
    missing = [f"{cmd} {a.option_strings or a.dest}" for cmd, sp in sub.choices.items() for a in sp._actions
               if a.help is None and a.dest != "help"]
    assert missing == []
    assert "(default results/studies)" in " ".join(sub.choices["study"].format_help().split())


def test_control_rate_without_mujoco_names_the_flag_and_the_scenario_key(capsys, tmp_path):
    rc, out, err = cli(capsys, "run", "paper", "--control-rate", "1000", "--out", tmp_path / "x")
    assert rc == 2 and len(err) == 1
    assert "--control-rate: only with --plant mujoco" in err[0] and "simulation.control_rate" in err[0]
    assert "Sampled(" not in err[0] and "control_rate:" not in err[0].replace("--control-rate:", "")


@pytest.mark.parametrize("cmd", ["run", "sweep", "compare", "simulate"])
def test_ctrl_c_is_one_line_and_exit_130(capsys, tmp_path, monkeypatch, cmd):
    import flexjoint.simulation as sim
    import flexjoint.studies.compare as cmp
    import flexjoint.studies.sweep as sw

    def interrupt(*a, **k):
        raise KeyboardInterrupt
    monkeypatch.setattr(sim, "simulate", interrupt)
    monkeypatch.setattr(sw, "_run_chunk", interrupt)
    monkeypatch.setattr(cmp, "run_chunk", interrupt)
    args = {"run": ["run", "paper", "--out", tmp_path / "r"], "simulate": ["simulate", "--out", tmp_path / "r"],
            "sweep": ["sweep", "paper", "--grid", "plant.stiffness=[3000.0, 1e4]", "--out", tmp_path / "s.parquet"],
            "compare": ["compare", "--scenarios", "paper", "--controllers", "rac", "--T", "0.1",
                        "--out", tmp_path / "c"]}[cmd]
    rc, out, err = cli(capsys, *args)
    assert rc == 130
    errors = [ln for ln in err if not ln.startswith("flexjoint run: ")]      # the run's banner comes first
    assert len(errors) == 1 and errors[0].startswith("flexjoint: interrupted; "), err
    assert ("rerun the same command to resume" in errors[0]) == (cmd in ("sweep", "compare"))
    assert not (tmp_path / "r").exists()


def test_metrics_print_rounded_with_units():
    from flexjoint.metrics.table1 import format_metrics
    from flexjoint.metrics.tracking import NotMet
    lines = format_metrics({"rms[3]": 4.981817905758917e-05, "max_torque[1]": 661.7123, "adjusting_time[2]": 0.35861,
                            "recovery_time[1]": NotMet("never back in the band")})
    assert lines == ["rms[3]                     4.982e-05 rad", "max_torque[1]              661.7 Nm",
                     "adjusting_time[2]          0.3586 s", "recovery_time[1]           not met (never back in the band)"]


# ---- compare, its page and its league; plots -------------------------------------------------------------
def test_compare_too_large_is_refused_before_any_work(capsys, tmp_path):
    rc, out, err = cli(capsys, "compare", "--T", "1e9", "--out", tmp_path / "c", "--quiet")
    assert rc == 2 and len(err) == 1, err
    assert re.match(r"flexjoint: error: --T: T = 1e\+09 s at dt = 0.0001 s is 1e\+13 RK4 steps", err[0]), err
    assert list(tmp_path.iterdir()) == []


def _made_up_league():
    import pandas as pd
    from flexjoint.studies.compare import METRICS, league_table, scenario
    rows = []
    for c, v in {"a": 1.0, "b": 2.0}.items():
        rows.append({"scenario": "paper", "controller": c, "title": c.upper(),
                     **{m: v for m, _, _ in METRICS}, "diverged": False, "t_diverged": np.nan,
                     "diverged_signal": "", "error": "" if c == "a" else "refused: |x| too big"})
    df = pd.DataFrame(rows)
    lg, ov = league_table(df, ["a", "b"], [scenario("paper")])
    return df, lg, ov, [scenario("paper")]


def test_league_markdown_tables_have_as_many_cells_as_delimiters():
    """Every row of every table of league.md (header, delimiter, rows) has the same number of cells: a '|' in a
    label ('max |e|') or in an outcome is escaped."""
    from flexjoint.studies.compare import league_markdown
    df, lg, ov, scs = _made_up_league()
    md = league_markdown(lg, ov, scs, T=3.0)
    tables, cur = [], []
    for ln in md.splitlines() + [""]:
        if ln.startswith("|"):
            cur.append(ln)
        elif cur:
            tables.append(cur)
            cur = []
    assert len(tables) == 2
    for table in tables:
        widths = {len(re.split(r"(?<!\\)\|", ln.strip())) for ln in table}
        assert len(widths) == 1, table
    assert any("max \\|e\\| after the transient" in ln for ln in tables[1])
    assert "refused: refused: \\|x\\| too big" in md


def test_compare_page_fits_a_phone_and_survives_every_run_refused():
    from flexjoint.report.compare_html import compare_html
    df, lg, ov, scs = _made_up_league()
    page = compare_html(lg, ov, df, scs, T=3.0)              # no trace_t column: every run without a trace
    assert '<meta name="viewport" content="width=device-width, initial-scale=1">' in page
    assert "@media (max-width: 760px)" in page and page.count("<div class=scroll><table>") >= 3


def test_trace_peak_at_t0_is_marked_off_the_axis_line():
    """A start-up spike at t = 0 (which decides the max |u| rank) gets a marker inside the plot, not on the axis."""
    import matplotlib.pyplot as plt
    import pandas as pd
    from flexjoint.report import compare_html as ch
    t = np.linspace(0.0, 1.0, 201)
    u = np.sin(2 * np.pi * t)
    u[0] = 60.0                                              # the spike, at t = 0
    runs = pd.DataFrame([{"scenario": "paper", "controller": "a", "trace_t": t.tolist(),
                          "trace_e[1]": (0.01 * u).tolist(), "trace_u[1]": u.tolist(), "diverged": False,
                          "t_diverged": np.nan, "error": ""}])
    from flexjoint.studies.compare import scenario
    seen = {}
    real = plt.Figure.savefig

    def keep(fig, *a, **k):
        seen["fig"] = fig
        return real(fig, *a, **k)
    try:
        plt.Figure.savefig = keep
        ch.trace_figure(runs, scenario("paper"), ["a"], {"a": "#1f77b4"}, {"a": "A"})
    finally:
        plt.Figure.savefig = real
    axu = seen["fig"].axes[1]
    assert axu.get_xlim()[0] < 0                              # a margin left of t = 0
    marks = [ln for ln in axu.lines if ln.get_marker() in ("v", "^")]
    assert marks and marks[0].get_xdata()[0] == 0.0 and not marks[0].get_clip_on()


def test_plot_of_an_all_refused_sweep_says_so(capsys, tmp_path):
    import pandas as pd
    pq = tmp_path / "s.parquet"
    pd.DataFrame({"run_id": ["a", "b"], "param:plant.stiffness": [1.0, 2.0], "diverged": [False, False],
                  "error": ["simulation.T: T = 1e+06 s ... the limit is", "simulation.T: T = 1e+06 s ..."]}
                 ).to_parquet(pq)
    rc, out, err = cli(capsys, "plot", pq)
    assert rc == 2 and len(err) == 1
    assert "every one of the 2 runs of this sweep was refused" in err[0] and "simulation.T: T = 1e+06" in err[0]
    assert not (tmp_path / "s.png").exists()


def test_diverged_marks_of_two_controllers_at_one_value_both_show(tmp_path):
    import matplotlib.pyplot as plt
    import pandas as pd
    from flexjoint.studies.plot import plot_sweep
    df = pd.DataFrame({"param:plant.stiffness": [100.0, 1e4, 100.0, 1e4],
                       "param:controller.kind": ["ra-oftc", "ra-oftc", "rac", "rac"],
                       "rms[all]": [np.nan, 0.01, np.nan, 0.02], "diverged": [True, False, True, False],
                       "error": ["", "", "", ""]})
    seen = {}
    real = plt.Figure.savefig

    def keep(fig, *a, **k):
        seen["fig"] = fig
        return real(fig, *a, **k)
    try:
        plt.Figure.savefig = keep
        plot_sweep(df, tmp_path / "s.png")
    finally:
        plt.Figure.savefig = real
    marks = [ln for ln in seen["fig"].axes[0].lines if "diverged" in str(ln.get_label())]
    assert len(marks) == 2
    (a, b) = marks
    assert a.get_marker() != b.get_marker() and a.get_markersize() > b.get_markersize()
    assert b.get_zorder() > a.get_zorder()                    # the smaller mark is drawn above the larger one


# ---- the MuJoCo plant: one size guard for its real cost, its disturbance in blocks, a progress bar ------------
@pytest.mark.parametrize("kw, needle", [
    (dict(T=3000.0, control_rate=1e4), r"3e\+07 controller samples .* a compiled loop of about [\d.]+ min"),
    (dict(T=30.0, control_rate=1e6), r"3e\+07 controller samples .* a compiled loop of about"),
])
def test_mujoco_runs_too_long_for_python_are_refused_before_the_loop(kw, needle, monkeypatch):
    import flexjoint.simulation.mujoco_plant as mp
    monkeypatch.setattr(mp, "disturbance_at", lambda *a: pytest.fail("built before the guard"))
    with pytest.raises(ValueError, match=needle + r".*the limit is 1e\+09 steps"):
        simulate(PLANT, RAC.section6(), REF, None, physics="mujoco", **kw)


def test_mujoco_cli_refuses_before_the_banner(capsys, tmp_path):
    rc, out, err = cli(capsys, "run", "paper", "--plant", "mujoco", "--set", "simulation.T=3000.0",
                       "--out", tmp_path / "m")
    assert rc == 2 and len(err) == 1 and "controller samples" in err[0], err
    assert not (tmp_path / "m").exists()


def test_mujoco_builds_no_table_of_every_step(monkeypatch):
    """At 1 MHz the loop once tabulated tau_d for every MuJoCo step before it started (4.47 GiB for a long run):
    the compiled loop evaluates the disturbance at each step itself, so nothing grows with the steps but the
    records the size guard counts."""
    pytest.importorskip("mujoco")
    import flexjoint.simulation.mujoco_plant as mp
    from flexjoint.simulation import section6_disturbance
    monkeypatch.setattr(mp, "disturbance_at", lambda *a: pytest.fail("a table of every step was built"))
    r = simulate(PLANT, RAC.section6(), REF, section6_disturbance(), T=0.002, physics="mujoco", control_rate=1e6,
                 record_every=100)
    assert len(r.t) == 2000 // 100 + 1 and np.all(np.isfinite(r.x))


# ---- an open-loop torque for simulate(), and the torque that was applied -----------------------------------
def test_replaying_the_applied_torque_reproduces_q():
    """A sampled-data run records the torque it held over each step (what was applied); fed back open loop,
    through the same engine or through the plant alone, it reproduces q to 1e-9 rad."""
    from flexjoint import OpenLoop, Sampled
    from flexjoint.simulation import section6_disturbance
    dist = section6_disturbance()
    T, dt = 0.2, 1e-4
    r1 = simulate(PLANT, RAOFTC.section6(), REF, dist, T=T, dt=dt, sampled=Sampled(rate=1 / dt))
    r2 = simulate(PLANT, OpenLoop((r1.t, r1.u), hold="zoh"), REF, dist, T=T, dt=dt, sampled=Sampled(rate=1 / dt))
    assert np.abs(r2.q - r1.q).max() < 1e-9 and np.abs(r2.theta - r1.theta).max() < 1e-9
    np.testing.assert_array_equal(r2.u, r1.u)                  # the replay records what it held: the same torque
    x = PLANT.rest_state(np.zeros(2))
    q = [x[:2]]
    for k in range(len(r1.t) - 1):                              # the plant alone, u and tau_d held over each step
        x = PLANT.step(x, r1.u[k], dt, r1.tau_d[k])
        q.append(x[:2])
    assert np.abs(np.array(q) - r1.q).max() < 1e-9


def test_a_continuous_run_records_the_mean_torque_each_step_applied():
    """u_applied[k] is RK4's quadrature of u over [t_k, t_k+1): (u1 + 2 u2 + 2 u3 + u4) / 6 of its stages, which
    is Simpson's rule, exact for a cubic u(t); with record_every = m it is the mean over the m steps."""
    from flexjoint import OpenLoop

    def f(t):                                                   # cubics, different per joint
        return [3.0 - 40.0 * t + 900.0 * t ** 2 - 2.0e4 * t ** 3, -1.0 + 7.0 * t + 5.0e3 * t ** 3]

    def F(t):                                                   # their integrals
        return np.array([3.0 * t - 20.0 * t ** 2 + 300.0 * t ** 3 - 5.0e3 * t ** 4, -t + 3.5 * t ** 2 + 1250.0 * t ** 4])
    T, dt = 0.05, 1e-3
    r = simulate(PLANT, OpenLoop(f), REF, None, T=T, dt=dt)
    exact = np.array([(F(b) - F(a)) / (b - a) for a, b in zip(r.t[:-1], r.t[1:])])
    np.testing.assert_allclose(r.u_applied[:-1], exact, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(r.u_applied[-1], r.u[-1])    # no interval after the last row: u there
    assert np.abs(r.u_applied[:-1] - r.u[:-1]).max() > 1e-2     # not the start-of-step torque
    r3 = simulate(PLANT, OpenLoop(f), REF, None, T=T, dt=dt, record_every=5)
    exact3 = np.array([(F(b) - F(a)) / (b - a) for a, b in zip(r3.t[:-1], r3.t[1:])])
    np.testing.assert_allclose(r3.u_applied[:-1], exact3, rtol=1e-12, atol=1e-12)
    cols = r3.columns()
    np.testing.assert_array_equal(cols["u_applied[2]"], r3.u_applied[:, 1])


def test_the_mean_hold_gives_back_a_quadratic_torque_from_its_means():
    """hold='mean' reads a table of means over [t_j, t_j+1): the torque it applies is the derivative of the
    not-a-knot cubic spline through their running integral, exact for a torque quadratic in t (its integral
    is a cubic), on a non-uniform grid, different per joint."""
    from flexjoint.controllers.open_loop import mean_torque
    t = np.cumsum(np.r_[0.0, np.random.default_rng(3).uniform(0.5e-3, 2e-3, 40)])

    def u(x):
        return np.stack([2.0 - 30.0 * x + 400.0 * x ** 2, -1.5 + 80.0 * x - 900.0 * x ** 2], axis=-1)

    def U(x):                                                   # its integral
        return np.stack([2.0 * x - 15.0 * x ** 2 + 400.0 / 3 * x ** 3, -1.5 * x + 40.0 * x ** 2 - 300.0 * x ** 3],
                        axis=-1)
    means = np.vstack([(U(t[1:]) - U(t[:-1])) / np.diff(t)[:, None], [[7.0, 7.0]]])   # the last row: not read
    probe = np.linspace(t[0], t[-1], 301)
    np.testing.assert_allclose(mean_torque(t, means, probe), u(probe), rtol=0, atol=1e-9)
    assert np.abs(mean_torque(t, means, t[:-1]) - means[:-1]).max() > 1e-3   # not the held means


def test_a_continuous_run_replays_from_its_applied_torque():
    """The mean torques of a continuous run, fed back open loop (hold='mean': the smooth torque with those means),
    reproduce its q to 1e-9 rad; the gap is RK4's own, fourth order in dt (measured: RAC 5.1e-10 rad at 1e-4 s,
    RA-OFTC 3.5e-10 at 5e-5 s and 5.6e-9 at 1e-4 s, its filters' start-up spike).  The start-of-step torque
    replayed instead (hold='linear') misses by 1e-4 rad; a held mean, by 1e-7 (second order)."""
    from flexjoint import OpenLoop
    from flexjoint.simulation import section6_disturbance
    dist = section6_disturbance()

    def gap(spec, dt, T=0.12, hold="mean", field="u_applied"):
        r1 = simulate(PLANT, spec, REF, dist, T=T, dt=dt)
        r2 = simulate(PLANT, OpenLoop((r1.t, getattr(r1, field)), hold=hold), REF, dist, T=T, dt=dt)
        assert np.abs(r1.q - r1.q[0]).max() > 1e-3               # it moved
        return max(np.abs(r2.q - r1.q).max(), np.abs(r2.theta - r1.theta).max() / 100)
    assert gap(RAC.section6(), 1e-4) < 1e-9
    fine, coarse = gap(RAOFTC.section6(), 5e-5), gap(RAOFTC.section6(), 1e-4)
    assert fine < 1e-9 and coarse / fine > 10                  # fourth order (16x per halving), not second (4x)
    assert gap(RAC.section6(), 1e-4, hold="linear", field="u") > 1e-6


def test_a_sampled_run_records_the_held_torque_as_applied():
    from flexjoint import Sampled
    T, dt = 0.02, 1e-4
    r1 = simulate(PLANT, RAC.section6(), REF, None, T=T, dt=dt, sampled=Sampled(rate=2e3))
    np.testing.assert_allclose(r1.u_applied, r1.u, rtol=1e-14, atol=1e-12)   # held: the same torque, to rounding
    r4 = simulate(PLANT, RAC.section6(), REF, None, T=T, dt=dt, sampled=Sampled(rate=2e3), record_every=4)
    means = np.array([r1.u[k:k + 4].mean(axis=0) for k in range(0, len(r1.t) - 1, 4)])
    np.testing.assert_allclose(r4.u_applied[:-1], means, rtol=1e-12, atol=1e-9)
    assert np.abs(r4.u_applied[:-1] - r4.u[:-1]).max() > 1e-6   # two samples per interval: a mean, not u


def test_an_adaptive_run_has_no_applied_torque_and_the_npz_keeps_it(tmp_path):
    r = simulate(PLANT, RAC.section6(), REF, None, T=0.01, method="dopri5")
    assert r.u_applied is None and "u_applied[1]" not in r.columns()
    c = simulate(PLANT, RAC.section6(), REF, None, T=0.01, dt=1e-4)
    c.to_npz(tmp_path / "c.npz")
    np.testing.assert_array_equal(SimResult.from_npz(tmp_path / "c.npz").u_applied, c.u_applied)


def test_an_open_loop_callable_is_applied_at_every_rk4_stage():
    from flexjoint import OpenLoop
    from flexjoint.simulation.engine import time_grid
    from flexjoint.simulation.simulate import stage_times

    def f(t):
        return [5.0 * np.sin(10.0 * t), 2.0 * np.cos(5.0 * t)]
    T, dt = 0.1, 1e-4
    r = simulate(PLANT, OpenLoop(f), REF, None, T=T, dt=dt)
    np.testing.assert_allclose(r.u, [f(t) for t in r.t], rtol=0, atol=1e-12)   # u(t_k) recorded at the starts
    st = stage_times(*time_grid(T, dt, []))
    assert st.size == 2 * 1000 + 1
    table = simulate(PLANT, OpenLoop((st, [f(t) for t in st]), hold="linear"), REF, None, T=T, dt=dt)
    np.testing.assert_array_equal(table.x, r.x)                # exactly a table at every stage time
    assert r.settings["controller"]["torque"] == "table of 2001 samples" and r.signals == {}


@pytest.mark.parametrize("make, needle", [
    (lambda OL: OL(([0.0, 0.1, 0.1], [[0, 0]] * 3)), "controller.torque: t must increase; t\\[2\\]"),
    (lambda OL: OL(([0.0, 0.1], [[0, np.nan], [0, 0]])), "controller.torque: t and u must be finite"),
    (lambda OL: OL(([0.0, 0.1], [[0, 0, 0]] * 2)), "controller.torque: u has 3 columns, the plant has 2"),
    (lambda OL: OL(([0.0, 0.1], [[0, 0]] * 2), hold="zoh"), "controller.hold: 'zoh' holds each torque"),
    (lambda OL: OL(([0.0, 0.1], [[0, 0]] * 2), hold="cubic"), "controller.hold: must be one of linear, zoh"),
    (lambda OL: OL(lambda t: [np.nan, 0.0]), "controller.torque: u\\(t\\) at t = 0 s must be finite"),
    (lambda OL: OL(lambda t: [0.0] * (2 if t < 0.01 else 3)), "the same number of torques at every t"),
    (lambda OL: OL("abc"), "controller.torque: must be a table"),
])
def test_open_loop_refusals_name_the_key(make, needle):
    from flexjoint import OpenLoop
    with pytest.raises(ValueError, match=needle):
        simulate(PLANT, make(OpenLoop), REF, None, T=0.02, dt=1e-4)


def test_the_open_loop_input_is_not_offered_as_a_controller():
    from flexjoint import OpenLoop
    from flexjoint.controllers import registry
    assert "open-loop" not in registry.names() and registry.get("open-loop").spec is OpenLoop
    with pytest.raises(ValueError, match="controller.torque: a callable u\\(t\\) is tabulated on simulate"):
        Controller(OpenLoop(np.sin), PLANT, REF)


def test_every_study_of_study_list_is_in_docs_studies():
    from flexjoint.studies.catalogue import study_names
    text = (Path(__file__).resolve().parents[1] / "docs" / "studies.md").read_text()
    assert [n for n in study_names() if f"(`flexjoint study {n}`)" not in text] == []


def test_a_real_ctrl_c_in_a_sweep_is_one_line_and_exit_130(tmp_path):
    """SIGINT while a sweep runs (from a terminal's Ctrl-C): exit 130 and one visible line that says how to
    resume; the rerun finishes only what is missing."""
    import os
    import signal
    import subprocess
    import sys
    import time
    vals = ", ".join(str(1000.0 + 10 * i) for i in range(600))
    f = tmp_path / "big.toml"
    f.write_text(f'base = "paper"\n[set]\n"simulation.T" = 1.0\n[grid]\n"plant.stiffness" = [{vals}]\n')
    p = subprocess.Popen([sys.executable, "-m", "flexjoint", "sweep", str(f), "--out", str(tmp_path / "s.parquet"),
                          "--chunk", "4"], stderr=subprocess.PIPE, stdout=subprocess.PIPE,
                         env=dict(os.environ, MPLBACKEND="Agg"),     # bytes: text mode would turn the bar's \r into \n
                         # SIGINT as a terminal's foreground job has it: a suite started in the background of a
                         # shell without job control (`cmd &`) passes SIGINT on ignored, and Python keeps it so
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    parts = tmp_path / "s.parquet.parts"
    for _ in range(6000):                             # until the first part is written (no timing assertion)
        if p.poll() is not None or (parts.is_dir() and any(parts.glob("part-*.parquet"))):
            break
        time.sleep(0.05)
    if p.poll() is not None:
        pytest.skip("the sweep finished before it could be interrupted")
    os.kill(p.pid, signal.SIGINT)
    out, err = p.communicate(timeout=300)
    err = err.decode()
    shown = [ln.split("\r")[-1] for ln in err.split("\n") if ln.split("\r")[-1].strip()]
    assert p.returncode == 130, err
    assert shown == ["flexjoint: interrupted; rerun the same command to resume (finished runs are kept)"], err
    assert "Traceback" not in err
