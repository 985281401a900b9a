"""`flexjoint compare`: every registered controller over one scenario set, a league table and one HTML page.

The scenario set (:data:`SCENARIOS`) is data: each entry is the packaged paper
scenario with a few key paths set.

- ``paper``: the packaged paper scenario (K = 1e4 I, exact model, 3 / 2 Nm pulses on [1, 2) s);
- ``soft-joints``: K = 3000 I;
- ``model-error``: the law's nominal model has P = 1.2 P_true (``controller.nominal.P``), a 20 % error.
  An adaptive law starts its estimate there, P_hat(0) = 1.2 P_true;
- ``payload``: 1 kg picked up at the tip of link 2 at t = T / 2 (``plant.changes``; 1.5 s at T = 3 s).
  The law keeps its nominal model;
- ``encoders``: sampled-data control at 1 kHz (zero-order hold), encoders of 2^16 counts per revolution on
  links and motors with Gaussian noise of 1e-5 rad (seed 0). A full-state law gets backward-difference
  velocities.

Each controller runs with its own registered parameters (the defaults of its parameter dataclass, which
for RA-OFTC and RAC are the paper's gains). The scenario's ``[controller]`` table is replaced by
``{kind, nominal}``, so a law never inherits another law's gain of the same name.

Runs go through the sweep machinery (studies/sweep.py): the same resumable Parquet parts
(DIR/runs.parquet.parts), lock, damaged-part handling, Dask submission and progress bar. Within a chunk,
continuous runs that share a time grid are grouped as run_sweep groups them; a group that fills the batch
engine's lanes (:data:`BATCH_MIN`) goes to it (simulation/batch.py), with its e and u signals returned, a
smaller one runs one by one through ``simulate`` at the group's step (the same rows, for less compilation).
Sampled-data runs go one by one through ``simulate``. A run that diverges in the batch is run again alone,
at the same step, so that its partial trace up to the blow-up can be drawn.

Per (scenario, controller) the league table gives:

- ``rms_e``: RMS(e), eq. (71): sqrt(integral ||e||^2 dt / T) over the whole run (rad);
- ``max_e_late``: max_i,t |e_i(t)| after the transient, t >= min(0.5 s, T / 2) (rad);
- ``max_u``: max_i,t |u_i(t)| over the whole run (Nm);
- ``hf_u``: the RMS of u above 50 Hz over t >= min(0.5 s, T / 2), i.e. chattering
  (studies/output_feedback.py::hf_rms; Nm);
- ``diverged``, ``t_diverged``, ``diverged_signal``; ``error`` when the scenario refused the law.

Ranks (stated in the outputs too). In each scenario, every controller is ranked on each of the four
metrics: 1 is the smallest value, equal values share the better rank, and a run that diverged or was
refused ranks last on all four. The scenario score is the mean of the four metric ranks. The scenario rank
orders the scores, with ties broken by RMS(e). The overall rank orders the mean scenario rank over the
scenarios, with ties broken by the number of scenario wins (rank 1).
"""
from __future__ import annotations

import hashlib
import json
import math
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from .. import controllers as _controllers  # noqa: F401  (registers the packaged laws)
from ..scenarios.schema import ScenarioError, build, packaged_data, set_path

#: bump when the metrics or the traces change: a run of an older version is redone, not reused
VERSION = 1
T_TRANSIENT = 0.5          # s: "after the transient" starts here (or at T / 2 when T is shorter)
F_CUT = 50.0               # Hz: the chattering band of hf_u
TRACE_EVERY = 5            # the traces keep every 5th recorded step (0.5 ms at dt = 1e-4)
MID_RUN = "T/2"            # in the scenario data: replaced by half the run's duration


@dataclass(frozen=True)
class CompareScenario:
    name: str
    title: str
    what: str                               # one sentence for the outputs
    set: dict = field(default_factory=dict)  # key path -> value, applied to the packaged paper scenario
    data: dict | None = None                # or the whole scenario (an arm's task, a URDF scenario), as given


_P = packaged_data("paper")["plant"]["P"]

SCENARIOS = (
    CompareScenario("paper", "Paper (section 6)",
                    "the packaged paper scenario: K = 1e4 I, exact model, 3 / 2 Nm pulses on [1, 2) s"),
    CompareScenario("soft-joints", "Soft joints", "K = 3000 I, 3.3 times softer than the paper",
                    {"plant.stiffness": 3000.0}),
    CompareScenario("model-error", "20 % parameter error",
                    "the law's nominal model has P = 1.2 P_true (adaptive laws start from P_hat(0) = 1.2 P_true)",
                    {"controller.nominal.P": [round(1.2 * p, 12) for p in _P]}),
    CompareScenario("payload", "Payload mid-run",
                    "1 kg picked up at the tip of link 2 at t = T / 2; the law keeps its nominal model",
                    {"plant.changes": [{"t": MID_RUN, "payload": 1.0}]}),
    CompareScenario("encoders", "Encoders at 1 kHz",
                    "sampled-data control at 1 kHz (zero-order hold), 2^16-count encoders with 1e-5 rad noise",
                    {"simulation.control_rate": 1000.0,
                     "sensors": {"counts_link": 65536.0, "counts_motor": 65536.0, "noise_link": 1e-5,
                                 "noise_motor": 1e-5, "seed": 0}}),
)

