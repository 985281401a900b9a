"""Plug-ins: a law in a package of its own, installed in a temporary folder, known to every command and to the
Python API with no edit of flexjoint (controllers/plugins.py, docs/extending.md, 'Plug-ins').

The package is docs/extending.md's worked example (the motor PD), installed into a temporary folder with
its .dist-info (as ``pip install --target`` lays it out), its law declared by an entry point in the group
``flexjoint.controllers``.  The CLI runs in subprocesses with that folder on PYTHONPATH.  A plug-in that
cannot be imported, registers no law or a bad one is refused in one line naming it, exit 2, nothing written.
"""
from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "extending.md"
SRC = ROOT / "src"

SCENARIO = textwrap.dedent("""
    name = "motor-pd-plugin"
    description = "the section-6 arm under the plug-in's motor PD"

    [plant]
    stiffness = 1e4

    [reference]
    kind = "sines"
    amplitude = 0.0318
    omega = 31.4
    phase = 0.52

    [controller]
    kind = "motor-pd"

    [controller.gains]
    KP = [400.0, 300.0]

    [simulation]
    T = 0.05
""")


def worked_example() -> str:
    text = DOC.read_text()
    i = text.index("# motor_pd.py:")
    return text[i:text.index("```", i)]


def cli(args, path=(), env=None, cwd=None):
    """``python -m flexjoint ARGS`` with the folders ``path`` (then this source tree) on PYTHONPATH."""
    e = dict(os.environ, MPLBACKEND="Agg", PYTHONPATH=os.pathsep.join([*map(str, path), str(SRC)]))
    e.pop("FLEXJOINT_PLUGINS", None)
    e.update(env or {})
    return subprocess.run([sys.executable, "-m", "flexjoint", *args], capture_output=True, text=True, env=e,
                          cwd=cwd, timeout=600)


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """The worked example as the distribution ``motor-pd-plugin`` 1.0 (its one module ``motor_pd``), installed into
    a folder of its own as pip installs a wheel there (``pip install --target``): the module, and its .dist-info
    with the METADATA and the entry point that declares the law.  (Written here rather than by pip: CI has no
    setuptools or wheel to build with, and nothing is downloaded.)  The module is named as in
    tests/test_extending.py, so that the engines compiled for the law there serve here (the compile cache keys
    them on the module's name and the definitions' fingerprints, not on the folder)."""
    site = tmp_path_factory.mktemp("site")
    (site / "motor_pd.py").write_text(worked_example())
    dist = site / "motor_pd_plugin-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: motor-pd-plugin\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text("[flexjoint.controllers]\nmotor-pd = motor_pd\n")
    (dist / "top_level.txt").write_text("motor_pd\n")
    (dist / "RECORD").write_text("motor_pd.py,,\nmotor_pd_plugin-1.0.dist-info/METADATA,,\n"
                                 "motor_pd_plugin-1.0.dist-info/entry_points.txt,,\n")
    return site


def test_an_installed_plugin_is_known_to_every_command(installed, tmp_path):
    """Declared by its entry point: run, simulate, check and conform know the law with no --plugin."""
    sc = tmp_path / "mpd.toml"
    sc.write_text(SCENARIO)
    p = cli(["run", str(sc), "--out", str(tmp_path / "run")], [installed])
    assert p.returncode == 0, p.stderr
    assert (tmp_path / "run").is_dir() and "max_torque[2]" in p.stdout
    p = cli(["simulate", "--controller", "motor-pd", "--T", "0.02", "--no-disturbance", "--out", str(tmp_path / "s")],
            [installed])
    assert p.returncode == 0, p.stderr
    p = cli(["check", str(sc), "--no-floquet"], [installed])
    assert p.returncode == 0 and "motor PD has none, so the Floquet test decides" in p.stdout, p.stdout + p.stderr
    p = cli(["conform", "motor-pd", "--robot", "two-link", "--check", "reference,registry"], [installed])
    assert p.returncode == 0 and "result: conforms" in p.stdout, p.stdout + p.stderr
    # the Python API: the registry imports the entry point on its first question
    code = "from flexjoint.controllers import registry; print(registry.get('motor-pd').title)"
    e = dict(os.environ, PYTHONPATH=os.pathsep.join([str(installed), str(SRC)]))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=e, timeout=300)
    assert out.stdout.strip() == "motor PD", out.stderr


