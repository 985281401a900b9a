"""Sweeps: expansion, resumability, Parquet rows, a real Dask LocalCluster, plots."""
import os
import subprocess
import sys

import pandas as pd
import pytest

from flexjoint.scenarios.schema import ScenarioError, packaged_data
from flexjoint.studies.sweep import SweepSpec, _run_chunk, expand, finished_ids, load_sweep, run_sweep

SWEEP = """
base = "paper"
controllers = ["ra-oftc", "rac"]
[set]
"simulation.T" = 0.6
"simulation.dt" = 2e-4
"metrics.t_dist_on" = 0.4
"metrics.t_dist_off" = 0.5
[grid]
"plant.stiffness" = [300.0, 3000.0, 10000.0]
"controller.gains.Ks" = [60.0, 80.0]
"""


@pytest.fixture
def sweep_file(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text(SWEEP)
    return f


def test_grid_expansion(sweep_file):
    spec = load_sweep(sweep_file)
    pts = expand(spec)
    assert len(pts) == 3 * 2 * 2
    assert len({p["run_id"] for p in pts}) == 12
    ks = sorted({p["params"]["plant.stiffness"] for p in pts})
    assert ks == [300.0, 3000.0, 10000.0]
    rac = [p for p in pts if p["params"]["controller.kind"] == "rac"]
    assert all("reading" not in p["data"]["controller"] for p in rac)


def test_random_samples_are_seeded():
    d = packaged_data("paper")
    a = expand(SweepSpec(d, None, ranges={"controller.gains.Ks": [60.0, 100.0]}, samples=5, seed=4))
    b = expand(SweepSpec(d, None, ranges={"controller.gains.Ks": [60.0, 100.0]}, samples=5, seed=4))
    c = expand(SweepSpec(d, None, ranges={"controller.gains.Ks": [60.0, 100.0]}, samples=5, seed=5))
    va = [p["params"]["controller.gains.Ks"] for p in a]
    assert va == [p["params"]["controller.gains.Ks"] for p in b]
    assert va != [p["params"]["controller.gains.Ks"] for p in c]
    assert all(60.0 <= v <= 100.0 for v in va)


def test_bad_sweep_files(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text('base = "paper"\n[grid]\n"plant.stiffness" = 5\n')
    with pytest.raises(ScenarioError, match="sweep.grid.plant.stiffness: must be a non-empty list"):
        load_sweep(f)
    f.write_text('base = "nope"\n')
    with pytest.raises(ScenarioError, match="sweep.base: no such scenario 'nope'"):
        load_sweep(f)
    f.write_text('base = "paper"\n[grdi]\n')
    with pytest.raises(ScenarioError, match="sweep.grdi: unknown key"):
        load_sweep(f)


def test_sweep_rows_and_resume(sweep_file, tmp_path):
    out = tmp_path / "s.parquet"
    spec = load_sweep(sweep_file)
    df = run_sweep(spec, out, chunk=5, progress=False)
    assert len(df) == 12 and out.exists()
    assert set(df["param:plant.stiffness"]) == {300.0, 3000.0, 10000.0}
    soft = df[df["param:plant.stiffness"] == 300.0]
    assert soft["diverged"].all() and (soft["t_diverged"] > 0).all()
    stiff = df[df["param:plant.stiffness"] == 10000.0]
    assert not stiff["diverged"].any() and stiff["rms[all]"].notna().all()
    # a rerun skips everything
    before = sorted(p.name for p in (tmp_path / "s.parquet.parts").glob("part-*.parquet"))
    df2 = run_sweep(spec, out, chunk=5, progress=False)
    after = sorted(p.name for p in (tmp_path / "s.parquet.parts").glob("part-*.parquet"))
    assert before == after and len(df2) == 12


def test_killed_sweep_completes_the_rest(sweep_file, tmp_path):
    """Simulate a kill: only the first chunk's part exists; the rerun finishes exactly the missing runs."""
    spec = load_sweep(sweep_file)
    pts = expand(spec)
    parts = tmp_path / "k.parquet.parts"
    parts.mkdir()
    rows = _run_chunk(pts[:4], None)
    pd.DataFrame(rows).to_parquet(parts / "part-00000-1.parquet", index=False)
    (parts / ".part-00001-1.tmp").write_bytes(b"half-written")   # a part cut short by the kill
    assert finished_ids(parts) == {p["run_id"] for p in pts[:4]}
    df = run_sweep(spec, tmp_path / "k.parquet", chunk=4, progress=False)
    assert sorted(df["run_id"]) == sorted(p["run_id"] for p in pts)
    full = run_sweep(spec, tmp_path / "full.parquet", chunk=12, progress=False)
    cols = ["run_id", "rms[all]", "diverged"]
    a = df[cols].sort_values("run_id").reset_index(drop=True)
    b = full[cols].sort_values("run_id").reset_index(drop=True)
    pd.testing.assert_frame_equal(a, b)


def test_a_bad_axis_value_is_refused_before_any_run(tmp_path):
    d = packaged_data("paper")
    d["simulation"]["T"] = 0.2
    spec = SweepSpec(d, None, grid={"plant.stiffness": [-1.0, 1e4]})
    with pytest.raises(ScenarioError, match=r"plant.stiffness: must be positive.*\(sweep.grid.plant.stiffness = -1\)"):
        run_sweep(spec, tmp_path / "r.parquet", progress=False)
    assert list(tmp_path.iterdir()) == []


def test_points_refused_only_in_combination_get_a_row(tmp_path):
    from flexjoint.studies.sweep import summary
    d = packaged_data("paper")
    d["simulation"]["T"] = 0.2
    spec = SweepSpec(d, None, grid={"metrics.t_dist_on": [0.5, 1.5], "metrics.t_dist_off": [1.2, 3.0]})
    df = run_sweep(spec, tmp_path / "r.parquet", progress=False)
    bad = df[(df["param:metrics.t_dist_on"] == 1.5) & (df["param:metrics.t_dist_off"] == 1.2)].iloc[0]
    assert bad["error"].startswith("metrics.t_dist_off: must be >= metrics.t_dist_on")
    assert summary(df) == (4, 0, 1)


def test_dask_localcluster_gives_the_same_rows(sweep_file, tmp_path):
    from distributed import LocalCluster
    spec = load_sweep(sweep_file)
    local = run_sweep(spec, tmp_path / "l.parquet", chunk=4, progress=False)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        dk = run_sweep(spec, tmp_path / "d.parquet", chunk=4, progress=False, dask_address=cluster.scheduler_address)
    cols = ["run_id", "rms[all]", "max_torque[1]", "diverged", "t_diverged"]
    pd.testing.assert_frame_equal(local[cols].sort_values("run_id").reset_index(drop=True),
                                  dk[cols].sort_values("run_id").reset_index(drop=True))


def test_cli_sweep_and_plot(sweep_file, tmp_path):
    env = dict(os.environ, MPLBACKEND="Agg")
    out = tmp_path / "c.parquet"
    p = subprocess.run([sys.executable, "-m", "flexjoint", "sweep", str(sweep_file), "--out", str(out), "--quiet"],
                       capture_output=True, text=True, env=env, timeout=600)
    assert p.returncode == 0, p.stderr
    assert "12 runs" in p.stdout and "diverged" in p.stdout
    png = tmp_path / "c.png"
    p = subprocess.run([sys.executable, "-m", "flexjoint", "plot", str(out), "--out", str(png)],
                       capture_output=True, text=True, env=env, timeout=300)
    assert p.returncode == 0, p.stderr
    assert png.stat().st_size > 20_000
    p = subprocess.run([sys.executable, "-m", "flexjoint", "plot", str(out), "--metric", "nope"],
                       capture_output=True, text=True, env=env, timeout=300)
    assert p.returncode == 2 and "plot.metric: no column 'nope'" in p.stderr


def test_cli_grid_option(tmp_path):
    env = dict(os.environ, MPLBACKEND="Agg")
    base = tmp_path / "b.toml"
    base.write_text('base = "paper"\n[set]\n"simulation.T" = 0.3\n"simulation.dt" = 2e-4\n')
    out = tmp_path / "g.parquet"
    p = subprocess.run([sys.executable, "-m", "flexjoint", "sweep", str(base), "--grid", "plant.stiffness=[3000, 10000]",
                        "--controllers", "ra-oftc,rac", "--out", str(out), "--quiet"],
                       capture_output=True, text=True, env=env, timeout=600)
    assert p.returncode == 0, p.stderr
    df = pd.read_parquet(out)
    assert len(df) == 4 and set(df["param:plant.stiffness"]) == {3000, 10000}
    p = subprocess.run([sys.executable, "-m", "flexjoint", "sweep", str(base), "--grid", "plant.stiffness=abc",
                        "--out", str(tmp_path / "x.parquet")], capture_output=True, text=True, env=env, timeout=300)
    assert p.returncode == 2 and "--grid plant.stiffness: values must be a non-empty TOML list" in p.stderr
    assert not (tmp_path / "x.parquet").exists()


def test_a_sweep_honours_the_scenarios_integrator_settings():
    """simulation.rtol sets the batch's automatic step as it sets simulate()'s; a dopri5 point runs alone,
    through simulate(), with the metrics simulate(method='dopri5') gives."""
    from flexjoint import simulate
    from flexjoint.metrics.table1 import table1_metrics
    from flexjoint.scenarios.schema import build
    from flexjoint.simulation.stepsize import choose_dt
    d = packaged_data("paper")
    d["simulation"] = {"T": 0.1}
    spec = SweepSpec(d, None, grid={"simulation.rtol": [1e-6, 1e-9]})
    rows = {r["param:simulation.rtol"]: r for r in _run_chunk(expand(spec), None)}
    sc = build(d)
    for rtol in (1e-6, 1e-9):
        auto = choose_dt(sc.plant, sc.controller, sc.reference, sc.disturbance, T=0.1, x0=sc.x0, rtol=rtol).dt
        assert auto / 1.01 < rows[rtol]["dt"] <= auto, (rtol, rows[rtol]["dt"], auto)   # rounded down, 3 digits
    assert rows[1e-9]["dt"] < 0.5 * rows[1e-6]["dt"]
    dd = dict(d, simulation={"T": 0.1, "method": "dopri5"})
    row, = _run_chunk(expand(SweepSpec(dd, None, grid={"controller.gains.Ks": [70.0]})), None)
    sc = build(dict(dd, controller=dict(dd["controller"], gains=dict(dd["controller"]["gains"], Ks=70.0))))
    r = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, **sc.simulate_kwargs())
    m = table1_metrics(r, sc.reference.peak_amplitude(), sc.metric_settings())
    assert row["error"] == "" and row["rms[all]"] == m["rms[all]"] and row["dt"] == r.settings["simulation"]["dt"]