#: (column, label, unit) of the ranked metrics, in the order of the table
METRICS = (("rms_e", "RMS(e)", "rad"), ("max_e_late", "max |e| after the transient", "rad"),
           ("max_u", "max |u|", "Nm"), ("hf_u", "RMS of u above 50 Hz", "Nm"))

RANKING = ("In each scenario every controller is ranked on each of the four metrics (1 = smallest; equal "
           "values share the better rank; a run that diverged or was refused ranks last on all four). "
           "Scenario score = mean of the four metric ranks; scenario rank orders the scores, ties broken by "
           "RMS(e). Overall rank orders the mean scenario rank over the scenarios, ties broken by the number "
           "of scenario wins.")


def scenario_names() -> list[str]:
    return [s.name for s in SCENARIOS]


def scenario(name: str) -> CompareScenario:
    for s in SCENARIOS:
        if s.name == name:
            return s
    raise ValueError(f"--scenarios: unknown scenario {name!r}; choose from {', '.join(scenario_names())}")


def _resolve(v, T):
    if isinstance(v, dict):
        return {k: _resolve(x, T) for k, x in v.items()}
    if isinstance(v, list):
        return [_resolve(x, T) for x in v]
    return 0.5 * T if v == MID_RUN else v


def scenario_data(s: CompareScenario, T: float = 3.0) -> dict:
    """The scenario dict of ``s`` (its own ``data``, or the packaged paper scenario with ``s.set``) at
    duration T."""
    if s.data is not None:
        return set_path(s.data, "simulation.T", float(T))
    data = packaged_data("paper")
    data = set_path(data, "name", s.name)
    data = set_path(data, "description", s.what)
    for k, v in s.set.items():
        data = set_path(data, k, _resolve(v, T))
    return set_path(data, "simulation.T", float(T))


def with_controller(data: dict, kind: str) -> dict:
    """The scenario run by ``kind`` at its design rule's gains (its registered parameters, every gain left to
    the rule); the scenario's nominal model stays."""
    c = {"kind": kind}
    if "nominal" in data.get("controller", {}):
        c["nominal"] = data["controller"]["nominal"]
    return set_path(data, "controller", c)


def robot_scenarios(robots, T: float | None = None) -> list[CompareScenario]:
    """The comparison's scenarios for ``robots``: a packaged robot's name or a URDF / MJCF file gets the
    out-of-the-box task of scenarios/task.py (0.2 rad, 0.5 Hz cosines from rest at mid-range); a scenario
    file or a packaged scenario's name (e.g. panda-flexible) is run as it is, every law at its rule's gains."""
    from ..scenarios.schema import ROBOT_NAMES, all_packaged, read_toml
    from ..scenarios.task import task_data
    out = []
    for r in robots:
        r = str(r).strip()
        if not r:
            raise ValueError("--robots: an empty name; list robots like two-link,three-link,panda")
        p = Path(r).expanduser()
        if r in all_packaged() and r not in ROBOT_NAMES:
            d = packaged_data(r)
            out.append(CompareScenario(r, d.get("name", r), d.get("description", r), data=d))
        elif p.suffix.lower() == ".toml":
            if not p.is_file():
                raise ValueError(f"--robots: no such scenario file {r!r}")
            d = read_toml(p)
            from ..stability.tuning import absolute_paths
            d = absolute_paths(d, p.parent.resolve())
            out.append(CompareScenario(p.stem, d.get("name", p.stem), d.get("description", p.stem), data=d))
        else:
            if r not in ROBOT_NAMES and not p.is_file():
                raise ValueError(f"--robots: {r!r} is neither a packaged robot ({', '.join(ROBOT_NAMES)}), a "
                                 "packaged scenario, nor a .urdf / .xml / .toml file")
            label = r if r in ROBOT_NAMES else p.stem
            d = task_data(r, name=label)
            out.append(CompareScenario(label, label, f"{label}: 0.2 rad, 0.5 Hz cosines on every joint from rest at "
                                       "mid-range", data=d))
    if len({s.name for s in out}) != len(out):
        raise ValueError("--robots: a robot is listed twice; list each once")
    if T is not None:
        out = [CompareScenario(s.name, s.title, s.what, data=set_path(s.data, "simulation.T", float(T)))
               for s in out]
    return out


