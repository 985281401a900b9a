"""Hostile input: every bad input is refused with one line per problem (exit 2) before any work, nothing is
written, sweeps count their failures, outputs land only where asked, and the docs stand on their own."""
import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from flexjoint.cli.main import main
from flexjoint.scenarios.schema import ScenarioError, build, packaged, packaged_data, set_path
from flexjoint.stability.tuning import dump_toml

ROOT = Path(__file__).resolve().parents[1]
SHORT = ["--set", "simulation.T=0.05", "--set", "metrics.t_dist_on=0.02", "--set", "metrics.t_dist_off=0.04"]


@pytest.fixture(autouse=True)
def _in_tmp(tmp_path, monkeypatch):
    """Every test runs in its own folder: a default output path can never land in the repository."""
    monkeypatch.chdir(tmp_path)


def cli(capsys, *args):
    """Run the CLI in this process: (exit code, stdout, stderr lines)."""
    try:
        rc = main([str(a) for a in args])
    except SystemExit as exc:          # argparse's own refusals
        rc = exc.code
    out, err = capsys.readouterr()
    return rc, out, [ln for ln in err.splitlines() if ln.strip()]


def refused(capsys, *args, needle=None, lines=1):
    rc, out, err = cli(capsys, *args)
    assert rc == 2, (rc, out, err)
    assert len(err) == lines, err
    assert all(ln.startswith("flexjoint: error: ") or ln.startswith("flexjoint ") for ln in err), err
    if needle:
        assert any(re.search(needle, ln) for ln in err), err
    return err


def nothing_in(folder: Path, keep=()):
    return sorted(p.name for p in folder.iterdir() if p.name not in keep) == []


# --- sizes -------------------------------------------------------------------------------------------
@pytest.mark.parametrize("args", [
    ("simulate", "--T", "1e9", "--out", "X"),
    ("run", "paper", "--set", "simulation.T=1e9", "--out", "X"),
    ("run", "paper", "--set", "simulation.dt=1e-12", "--out", "X"),
    ("paper", "--T", "1e9", "--out", "X"),
])
def test_huge_runs_are_refused_with_steps_memory_and_limit(capsys, tmp_path, args):
    args = [str(tmp_path / a) if a == "X" else a for a in args]
    err = refused(capsys, *args, needle=r"RK4 steps.*of recorded signals; the limit is .* steps and 4 GiB")
    assert "compiling" not in " ".join(err) and nothing_in(tmp_path)


def test_one_guard_for_batch_sweep_and_studies(capsys, tmp_path, monkeypatch):
    from flexjoint.scenarios.schema import load
    from flexjoint.simulation.batch import BatchRun, run_batch
    from flexjoint.simulation.limits import SizeError
    sc = load("paper")
    with pytest.raises(SizeError, match=r"simulation.T: T = 1e\+06 s at dt = 0.0001 s is 1e\+10 RK4 steps"):
        run_batch([BatchRun(sc.plant, sc.controller, sc.reference, sc.disturbance, sc.x0)], T=1e6, dt=1e-4)
    f = tmp_path / "s.toml"
    f.write_text('base = "paper"\n[set]\n"simulation.T" = 1e6\n[grid]\n"plant.stiffness" = [3000.0]\n')
    refused(capsys, "sweep", f, "--out", tmp_path / "o.parquet", needle=r"simulation.T: T = 1e\+06 s .* the limit is")
    monkeypatch.setenv("FLEXJOINT_MAX_STEPS", "1000")                 # the paper's 30 000 steps are now too many
    refused(capsys, "study", "stiffness", "--out", tmp_path / "st", needle=r"3e\+04 RK4 steps.*the limit is 1e\+03 steps")
    refused(capsys, "paper", "--out", tmp_path / "p", needle=r"3e\+04 RK4 steps")
    monkeypatch.setenv("FLEXJOINT_MAX_POINTS", "10")
    refused(capsys, "study", "stiffness", "--out", tmp_path / "st", needle=r"14 points is more than the limit of 10")
    assert nothing_in(tmp_path, keep={"s.toml"})


