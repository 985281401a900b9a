"""Every shell, Python and TOML block of the README, run as printed in a fresh temporary folder, so that the
README cannot drift from the code.

A block may carry one marker, an HTML comment on the line just before it, with parts separated by ';':

- ``skip (why)``: not run (``make test`` would run this suite inside itself);
- ``skip-lines "text" ... (why)``: the lines holding one of the texts are not run (``pip install`` would
  install into the environment, ``pytest`` would run this suite inside itself);
- ``fragment NAME (what is missing)``: completed by COMPLETIONS[NAME] below, then run;
- ``file NAME``: a file that the shell blocks use, written into every shell block's folder;
- ``reduced "ARGS"``: each ``flexjoint run`` line gets ARGS (e.g. a shorter T); the README says so in words
  next to the block.

Shell blocks run in bash with the environment of this interpreter activated (its bin first on PATH: the
README's ``. .venv/bin/activate``), in a folder that holds ``.venv`` (a link to this interpreter's
environment) as a checkout would.  Python blocks run as scripts there.  The Table I that ``flexjoint paper``
prints must be the README's, line for line.
"""
from __future__ import annotations

import os
import re
import subprocess
import sys
import textwrap
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()
FENCE = re.compile(r"(?:^<!-- readme-test: (?P<mark>.*?) -->\n)?^```(?P<lang>\w+)\n(?P<body>.*?)^```\s*$",
                   re.S | re.M)


def blocks():
    out = []
    for m in FENCE.finditer(README):
        line = README.count("\n", 0, m.start("lang")) + 1
        out.append((line, m.group("lang"), m.group("mark") or "", m.group("body")))
    return out


BLOCKS = blocks()


def marks(mark: str) -> dict:
    """{'skip': why, 'skip-lines': [texts], 'fragment': name, 'file': name, 'reduced': args}."""
    out = {}
    parts, depth, cur = [], 0, ""
    for ch in mark:                                   # ';' separates parts, except inside a (reason)
        depth += (ch == "(") - (ch == ")")
        if ch == ";" and depth == 0:
            parts.append(cur)
            cur = ""
        else:
            cur += ch
    parts.append(cur)
    for part in filter(None, (p.strip() for p in parts)):
        kind = part.split()[0]
        quoted = re.findall(r'"([^"]*)"', part)
        if kind == "skip":
            out["skip"] = part[4:].strip()
        elif kind == "skip-lines":
            out["skip-lines"] = quoted
        elif kind == "fragment":
            out["fragment"] = part.split()[1]
        elif kind == "file":
            out["file"] = part.split()[1]
        elif kind == "reduced":
            out["reduced"] = quoted[0]
        else:
            raise AssertionError(f"README: unknown readme-test marker {part!r}")
    return out


MY_ARM_URDF = """<?xml version="1.0"?>
<robot name="my_arm">
  <link name="base"/>
  <joint name="shoulder" type="revolute">
    <parent link="base"/><child link="l1"/><origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 -1 0"/>
    <limit lower="-3" upper="3" effort="100" velocity="10"/>
  </joint>
  <link name="l1"><inertial><origin xyz="0.4 0 0" rpy="0 0 0"/><mass value="2"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial></link>
  <joint name="gripper_joint" type="prismatic">
    <parent link="l1"/><child link="finger"/><origin xyz="0.8 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="0" upper="0.04" effort="10" velocity="0.1"/>
  </joint>
  <link name="finger"><inertial><mass value="0.1"/>
    <inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/></inertial></link>
</robot>
"""

#: what each fragment leaves to the reader, written or run before it
COMPLETIONS = {
    "online-reference": textwrap.dedent("""\
        import numpy as np
        from flexjoint import RAOFTC, Controller, FlexibleJointPlant, two_link, section6_reference
        nominal = FlexibleJointPlant(two_link(), K=1e4)
        x = nominal.rest_state(np.zeros(2))
        q, theta = x[:2], x[2:4]
        qd, qd_dot, qd_ddot = section6_reference()(0.0)
        t, Ts = 0.0, 1e-3
        """),
    "my-arm": None,            # a scenario file: written by _complete_shell
    "urdf-plant": None,        # a scenario's [plant] table: completed by test_toml_block
}


def _complete_shell(folder: Path, name: str) -> None:
    if name == "my-arm":
        from flexjoint.scenarios.schema import packaged_data, set_path
        from flexjoint.stability.tuning import dump_toml
        data = set_path(packaged_data("paper"), "name", "my_arm")
        (folder / "my_arm.toml").write_text(dump_toml(data) + "\n")
    else:
        raise AssertionError(f"README: no completion for the shell fragment {name!r}")