def check_names(controllers=None, scenarios=None) -> tuple[list[str], list[CompareScenario]]:
    """The controllers (default: every registered one) and scenarios (default: all), checked; one-line
    ValueError naming the choices otherwise."""
    from ..controllers.registry import names
    ctrls = list(names()) if not controllers else [c.strip() for c in controllers]
    for c in ctrls:
        if c not in names():
            raise ValueError(f"--controllers: unknown controller {c!r}; choose from {', '.join(names())}")
    if len(set(ctrls)) != len(ctrls):
        raise ValueError("--controllers: a controller is listed twice; list each once")
    scs = [scenario(s.strip()) for s in scenarios] if scenarios else list(SCENARIOS)
    if len({s.name for s in scs}) != len(scs):
        raise ValueError("--scenarios: a scenario is listed twice; list each once")
    if not ctrls or not scs:
        raise ValueError("compare: nothing to run (no controller or no scenario)")
    return ctrls, scs


def points(controllers, scenarios, T: float = 3.0) -> list[dict]:
    """Every run, controller-major (a chunk then compiles one law): {'scenario', 'controller', 'data', 'run_id'}.
    The run id hashes the scenario, the law's registry id and version (its module's source) and VERSION."""
    from ..controllers.registry import get
    out = []
    bases = {s.name: scenario_data(s, T) for s in scenarios}
    for c in controllers:
        law = get(c)                # its version hashes the law's module source: a law edited since is run again
        for s in scenarios:
            data = with_controller(bases[s.name], c)
            rid = hashlib.sha1(json.dumps({"compare": VERSION, "law": [law.id, law.version], "data": data},
                                          sort_keys=True,
                                          default=str).encode()).hexdigest()[:16]
            out.append({"scenario": s.name, "controller": c, "data": data, "run_id": rid})
    return out


# ---- one chunk of runs (importable by dask workers)

def run_metrics(t, e, u, T: float) -> dict:
    """The league's metrics of one run's signals."""
    from ..metrics import rms
    from .output_feedback import hf_rms
    t = np.asarray(t, float)
    e = np.asarray(e, float)
    u = np.asarray(u, float)
    t0 = min(T_TRANSIENT, 0.5 * T)
    late = t >= t0
    return {"rms_e": rms(t, e), "max_e_late": float(np.max(np.abs(e[late]))), "max_u": float(np.max(np.abs(u))),
            "hf_u": hf_rms(t, u, F_CUT, t0)}


def _traces(row, t, e, u, n):
    k = slice(None, None, TRACE_EVERY)
    row["trace_t"] = np.asarray(t, float)[k].tolist()
    for i in range(n):
        row[f"trace_e[{i + 1}]"] = np.asarray(e, float)[k, i].tolist()
        row[f"trace_u[{i + 1}]"] = np.asarray(u, float)[k, i].tolist()


def _nan_metrics(row):
    row.update({m: math.nan for m, _, _ in METRICS})


def _single(sc, row, dt=None, T=None):
    """One run through simulate (sampled-data runs, the members of a small group, and a batch member that
    diverged: its partial trace).  ``dt``: the group's step (continuous runs), recorded at every step as the
    batch records them.  ``T``: a shorter run than the scenario's (:func:`compile_beside`)."""
    from ..simulation import DivergenceError, simulate
    T = sc.model.simulation.T if T is None else T
    kw = dict(sc.simulate_kwargs(), T=T)
    if dt is not None:
        kw.update(dt=dt, record_every=1, rtol=None)
    try:
        r = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, **kw)
    except DivergenceError as exc:
        _nan_metrics(row)
        row.update(diverged=True, t_diverged=float(exc.t), diverged_signal=exc.signal, error="")
        if exc.result is not None and len(exc.result.t) > 1:
            _traces(row, exc.result.t, exc.result.e, exc.result.u, sc.plant.n)
        return row
    except ValueError as exc:
        _nan_metrics(row)
        row.update(diverged=False, t_diverged=math.nan, diverged_signal="", error=str(exc).splitlines()[0])
        return row
    row.update(run_metrics(r.t, r.e, r.u, T))
    row.update(diverged=False, t_diverged=math.nan, diverged_signal="", error="",
               dt=float(r.settings["simulation"]["dt"]))
    _traces(row, r.t, r.e, r.u, sc.plant.n)
    return row


#: a group of continuous runs that share a time grid goes to the batch engine only when it fills its lanes
#: (simulation/lanes.py's LANES, 8): a smaller group runs one by one through simulate, with the group's step.
#: The rows are the same either way (the batch's rows equal simulate's, tests/test_batch.py); what differs is
#: the cost.  A group of the paper set holds one law's three to four continuous scenarios, and on a cold cache
#: the batch engine of a law compiles in about twice the time of its single-run engine, which the sampled-data
#: scenario and any diverged member need anyway (docs/performance-notes.md, 'A warm command, a faster cold one').
BATCH_MIN = 8