def test_kill_9_leaves_a_staging_folder_that_the_next_run_removes(tmp_path):
    import signal
    import time
    out = tmp_path / "r"
    env = dict(os.environ, MPLBACKEND="Agg")
    p = subprocess.Popen([sys.executable, "-m", "flexjoint", "run", "paper", "--set", "simulation.T=20.0",
                          "--out", str(out)], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    staging = []
    for _ in range(30000):                      # poll (no timing assertion): until its staging folder appears
        staging = list(tmp_path.glob(f".flexjoint-{p.pid}-*"))
        if staging or p.poll() is not None:
            break
        time.sleep(0.005)
    if not staging:
        p.wait()
        pytest.skip("the run finished before its staging folder could be seen")
    os.kill(p.pid, signal.SIGKILL)
    p.wait()
    assert staging[0].exists() and not out.exists()
    q = subprocess.run([sys.executable, "-m", "flexjoint", "run", "paper", *SHORT, "--out", str(out)], env=env,
                       capture_output=True, text=True, timeout=300)
    assert q.returncode == 0, q.stderr
    assert sorted(x.name for x in tmp_path.iterdir()) == ["r"]


def test_huge_sweep_is_sized_before_expansion(capsys, tmp_path, monkeypatch):
    import flexjoint.studies.sweep as sw
    vals = "[" + ", ".join(str(1000.0 + i) for i in range(56)) + "]"
    f = tmp_path / "big.toml"
    f.write_text(f'base = "paper"\n[grid]\n"plant.stiffness" = {vals}\n"controller.gains.Ks" = {vals}\n'
                 f'"controller.gains.KD" = {vals}\n"controller.gains.KP" = {vals}\n')
    monkeypatch.setattr(sw, "iter_points", lambda spec: pytest.fail("expanded before sizing"))
    refused(capsys, "sweep", f, "--out", tmp_path / "o.parquet", needle=r"9,834,496 points is more than the limit")
    assert nothing_in(tmp_path, keep={"big.toml"})


def test_progress_bar_from_the_start_and_lazy_points(capsys, tmp_path):
    from flexjoint.studies.sweep import SweepSpec, count_points, iter_points, run_sweep
    d = set_path(set_path(packaged_data("paper"), "simulation.T", 0.1), "simulation.dt", 2e-4)
    spec = SweepSpec(d, None, grid={"plant.stiffness": [3000.0, 1e4]}, controllers=["ra-oftc", "rac"])
    assert count_points(spec) == 4 and not isinstance(iter_points(spec), list)
    run_sweep(spec, tmp_path / "p.parquet", progress=True)
    err = capsys.readouterr().err
    assert "0/4" in err and "4/4" in err


# --- sweeps: validated once, failures counted ------------------------------------------------------------
@pytest.mark.parametrize("text, needle", [
    ('[grid]\n"plant.stiffnes" = [1000.0, 3000.0]\n', r"plant.stiffnes: unknown key.*\(sweep.grid.plant.stiffnes = 1000\)"),
    ('[set]\n"controller.gains.Kz" = 3\n', r"controller.gains.Kz: unknown key.*\(the sweep's base with its \[set\]\)"),
    ('[set]\n"plant.stiffness" = -5.0\n', r"plant.stiffness: must be positive"),
    ('[random]\nsamples = -5\n[random.ranges]\n"controller.gains.Ks" = [60.0, 100.0]\n',
     r"sweep.random.samples: must be a positive integer, got -5"),
    ('[grid]\n"controller.gains.Ks" = [60.0]\n[random]\nsamples = 3\n[random.ranges]\n"controller.gains.Ks" = [60.0, 90.0]\n',
     r"controller.gains.Ks is also a grid axis"),
    ('[grid]\n"plant.stiffness" = [3000.0, 3000.0]\n', r"sweep.grid.plant.stiffness: the value 3000.0 is listed twice"),
    ('[random]\nsamples = 4\n', r"sweep.random.ranges: samples = 4 needs at least one range"),
    ('[grid]\n"plant.stiffness" = [3000.0]\n[set]\n"simulation.dt" = 0.05\n',
     r"simulation.dt: 0.05 s is beyond RK4's stability boundary .* use dt <= 0.00\d+ s"),
])
def test_bad_sweeps_are_refused_before_any_run(capsys, tmp_path, text, needle):
    f = tmp_path / "s.toml"
    f.write_text('base = "paper"\n' + text)
    refused(capsys, "sweep", f, "--out", tmp_path / "o.parquet", "--quiet", needle=needle)
    assert nothing_in(tmp_path, keep={"s.toml"})


def test_sweep_dt_option_beyond_stability_is_refused(capsys, tmp_path):
    f = tmp_path / "s.toml"
    f.write_text('base = "paper"\n[grid]\n"plant.stiffness" = [3000.0, 10000.0]\n')
    refused(capsys, "sweep", f, "--out", tmp_path / "o.parquet", "--dt", "0.05", "--quiet",
            needle=r"simulation.dt: 0.05 s is beyond RK4's stability boundary.*use dt <=")


def test_runs_refused_in_combination_are_counted_and_exit_nonzero(capsys, tmp_path):
    f = tmp_path / "s.toml"
    f.write_text('base = "paper"\n[set]\n"simulation.T" = 0.1\n"simulation.dt" = 2e-4\n[grid]\n'
                 '"metrics.t_dist_on" = [0.5, 1.5]\n"metrics.t_dist_off" = [1.2, 3.0]\n')
    rc, out, err = cli(capsys, "sweep", f, "--out", tmp_path / "o.parquet", "--quiet")
    assert rc == 1
    assert "4 runs in" in out and "(0 diverged, 1 refused)" in out
    assert len(err) == 1 and err[0].startswith("flexjoint: error: sweep: 1 of 4 runs were refused")


def test_grid_option_replacing_an_axis_warns(capsys, tmp_path):
    f = tmp_path / "s.toml"
    f.write_text('base = "paper"\n[grid]\n"plant.stiffness" = [3000.0, -1.0]\n')
    rc, out, err = cli(capsys, "sweep", f, "--grid", "plant.stiffness=[-2.0]", "--out", tmp_path / "o.parquet")
    assert rc == 2 and err[0].startswith("flexjoint: warning: --grid plant.stiffness: replaces")
    assert "(sweep.grid.plant.stiffness = -2)" in err[1]


def test_run_batch_refuses_a_dt_beyond_stability():
    from flexjoint.scenarios.schema import load
    from flexjoint.simulation.batch import BatchRun, run_batch
    sc = load("paper")
    runs = [BatchRun(sc.plant, sc.controller, sc.reference, sc.disturbance, sc.x0)] * 2
    with pytest.raises(ValueError, match=r"simulation.dt: 0.05 s is beyond RK4's stability boundary.*use dt <= 0.00"):
        run_batch(runs, T=0.5, dt=0.05)


# --- Dask -----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("cmd", ["sweep", "study"])
def test_unreachable_dask_is_one_line_and_writes_nothing(capsys, tmp_path, cmd):
    args = (["sweep", "paper", "--out", tmp_path / "o.parquet", "--quiet"] if cmd == "sweep"
            else ["study", "stiffness", "--out", tmp_path / "st"])
    refused(capsys, *args, "--dask", "tcp://127.0.0.1:1",
            needle=r"--dask: cannot reach the Dask scheduler at tcp://127.0.0.1:1")
    assert nothing_in(tmp_path)


# --- output paths ---------------------------------------------------------------------------------------
def test_bad_out_paths_are_refused_before_any_work(capsys, tmp_path):
    f = tmp_path / "afile"
    f.write_text("x")
    refused(capsys, "run", "paper", "--out", f, needle="is an existing file")
    refused(capsys, "run", "paper", "--out", f / "sub", needle="is a file, so")
    refused(capsys, "simulate", "--out", f / "sub", needle="is a file, so")
    refused(capsys, "tune", "paper", "--out", f, needle="is an existing file")
    refused(capsys, "sweep", "paper", "--out", tmp_path, needle="is a folder; give a file")
    refused(capsys, "sweep", "paper", "--out", f / "x.parquet", needle="is a file, so")
    for cmd in (["paper"], ["run", "paper"], ["simulate"], ["tune", "paper"], ["study", "stiffness"]):
        refused(capsys, *cmd, "--out", "", needle="--out: an empty path")
    refused(capsys, "sweep", "paper", "--out", "", needle="--out: an empty path")
    assert nothing_in(tmp_path, keep={"afile"})


def test_read_only_folder_is_refused(capsys, tmp_path):
    if os.geteuid() == 0:
        target = Path("/proc/flexjoint-out")          # root may write anywhere except a read-only file system
    else:
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o555)
        target = ro / "out"
    refused(capsys, "run", "paper", "--out", target, needle="is not writable")
    refused(capsys, "sweep", "paper", "--out", target / "s.parquet", needle="is not writable")


