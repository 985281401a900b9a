"""Scenario files: packaged scenarios, strict one-line validation, references and disturbances they build."""
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from flexjoint.controllers.registry import names
from flexjoint.scenarios.schema import ScenarioError, build, load, packaged, packaged_data, set_path
from flexjoint.simulation import Quintic, SampledReference


def test_packaged_scenarios_load():
    assert {"paper", "quintic-move", "soft-joints"} <= set(packaged())
    for name in packaged():
        sc = load(name)
        assert sc.plant.n == 2 and sc.x0.shape == (8,)


def test_paper_toml_is_the_section6_setup():
    sc = load("paper")
    assert sc.plant.K == (1e4, 1e4)
    assert sc.controller.Ks == 80.0 and sc.controller.Gamma == 1000.0 and sc.controller.reading == "implementable"
    qd, qd_d, _ = sc.reference(0.0)
    np.testing.assert_allclose(qd, 1 / (10 * np.pi) * np.sin(np.pi / 6), rtol=1e-15)
    np.testing.assert_allclose(qd_d, np.cos(np.pi / 6), rtol=1e-15)
    assert sc.disturbance.edges(3.0) == [1.0, 2.0]
    np.testing.assert_array_equal(sc.disturbance(1.5), [3.0, 2.0])
    np.testing.assert_allclose(sc.x0[2:4], sc.plant.rest_state(np.zeros(2))[2:4])


@pytest.mark.parametrize("path, value, message", [
    ("controller.gains.Ks", [80, -1], "controller.gains.Ks: must be positive definite, got [80, -1]"),
    ("controller.gainz", 1, "controller.gainz: unknown key; allowed here:"),
    ("plant.stiffness", -5.0, "plant.stiffness: must be positive and finite"),
    ("plant.stiffness", "stiff", "plant.stiffness: must be a number or a list of numbers, got 'stiff'"),
    ("reference.kind", "square", "reference.kind: must be one of 'sines', 'quintic', 'csv', got 'square'"),
    ("controller.kind", "pid", f"controller.kind: must be one of {', '.join(names())}, got 'pid'"),
    ("controller.gains.A1", 0.0, "controller.gains.A1: must be positive definite, got [0, 0]"),
    ("initial.q", [0, 0, 0], "initial.q: needs 1 or 2 entries, got [0, 0, 0]"),
    ("simulation.dt", -1.0, "simulation.dt: must be in (0, T = 3] s, got -1"),
    ("simulation.record_every", 0, "simulation.record_every: must be >= 1"),
    ("plant.mass", 3.0, "plant.mass: unknown key; allowed here: J, P, changes, coulomb_velocity, damping, g,"),
    ("controller.h0dot", "filter", "controller.h0dot: not an option of RA-OFTC"),
])
def test_validation_is_one_line_naming_the_key(path, value, message):
    with pytest.raises(ScenarioError) as ei:
        build(set_path(packaged_data("paper"), path, value))
    msg = str(ei.value)
    assert message in msg
    assert "\n" not in msg


def test_missing_reference_is_named():
    d = packaged_data("paper")
    d.pop("reference")
    with pytest.raises(ScenarioError, match="reference: required key is missing"):
        build(d)


