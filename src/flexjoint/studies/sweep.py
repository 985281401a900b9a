"""Sweeps: a base scenario expanded over key paths (grid or seeded random samples), run in
parallel, one Parquet row per run, resumable.

Sweep file (TOML):

    base = "paper"                       # a packaged scenario, or a path relative to this file
    controllers = ["ra-oftc", "rac"]     # optional: every point with each controller
    [set]                                # optional: fixed overrides for the whole sweep
    "simulation.dt" = 5e-4
    [grid]                               # the Cartesian product of these lists
    "plant.stiffness" = [1000.0, 3000.0, 10000.0]
    "controller.gains.KD" = [0.005, 0.01, 0.02]
    [random]                             # optional: seeded uniform samples
    samples = 20
    seed = 1
    [random.ranges]
    "controller.gains.Ks" = [60.0, 100.0]

Each run's row holds its swept values (one column per key path), the
controller, whether it diverged (time and state), every Table I metric, and
an error message for a point that the scenario validation refused.  Rows are
written as each chunk finishes (OUT.parts/part-*.parquet, then OUT); a sweep
killed at any moment and started again skips the runs it finished.
"""
from __future__ import annotations

import hashlib
import itertools
import json
import os
import sys
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..scenarios.schema import ScenarioError, build, packaged, packaged_data, set_path


@dataclass
class SweepSpec:
    base: dict
    base_dir: Path | None
    grid: dict = field(default_factory=dict)
    ranges: dict = field(default_factory=dict)
    samples: int = 0
    seed: int = 0
    controllers: list = field(default_factory=list)
    fixed: dict = field(default_factory=dict)
    name: str = "sweep"


def _base_data(base: str, rel: Path | None):
    p = Path(base)
    if rel is not None and not p.is_absolute():
        p = rel / p
    if p.is_file():
        return tomllib.loads(p.read_text()), p.parent
    if base in packaged():
        return packaged_data(base), None
    raise ScenarioError(f"sweep.base: no such scenario {base!r} (packaged: {', '.join(packaged())})")


def load_sweep(path) -> SweepSpec:
    """Read a sweep file; a plain scenario file is accepted as a base with no axes."""
    p = Path(path)
    if not p.is_file():
        if str(path) in packaged():
            return SweepSpec(packaged_data(str(path)), None, name=str(path))
        raise ScenarioError(f"sweep: no such file {str(path)!r}")
    try:
        d = tomllib.loads(p.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"sweep: {p.name} is not valid TOML ({str(exc).splitlines()[0]})") from None
    if "base" not in d:
        return SweepSpec(d, p.parent, name=p.stem)
    allowed = {"base", "controllers", "set", "grid", "random", "name", "description"}
    extra = set(d) - allowed
    if extra:
        raise ScenarioError(f"sweep.{sorted(extra)[0]}: unknown key; allowed here: {', '.join(sorted(allowed))}")
    base, bdir = _base_data(d["base"], p.parent)
    rnd = d.get("random", {})
    for k, v in d.get("grid", {}).items():
        if not isinstance(v, list) or not v:
            raise ScenarioError(f"sweep.grid.{k}: must be a non-empty list of values")
    for k, v in rnd.get("ranges", {}).items():
        if not (isinstance(v, list) and len(v) == 2 and all(isinstance(x, (int, float)) for x in v) and v[1] >= v[0]):
            raise ScenarioError(f"sweep.random.ranges.{k}: must be [low, high] with low <= high, got {v!r}")
    ctrls = d.get("controllers", [])
    for c in ctrls:
        if c not in ("ra-oftc", "rac"):
            raise ScenarioError(f"sweep.controllers: unknown controller {c!r}; choose from ra-oftc, rac")
    return SweepSpec(base, bdir, d.get("grid", {}), rnd.get("ranges", {}), int(rnd.get("samples", 0)),
                     int(rnd.get("seed", 0)), ctrls, d.get("set", {}), d.get("name", p.stem))