def test_stale_staging_folders_are_cleaned_and_live_ones_kept(capsys, tmp_path):
    p = subprocess.Popen(["true"])
    p.wait()
    from flexjoint.report.outputs import _host
    stale = tmp_path / f".flexjoint-{p.pid}-{_host()}-abc"
    live = tmp_path / f".flexjoint-{os.getppid()}-{_host()}-def"
    elsewhere = tmp_path / f".flexjoint-{p.pid}-0000beef-ghi"          # another machine's: not judged here
    for d in (stale, live, elsewhere):
        d.mkdir()
        (d / "signals.npz").write_bytes(b"x" * 100)
    rc, out, err = cli(capsys, "run", "paper", *SHORT, "--out", tmp_path / "r")
    assert rc == 0, err
    assert not stale.exists() and live.exists() and elsewhere.exists()
    assert sorted(x.name for x in tmp_path.iterdir()) == sorted(["r", live.name, elsewhere.name])


# --- sweeps on disk: damaged parts, one writer at a time --------------------------------------------------
SMALL = ('base = "paper"\ncontrollers = ["ra-oftc", "rac"]\n[set]\n"simulation.T" = 0.1\n"simulation.dt" = 2e-4\n'
         '[grid]\n"plant.stiffness" = [3000.0, 10000.0]\n')