def plan_chunk(pts) -> tuple[list, list]:
    """What :func:`run_chunk` will run: (rows already final (refused scenarios), [(engine, dt, [(sc, row)])])
    in order, engine "single" (one by one through simulate; dt None: the scenario's own settings) or
    "batch".  Sampled-data and dopri5 runs are single with dt None; continuous runs are grouped on their time
    grid and layout, as run_sweep groups them, and on their law; a group smaller than BATCH_MIN is single
    with its dt."""
    from ..controllers.registry import get
    from .sweep import _fixed_dt, _unstable_dt, batchable, group_dt, layout
    done, runs, work = [], [], []
    for p in pts:
        row = {"run_id": p["run_id"], "scenario": p["scenario"], "controller": p["controller"],
               "title": get(p["controller"]).title}
        try:
            sc = build(p["data"], f"compare:{p['scenario']}")
            step = _fixed_dt(sc, None)
            if step is not None and sc.sampled is None:
                msg = _unstable_dt(sc, step)
                if msg:
                    raise ScenarioError(msg)
        except ScenarioError as exc:
            _nan_metrics(row)
            row.update(diverged=False, t_diverged=math.nan, diverged_signal="", error="; ".join(exc.problems))
            done.append(row)
            continue
        if not batchable(sc):             # sampled-data and dopri5 runs: one by one
            work.append(("single", None, [(sc, row)]))
        else:
            runs.append((sc, row))
    groups: dict = {}
    for sc, row in runs:
        s = sc.model.simulation
        dt = group_dt(sc)                 # as run_sweep's groups
        # the law too: run_batch runs each law's members in lanes of their own, so the lanes fill per law
        key = (s.T, tuple(sc.disturbance.edges(s.T)), tuple(t for t, _ in sc.plant_changes), dt, layout(sc),
               row["controller"])
        groups.setdefault(key, []).append((sc, row))
    for key, members in groups.items():
        work.append(("batch" if len(members) >= BATCH_MIN else "single", key[3], members))
    return done, work


def run_chunk(pts) -> list[dict]:
    """Run points; one row each (metrics, divergence, decimated e and u): :func:`plan_chunk`'s groups, a
    batch call each or their members one by one."""
    rows, work = plan_chunk(pts)
    for group in work:
        rows += _run_group(*group)
    return rows


def _run_group(engine, dt, members, T=None) -> list[dict]:
    """The rows of one of :func:`plan_chunk`'s groups.  ``T``: a shorter run than the scenarios'
    (:func:`compile_beside`)."""
    from ..simulation.batch import BatchRun, run_batch
    if engine == "single":
        return [_single(sc, row, dt, T) for sc, row in members]
    rows = []
    T = members[0][0].model.simulation.T if T is None else T
    bruns = [BatchRun(sc.plant, sc.controller, sc.reference, sc.disturbance, sc.x0,
                      plant_changes=tuple(sc.plant_changes), nominal=sc.nominal) for sc, _ in members]
    try:
        res = run_batch(bruns, T=T, dt=dt, metrics=members[0][0].metric_settings(), decimate=1, check_dt=False)
    except ValueError as exc:
        for sc, row in members:
            _nan_metrics(row)
            row.update(diverged=False, t_diverged=math.nan, diverged_signal="", error=str(exc).splitlines()[0])
            rows.append(row)
        return rows
    for j, ((sc, row), (_, trow)) in enumerate(zip(members, res.table.iterrows())):
        if bool(trow["diverged"]):
            rows.append(_single(sc, row, dt, T))
            continue
        n = sc.plant.n
        e, u = res.signals[j, :, :n], res.signals[j, :, n:]
        row.update(run_metrics(res.t_signals, e, u, T))
        row.update(diverged=False, t_diverged=math.nan, diverged_signal="", error="", dt=dt)
        _traces(row, res.t_signals, e, u, n)
        rows.append(row)
    return rows


def compile_later_chunks(chunks):
    """On a cold cache, compile the engines of the later chunks' laws in a helper process on a second core,
    last chunk first, while this process runs the first chunks (flexjoint._jit.compile_in_background): the
    two meet in the middle, and each loads what the other compiled.  Only chunks with a law that has never
    been compiled here (no cache entry of its kernel); nothing on one core, under a helper, or without the JIT.
    Returns the helper's Popen, or None."""
    from .._jit import compile_in_background, is_cached
    from ..controllers.registry import get
    cold = [c for c in chunks[1:] if not all(is_cached(get(p["controller"]).kernel) for p in c)]
    if not cold:
        return None
    return compile_in_background("flexjoint.studies.compare:compile_beside", payload=cold[::-1])