def _for_controller(data: dict, kind: str) -> dict:
    data = set_path(data, "controller.kind", kind)
    if kind == "rac":
        c = data["controller"]
        for k in ("reading", "fast_gains", "filter_init", "regressor"):
            c.pop(k, None)
        for k in ("m1", "l1", "A1", "B1", "A2", "B2", "kp", "kv"):
            c.get("gains", {}).pop(k, None)
    return data


def expand(spec: SweepSpec) -> list[dict]:
    """Every point of the sweep: {'params': {key: value}, 'data': scenario dict, 'run_id': str}."""
    base = spec.base
    for k, v in spec.fixed.items():
        base = set_path(base, k, v)
    keys = list(spec.grid)
    points = [dict(zip(keys, combo)) for combo in itertools.product(*(spec.grid[k] for k in keys))] or [{}]
    if spec.samples:
        rng = np.random.default_rng(spec.seed)
        rpts = []
        for _ in range(spec.samples):
            rpts.append({k: float(rng.uniform(lo, hi)) for k, (lo, hi) in spec.ranges.items()})
        points = [{**a, **b} for a in points for b in rpts]
    ctrls = spec.controllers or [None]
    out = []
    for pt in points:
        for c in ctrls:
            data = base
            for k, v in pt.items():
                for kk in k.split("|"):          # linked keys: "a|b" sets both to the same value
                    data = set_path(data, kk, v)
            if c is not None:
                data = _for_controller(data, c)
            params = dict(pt)
            params["controller.kind"] = c or data.get("controller", {}).get("kind", "ra-oftc")
            rid = hashlib.sha1(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()[:16]
            out.append({"params": params, "data": data, "run_id": rid})
    return out


def _run_chunk(points, base_dir, dt_override=None):
    """Run points that share a grid; returns a list of row dicts.  Importable by dask workers."""
    from ..simulation.batch import BatchRun, run_batch
    from ..simulation.stepsize import choose_dt
    rows, runs = [], []
    for p in points:
        row = {"run_id": p["run_id"], **{f"param:{k}": (v if isinstance(v, (int, float, str, bool)) else
                                                           json.dumps(v)) for k, v in p["params"].items()}}
        try:
            sc = build(p["data"], "sweep", base_dir)
        except ScenarioError as exc:
            row.update(error=str(exc), diverged=False)
            rows.append(row)
            continue
        runs.append((sc, row))
    groups = {}
    sampled_runs = [(sc, row) for sc, row in runs if sc.sampled is not None]
    runs = [(sc, row) for sc, row in runs if sc.sampled is None]
    for sc, row in sampled_runs:           # sampled-data runs: one by one (the batch engine is continuous)
        rows.append(_single_row(sc, row))
    for sc, row in runs:
        s = sc.model.simulation
        if dt_override:
            dt = float(dt_override)
        elif s.dt is not None:
            dt = float(s.dt)
        else:   # the run's own automatic step, rounded down to 3 significant digits so that twins share a call
            dt = choose_dt(sc.plant, sc.controller, sc.reference, sc.disturbance, T=s.T, x0=sc.x0,
                           nominal=sc.nominal).dt
            dt = float(np.floor(dt / 10 ** np.floor(np.log10(dt) - 2)) * 10 ** np.floor(np.log10(dt) - 2))
        key = (s.T, tuple(sc.disturbance.edges(s.T)), tuple(t for t, _ in sc.plant_changes),
               sc.model.metrics.model_dump_json(), dt)
        groups.setdefault(key, []).append((sc, row))
    for (T, _, _, _, dt), members in groups.items():
        bruns = [BatchRun(sc.plant, sc.controller, sc.reference, sc.disturbance, sc.x0,
                          plant_changes=tuple(sc.plant_changes), nominal=sc.nominal) for sc, _ in members]
        res = run_batch(bruns, T=T, dt=dt, metrics=members[0][0].metric_settings())
        for (sc, row), (_, trow) in zip(members, res.table.iterrows()):
            row.update({k: trow[k] for k in res.table.columns})
            row["dt"] = dt
            row["error"] = ""
            rows.append(row)
    return rows


def _single_row(sc, row):
    from ..metrics.table1 import metric_names, table1_metrics
    from ..simulation import DivergenceError, simulate
    try:
        r = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, **sc.simulate_kwargs())
        m = table1_metrics(r, sc.reference.peak_amplitude(), sc.metric_settings())
        row.update({k: (float(v) if isinstance(v, float) else np.nan) for k, v in m.items()})
        row.update(controller=sc.controller.name, diverged=False, t_diverged=np.nan, diverged_signal="",
                   dt=float(r.settings["simulation"]["dt"]), error="")
    except DivergenceError as exc:
        row.update({k: np.nan for k in metric_names(sc.plant.n)})
        row.update(controller=sc.controller.name, diverged=True, t_diverged=exc.t, diverged_signal=exc.signal,
                   dt=np.nan, error="")
    except ValueError as exc:
        row.update(error=str(exc), diverged=False)
    return row


