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

Before any run: the sweep's size is checked (simulation/limits.py), the base
scenario, every [set] key and every axis value are validated once (a bad key
stops the sweep with one line naming it), and a fixed dt is checked against
RK4's stability boundary.  Points are expanded lazily, chunk by chunk.  One
sweep at a time writes to an OUT (a lock in OUT.parts); a damaged part file
is set aside in OUT.parts/damaged/ and its runs are redone.
"""
from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..scenarios.schema import ScenarioError, all_packaged, build, packaged, packaged_data, read_toml, set_path
from ..simulation.limits import check_points

def controllers() -> list[str]:
    """The registered controllers' names (controllers/registry.py)."""
    from ..controllers.registry import names
    return names()


class _Names:
    """CONTROLLERS: the registered names, read live (a law registered later is in it too)."""

    def __contains__(self, c):
        return c in controllers()

    def __iter__(self):
        return iter(controllers())

    def __repr__(self):
        return repr(tuple(controllers()))


CONTROLLERS = _Names()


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


def warn(message: str) -> None:
    print(f"flexjoint: warning: {message}", file=sys.stderr, flush=True)


def _base_data(base, rel: Path | None):
    if not isinstance(base, str) or not base.strip():
        raise ScenarioError(f"sweep.base: must be a packaged scenario's name or a file, got {base!r}")
    p = Path(base)
    if rel is not None and not p.is_absolute():
        p = rel / p
    if p.is_file():
        return read_toml(p, "sweep.base"), p.parent
    if base in all_packaged():
        return packaged_data(base), None
    raise ScenarioError(f"sweep.base: no such scenario {base!r} (packaged: {', '.join(all_packaged())})")


def _keys(k: str) -> list[str]:
    return [kk.strip() for kk in k.split("|")]


def check_axes(grid: dict, ranges: dict, samples: int, where: str = "sweep") -> None:
    """Axes that say what they mean: non-empty grids without repeats, ranges [low, high], no key on two axes,
    ranges together with samples."""
    for k, v in grid.items():
        if not isinstance(v, list) or not v:
            raise ScenarioError(f"{where}.grid.{k}: must be a non-empty list of values")
        seen = []
        for x in v:
            if x in seen:
                raise ScenarioError(f"{where}.grid.{k}: the value {x!r} is listed twice; list each value once")
            seen.append(x)
    for k, v in ranges.items():
        if not (isinstance(v, list) and len(v) == 2
                and all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in v)
                and v[1] >= v[0]):
            raise ScenarioError(f"{where}.random.ranges.{k}: must be [low, high] with finite low <= high, got {v!r}")
    gk = {kk: k for k in grid for kk in _keys(k)}
    for k in ranges:
        for kk in _keys(k):
            if kk in gk:
                raise ScenarioError(f"{where}.random.ranges.{k}: {kk} is also a grid axis ({where}.grid.{gk[kk]}); "
                                    "sweep each key on one axis")
    if ranges and not samples:
        raise ScenarioError(f"{where}.random.samples: [random.ranges] needs samples = N (a positive integer)")
    if samples and not ranges:
        raise ScenarioError(f"{where}.random.ranges: samples = {samples} needs at least one range to sample")


def load_sweep(path) -> SweepSpec:
    """Read a sweep file; a plain scenario file is accepted as a base with no axes."""
    p = Path(path)
    if not p.is_file():
        if str(path) in all_packaged():
            return SweepSpec(packaged_data(str(path)), None, name=str(path))
        raise ScenarioError(f"sweep: no such file {str(path)!r}")
    d = read_toml(p, "sweep")
    if "base" not in d:
        return SweepSpec(d, p.parent, name=p.stem)
    allowed = {"base", "controllers", "set", "grid", "random", "name", "description"}
    extra = sorted(set(d) - allowed)
    if extra:
        raise ScenarioError([f"sweep.{k}: unknown key; allowed here: {', '.join(sorted(allowed))}" for k in extra])
    base, bdir = _base_data(d["base"], p.parent)
    for k in ("set", "grid", "random"):
        if not isinstance(d.get(k, {}), dict):
            raise ScenarioError(f"sweep.{k}: must be a table")
    rnd = d.get("random", {})
    extra = sorted(set(rnd) - {"samples", "seed", "ranges"})
    if extra:
        raise ScenarioError(f"sweep.random.{extra[0]}: unknown key; allowed here: ranges, samples, seed")
    samples, seed = rnd.get("samples", 0), rnd.get("seed", 0)
    if not (isinstance(samples, int) and not isinstance(samples, bool) and samples >= 0):
        raise ScenarioError(f"sweep.random.samples: must be a positive integer, got {samples!r}")
    if not (isinstance(seed, int) and not isinstance(seed, bool) and seed >= 0):
        raise ScenarioError(f"sweep.random.seed: must be an integer >= 0, got {seed!r}")
    ranges = rnd.get("ranges", {})
    if not isinstance(ranges, dict):
        raise ScenarioError("sweep.random.ranges: must be a table of key = [low, high]")
    check_axes(d.get("grid", {}), ranges, samples)
    ctrls = d.get("controllers", [])
    if not isinstance(ctrls, list):
        raise ScenarioError(f"sweep.controllers: must be a list such as ['ra-oftc', 'rac'], got {ctrls!r}")
    for c in ctrls:
        if c not in CONTROLLERS:
            raise ScenarioError(f"sweep.controllers: unknown controller {c!r}; choose from "
                                f"{', '.join(controllers())}")
    if len(set(ctrls)) != len(ctrls):
        raise ScenarioError("sweep.controllers: a controller is listed twice; list each once")
    name = d.get("name", p.stem)
    return SweepSpec(base, bdir, d.get("grid", {}), ranges, samples, seed, ctrls, d.get("set", {}),
                     name if isinstance(name, str) else p.stem)