def test_truncated_part_is_named_set_aside_and_redone(capsys, tmp_path):
    f = tmp_path / "s.toml"
    f.write_text(SMALL)
    out = tmp_path / "s.parquet"
    assert cli(capsys, "sweep", f, "--out", out, "--chunk", "2", "--quiet")[0] == 0
    first = pd.read_parquet(out).sort_values("run_id").reset_index(drop=True)
    part = sorted((tmp_path / "s.parquet.parts").glob("part-*.parquet"))[0]
    part.write_bytes(part.read_bytes()[:100])                         # cut short
    rc, o, err = cli(capsys, "sweep", f, "--out", out, "--chunk", "2", "--quiet")
    assert rc == 0 and "4 runs" in o
    # one line for the damaged part; the design rule's warning on RAC at K = 3000 may come too (once per
    # process, so it depends on what ran before in this worker)
    said = [ln for ln in err if "design rule" not in ln]
    assert len(said) == 1 and part.name in said[0] and "damaged" in said[0] and "redone" in said[0], err
    assert (tmp_path / "s.parquet.parts" / "damaged" / part.name).exists()
    again = pd.read_parquet(out).sort_values("run_id").reset_index(drop=True)
    pd.testing.assert_frame_equal(first[["run_id", "rms[all]"]], again[["run_id", "rms[all]"]])


def test_a_second_sweep_on_the_same_out_refuses(capsys, tmp_path):
    from flexjoint.studies.sweep import _Lock
    f = tmp_path / "s.toml"
    f.write_text(SMALL)
    out = tmp_path / "s.parquet"
    with _Lock(tmp_path / "s.parquet.parts", out):          # another sweep holds OUT
        refused(capsys, "sweep", f, "--out", out, "--quiet", needle=rf"another sweep \(pid {os.getpid()}\) is writing")
    assert not out.exists()
    assert cli(capsys, "sweep", f, "--out", out, "--quiet")[0] == 0     # the lock is freed with its holder


# --- scenario values ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("sets, needles", [
    (["metrics.t_dist_on=nan"], ["metrics.t_dist_on: must be a finite number, got nan"]),
    (["metrics.t_dist_on=5.0", "metrics.t_dist_off=6.0"], ["metrics.t_dist_on: 5 s is beyond the run's end"]),
    (["plant.P=[nan, 0.76, 0.87, 3.04, 0.87]"], ["plant.P[0]: must be a finite number, got nan"]),
    (["initial.q=[0, nan]"], ["initial.q[1]: must be a finite number, got nan"]),
    (["initial.theta=[0, nan]"], ["initial.theta[1]: must be a finite number, got nan"]),
    (["plant.stiffness=true"], ["plant.stiffness: must be a number or a list of numbers, got True"]),
    (['plant.stiffness="3000"'], ["plant.stiffness: must be a number or a list of numbers, got '3000'"]),
    (["plant.stiffness=inf"], ["plant.stiffness: must be a finite number"]),
    (["plant.P=[nan, 0.76, 0.87, 3.04, 0.87]", "initial.q=[0, nan]", "plant.stiffnes=3"],
     ["plant.stiffnes: unknown key", "plant.P[0]: must be a finite", "initial.q[1]: must be a finite"]),
])
def test_bad_values_are_named_before_the_banner(capsys, tmp_path, sets, needles):
    args = [x for s in sets for x in ("--set", s)]
    err = refused(capsys, "run", "paper", *args, "--out", tmp_path / "x", lines=len(needles))
    for n in needles:
        assert any(n in ln for ln in err), err
    assert nothing_in(tmp_path)


def test_metrics_json_is_strict_and_nan_becomes_null_with_a_reason(capsys, tmp_path):
    from flexjoint.metrics.table1 import to_jsonable
    from flexjoint.report.outputs import dumps
    assert to_jsonable({"rms[1]": float("nan"), "rms[2]": 0.5}) == {
        "rms[1]": {"value": None, "reason": "not a finite number (nan)"}, "rms[2]": 0.5}
    assert json.loads(dumps({"a": [np.inf, np.float64(np.nan), 1.0]})) == {"a": [None, None, 1.0]}
    rc, out, err = cli(capsys, "run", "paper", *SHORT, "--set", "actuators.torque_limit=inf",
                       "--set", "simulation.control_rate=5000.0", "--out", tmp_path / "r")
    assert rc == 0, err

    def no_constants(name):
        raise AssertionError(f"bare {name} in metrics.json")
    doc = json.loads((tmp_path / "r" / "metrics.json").read_text(), parse_constant=no_constants)
    assert doc["scenario"]["actuators"]["torque_limit"] is None and "null" in doc