def test_quintic_reference_derivatives_are_consistent():
    r = Quintic((0.0, 0.1), (0.5, -0.2), 0.2, 1.2)
    h = 1e-5
    for t in (0.3, 0.7, 1.1):
        q_m, qd_m, _ = r(t - h)
        q_p, qd_p, _ = r(t + h)
        q, qd, qdd = r(t)
        np.testing.assert_allclose(qd, (q_p - q_m) / (2 * h), rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(qdd, (qd_p - qd_m) / (2 * h), rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(r(0.0)[0], (0.0, 0.1))
    np.testing.assert_allclose(r(2.0)[0], (0.5, -0.2))
    np.testing.assert_array_equal(r(2.0)[1], 0.0)


def test_csv_reference_interpolates_samples(tmp_path):
    t = np.linspace(0, 2, 201)
    q = np.column_stack([0.1 * np.sin(3 * t), 0.05 * t ** 2])
    f = tmp_path / "traj.csv"
    f.write_text("t,a,b\n" + "\n".join(f"{a},{b},{c}" for a, b, c in zip(t, *q.T)))
    r = SampledReference.from_csv(f)
    for tt in (0.37, 1.21):
        qd, qd_d, qd_dd = r(tt)
        np.testing.assert_allclose(qd, [0.1 * np.sin(3 * tt), 0.05 * tt ** 2], atol=1e-7)
        np.testing.assert_allclose(qd_d, [0.3 * np.cos(3 * tt), 0.1 * tt], atol=1e-5)
    d = set_path(packaged_data("paper"), "reference", {"kind": "csv", "file": "traj.csv", "columns": ["a", "b"]})
    sc = build(d, base_dir=tmp_path)
    np.testing.assert_allclose(sc.reference(0.5)[0], r(0.5)[0])
    with pytest.raises(ScenarioError, match="reference.columns: \\['c'\\] not in traj.csv"):
        build(set_path(d, "reference.columns", ["a", "c"]), base_dir=tmp_path)
    with pytest.raises(ScenarioError, match="reference.file: no such file"):
        build(set_path(d, "reference.file", "nope.csv"), base_dir=tmp_path)


def test_random_disturbance_is_seeded_and_bounded():
    d = set_path(packaged_data("paper"), "disturbance",
                 {"random": {"seed": 7, "t_start": 0.5, "t_end": 2.5, "interval": 0.1, "amplitude": [2.0, 1.0]}})
    a, b = build(d).disturbance, build(d).disturbance
    c = build(set_path(d, "disturbance.random.seed", 8)).disturbance
    ts = np.linspace(0, 3, 601)
    va = np.array([a(t) for t in ts])
    np.testing.assert_array_equal(va, np.array([b(t) for t in ts]))
    assert not np.array_equal(va, np.array([c(t) for t in ts]))
    assert np.all(np.abs(va[:, 0]) <= 2.0) and np.all(np.abs(va[:, 1]) <= 1.0)
    assert np.all(va[ts < 0.5] == 0) and np.all(va[ts >= 2.5] == 0)
    assert len(a.edges(3.0)) == 21


def _cli(*args, cwd=None):
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.run([sys.executable, "-m", "flexjoint", *args], capture_output=True, text=True, env=env,
                          cwd=cwd, timeout=300)


def test_cli_run_and_scenarios(tmp_path):
    p = _cli("scenarios")
    assert p.returncode == 0 and "paper" in p.stdout and "quintic-move" in p.stdout
    assert "soft-joints" in p.stdout and p.stderr == ""      # a listing runs nothing: no design warning of a run
    out = tmp_path / "q"
    p = _cli("run", "quintic-move", "--set", "simulation.T=1.5", "--out", str(out))
    assert p.returncode == 0, p.stderr
    assert {f.name for f in out.iterdir()} == {"signals.csv", "signals.npz", "metrics.json", "run.png"}
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["scenario"]["simulation"]["T"] == 1.5
    assert doc["scenario"]["reference"]["kind"] == "quintic"


@pytest.mark.parametrize("args, needle", [
    (("run", "nowhere.toml", "--out", "O"), "scenario: no such file 'nowhere.toml'"),
    (("run", "paper", "--set", "controller.gains.Ks=[80, -1]", "--out", "O"),
     "controller.gains.Ks: must be positive definite, got [80, -1]"),
    (("run", "paper", "--set", "simulation.dt=0.01", "--out", "O"), "simulation.dt: 0.01 s is beyond RK4's"),
    (("run", "BAD", "--out", "O"), "is not valid TOML"),
])
def test_cli_run_bad_input_writes_nothing(tmp_path, args, needle):
    (tmp_path / "bad.toml").write_text("name = \n")
    args = tuple(str(tmp_path / "O") if a == "O" else (str(tmp_path / "bad.toml") if a == "BAD" else a)
                 for a in args)
    p = _cli(*args, cwd=tmp_path)
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert needle in lines[-1] and lines[-1].startswith("flexjoint: error:")
    assert len([ln for ln in lines if "error" in ln]) == 1
    assert not (tmp_path / "O").exists()


def test_payload_change_mid_run_switches_the_true_plant_only():
    from flexjoint import simulate
    d = set_path(packaged_data("paper"), "plant.changes", [{"t": 1.5, "payload": 0.5}])
    d = set_path(d, "simulation.T", 2.0)
    sc = build(d)
    (t, p2), = sc.plant_changes
    assert t == 1.5
    np.testing.assert_allclose(p2.rigid.P, np.asarray(sc.plant.rigid.P) + 0.5)
    kw = dict(T=2.0, dt=1e-4, x0=sc.x0)
    with_change = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, plant_changes=sc.plant_changes, **kw)
    without = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, **kw)
    before = with_change.t < 1.5
    np.testing.assert_array_equal(with_change.x[before], without.x[before])   # identical up to the change
    assert 1.5 in with_change.t                                                 # stepped onto exactly
    after = with_change.t > 1.6
    assert np.max(np.abs(with_change.e[after] - without.e[after])) > 1e-4      # the heavier arm tracks worse
    with pytest.raises(ScenarioError, match=r"plant.changes\[0\]: give exactly one of P or payload"):
        build(set_path(d, "plant.changes", [{"t": 1.0}]))
