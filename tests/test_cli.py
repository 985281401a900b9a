"""The command line: `flexjoint paper` writes every file; bad input gets one line and a non-zero exit."""
import json
import os
import subprocess
import sys

import pytest

EXE = [sys.executable, "-m", "flexjoint"]
EXPECTED = {"table1.md", "table1.csv", "metrics.json", "fig3_error_link1.png", "fig4_error_link2.png",
            "fig5_torque_joint1.png", "fig6_torque_joint2.png"}


def run(*args, **kw):
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.run([*EXE, *args], capture_output=True, text=True, env=env, timeout=300, **kw)


def test_paper_writes_every_file(tmp_path):
    out = tmp_path / "paper"
    p = run("paper", "--out", str(out), "--quiet")
    assert p.returncode == 0, p.stderr
    assert {f.name for f in out.iterdir()} == EXPECTED
    doc = json.loads((out / "metrics.json").read_text())
    assert set(doc["metrics"]) == {"RA-OFTC (paper)", "RA-OFTC (implementable)", "RAC"}
    assert doc["scenario"]["stiffness"] == 1e4
    assert doc["paper_table1"]["max_torque[1]"] == {"RA-OFTC": 93.55, "RAC": 348.82}
    md = (out / "table1.md").read_text()
    assert "Max torque (Nm)" in md and "93.55" in md
    assert "| Adjusting time (s) | link 1 | 0.39 |" in p.stdout
    for f in out.glob("*.png"):
        assert f.stat().st_size > 10_000


@pytest.mark.parametrize("args,needle", [
    (("paper", "--dt", "-1"), "argument --dt: must be positive"),
    (("paper", "--stiffness", "stiff"), "argument --stiffness"),
    (("paper", "--bogus"), "unrecognized arguments: --bogus"),
    (("fly",), "invalid choice: 'fly'"),
    (("simulate", "--controller", "pid", "--out", "X"), "unknown controller 'pid'"),
    (("simulate", "--reading", "exact", "--out", "X"), "controller.reading"),
])
def test_bad_arguments_one_line_nonzero(tmp_path, args, needle):
    args = tuple(str(tmp_path / a) if a == "X" else a for a in args)
    p = run(*args, cwd=tmp_path)
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1, p.stderr
    assert needle in lines[0]
    assert not (tmp_path / "X").exists()
    assert not (tmp_path / "results").exists()


def test_divergence_exits_nonzero_without_output(tmp_path):
    out = tmp_path / "div"           # section 6's gains (the paper scenario's) on joints 100 times softer
    p = run("run", "paper", "--set", "plant.stiffness=[100.0, 100.0]", "--out", str(out))
    assert p.returncode == 3, p.stdout + p.stderr
    assert "diverged at t =" in p.stderr
    errors = [ln for ln in p.stderr.strip().splitlines() if not ln.startswith("flexjoint run: ")]   # the banner
    assert len(errors) == 1
    assert not out.exists()


def test_simulate_writes_signals(tmp_path):
    out = tmp_path / "sim"
    p = run("simulate", "--controller", "rac", "--T", "0.5", "--out", str(out))
    assert p.returncode == 0, p.stderr
    assert {f.name for f in out.iterdir()} == {"signals.csv", "signals.npz", "metrics.json"}
