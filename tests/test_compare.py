"""`flexjoint compare` (studies/compare.py, report/compare_html.py), CI-sized: T = 0.3 s, two controllers,
two scenarios (one continuous, one sampled-data, both run by run; the batch engine's path, which a group takes
when it fills the lanes, is checked against them below)."""
import json
import os
import re

import numpy as np
import pandas as pd
import pytest

from flexjoint.cli.main import main
from flexjoint.studies.compare import (METRICS, SCENARIOS, check_names, league_table, points, run_compare,
                                       scenario, scenario_data)

T = 0.3
CTRLS = ["ra-oftc", "rac"]
SCENS = ["paper", "encoders"]


@pytest.fixture(scope="module")
def done(tmp_path_factory):
    out = tmp_path_factory.mktemp("compare") / "out"
    r = run_compare(out, controllers=CTRLS, scenarios=SCENS, T=T, progress=False)
    return out, r


def test_the_scenario_set():
    assert [s.name for s in SCENARIOS] == ["paper", "soft-joints", "model-error", "payload", "encoders"]
    P = np.array(scenario_data(scenario("paper"))["plant"]["P"])
    assert scenario_data(scenario("soft-joints"))["plant"]["stiffness"] == 3000.0
    np.testing.assert_allclose(scenario_data(scenario("model-error"))["controller"]["nominal"]["P"], 1.2 * P)
    assert scenario_data(scenario("payload"), T=3.0)["plant"]["changes"] == [{"t": 1.5, "payload": 1.0}]
    enc = scenario_data(scenario("encoders"))
    assert enc["simulation"]["control_rate"] == 1000.0 and enc["sensors"]["counts_link"] == 2.0 ** 16
    # each law runs with its own parameters; the nominal model stays
    pts = points(["rac"], [scenario("model-error")], T=1.0)
    assert set(pts[0]["data"]["controller"]) == {"kind", "nominal"}
    assert pts[0]["data"]["simulation"]["T"] == 1.0
    assert check_names()[0][:2] == ["ra-oftc", "rac"]          # every registered law by default


def test_files_and_one_row_per_scenario_and_controller(done):
    out, r = done
    for f in ("league.md", "league.csv", "compare.html", "runs.parquet"):
        assert (out / f).is_file() and (out / f).stat().st_size > 0
    lg = pd.read_csv(out / "league.csv")
    assert len(lg) == 4
    assert sorted(zip(lg["scenario"], lg["controller"])) == sorted((s, c) for s in SCENS for c in CTRLS)
    assert not lg["diverged"].any() and lg["error"].isna().all()
    for m, _, _ in METRICS:
        assert (lg[m] > 0).all()
    runs = pd.read_parquet(out / "runs.parquet")
    assert len(runs) == 4 and all(len(t) > 10 for t in runs["trace_t"])
    md = (out / "league.md").read_text()
    assert "## Overall" in md and "## paper" in md and "## encoders" in md and "mean of the four metric ranks" in md
    # the batch engine's row equals a single run's metrics
    from flexjoint.scenarios.schema import build
    from flexjoint.simulation import simulate
    from flexjoint.studies.compare import run_metrics
    p = next(p for p in points(["rac"], [scenario("paper")], T=T))
    sc = build(p["data"])
    res = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, **sc.simulate_kwargs())
    row = r.league[(r.league["scenario"] == "paper") & (r.league["controller"] == "rac")].iloc[0]
    for k, v in run_metrics(res.t, res.e, res.u, T).items():
        assert row[k] == pytest.approx(v, rel=1e-9), k


def test_html_is_self_contained(done):
    out, _ = done
    page = (out / "compare.html").read_text()
    assert not re.search(r"""(src|href)\s*=\s*["']?\s*(https?:|//)""", page, re.I)
    assert "<script" not in page.lower() and "<link" not in page.lower() and "@import" not in page
    imgs = re.findall(r'<img src="([^"]*)"', page)
    assert len(imgs) == len(METRICS) + len(SCENS)                  # a bar chart per metric, traces per scenario
    assert all(s.startswith("data:image/png;base64,") for s in imgs)
    assert "Where each controller diverged" in page and "RA-OFTC" in page