def test_plugin_by_flag_and_by_environment(tmp_path):
    """A module on the path (no package): unknown without --plugin, known with it or with $FLEXJOINT_PLUGINS;
    a .py file works as well."""
    mod = tmp_path / "mods"
    mod.mkdir()
    (mod / "motor_pd.py").write_text(worked_example())
    sc = tmp_path / "mpd.toml"
    sc.write_text(SCENARIO)
    p = cli(["run", str(sc), "--out", str(tmp_path / "a")], [mod])
    assert p.returncode == 2 and "controller.kind: must be one of" in p.stderr and not (tmp_path / "a").exists()
    p = cli(["run", str(sc), "--out", str(tmp_path / "b"), "--plugin", "motor_pd"], [mod])
    assert p.returncode == 0, p.stderr
    p = cli(["run", str(sc), "--out", str(tmp_path / "c")], [mod], env={"FLEXJOINT_PLUGINS": "motor_pd"})
    assert p.returncode == 0, p.stderr
    p = cli(["conform", "motor-pd", "--plugin", str(mod / "motor_pd.py"), "--robot", "two-link", "--check",
             "disable-jit"])
    assert p.returncode == 0 and "result: conforms" in p.stdout, p.stdout + p.stderr    # the subprocess has it too


BAD = {
    "missing": (None, "plugin 'missing': no module named 'missing' on the Python path"),
    "broken_import": ("import numpyy\n", "plugin 'broken_import': cannot import it (ModuleNotFoundError: No module "
                                          "named 'numpyy' at broken_import.py:1)"),
    "bad_name": ("from flexjoint.controllers.registry import Law, register\n"
                 "register(Law(name='Bad Name', title='x', spec=object, kernel=None, state_size=None,\n"
                 "             packed_size=None, signals=(), initial_state=None))\n",
                 "plugin 'bad_name': registers a bad law: controller name: must be lower case without spaces, "
                 "got 'Bad Name'"),
    "no_law": ("x = 1\n", "plugin 'no_law': registers no control law"),
}


@pytest.mark.parametrize("name", sorted(BAD))
def test_a_bad_plugin_is_one_line_naming_it(name, tmp_path):
    code, want = BAD[name]
    if code is not None:
        (tmp_path / f"{name}.py").write_text(code)
    p = cli(["run", "paper", "--out", str(tmp_path / "out"), "--plugin", name], [tmp_path])
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"flexjoint: error: {want}"), lines
    assert not (tmp_path / "out").exists()


def test_a_law_that_breaks_the_contract_is_refused(tmp_path):
    """The worked example with a kernel of the wrong signature: refused at import, naming the law and the field."""
    (tmp_path / "wrong_kernel.py").write_text(worked_example().replace(
        "def motor_pd_kernel(lp, xc, xco, dxc, dxo, sig, so, w, l, S_, code_, kind_, n_, n_par_, n_mc_):",
        "def motor_pd_kernel(lp, xc, dxc, sig, w, l, S_, code_, kind_, n_, n_par_, n_mc_):"))
    p = cli(["conform", "motor-pd", "--plugin", "wrong_kernel"], [tmp_path])
    assert p.returncode == 2
    assert p.stderr.strip() == ("flexjoint: error: plugin 'wrong_kernel': registers a bad law: controller "
                                "'motor-pd': kernel: takes the 15 arguments (lp, xc, xco, dxc, dxo, sig, so, w, l, "
                                "S_, code_, kind_, n_, n_par_, n_mc_), got 12 (lp, xc, dxc, sig, w, l, S_, code_, "
                                "kind_, n_, n_par_, n_mc_)"), p.stderr


def test_the_design_hooks_of_a_law_are_checked():
    """A law's optional design hooks (docs/extending.md): start_torque a function, sample_limit a positive
    number, each or None; anything else is refused naming the field."""
    from dataclasses import replace
    from flexjoint.controllers import registry
    from flexjoint.controllers.plugins import check_law
    law = registry.get("ra-oftc")
    assert check_law(law) == "" and check_law(replace(law, start_torque=None, sample_limit=None)) == ""
    assert check_law(replace(law, start_torque=3.0)) == "start_torque: must be a function or None, got 3.0"
    assert check_law(replace(law, design="rule")) == "design: must be a function or None, got 'rule'"
    for bad in ("0.8", -1.0, 0.0, float("nan"), True):
        assert check_law(replace(law, sample_limit=bad)).startswith("sample_limit: must be a positive number"), bad


def test_a_broken_entry_point_names_its_package(tmp_path):
    """An installed package whose entry point fails: every command refuses in one line naming the package."""
    dist = tmp_path / "broken_pkg-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: broken-pkg\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text("[flexjoint.controllers]\nbroken = broken_pkg_law\n")
    (tmp_path / "broken_pkg_law.py").write_text("raise RuntimeError('the plug-in needs a licence file')\n")
    p = cli(["scenarios"], [tmp_path])
    assert p.returncode == 2
    assert p.stderr.strip() == ("flexjoint: error: plugin 'broken_pkg_law' (entry point 'broken' of broken-pkg): "
                                "cannot import it (RuntimeError: the plug-in needs a licence file at "
                                "broken_pkg_law.py:1)"), p.stderr