def _write_part(rows, parts_dir: Path, index: int):
    import pandas as pd
    parts_dir.mkdir(parents=True, exist_ok=True)
    tmp = parts_dir / f".part-{index:05d}-{os.getpid()}.tmp"
    pd.DataFrame(rows).to_parquet(tmp, index=False)
    os.replace(tmp, parts_dir / f"part-{index:05d}-{os.getpid()}.parquet")


def _consolidate(parts_dir: Path, out: Path):
    import pandas as pd
    files = sorted(parts_dir.glob("part-*.parquet"))
    if not files:
        return pd.DataFrame()
    df = pd.concat([pd.read_parquet(f) for f in files], ignore_index=True).drop_duplicates("run_id", keep="last")
    tmp = out.with_suffix(".tmp.parquet")
    df.to_parquet(tmp, index=False)
    os.replace(tmp, out)
    return df


def finished_ids(parts_dir: Path) -> set:
    import pandas as pd
    ids = set()
    for f in sorted(parts_dir.glob("part-*.parquet")):
        try:
            ids.update(pd.read_parquet(f, columns=["run_id"])["run_id"])
        except Exception:        # a part cut short by a kill is ignored and rerun
            pass
    return ids


def run_sweep(spec: SweepSpec, out, *, chunk: int = 16, dask_address: str | None = None, progress: bool = True,
              dt: float | None = None):
    """Run every point not already in ``out``; returns the consolidated DataFrame."""
    from tqdm import tqdm
    out = Path(out)
    parts = out.with_name(out.name + ".parts")
    points = expand(spec)
    done = finished_ids(parts)
    todo = [p for p in points if p["run_id"] not in done]
    chunks = [todo[i:i + chunk] for i in range(0, len(todo), chunk)]
    start = len(list(parts.glob("part-*.parquet"))) if parts.exists() else 0
    bar = tqdm(total=len(points), initial=len(points) - len(todo), desc=f"sweep {spec.name}", unit="run",
               disable=not progress, file=sys.stderr)
    if dask_address:
        from distributed import Client, as_completed
        client = Client(dask_address)
        try:
            futs = {client.submit(_run_chunk, c, spec.base_dir, dt, pure=False): i for i, c in enumerate(chunks)}
            for fut in as_completed(futs):
                rows = fut.result()
                _write_part(rows, parts, start + futs[fut])
                _consolidate(parts, out)
                bar.update(len(rows))
        finally:
            client.close()
    else:
        for i, c in enumerate(chunks):
            rows = _run_chunk(c, spec.base_dir, dt)
            _write_part(rows, parts, start + i)
            _consolidate(parts, out)
            bar.update(len(rows))
    bar.close()
    return _consolidate(parts, out)