@pytest.mark.parametrize("csv, needle", [
    ("t,a,b\n0,0,0\n0.5,abc,0\n1,0,0\n", "r.csv row 3, column 'a': 'abc' is not a number"),
    ("t,a,b\n0,0,0\n0.5,0,0,7\n1,0,0\n", "r.csv row 3: 4 fields, the header has 3"),
    ("", "r.csv is empty"),
    ("t,a,b\n0,0,0\n0.5,0,0\n0.4,0,0\n", "r.csv row 4: t = 0.4 is not after the row before"),
])
def test_csv_reference_problems_name_the_file_and_row(capsys, tmp_path, csv, needle):
    (tmp_path / "r.csv").write_text(csv)
    f = tmp_path / "c.toml"
    f.write_text('name = "c"\n[reference]\nkind = "csv"\nfile = "r.csv"\n[simulation]\nT = 1.0\n')
    refused(capsys, "run", f, "--out", tmp_path / "x", needle=re.escape(needle))
    assert not (tmp_path / "x").exists()


def test_binary_toml_is_named(capsys, tmp_path):
    f = tmp_path / "bin.toml"
    f.write_bytes(b"\x00\x01\xff\xfe")
    refused(capsys, "run", f, "--out", tmp_path / "x", needle="bin.toml is not a text TOML file")
    refused(capsys, "sweep", f, "--out", tmp_path / "x.parquet", needle="bin.toml is not a text TOML file")


def test_every_problem_of_a_file_at_once(capsys, tmp_path):
    f = tmp_path / "m.toml"
    f.write_text('name = "m"\n[plant]\nstiffnes = 3\n[controller]\nreading = "exact"\n[simulation]\nT = "3"\n')
    err = refused(capsys, "run", f, "--out", tmp_path / "x", lines=4)
    for key in ("plant.stiffnes: unknown key", "reference: required key is missing", "controller.reading:",
                "simulation.T: input should be a valid number"):
        assert any(key in ln for ln in err), err
    d = packaged_data("paper")
    d = set_path(set_path(d, "controller.gains.Ks", [80, -1]), "simulation.record_every", 0)
    with pytest.raises(ScenarioError) as ei:
        build(set_path(d, "metrics.band_frac", 2.0))
    assert len(ei.value.problems) == 3


def test_tune_and_check_refuse_bad_numbers(capsys, tmp_path):
    refused(capsys, "tune", "paper", "--weight", "nan", "--out", tmp_path / "t", needle="--weight: must be a finite")
    refused(capsys, "tune", "paper", "--weight", "-5", "--out", tmp_path / "t", needle="--weight: must be a finite number >= 0")
    refused(capsys, "tune", "paper", "--margin", "1.5", "--out", tmp_path / "t", needle="--margin: must be in")
    refused(capsys, "check", "paper", "--set", "initial.q=[0, nan]", needle=r"initial.q\[1\]: must be a finite number")
    assert nothing_in(tmp_path)


def test_rac_has_no_reading(capsys, tmp_path):
    refused(capsys, "simulate", "--controller", "rac", "--reading", "paper", "--out", tmp_path / "x",
            needle="--reading: RAC has no reading")
    assert nothing_in(tmp_path)


def test_study_help_and_list_give_one_list(capsys):
    from flexjoint.cli.main import build_parser
    from flexjoint.studies.catalogue import study_names
    rc, out, _ = cli(capsys, "study", "list")
    assert rc == 0 and out.split() == study_names()
    helptext = " ".join(build_parser()._subparsers._group_actions[0].choices["study"].format_help().split())
    assert ", ".join(study_names()) in helptext


# --- docs stand on their own --------------------------------------------------------------------------------
def test_no_spec_or_issue_talk_in_the_package_and_docs():
    files = [*(ROOT / "src" / "flexjoint").rglob("*.py"), *(ROOT / "src" / "flexjoint").rglob("*.toml"),
             *(ROOT / "docs").rglob("*.md"), ROOT / "README.md"]
    bad = re.compile(r"SPEC|the (speed|studies|hardening) issue|\bissue \d+|seed-paper|/work/shared")
    hits = [f"{f.relative_to(ROOT)}:{i}: {ln.strip()[:80]}" for f in files
            for i, ln in enumerate(f.read_text().splitlines(), 1) if bad.search(ln)]
    assert hits == []


def test_fidelity_sections_that_the_code_cites_exist():
    text = (ROOT / "docs" / "fidelity.md").read_text()
    cited = set()
    for f in (ROOT / "src" / "flexjoint").rglob("*.py"):
        cited |= set(re.findall(r"docs/fidelity\.md, '([^']+)'", f.read_text()))
    heads = {h.strip() for h in re.findall(r"^#+ (?:\d+\. )?(.+)$", text, flags=re.M)}
    assert cited and cited <= heads, cited - heads