def compile_beside(chunks, T_short: float = 0.02) -> dict:
    """Run every group of :func:`plan_chunk` of each chunk, in order, for ``T_short`` s only, as run_chunk
    runs it (:func:`_run_group`): the engines and metric kernels that run_chunk will use are compiled into
    the cache (the helper of :func:`compile_later_chunks`; what it computes is thrown away).  A chunk that
    fails to plan or run is skipped (run_chunk meets and reports the problem).  Returns
    {"ran": [(engine, law, members)], "failed": [(chunk index, message)]}."""
    out = {"ran": [], "failed": []}
    for i, c in enumerate(chunks):
        try:
            _, work = plan_chunk(c)
            for engine, dt, members in work:
                _run_group(engine, dt, members, T=min(T_short, members[0][0].model.simulation.T))
                out["ran"].append((engine, members[0][1]["controller"], len(members)))
        except Exception as exc:    # noqa: BLE001  (a helper: the main process meets and reports any problem)
            out["failed"].append((i, str(exc).splitlines()[0] if str(exc) else type(exc).__name__))
    return out


def tune_points(pts, *, budget: int, popsize: int, seed: int, weight: float, out: Path, progress=False):
    """Each point's law tuned on its scenario with the same budget of evaluations (stability/tuning.py); the
    tuned points (their gains written out), cached in out/tuned/ so that a rerun reads them back."""
    from ..controllers.registry import get
    from ..stability.tuning import tune
    from .sweep import warn
    from tqdm import tqdm
    folder = out / "tuned"
    folder.mkdir(parents=True, exist_ok=True)
    res = []
    bar = tqdm(total=len(pts), desc="compare: tuning", unit="pair", disable=not progress, file=sys.stderr)
    for p in pts:
        law = get(p["controller"])
        bar.set_postfix_str(f"{p['controller']} on {p['scenario']}")
        key = hashlib.sha1(json.dumps({"tune": VERSION, "law": [law.id, law.version], "data": p["data"],
                                       "budget": budget, "popsize": popsize, "seed": seed, "weight": weight},
                                      sort_keys=True, default=str).encode()).hexdigest()[:16]
        f = folder / f"{key}.json"
        if f.is_file():
            doc = json.loads(f.read_text())
        else:
            try:
                r = tune(p["data"], budget=budget, popsize=popsize, seed=seed, weight=weight, progress=False)
                doc = {"data": r.data, "cost": r.cost, "start_cost": r.start_cost, "evaluations": r.evaluations,
                       "floquet": r.floquet, "gains": r.gains, "error": ""}
            except ValueError as exc:          # no candidate passed: the rule's gains stay, and the reason is kept
                doc = {"data": p["data"], "cost": math.nan, "start_cost": math.nan, "evaluations": budget,
                       "floquet": math.nan, "gains": {}, "error": str(exc).splitlines()[0]}
                warn(f"compare: tuning {law.title} on {p['scenario']}: {doc['error']}")
            from ..report.outputs import dumps
            tmp = f.with_suffix(".tmp")
            tmp.write_text(dumps(doc))
            tmp.replace(f)
        rid = hashlib.sha1(json.dumps({"compare": VERSION, "tuned": key, "data": doc["data"]}, sort_keys=True,
                                      default=str).encode()).hexdigest()[:16]
        res.append({**p, "data": doc["data"], "run_id": rid, "tuning": doc})
        bar.update(1)
    bar.close()
    return res


def check_sizes(scenarios, controllers, T: float) -> None:
    """Refuse (SizeError, one line naming --T) a comparison whose runs the size guard would refuse, before any
    work: each scenario's runs at its dt (the batch records e and u of every controller's run)."""
    from ..simulation.limits import check_run, record_floats
    for s in scenarios:
        sim = scenario_data(s, T).get("simulation", {})
        dt = sim.get("dt")
        if dt is None:
            continue                           # an automatic step: sized by the engine itself
        n = 2 if s.data is None else build(scenario_data(s, T), s.name).plant.n
        check_run(T, float(dt), floats_per_record=record_floats(n) + 2 * n * len(controllers),
                  record_every=int(sim.get("record_every", 1)), key="--T")


# ---- the driver

@dataclass
class CompareResult:
    runs: object              # pandas: one row per (scenario, controller), with traces
    league: object            # pandas: the league table (no traces), with the ranks
    overall: object           # pandas: one row per controller
    new_runs: int             # runs done by this call (0 when everything was already in DIR)
    wall_s: float             # the runs and the table (JIT compilation included), before the outputs are drawn
    files: list
    scenarios: list = field(default_factory=list)
    tuned: object = None      # with tuning (arms): (runs, league, overall) after the same budget per (law, arm)
    tuning: dict = field(default_factory=dict)   # the tuning's settings (budget, population, seed, weight)