def test_ranks_follow_the_metrics(done):
    _, r = done
    lg = r.league
    for s in SCENS:
        d = lg[lg["scenario"] == s]
        for m, _, _ in METRICS:
            o = d.sort_values(f"rank_{m}")
            assert np.all(np.diff(o[m].to_numpy()) >= 0), (s, m)
        assert np.all(np.diff(d.sort_values("rank")["score"].to_numpy()) >= 0)
    ov = r.overall
    assert np.all(np.diff(ov.sort_values("rank")["mean_rank"].to_numpy()) >= 0)


def test_ranking_rules_on_a_made_up_table():
    """Smaller is better; ties share the better rank; a diverged run ranks last on every metric."""
    rows = []
    vals = {"a": (1.0, 1.0, 5.0, 5.0), "b": (2.0, 2.0, 1.0, 1.0), "c": (0.5, 0.5, 0.5, 0.5)}
    for c, v in vals.items():
        rows.append({"scenario": "paper", "controller": c, "title": c.upper(), **dict(zip([m for m, _, _ in METRICS], v)),
                     "diverged": c == "c", "t_diverged": 0.1 if c == "c" else np.nan,
                     "diverged_signal": "q[0]" if c == "c" else "", "error": ""})
    lg, ov = league_table(pd.DataFrame(rows), ["a", "b", "c"], [scenario("paper")])
    lg = lg.set_index("controller")
    assert list(lg.loc["c", [f"rank_{m}" for m, _, _ in METRICS]]) == [3, 3, 3, 3]
    assert lg.loc["a", "rank_rms_e"] == 1 and lg.loc["b", "rank_max_u"] == 1
    assert lg.loc["a", "score"] == lg.loc["b", "score"] == 1.5
    assert (lg.loc["a", "rank"], lg.loc["b", "rank"], lg.loc["c", "rank"]) == (1, 2, 3)   # tie broken by RMS(e)
    assert list(ov["controller"]) == ["a", "b", "c"] and ov.iloc[2]["diverged_in"] == "paper (t = 0.1 s)"


def test_resumable(done, tmp_path):
    out, r = done
    parts = out / "runs.parquet.parts"
    before = sorted(p.name for p in parts.glob("part-*.parquet"))
    again = run_compare(out, controllers=CTRLS, scenarios=SCENS, T=T, progress=False)
    assert again.new_runs == 0
    assert sorted(p.name for p in parts.glob("part-*.parquet")) == before
    cols = ["scenario", "controller", *[m for m, _, _ in METRICS], "rank"]
    pd.testing.assert_frame_equal(again.league[cols], r.league[cols])
    # a run killed after one chunk: the rerun does only the missing runs
    import shutil
    cut = tmp_path / "cut"
    shutil.copytree(out, cut)
    first = sorted((cut / "runs.parquet.parts").glob("part-*.parquet"))
    first[-1].unlink()
    (cut / "runs.parquet.parts" / ".part-00009-1.tmp").write_bytes(b"half-written")
    missing = len(pd.read_parquet(out / "runs.parquet")) - sum(len(pd.read_parquet(f)) for f in first[:-1])
    redo = run_compare(cut, controllers=CTRLS, scenarios=SCENS, T=T, progress=False)
    assert redo.new_runs == missing > 0
    pd.testing.assert_frame_equal(redo.league[cols], r.league[cols])


def test_cli_reads_back_and_prints_the_ranking(done, capsys):
    out, _ = done
    rc = main(["compare", "--controllers", ",".join(CTRLS), "--scenarios", ",".join(SCENS), "--T", str(T),
               "--out", str(out)])
    cap = capsys.readouterr()
    assert rc == 0
    assert "| rank | controller | mean scenario rank | paper | encoders |" in cap.out
    assert "0 runs done now, 4 read back" in cap.err