# --- property-based: random mutations of the packaged scenarios ------------------------------------------------


def _leaves(d, prefix=""):
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            yield from _leaves(v, key + ".")
        elif not (isinstance(v, list) and v and isinstance(v[0], dict)):
            yield key


_numbers = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10 ** 6, 10 ** 6),
                     st.sampled_from([0.0, -1.0, 1e-9, 1e9, float("nan"), float("inf"), -float("inf")]))
_values = st.one_of(_numbers, st.booleans(), st.text(max_size=6), st.lists(_numbers, max_size=4),
                    st.sampled_from(["rest", "sines", "rac", "paper", "filter", [[1.0]], {}]))


@st.composite
def _mutation(draw):
    name = draw(st.sampled_from(packaged()))
    data = packaged_data(name)
    keys = sorted(_leaves(data)) + ["plant.bogus", "controller.gains.Kz", "simulation.T", "simulation.dt",
                                    "metrics.t_dist_on", "initial.theta", "reference.kind"]
    edits = draw(st.lists(st.tuples(st.sampled_from(keys), _values, st.sampled_from(["file", "set", "drop"])),
                          min_size=1, max_size=3))
    return name, data, edits


def _toml_value(v):
    return dump_toml({"v": v}).split("=", 1)[1].strip()


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_mutation())
def test_random_mutations_run_cleanly_or_are_refused_line_by_line(tmp_path_factory, m):
    name, data, edits = m
    root = tmp_path_factory.mktemp("fuzz")
    data = set_path(set_path(data, "simulation.T", 0.05), "metrics", {"t_dist_on": 0.02, "t_dist_off": 0.04})
    sets = []
    for key, value, how in edits:
        if how == "drop":
            head, _, last = key.rpartition(".")
            cur = data
            for part in head.split(".") if head else []:
                cur = cur.get(part, {}) if isinstance(cur, dict) else {}
            if isinstance(cur, dict):
                cur.pop(last, None)
        elif how == "set" and not isinstance(value, dict):
            sets += ["--set", f"{key}={_toml_value(value)}"]
        else:
            try:
                data = set_path(data, key, value)
            except ScenarioError:
                return
    f = root / "s.toml"
    try:
        f.write_text(dump_toml(data))
    except TypeError:
        return
    out = root / "out"
    import contextlib
    import io
    o, e = io.StringIO(), io.StringIO()
    old = os.environ.get("FLEXJOINT_MAX_STEPS")
    os.environ["FLEXJOINT_MAX_STEPS"] = "20000"                 # the size guard keeps every example short
    try:
        with contextlib.redirect_stdout(o), contextlib.redirect_stderr(e):
            rc = main(["run", str(f), *sets, "--out", str(out)])   # an exception here is a traceback
    finally:
        if old is None:
            os.environ.pop("FLEXJOINT_MAX_STEPS", None)
        else:
            os.environ["FLEXJOINT_MAX_STEPS"] = old
    p = subprocess.CompletedProcess([], rc, o.getvalue(), e.getvalue())
    err = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert "Traceback" not in p.stderr, p.stderr
    if p.returncode == 0:
        assert {x.name for x in out.iterdir()} == {"signals.csv", "signals.npz", "metrics.json", "run.png"}
        json.loads((out / "metrics.json").read_text(), parse_constant=lambda c: pytest.fail(f"bare {c}"))
    else:
        assert p.returncode in (2, 3), (p.returncode, p.stderr)     # 3: the run diverged (one line)
        problems = [ln for ln in err if not ln.startswith(("flexjoint: warning:", "flexjoint run: "))]
        assert problems and all(ln.startswith("flexjoint: error: ") for ln in problems), err
        assert len(set(problems)) == len(problems), err
        assert not out.exists(), err
    assert sorted(x.name for x in root.iterdir() if x.name.startswith(".flexjoint-")) == []


def test_warnings_are_one_line_each(tmp_path):
    import warnings
    before = warnings.formatwarning
    p = subprocess.run([sys.executable, "-m", "flexjoint", "run", "paper", *SHORT, "--set", "controller.gains.A1=500.0",
                        "--out", str(tmp_path / "r")], capture_output=True, text=True, timeout=300,
                       env=dict(os.environ, MPLBACKEND="Agg"))
    assert p.returncode == 0, p.stderr
    warn = [ln for ln in p.stderr.splitlines() if "warning:" in ln or ln.startswith(" ")]
    assert warn == ["flexjoint: warning: controller.gains.A1/B1: A != B, so the filter output is B/A times the "
                    "derivative at low frequency, not the derivative (docs/fidelity.md, 'Filter readings')"], p.stderr
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        main(["scenarios"])
    assert warnings.formatwarning is before                 # main() leaves the caller's warning format alone