def _run_points(pts, parts, progress_desc, progress, client, chunk):
    """Run every point not already in ``parts`` (resumable, as sweeps); returns the consolidated table and the
    number of runs done now."""
    from tqdm import tqdm

    from .sweep import _consolidate, _Lock, _write_part, finished_ids, set_aside_damaged
    pq = parts.with_name(parts.name.removesuffix(".parts"))
    bar = tqdm(total=len(pts), desc=progress_desc, unit="run", disable=not progress, file=sys.stderr)
    new = 0
    try:
        with _Lock(parts, pq):
            for f in parts.glob(".*.tmp"):
                f.unlink(missing_ok=True)
            set_aside_damaged(parts)
            done = finished_ids(parts)
            start = len(list(parts.glob("part-*.parquet")))
            todo = [{k: v for k, v in p.items() if k != "tuning"} for p in pts if p["run_id"] not in done]
            bar.update(len(pts) - len(todo))
            chunks = [todo[i:i + chunk] for i in range(0, len(todo), chunk)]
            if client is not None:
                from distributed import as_completed
                futs = {client.submit(run_chunk, c, pure=False): i for i, c in enumerate(chunks)}
                for fut in as_completed(list(futs)):
                    rows = fut.result()
                    _write_part(rows, parts, start + futs[fut])
                    new += len(rows)
                    bar.update(len(rows))
            else:
                compile_later_chunks(chunks)
                for i, c in enumerate(chunks):
                    bar.set_postfix_str(c[0]["controller"])
                    rows = run_chunk(c)
                    _write_part(rows, parts, start + i)
                    new += len(rows)
                    bar.update(len(rows))
            df = _consolidate(parts, pq)
    except KeyboardInterrupt:
        bar.leave = False             # Ctrl-C: the CLI's one line, not a frozen bar above it
        raise
    finally:
        bar.close()
    ids = [p["run_id"] for p in pts]
    return df.set_index("run_id").loc[ids].reset_index(), new      # this call's runs, in the order of the points


def run_compare(out, *, controllers=None, scenarios=None, T: float | None = None, dask_address: str | None = None,
                progress: bool = True, chunk: int | None = None, client=None, write: bool = True, robots=None,
                tune_budget: int = 0, tune_popsize: int = 8, tune_seed: int = 0,
                tune_weight: float = 0.1) -> CompareResult:
    """Run every (scenario, controller) not already in ``out``; write league.md, league.csv, compare.html
    and runs.parquet.  Names, T, ``out`` and the Dask scheduler are checked before anything is written.

    ``robots``: compare across arms instead of the paper's scenario set (robot_scenarios: each robot's task,
    or a URDF scenario as it is), every law at its design rule's gains; with ``tune_budget`` > 0 evaluations,
    a second league after tuning each (law, arm) with that budget (stability/tuning.py, the same for all)."""
    from ..report.outputs import check_out_dir
    from ..simulation.limits import check_points
    from .sweep import connect_dask
    t_start = time.perf_counter()
    if robots and scenarios:
        raise ValueError("--robots: compares arms on their own tasks; leave --scenarios out (they are the paper "
                         "arm's)")
    if T is not None and not (isinstance(T, (int, float)) and math.isfinite(T) and T > 0):
        raise ValueError(f"--T: must be a positive duration in s, got {T!r}")
    if robots:
        from ..scenarios.task import T_TASK
        T = float(T_TASK if T is None else T)
        ctrls, _ = check_names(controllers, None)
        scs = robot_scenarios(robots, T)
    else:
        T = 3.0 if T is None else float(T)
        if tune_budget:
            raise ValueError("--tune-budget: the tuned league is for --robots (the paper's set has its tuned "
                             "table in docs/controllers.md)")
        ctrls, scs = check_names(controllers, scenarios)
    if tune_budget:
        from ..stability.tuning import check_tune_options
        check_tune_options(weight=tune_weight, budget=tune_budget, popsize=tune_popsize)
    out = check_out_dir(out)
    pts = points(ctrls, scs, T)
    check_points(len(pts), key="compare")
    check_sizes(scs, ctrls, T)                 # the size guard, before anything is written
    for s in scs:
        if s.data is not None:
            build(scenario_data(s, T), s.name)         # a robot that cannot be built: one line, nothing written
    chunk = chunk or len(scs)
    own_client = client is None and dask_address
    if own_client:
        client = connect_dask(dask_address)
    try:
        out.mkdir(parents=True, exist_ok=True)
        df, new = _run_points(pts, out / "runs.parquet.parts", "compare", progress, client, chunk)
        tuned = None
        if tune_budget:
            tpts = tune_points(pts, budget=tune_budget, popsize=tune_popsize, seed=tune_seed, weight=tune_weight,
                               out=out, progress=progress)
            tdf, tnew = _run_points(tpts, out / "tuned.parquet.parts", "compare (tuned)", progress, client, chunk)
            tdf["evaluations"] = [p["tuning"]["evaluations"] for p in tpts]
            tdf["tuned_gains"] = [json.dumps(p["tuning"]["gains"]) for p in tpts]
            tdf["tuning_error"] = [p["tuning"]["error"] for p in tpts]
            tdf.to_parquet(out / "tuned.parquet", index=False)     # with what each tuning spent and found
            new += tnew
            tl, to = league_table(tdf, ctrls, scs)
            tuned = (tdf, tl, to)
    finally:
        if own_client:
            client.close()
    league, overall = league_table(df, ctrls, scs)
    wall = time.perf_counter() - t_start
    files = [out / "runs.parquet"] + ([out / "tuned.parquet"] if tuned else [])
    settings = dict(budget=tune_budget, popsize=tune_popsize, seed=tune_seed, weight=tune_weight) if tuned else {}
    if write:
        files += write_outputs(out, league, overall, df, scs, T=T, wall_s=wall, new_runs=new, controllers=ctrls,
                               tuned=tuned, tuning=settings)
    return CompareResult(df, league, overall, new, wall, files, scs, tuned, settings)