def _for_controller(data: dict, kind: str) -> dict:
    """The scenario with controller ``kind`` (a registered law), its own gains only
    (scenarios/schema.py::switch_law: the gains the two laws share by definition are kept, the rest dropped)."""
    from ..scenarios.schema import switch_law
    return switch_law(data, kind)[0]


def count_points(spec: SweepSpec) -> int:
    """Points of the sweep, without expanding it."""
    n = 1
    for v in spec.grid.values():
        n *= len(v)
    return n * max(1, int(spec.samples or 0) if spec.ranges else 1) * max(1, len(spec.controllers))


def _fixed_base(spec: SweepSpec) -> dict:
    base = spec.base
    for k, v in sorted(spec.fixed.items(), key=lambda kv: "controller.kind" not in _keys(kv[0])):
        for kk in _keys(k):
            base = _set(base, kk, v)
    return base


def _set(data: dict, key: str, v) -> dict:
    """data with ``key`` set to ``v``; controller.kind switches the law with its own gains (switch_law)."""
    if key == "controller.kind" and isinstance(v, str):
        from ..scenarios.schema import switch_law
        return switch_law(data, v)[0]
    return set_path(data, key, v)


def _point(base: dict, pt: dict, c) -> dict:
    data = base
    for k, v in sorted(pt.items(), key=lambda kv: "controller.kind" not in _keys(kv[0])):   # the law first
        for kk in _keys(k):          # linked keys: "a|b" sets both to the same value
            data = _set(data, kk, v)
    if c is not None:
        data = _for_controller(data, c)
    params = dict(pt)
    params["controller.kind"] = c or data.get("controller", {}).get("kind", "ra-oftc")
    rid = hashlib.sha1(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()[:16]
    return {"params": params, "data": data, "run_id": rid}


def iter_points(spec: SweepSpec):
    """Every point of the sweep, lazily: {'params': {key: value}, 'data': scenario dict, 'run_id': str}."""
    base = _fixed_base(spec)
    keys = list(spec.grid)
    rpts = [{}]
    if spec.samples and spec.ranges:
        rng = np.random.default_rng(spec.seed)
        rpts = [{k: float(rng.uniform(lo, hi)) for k, (lo, hi) in spec.ranges.items()} for _ in range(spec.samples)]
    ctrls = spec.controllers or [None]
    for combo in itertools.product(*(spec.grid[k] for k in keys)):
        a = dict(zip(keys, combo))
        for b in rpts:
            for c in ctrls:
                yield _point(base, {**a, **b}, c)


def expand(spec: SweepSpec) -> list[dict]:
    """Every point of the sweep as a list (see iter_points)."""
    check_points(count_points(spec))
    return list(iter_points(spec))


def _fixed_dt(sc, dt_override):
    s = sc.model.simulation
    return float(dt_override) if dt_override else (float(s.dt) if s.dt is not None else None)


def _unstable_dt(sc, dt) -> str:
    """The error of a dt beyond RK4's stability boundary at this point ('' when it is within)."""
    from ..simulation.stepsize import choose_dt
    c = choose_dt(sc.plant, sc.controller, sc.reference, sc.disturbance, T=sc.model.simulation.T, x0=sc.x0,
                  nominal=sc.nominal)
    if dt > c.dt_stable:
        return (f"simulation.dt: {dt:g} s is beyond RK4's stability boundary for this closed loop (fastest "
                f"eigenvalue {c.fastest:.4g} rad/s at t = 0); use dt <= {c.dt_stable:.3g} s")
    return ""


def validate(spec: SweepSpec, dt: float | None = None, limit: int = 400) -> int:
    """Check a sweep before any run: its size, the base with [set], each controller, and each axis value
    on its own (at most ``limit`` builds); raises ScenarioError with one line per problem.  Returns the points."""
    from ..simulation.limits import check_run, record_floats
    total = check_points(count_points(spec))
    if dt is not None and not (math.isfinite(dt) and dt > 0):
        raise ScenarioError(f"--dt: must be a positive number of seconds, got {dt!r}")
    base = _fixed_base(spec)
    problems = []

    def trial(data, where):
        """Build one point; its problems go to ``problems`` (True if it had any)."""
        before = len(problems)
        try:
            sc = build(data, "sweep", spec.base_dir)
        except ScenarioError as exc:
            problems.extend(f"{ln} ({where})" if where else ln for ln in exc.problems)
            return None
        step = _fixed_dt(sc, dt)
        if step is not None:
            if step > sc.model.simulation.T:
                problems.append(f"simulation.dt: must be in (0, T = {sc.model.simulation.T:g}] s, got {step:g}"
                                + (f" ({where})" if where else ""))
                return None
            msg = _unstable_dt(sc, step)
            if msg:
                problems.append(msg + (f" ({where})" if where else ""))
        return sc if len(problems) == before else None

    ctrls = spec.controllers or [None]
    base_ok = []
    for c in ctrls:
        data = base if c is None else _for_controller(base, c)
        where = "the sweep's base with its [set]" + (f", controller {c}" if c else "")
        sc = trial(data, where)
        if sc is not None:
            base_ok.append((c, sc))
    if problems:
        raise ScenarioError(problems)
    c0, sc0 = base_ok[0]
    s = sc0.model.simulation
    step = _fixed_dt(sc0, dt)
    if step is not None:
        check_run(s.T, step, floats_per_record=record_floats(sc0.plant.n), record_every=s.record_every)
    budget = limit
    axes = [(k, list(v), "grid") for k, v in spec.grid.items()]
    axes += [(k, list(v), "random.ranges") for k, v in spec.ranges.items()]
    for k, vals, kind in axes:
        for v in vals:                        # an axis's first bad value is reported, not every one
            if budget <= 0:
                break
            budget -= 1
            data = base
            for kk in _keys(k):
                data = _set(data, kk, v)
            if c0 is not None:
                data = _for_controller(data, c0)
            shown = json.dumps(v) if not isinstance(v, float) else f"{v:g}"
            if trial(data, f"sweep.{kind}.{k} = {shown[:60]}") is None:
                break
    if problems:
        raise ScenarioError(problems)
    return total


def _run_chunk(points, base_dir, dt_override=None):
    """Run points that share a grid; returns a list of row dicts.  Importable by dask workers."""
    from ..simulation.batch import BatchRun, run_batch
    rows, runs = [], []
    for p in points:
        row = {"run_id": p["run_id"], **{f"param:{k}": (v if isinstance(v, (int, float, str, bool)) else
                                                           json.dumps(v)) for k, v in p["params"].items()}}
        try:
            sc = build(p["data"], "sweep", base_dir)
            step = _fixed_dt(sc, dt_override)
            if step is not None and sc.sampled is None:
                msg = _unstable_dt(sc, step)
                if msg:
                    raise ScenarioError(msg)
        except ScenarioError as exc:
            row.update(error="; ".join(exc.problems), diverged=False)
            rows.append(row)
            continue
        runs.append((sc, row))
    groups = {}
    sampled_runs = [(sc, row) for sc, row in runs if not batchable(sc)]
    runs = [(sc, row) for sc, row in runs if batchable(sc)]
    for sc, row in sampled_runs:           # sampled-data and dopri5 runs: one by one (the batch is RK4, continuous)
        rows.append(_single_row(sc, row))
    for sc, row in runs:
        s = sc.model.simulation
        dt = group_dt(sc, dt_override)
        key = (s.T, tuple(sc.disturbance.edges(s.T)), tuple(t for t, _ in sc.plant_changes),
               sc.model.metrics.model_dump_json(), dt, layout(sc))
        groups.setdefault(key, []).append((sc, row))
    for (T, _, _, _, dt, _), members in groups.items():
        bruns = [BatchRun(sc.plant, sc.controller, sc.reference, sc.disturbance, sc.x0,
                          plant_changes=tuple(sc.plant_changes), nominal=sc.nominal) for sc, _ in members]
        try:
            res = run_batch(bruns, T=T, dt=dt, metrics=members[0][0].metric_settings(), check_dt=False)
        except ValueError as exc:          # e.g. the size guard: every member of the call gets the reason
            for sc, row in members:
                row.update(error=str(exc).splitlines()[0], diverged=False)
                rows.append(row)
            continue
        for (sc, row), (_, trow) in zip(members, res.table.iterrows()):
            row.update({k: trow[k] for k in res.table.columns})
            row["dt"] = dt
            row["error"] = ""
            rows.append(row)
    return rows


def layout(sc) -> tuple:
    """What the runs of one batch call must share besides the time grid: the robot's layout (kind, joints,
    parameters, constants) and the sizes of the packed reference and disturbance.  A sweep over plant.robot
    (or any key that changes them) is split into one batch per layout."""
    rig = sc.plant.rigid
    return (int(rig.kind), int(rig.n), int(rig.n_par), len(rig.mc), int(sc.reference.kernel().size),
            int(np.concatenate(sc.disturbance.sine_arrays()).size))


def group_dt(sc, dt_override=None) -> float:
    """The step of a continuous run in a batch group: the fixed one (:func:`_fixed_dt`), else the run's own
    automatic step rounded down to 3 significant digits, so that twins share a call."""
    from ..simulation.stepsize import choose_dt
    dt = _fixed_dt(sc, dt_override)
    if dt is None:
        s = sc.model.simulation
        dt = choose_dt(sc.plant, sc.controller, sc.reference, sc.disturbance, T=s.T, x0=sc.x0,
                       nominal=sc.nominal, rtol=_auto_rtol(sc)).dt
        dt = float(np.floor(dt / 10 ** np.floor(np.log10(dt) - 2)) * 10 ** np.floor(np.log10(dt) - 2))
    return dt


def batchable(sc) -> bool:
    """Whether the batch engine (continuous, fixed-step RK4) runs this scenario as simulate() would."""
    return sc.sampled is None and sc.model.simulation.method == "rk4"


def _auto_rtol(sc) -> float:
    """The automatic RK4 step's accuracy of the scenario (simulation.rtol, default 1e-6)."""
    r = sc.model.simulation.rtol
    return 1e-6 if r is None else float(r)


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
        row.update(error=str(exc).splitlines()[0], diverged=False)
    return row


def _write_part(rows, parts_dir: Path, index: int):
    import pandas as pd
    parts_dir.mkdir(parents=True, exist_ok=True)
    tag = f"{index:05d}-{os.getpid()}-{os.urandom(4).hex()}"     # unique even when a pid comes back
    tmp = parts_dir / f".part-{tag}.tmp"
    pd.DataFrame(rows).to_parquet(tmp, index=False)
    os.replace(tmp, parts_dir / f"part-{tag}.parquet")


def _consolidate(parts_dir: Path, out: Path):
    import pandas as pd
    files = sorted(parts_dir.glob("part-*.parquet"))
    if not files:
        return pd.DataFrame()
    df = pd.concat([pd.read_parquet(f) for f in files], ignore_index=True).drop_duplicates("run_id", keep="last")
    tmp = parts_dir / f".consolidated-{os.getpid()}.tmp"      # inside OUT.parts: nothing else lands beside OUT
    df.to_parquet(tmp, index=False)
    os.replace(tmp, out)
    return df


def set_aside_damaged(parts_dir: Path) -> list[Path]:
    """Move every part file that does not read back into OUT.parts/damaged/ (with a warning naming it)."""
    import pyarrow.parquet as pq
    moved = []
    for f in sorted(parts_dir.glob("part-*.parquet")):
        try:
            pq.read_table(f, columns=["run_id"])
        except Exception as exc:           # truncated or otherwise unreadable: its runs are redone
            dest = parts_dir / "damaged"
            dest.mkdir(exist_ok=True)
            os.replace(f, dest / f.name)
            moved.append(dest / f.name)
            warn(f"sweep: {f} is damaged ({str(exc).splitlines()[0][:80]}); set aside in {dest}, its runs are redone")
    return moved


def finished_ids(parts_dir: Path) -> set:
    import pandas as pd
    ids = set()
    for f in sorted(parts_dir.glob("part-*.parquet")):
        try:
            ids.update(pd.read_parquet(f, columns=["run_id"])["run_id"])
        except Exception:        # a part cut short by a kill is ignored and rerun
            pass
    return ids


class _Lock:
    """One sweep at a time per OUT: an exclusive, non-blocking flock on OUT.parts/.lock (freed by the kernel
    if the process dies)."""

    def __init__(self, parts_dir: Path, out: Path):
        self.path, self.out, self.fd = parts_dir / ".lock", out, None

    def __enter__(self):
        import fcntl
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            other = os.read(fd, 32).decode(errors="replace").strip() or "?"
            os.close(fd)
            raise ScenarioError(f"--out: another sweep (pid {other}) is writing {str(self.out)!r}; wait for it "
                                "to finish (then run again to resume) or choose another --out") from None
        os.ftruncate(fd, 0)
        os.write(fd, str(os.getpid()).encode())
        self.fd = fd
        return self

    def __exit__(self, *exc):
        import fcntl
        fcntl.flock(self.fd, fcntl.LOCK_UN)
        os.close(self.fd)


def connect_dask(address: str, timeout: float = 5.0):
    """A Dask client, or a one-line ValueError within ``timeout`` seconds when the scheduler cannot be reached."""
    import logging

    from distributed import Client
    names = ("distributed", "distributed.client", "distributed.core", "distributed.comm")
    levels = {n: logging.getLogger(n).level for n in names}
    for n in names:                   # the retries' log lines would bury the one-line error
        logging.getLogger(n).setLevel(logging.CRITICAL)
    try:
        return Client(address, timeout=timeout)
    except Exception as exc:      # OSError, TimeoutError, a malformed address: all the same to the user
        why = str(exc).splitlines()[0][:100] if str(exc) else type(exc).__name__
        raise ValueError(f"--dask: cannot reach the Dask scheduler at {address} ({why}); start one "
                         "('dask scheduler') or leave --dask out") from None
    finally:
        for n, lev in levels.items():
            logging.getLogger(n).setLevel(lev)


def run_sweep(spec: SweepSpec, out, *, chunk: int = 16, dask_address: str | None = None, progress: bool = True,
              dt: float | None = None, client=None):
    """Run every point not already in ``out``; returns the consolidated DataFrame.

    The sweep is validated first (see ``validate``), the Dask scheduler (if
    any) reached, then OUT.parts locked; nothing is written before.
    """
    from tqdm import tqdm
    out = Path(out)
    parts = out.with_name(out.name + ".parts")
    total = validate(spec, dt)
    own_client = client is None and dask_address
    if own_client:
        client = connect_dask(dask_address)
    bar = tqdm(total=total, desc=f"sweep {spec.name}", unit="run", disable=not progress, file=sys.stderr)
    try:
        with _Lock(parts, out):
            for f in parts.glob(".*.tmp"):               # temporary files of a killed run: ours now, under the lock
                f.unlink(missing_ok=True)
            set_aside_damaged(parts)
            done = finished_ids(parts)
            start = len(list(parts.glob("part-*.parquet")))
            bar.update(0)

            def chunks():
                buf = []
                for p in iter_points(spec):
                    if p["run_id"] in done:
                        bar.update(1)
                        continue
                    buf.append(p)
                    if len(buf) == chunk:
                        yield buf
                        buf = []
                if buf:
                    yield buf

            if client is not None:
                from distributed import as_completed
                window = max(4, 2 * len(client.scheduler_info().get("workers", {})))
                it = enumerate(chunks())
                futs = {}
                ac = as_completed()
                for i, c in itertools.islice(it, window):
                    f = client.submit(_run_chunk, c, spec.base_dir, dt, pure=False)
                    futs[f] = i
                    ac.add(f)
                for fut in ac:
                    rows = fut.result()
                    _write_part(rows, parts, start + futs.pop(fut))
                    _consolidate(parts, out)
                    bar.update(len(rows))
                    for i, c in itertools.islice(it, 1):
                        f = client.submit(_run_chunk, c, spec.base_dir, dt, pure=False)
                        futs[f] = i
                        ac.add(f)
            else:
                for i, c in enumerate(chunks()):
                    rows = _run_chunk(c, spec.base_dir, dt)
                    _write_part(rows, parts, start + i)
                    _consolidate(parts, out)
                    bar.update(len(rows))
            return _consolidate(parts, out)
    except KeyboardInterrupt:
        bar.leave = False             # Ctrl-C: the CLI's one line, not a frozen bar above it
        raise
    finally:
        bar.close()
        if own_client:
            client.close()


def summary(df) -> tuple[int, int, int]:
    """(runs, diverged, refused) of a sweep's table."""
    if df is None or len(df) == 0:
        return 0, 0, 0
    nd = int(df["diverged"].fillna(False).astype(bool).sum()) if "diverged" in df else 0
    ne = int((df["error"].fillna("").astype(str) != "").sum()) if "error" in df else 0
    return len(df), nd, ne