@pytest.mark.parametrize("argv, message", [
    (["--controllers", "ra-oftc,nope"], "--controllers: unknown controller 'nope'; choose from ra-oftc, rac"),
    (["--scenarios", "paper,nope"], "--scenarios: unknown scenario 'nope'; choose from paper, soft-joints"),
    (["--controllers", "rac,rac"], "--controllers: a controller is listed twice"),
])
def test_bad_input_is_refused_in_one_line_with_nothing_written(tmp_path, capsys, argv, message):
    out = tmp_path / "out"
    rc = main(["compare", *argv, "--T", "0.1", "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2 and err.startswith(f"flexjoint: error: {message}") and err.count("\n") == 1
    assert list(tmp_path.iterdir()) == []


def test_bad_out_is_refused(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    for out in (f, f / "sub"):
        rc = main(["compare", "--scenarios", "paper", "--T", "0.1", "--out", str(out), "--quiet"])
        err = capsys.readouterr().err
        assert rc == 2 and err.startswith("flexjoint: error: --out: ") and err.count("\n") == 1
    assert [p.name for p in tmp_path.iterdir()] == ["file"] and f.read_text() == "x"


def test_dask_gives_the_same_rows(done, tmp_path):
    from distributed import LocalCluster
    _, r = done
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=":0") as cluster:
        dk = run_compare(tmp_path / "d", controllers=CTRLS, scenarios=["paper"], T=T, progress=False,
                         dask_address=cluster.scheduler_address)
    assert dk.new_runs == 2
    a = r.league[r.league["scenario"] == "paper"].set_index("controller")
    b = dk.league.set_index("controller")
    for m, _, _ in METRICS:
        np.testing.assert_array_equal(a.loc[CTRLS, m].to_numpy(), b.loc[CTRLS, m].to_numpy())


def test_a_group_runs_in_the_batch_or_one_by_one_with_the_same_rows(monkeypatch):
    """A group of continuous runs that fills the lanes goes to the batch engine, a smaller one runs one by one
    at the group's step: the rows agree (e and u exactly, metrics to the rounding of the batch's time grid),
    a group of BATCH_MIN members or more takes the batch, and the payload scenario (a plant change: a group of
    its own) and the sampled-data one run alone either way."""
    from flexjoint.studies import compare
    scs = [scenario(n) for n in ("paper", "soft-joints", "model-error", "payload", "encoders")]
    pts = points(CTRLS, scs, T=0.2)
    _, work = compare.plan_chunk(pts)
    assert [e for e, _, _ in work] == ["single"] * len(work)
    assert sorted(len(m) for e, _, m in work) == [1, 1, 1, 1, 3, 3]     # per law: 3 share a grid; payload, encoders
    one = {r["run_id"]: r for r in compare.run_chunk(pts)}
    monkeypatch.setattr(compare, "BATCH_MIN", 3)
    _, work = compare.plan_chunk(pts)
    assert sorted((e, len(m)) for e, _, m in work) == [("batch", 3)] * 2 + [("single", 1)] * 4
    batch = {r["run_id"]: r for r in compare.run_chunk(pts)}
    assert set(one) == set(batch) == {p["run_id"] for p in pts}
    for rid, a in one.items():
        b = batch[rid]
        assert a["error"] == b["error"] == "" and a["diverged"] == b["diverged"] is False, (a["scenario"], a["error"])
        assert a["dt"] == b["dt"]
        for m, _, _ in METRICS:
            np.testing.assert_allclose(a[m], b[m], rtol=1e-12, atol=0, err_msg=f"{a['scenario']} {m}")
        traces = [k for k in a if k.startswith(("trace_e", "trace_u"))]
        assert len(traces) == 4
        for k in traces:
            np.testing.assert_array_equal(a[k], b[k])
        np.testing.assert_allclose(a["trace_t"], b["trace_t"], rtol=0, atol=1e-12)


def test_an_automatic_step_group_one_by_one_runs_at_the_batchs_step_and_grid(monkeypatch):
    """A robot's task has no dt: the group's step is the automatic one rounded down to 3 digits, and a run one by
    one takes that step and records every step, as the batch does (not the scenario's own automatic dt)."""
    from flexjoint.studies import compare
    pts = points(["ra-oftc"], compare.robot_scenarios(["three-link"], 0.2), T=0.2)
    (one,) = compare.run_chunk(pts)
    monkeypatch.setattr(compare, "BATCH_MIN", 1)
    assert [e for e, _, _ in compare.plan_chunk(pts)[1]] == ["batch"]
    (batch,) = compare.run_chunk(pts)
    assert one["error"] == batch["error"] == "" and not one["diverged"]
    assert one["dt"] == batch["dt"] and one["dt"] == pytest.approx(float(f"{one['dt']:.3g}"), rel=1e-12)
    assert len(one["trace_t"]) == len(batch["trace_t"])
    for m, _, _ in METRICS:
        np.testing.assert_allclose(one[m], batch[m], rtol=1e-12, atol=0, err_msg=m)


def test_a_cold_compare_compiles_the_later_laws_beside(monkeypatch):
    """On a cold cache the helper gets the chunks after the first whose law was never compiled, last first;
    on a warm one it is not started.  What it runs compiles every engine that run_chunk then uses: after it,
    run_chunk adds no compiled signature to any of the package's kernels."""
    from flexjoint import _jit
    from flexjoint.studies import compare
    pts = points(["ra-oftc", "rac", "pd-gravity"], [scenario(n) for n in ("paper", "payload", "encoders")], T=0.2)
    chunks = [pts[i:i + 3] for i in range(0, len(pts), 3)]
    started = []
    monkeypatch.setattr(_jit, "compile_in_background", lambda target, payload=None, **kw: started.append(
        (target, payload)) or "proc")
    monkeypatch.setattr(_jit, "is_cached", lambda fn: False)
    assert compare.compile_later_chunks(chunks) == "proc"
    assert started == [("flexjoint.studies.compare:compile_beside", [chunks[2], chunks[1]])]
    monkeypatch.setattr(_jit, "is_cached", lambda fn: True)
    assert compare.compile_later_chunks(chunks) is None and len(started) == 1
    if os.environ.get("NUMBA_DISABLE_JIT") == "1":
        return
    json.loads(json.dumps(chunks))                       # the payload travels as JSON
    done = compare.compile_beside(chunks[1:2])
    assert done == {"ran": [("single", "rac", 1), ("single", "rac", 1), ("single", "rac", 1)], "failed": []}
    before = {k: set(d.overloads) for k, d in _jit.DISPATCHERS.items()}
    rows = compare.run_chunk(chunks[1])
    after = {k: set(d.overloads) for k, d in _jit.DISPATCHERS.items()}
    assert {k: v - before.get(k, set()) for k, v in after.items() if v - before.get(k, set())} == {}
    assert [r["error"] for r in rows] == ["", "", ""]


def test_the_page_is_the_same_drawn_in_one_process_or_two(done, monkeypatch):
    """compare.html's figures are drawn by a forked worker and this process in turn (two cores); the page is
    byte for byte the one drawn here alone, and every figure is in it, in order."""
    from flexjoint.report import compare_html as ch
    _, r = done
    kw = dict(T=T, controllers=CTRLS)
    one = ch.compare_html(r.league, r.overall, r.runs, r.scenarios, processes=1, **kw)
    forked = []
    monkeypatch.setattr(ch, "_fork_is_safe", lambda: forked.append(1) or True)   # the test runner's own threads
    two = ch.compare_html(r.league, r.overall, r.runs, r.scenarios, processes=2, **kw)
    assert forked, "the two-process path was not taken"
    assert one == two
    assert one.count('src="data:image/png;base64,') == len(METRICS) + len(SCENS)
    assert one.index('alt="bar chart of RMS(e)"') < one.index('alt="traces, paper"') < one.index('alt="traces, encoders"')