# ---- the league table

def _failed(df):
    return df["diverged"].fillna(False).astype(bool) | (df["error"].fillna("").astype(str) != "")


def _min_rank(values) -> np.ndarray:
    """1 + the number of strictly smaller values (equal values share the better rank)."""
    v = np.asarray(values, float)
    return np.array([1 + int(np.sum(v < x)) for x in v])


def _lex_rank(keys) -> np.ndarray:
    """1 + the number of keys lexicographically smaller (equal keys share the better rank)."""
    return np.array([1 + sum(1 for o in keys if tuple(o) < tuple(k)) for k in keys])


def league_table(df, controllers, scenarios):
    """(league, overall): per (scenario, controller) the metrics and ranks; per controller the overall rank."""
    import pandas as pd
    cols = ["scenario", "controller", "title", *[m for m, _, _ in METRICS], "diverged", "t_diverged",
            "diverged_signal", "error"]
    lg = df[cols].copy()
    lg["diverged"] = lg["diverged"].fillna(False).astype(bool)
    lg["error"] = lg["error"].fillna("").astype(str)
    parts = []
    for s in scenarios:
        d = lg[lg["scenario"] == s.name].copy()
        bad = _failed(d).to_numpy()
        for m, _, _ in METRICS:
            v = d[m].to_numpy(float)
            v = np.where(bad | ~np.isfinite(v), np.inf, v)
            d[f"rank_{m}"] = _min_rank(v)
        d["score"] = d[[f"rank_{m}" for m, _, _ in METRICS]].mean(axis=1)
        rms_e = np.where(bad | ~np.isfinite(d["rms_e"].to_numpy(float)), np.inf, d["rms_e"].to_numpy(float))
        # ties in score broken by RMS(e); equal score and equal RMS(e) (e.g. all diverged) share the rank
        d["rank"] = _lex_rank(list(zip(d["score"], rms_e)))
        parts.append(d)
    lg = pd.concat(parts, ignore_index=True)
    rows = []
    for c in controllers:
        d = lg[lg["controller"] == c]
        rows.append({"controller": c, "title": d["title"].iloc[0], "mean_rank": float(d["rank"].mean()),
                     "wins": int((d["rank"] == 1).sum()),
                     "diverged_in": ", ".join(f"{r.scenario} (t = {r.t_diverged:.3g} s)"
                                              for r in d.itertuples() if r.diverged),
                     "refused_in": ", ".join(r.scenario for r in d.itertuples() if r.error),
                     **{f"rank@{s.name}": int(d[d["scenario"] == s.name]["rank"].iloc[0]) for s in scenarios}})
    ov = pd.DataFrame(rows)
    ov["rank"] = _lex_rank(list(zip(ov["mean_rank"], -ov["wins"])))
    ov = ov.sort_values(["rank", "controller"]).reset_index(drop=True)
    lg = lg.merge(ov[["controller", "rank"]].rename(columns={"rank": "overall_rank"}), on="controller")
    order = {s.name: i for i, s in enumerate(scenarios)}
    lg = (lg.assign(_order=lg["scenario"].map(order)).sort_values(["_order", "rank", "controller"])
          .drop(columns="_order").reset_index(drop=True))
    return lg, ov


def fmt(v, digits: int = 4) -> str:
    return "-" if v is None or not np.isfinite(v) else f"{v:.{digits}g}"


def outcome(r) -> str:
    if r["error"]:
        return f"refused: {r['error']}"
    if r["diverged"]:
        return f"diverged at t = {r['t_diverged']:.3g} s ({r['diverged_signal']})"
    return "no"


def md_cell(x) -> str:
    """A Markdown table cell: a '|' in the text is escaped, so that the table keeps its columns."""
    return str(x).replace("|", "\\|")


def overall_markdown(overall, scenarios) -> str:
    """The overall ranking as a markdown table: the scenario ranks, the wins and where each diverged."""
    lines = ["| rank | controller | mean scenario rank | " + " | ".join(s.name for s in scenarios)
             + " | scenario wins | diverged in |", "|---" * (5 + len(scenarios)) + "|"]
    for r in overall.to_dict("records"):
        lines.append(f"| {r['rank']} | {md_cell(r['title'])} | {r['mean_rank']:.2f} | "
                     + " | ".join(str(r[f"rank@{s.name}"]) for s in scenarios)
                     + f" | {r['wins']} | {md_cell(r['diverged_in'] or '-')} |")
    return "\n".join(lines)