# --- property-based: random URDF robots (mass, inertia, axis, joint types, limits) ------------------------------
_urdf_numbers = st.one_of(st.floats(-10.0, 10.0), st.sampled_from([0.0, -0.0, 1e-12, 1e12, float("nan"),
                                                                   float("inf"), -float("inf"), -1.0]))
_JOINT_TYPES = ["revolute"] * 9 + ["continuous", "prismatic", "planar", "fixed", "floating"]


@st.composite
def _urdf(draw):
    """A chain of 1-3 moving links, each number drawn from finite, extreme and non-finite values."""
    def num(good=st.floats(-1.0, 1.0)):
        bad = draw(st.integers(0, 40)) == 17                  # each number sensible, about one in 40 not
        v = draw(_urdf_numbers if bad else good)
        return repr(float(v)) if not math.isnan(v) else "nan"
    joints, links = [], ['  <link name="base"/>']
    parent = "base"
    for i in range(draw(st.integers(1, 3))):
        jt = draw(st.sampled_from(_JOINT_TYPES))
        axis = draw(st.sampled_from(["0 0 1", "0 -1 0", "1 1 0", "0.6 0.8 0"] * 4 + ["0 0 0", "nan 0 1"]))
        lo, hi = num(st.floats(-3.0, -0.5)), num(st.floats(0.5, 3.0))
        m = num(st.floats(0.01, 5.0))
        a, b = draw(st.floats(0.05, 1.0)), draw(st.floats(0.05, 1.0))
        ixx, iyy = num(st.just(a)), num(st.just(b))
        izz = num(st.floats(abs(a - b) + 1e-3, a + b))              # principal moments that make a body
        ixy = num(st.just(0.0))
        ox = num(st.floats(0.0, 1.0))
        joints.append(f'  <joint name="j{i + 1}" type="{jt}"><parent link="{parent}"/><child link="l{i + 1}"/>'
                      f'<origin xyz="{ox} 0 0" rpy="0 0 0"/><axis xyz="{axis}"/>'
                      f'<limit lower="{lo}" upper="{hi}" effort="{num(st.floats(1.0, 100.0))}" velocity="10"/>'
                      '</joint>')
        links.append(f'  <link name="l{i + 1}"><inertial><origin xyz="0.3 0 0" rpy="0 0 0"/><mass value="{m}"/>'
                     f'<inertia ixx="{ixx}" ixy="{ixy}" ixz="0" iyy="{iyy}" iyz="0" izz="{izz}"/></inertial>'
                     f'</link>')
        parent = f"l{i + 1}"
    text = '<?xml version="1.0"?>\n<robot name="fuzz">\n' + "\n".join(links + joints) + "\n</robot>\n"
    cut = draw(st.sampled_from([None] * 20 + [0, 40, -30]))             # sometimes a truncated or empty file
    return text if cut is None else text[:cut]


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.function_scoped_fixture])
@given(_urdf())
def test_random_urdf_robots_load_cleanly_or_are_refused_in_one_line(tmp_path, capfd, monkeypatch, text):
    """Every URDF either loads (a finite arm whose M(q) at q = 0 is positive definite) or is refused with one
    ValueError line naming the file and its link or joint, and nothing of Pinocchio's reaches stderr."""
    pytest.importorskip("pinocchio")
    from flexjoint.models.urdf import load_urdf
    monkeypatch.setenv("FLEXJOINT_COMPILE_HELPER", "0")          # no compile helper for robots that load
    f = tmp_path / "fuzz.urdf"
    f.write_text(text)
    try:
        arm = load_urdf(f)
    except ValueError as exc:
        msg = str(exc)
        assert "\n" not in msg and msg, msg
        assert msg.startswith("urdf: fuzz.urdf") or re.match(r"joint 'j\d' is a \w+ joint \(URDF type=", msg), msg
        if msg.startswith("urdf: fuzz.urdf: "):
            assert re.match(r"urdf: fuzz.urdf: (link|joint) '(l|j)\d'|urdf: fuzz.urdf: the (root|arm|robot)",
                            msg) or "a <" in msg, msg
    else:
        assert arm.n >= 1 and np.all(np.isfinite(arm.pi)) and np.all(np.isfinite(arm.mc()))
        assert all(abs(np.linalg.norm(a) - 1.0) < 1e-12 for a in arm.axes)
    out, err = capfd.readouterr()
    assert err == "", err