def _env(folder: Path) -> dict:
    env = dict(os.environ, MPLBACKEND="Agg")
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    src = str(ROOT / "src")
    env["PYTHONPATH"] = os.pathsep.join([src] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    return env


def _checkout(folder: Path) -> None:
    """A newcomer's checkout, as far as the README's commands see it: .venv, and the files blocks write."""
    venv = Path(sys.prefix)
    if not (venv / "bin" / "activate").exists():
        pytest.skip("this interpreter is not in a virtual environment: no .venv to activate")
    (folder / ".venv").symlink_to(venv, target_is_directory=True)
    for line, lang, mark, body in BLOCKS:
        m = marks(mark)
        if "file" in m:
            (folder / m["file"]).write_text(body)


def _shell_script(body: str, m: dict) -> str:
    out = ["set -e"]
    for ln in body.splitlines():
        if any(s in ln for s in m.get("skip-lines", ())):
            out.append(f": skipped by the README test: {ln!r}")
            continue
        if "reduced" in m and ln.lstrip().startswith("flexjoint run "):
            cmd, hash_, note = ln.partition("#")
            ln = f"{cmd.rstrip()} {m['reduced']}" + (f"   #{note}" if hash_ else "")
        out.append(ln)
    return "\n".join(out) + "\n"


def _ids(kind):
    return [f"line{line}-{lang}" for line, lang, mark, body in BLOCKS if lang == kind]


@pytest.mark.parametrize("line, lang, mark, body", [b for b in BLOCKS if b[1] == "sh"], ids=_ids("sh"))
def test_shell_block(tmp_path, line, lang, mark, body):
    m = marks(mark)
    if "skip" in m:
        assert m["skip"], f"README line {line}: a skipped block must say why"
        pytest.skip(f"README line {line}: {m['skip']}")
    _checkout(tmp_path)
    if "fragment" in m:
        _complete_shell(tmp_path, m["fragment"])
    p = subprocess.run(["bash", "-c", _shell_script(body, m)], cwd=tmp_path, env=_env(tmp_path),
                       capture_output=True, text=True, timeout=900)
    assert p.returncode == 0, (f"README line {line}:\n{body}\n--- stdout\n{p.stdout[-3000:]}\n--- stderr\n"
                               f"{p.stderr[-3000:]}")
    assert "Traceback" not in p.stderr, p.stderr
    if "flexjoint paper --out" in body:                       # the README's Table I is the printed one
        start = README.index("## Table I, ours beside the paper's")
        table = [ln for ln in README[start:README.index("\n## ", start + 5)].splitlines() if ln.startswith("|")]
        printed = [ln for ln in p.stdout.splitlines() if ln.startswith("|")]
        assert table == printed, (table, printed)


@pytest.mark.parametrize("line, lang, mark, body", [b for b in BLOCKS if b[1] == "python"], ids=_ids("python"))
def test_python_block(tmp_path, line, lang, mark, body):
    m = marks(mark)
    assert "skip" not in m and "reduced" not in m, f"README line {line}: Python blocks run in full"
    code = body
    if "fragment" in m:
        code = COMPLETIONS[m["fragment"]] + body
    (tmp_path / "block.py").write_text(code)
    p = subprocess.run([sys.executable, "block.py"], cwd=tmp_path, env=_env(tmp_path), capture_output=True,
                       text=True, timeout=900)
    assert p.returncode == 0, f"README line {line}:\n{code}\n--- stderr\n{p.stderr[-3000:]}"


@pytest.mark.parametrize("line, lang, mark, body", [b for b in BLOCKS if b[1] == "toml"], ids=_ids("toml"))
def test_toml_block(tmp_path, line, lang, mark, body):
    m = marks(mark)
    data = tomllib.loads(body)
    if m.get("file"):
        assert "base" in data or "reference" in data, data       # a sweep or a scenario file
        return
    if m.get("fragment") == "urdf-plant":
        pytest.importorskip("pinocchio")
        from flexjoint.scenarios.schema import build
        (tmp_path / "my_arm.urdf").write_text(MY_ARM_URDF)
        data["reference"] = {"kind": "sines", "amplitude": 0.1, "omega": 1.0}
        sc = build(data, "README", tmp_path)
        assert sc.plant.n == 1 and sc.arm.joint_names == ("shoulder",)
        return
    raise AssertionError(f"README line {line}: a TOML block that is neither a file nor a marked fragment")


def test_every_block_is_run_or_marked():
    langs = {lang for _, lang, _, _ in BLOCKS}
    assert langs <= {"sh", "python", "toml"}, langs
    assert len(BLOCKS) >= 12
    for line, lang, mark, body in BLOCKS:
        m = marks(mark)
        if "fragment" in m:
            assert m["fragment"] in COMPLETIONS, (line, m)
        if "reduced" in m:                                       # a reduced run is said in words, beside it
            near = README[README.index(body):README.index(body) + len(body) + 400]
            assert m["reduced"] in near.replace("`", ""), (line, m["reduced"])