def _scenario_tables(league, scenarios, level="##") -> list[str]:
    head = " | ".join(md_cell(f"{lab} ({unit})") for _, lab, unit in METRICS)
    lines = []
    for s in scenarios:
        lines += ["", f"{level} {s.name}: {s.title}", "", f"{s.what[0].upper() + s.what[1:]}.", "",
                  f"| rank | controller | {head} | score | diverged |", "|---" * (4 + len(METRICS)) + "|"]
        for r in league[league["scenario"] == s.name].to_dict("records"):
            vals = " | ".join(f"{fmt(r[m])} ({r['rank_' + m]})" for m, _, _ in METRICS)
            lines.append(f"| {r['rank']} | {md_cell(r['title'])} | {vals} | {r['score']:.2f} | "
                         f"{md_cell(outcome(r))} |")
    return lines


def tuning_markdown(league, tuned_league, tuned_runs, scenarios) -> str:
    """Per (arm, law): RMS(e) and max |u| at the rule's gains and after tuning, and the evaluations spent."""
    lines = ["| arm | controller | RMS(e) rule (rad) | RMS(e) tuned (rad) | max abs(u) rule (Nm) | max abs(u) tuned "
             "(Nm) | evaluations |", "|---" * 7 + "|"]
    for s in scenarios:
        a = league[league["scenario"] == s.name].set_index("controller")
        b = tuned_league[tuned_league["scenario"] == s.name].set_index("controller")
        ev = tuned_runs[tuned_runs["scenario"] == s.name].set_index("controller")["evaluations"]
        for c in a.index:
            lines.append(f"| {s.name} | {md_cell(a.loc[c, 'title'])} | {fmt(a.loc[c, 'rms_e'])} | "
                         f"{fmt(b.loc[c, 'rms_e'])} | {fmt(a.loc[c, 'max_u'])} | {fmt(b.loc[c, 'max_u'])} | "
                         f"{int(ev.loc[c])} |")
    return "\n".join(lines)


def league_markdown(league, overall, scenarios, *, T: float, wall_s: float | None = None, tuned=None,
                    tuning=None) -> str:
    what = "arms" if any(s.data is not None for s in scenarios) else "scenarios"
    lines = ["# flexjoint compare: league table", "",
             f"T = {T:g} s; {len(overall)} controllers; {len(scenarios)} {what}"
             + (f"; the runs took {wall_s:.1f} s of wall time" if wall_s is not None else "") + ".", "", RANKING, "",
             "## Overall" + (", every law at its design rule's gains" if tuned is not None else ""), "",
             overall_markdown(overall, scenarios)]
    if tuned is None:
        lines += _scenario_tables(league, scenarios)
    else:
        truns, tleague, toverall = tuned
        lines += ["", f"## Overall after tuning: {tuning['budget']} evaluations per (law, arm), population "
                  f"{tuning['popsize']}, seed {tuning['seed']}, cost weight {tuning['weight']} (flexjoint tune)", "",
                  overall_markdown(toverall, scenarios), "", "## Rule and tuned, side by side", "",
                  tuning_markdown(league, tleague, truns, scenarios), "", "## At the design rule's gains"]
        lines += _scenario_tables(league, scenarios, "###")
        lines += ["", "## After tuning"]
        lines += _scenario_tables(tleague, scenarios, "###")
    lines += ["", "Metric ranks in brackets. RMS(e): eq. (71) over the whole run. max |e| and the RMS of u above "
              f"50 Hz: from t = {min(T_TRANSIENT, T / 2):g} s on. max |u|: over the whole run."]
    return "\n".join(lines) + "\n"


def write_outputs(out: Path, league, overall, runs, scenarios, *, T: float, wall_s: float, new_runs: int,
                  controllers=None, tuned=None, tuning=None) -> list:
    """league.md, league.csv and compare.html, staged and moved into ``out``."""
    from ..report.compare_html import compare_html
    from ..report.outputs import staged
    md = league_markdown(league, overall, scenarios, T=T, wall_s=wall_s, tuned=tuned, tuning=tuning)
    table = league if tuned is None else _both(league, tuned[1])
    with staged(Path(out)) as (tmp, written):
        (tmp / "league.md").write_text(md)
        table.to_csv(tmp / "league.csv", index=False)
        (tmp / "compare.html").write_text(compare_html(league, overall, runs, scenarios, T=T, wall_s=wall_s,
                                                       new_runs=new_runs, controllers=controllers, tuned=tuned,
                                                       tuning=tuning))
    return written


def _both(league, tuned_league):
    import pandas as pd
    return pd.concat([league.assign(gains="rule"), tuned_league.assign(gains="tuned")], ignore_index=True)