# --- property-based: the standalone Controller's arguments (types, shapes, finite extremes, out) -------------------
_CTRL_NAMES = ("t", "q", "theta", "dt", "qdot", "thetadot", "q_d", "q_d_dot", "q_d_ddot", "out")
_scalars = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10, 10 ** 6),
                     st.sampled_from([0.0, 1e-4, 1e-3, 1.0, 1e300, -1e-4, True, "0.1", 1j, None]))
_entries = st.one_of(st.floats(-1.0, 1.0), st.sampled_from([0.0, 1e150, -1e7, float("nan"), float("inf")]))


@st.composite
def _ctrl_value(draw, kind):
    if kind in ("t", "dt"):
        return draw(_scalars)
    shape = draw(st.sampled_from([(2,), (2,), (2,), (3,), (2, 1), ()]))
    dtype = draw(st.sampled_from([float, float, float, np.float32, int, complex, bool]))
    vals = draw(st.lists(_entries, min_size=int(np.prod(shape)), max_size=int(np.prod(shape))))
    with np.errstate(all="ignore"):
        a = np.array(vals, dtype=float).reshape(shape)
        try:
            a = a.astype(dtype)
        except (OverflowError, ValueError):
            pass
    if kind == "out" and draw(st.booleans()):
        a = np.zeros(2)
        a.flags.writeable = False
    return draw(st.sampled_from([a, a.tolist() if isinstance(a, np.ndarray) else a, "ab", None]))


@st.composite
def _ctrl_calls(draw):
    calls = []
    for _ in range(draw(st.integers(1, 4))):
        kw = {}
        for k in draw(st.lists(st.sampled_from(_CTRL_NAMES), min_size=1, max_size=3, unique=True)):
            kw[k] = draw(_ctrl_value(k))
        calls.append(kw)
    return draw(st.sampled_from(["bound", "online"])), draw(st.sampled_from(["ra-oftc", "rac"])), calls


def _ctrl_view(c):
    return (c.state.copy(), c.u, {k: v.copy() for k, v in c.signals.items()}, c.t)


def _same_view(a, b):
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert a[3] == b[3] and a[2].keys() == b[2].keys()
    for k in a[2]:
        np.testing.assert_array_equal(a[2][k], b[2][k])


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_ctrl_calls())
def test_random_controller_calls_are_clean_or_refused_leaving_the_state_as_a_twin(m):
    """A valid call equals the twin's; a bad one is one line naming an argument and leaves the controller
    bit-identical to a twin that never saw it (state, torque, signals, time), so the next call agrees."""
    from flexjoint import RAC, RAOFTC, Controller, FlexibleJointPlant, section6_reference, two_link
    mode, law, calls = m
    plant = FlexibleJointPlant(two_link(), K=1e4)
    ref = section6_reference()
    spec = RAOFTC.section6(reading="implementable") if law == "ra-oftc" else RAC.section6()
    c, twin = (Controller(spec, plant, ref if mode == "bound" else None) for _ in range(2))
    x = plant.rest_state(np.zeros(2))
    base = dict(q=x[:2].copy(), theta=x[2:4].copy())
    if law == "rac":
        base.update(qdot=np.zeros(2), thetadot=np.zeros(2))
    if mode == "online":
        qd, qdd, qddd = ref(0.0)
        base.update(q_d=qd, q_d_dot=qdd, q_d_ddot=qddd)
    for cc in (c, twin):
        cc.reset(0.0, **base)
    t = 0.0
    for kw in calls:
        args = {**base, "t": t, "dt": 1e-4, **kw}
        if args.get("out", 0) is None:
            args.pop("out")
        before = _ctrl_view(c)
        try:
            u = c.step(**args)
        except ValueError as exc:                        # (ArgumentTypeError is one too)
            msg = str(exc)
            assert "\n" not in msg and msg.split(":")[0] in _CTRL_NAMES + ("step",), msg
            _same_view(_ctrl_view(c), before)
            _same_view(_ctrl_view(c), _ctrl_view(twin))
            continue
        b = twin.step(**args)
        np.testing.assert_array_equal(u, b)
        assert np.all(np.isfinite(u)) and np.all(np.isfinite(c.state))
        t = args["t"] + args["dt"]
    # the next call returns what the twin returns, or both refuse it alike (after an accepted dt = 2^40 s, a
    # full-state law's t is so large that t + 1e-4 rounds to t: refused, "below the resolution of t")
    args = {**base, "t": t, "dt": 1e-4}
    try:
        u = c.step(**args)
    except ValueError as exc:
        with pytest.raises(ValueError) as twin_exc:
            twin.step(**args)
        assert str(twin_exc.value) == str(exc) and "resolution of t" in str(exc), str(exc)
        _same_view(_ctrl_view(c), _ctrl_view(twin))
    else:
        np.testing.assert_array_equal(u, twin.step(**args))
