"""Compile ahead: fill numba's cache with the engines a set of scenarios and laws will run, on every core.

The first run of a law on a robot compiles its engines (seconds to tens of
seconds each: the RK4 loop, the batch lanes, the sampled-data loop, the
standalone controller's step).  ``flexjoint compile`` does that work up front
and in parallel, one job per (scenario, law, engine) in a pool of processes,
so that the runs that follow load everything from the cache.  Jobs that share
kernels do not compile them twice: a process that needs an entry another one
is compiling waits for it (flexjoint/_cache.py).

Each job runs its engine for a few steps only; what it computes is thrown away.
An n-DOF robot's jobs compile the engines that every n-DOF robot shares (n read
at run time); ``specialise=True`` compiles the robot's own literal-n engines
instead (flexjoint/_jit.py::specialise).
"""
from __future__ import annotations

import os
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass

#: the engines a job can compile
ENGINES = ("simulate", "batch", "sampled", "step", "metrics", "mujoco")

#: rough relative cost of each engine's compilation (the order jobs are handed out: longest first)
_COST = {"batch": 4.0, "sampled": 3.0, "simulate": 2.0, "mujoco": 2.0, "step": 1.5, "metrics": 1.0}


@dataclass(frozen=True)
class Job:
    """One compilation job: ``engine`` for ``law`` (None: the scenario's own) on scenario ``scenario``
    (a packaged name or a path)."""

    scenario: str
    law: str | None
    engine: str
    specialise: bool = False

    def label(self) -> str:
        return f"{self.scenario} / {self.law or 'its law'} / {self.engine}"


def jobs(scenarios, laws=None, engines=ENGINES, specialise: bool = False) -> list[Job]:
    """Every (scenario, law, engine) job, most expensive first; ``laws`` None: each scenario's own law."""
    for e in engines:
        if e not in ENGINES:
            raise ValueError(f"--engines: unknown engine {e!r}; choose from {', '.join(ENGINES)}")
    out = []
    for s in scenarios:
        for law in (laws or [None]):
            for e in engines:
                if e == "metrics" and law is not None and law != (laws or [None])[0]:
                    continue                             # the metrics kernels do not depend on the law
                out.append(Job(str(s), law, e, specialise))
    return sorted(out, key=lambda j: -_COST[j.engine])


def _scenario(job: Job):
    from . import schema
    from pathlib import Path
    p = Path(job.scenario)
    if p.suffix == ".toml" or p.exists():
        data, base = schema.read_toml(p), p.resolve().parent
    else:
        data, base = schema.packaged_data(job.scenario), None
    if job.law is not None:
        data = dict(data)
        data["controller"] = {"kind": job.law}
    data.setdefault("simulation", {})
    return schema.build(data, source=job.scenario, base_dir=base)


def run_job(job: Job) -> tuple[str, float, dict]:
    """Run one job in this process; returns (label, wall s, the cache report's counts)."""
    import numpy as np

    from .. import _jit
    from ..controllers.standalone import Controller
    from ..simulation.result import DivergenceError
    from ..simulation.simulate import simulate
    t0, c0 = time.perf_counter(), time.process_time()
    sc = _scenario(job)
    plant, spec, ref, dist = sc.plant, sc.controller, sc.reference, sc.disturbance
    if job.specialise and plant.rigid.kind != 0:
        pp = plant.kernel()
        _jit.specialise(int(pp[0]), int(pp[1]), int(pp[2]), int(pp[3]))
    dt = sc.model.simulation.dt or 1e-4
    kw = sc.simulate_kwargs()
    kw.update(T=20 * dt, dt=dt, record_every=1)
    try:
        if job.engine == "simulate":
            simulate(plant, spec, ref, dist, **{**kw, "sampled": None})
        elif job.engine == "sampled":
            from ..simulation.sampled import Sampled
            simulate(plant, spec, ref, dist, **{**kw, "sampled": kw.get("sampled") or Sampled(rate=1.0 / (4 * dt))})
        elif job.engine == "batch":
            from ..simulation.batch import BatchRun, run_batch
            run_batch([BatchRun(plant, spec, ref, dist, x0=sc.x0)], T=20 * dt, dt=dt, threads=1)
        elif job.engine == "step":
            ctrl = Controller(spec, kw.get("nominal") or plant, ref)
            x = np.asarray(sc.x0, float)
            n = plant.n
            vel = dict(qdot=x[2 * n:3 * n], thetadot=x[3 * n:4 * n]) if ctrl.full_state else {}
            ctrl.reset(0.0, q=x[:n], theta=x[n:2 * n], **vel)
            ctrl.step(dt, q=x[:n], theta=x[n:2 * n], dt=dt, **vel)
        elif job.engine == "mujoco":
            rate = 1.0 / (10 * dt)
            simulate(plant, spec, ref, dist, T=20 / rate, dt=dt, physics="mujoco", control_rate=rate,
                     nominal=kw.get("nominal"))
        elif job.engine == "metrics":
            from ..metrics.table1 import table1_metrics
            r = simulate(plant, spec, ref, dist, **{**kw, "sampled": None})
            table1_metrics(r, ref.peak_amplitude(), sc.metric_settings())
    except DivergenceError:
        pass                                             # the engine is compiled all the same
    rep = _jit.cache_report()
    counts = {k: rep[k] for k in ("hits", "misses", "waited")}
    counts["cpu_s"] = time.process_time() - c0
    counts["entries"] = sorted(set(rep["loaded"]) | set(rep["saved"]))
    return job.label(), time.perf_counter() - t0, counts


_MANIFEST = "warm-manifest.json"


def _manifest_path():
    from .._jit import CACHE_DIR
    return os.path.join(CACHE_DIR, _MANIFEST)


def _read_manifest() -> dict:
    import json
    try:
        with open(_manifest_path()) as f:
            return json.load(f)
    except (OSError, ValueError):
        return {}


def _write_manifest(m: dict) -> None:
    import json
    import uuid
    p = _manifest_path()
    tmp = f"{p}.{uuid.uuid4().hex[:8]}"
    try:
        os.makedirs(os.path.dirname(p), exist_ok=True)
        with open(tmp, "w") as f:
            json.dump(m, f, indent=0, sort_keys=True)
        os.replace(tmp, p)
    except OSError:
        pass


def _job_key(job: Job) -> str:
    from pathlib import Path
    p = Path(job.scenario)
    where = str(p.resolve()) if p.exists() else job.scenario
    return f"{where}|{job.law}|{job.engine}|{int(job.specialise)}"


def pending(job_list) -> list[Job]:
    """The jobs whose engines are not all in the cache: those a previous warm-up did not record, or whose
    recorded entries are gone or built from definitions that changed since (flexjoint/_cache.py)."""
    from .. import _cache
    m = _read_manifest()
    out = []
    for j in job_list:
        entries = m.get(_job_key(j))
        if not entries or not all(_cache.entry_valid(e) is not None for e in entries):
            out.append(j)
    return out


def _init_worker():
    os.environ.setdefault("FLEXJOINT_COMPILE_HELPER", "0")     # the pool is the helper


def warm(job_list, processes: int | None = None, progress=None, skip_cached: bool = True) -> list:
    """Run ``job_list`` in a pool of ``processes`` (default: every core); ``progress(done, total, label, s)``
    is called as each finishes.  ``skip_cached``: leave out the jobs whose engines are all cached already
    (:func:`pending`).  Returns the jobs' (label, wall s, counts) in the order they finished."""
    job_list = pending(job_list) if skip_cached else list(job_list)
    if not job_list:
        return []
    processes = max(1, min(processes or os.cpu_count() or 1, len(job_list)))
    out = []
    keys = {j.label(): _job_key(j) for j in job_list}

    def record(result):
        out.append(result)
        m = _read_manifest()
        m[keys[result[0]]] = result[2]["entries"]
        _write_manifest(m)
        if progress:
            progress(len(out), len(job_list), *result[:2])

    if processes == 1:
        for j in job_list:
            record(run_job(j))
        return out
    import multiprocessing as mp
    ctx = mp.get_context("spawn")                        # a fresh interpreter: no state of this one's numba
    env_old = os.environ.get("FLEXJOINT_COMPILE_HELPER")
    os.environ["FLEXJOINT_COMPILE_HELPER"] = "0"
    try:
        with ProcessPoolExecutor(processes, mp_context=ctx, initializer=_init_worker) as pool:
            futs = [pool.submit(run_job, j) for j in job_list]
            for f in as_completed(futs):
                record(f.result())
    finally:
        if env_old is None:
            os.environ.pop("FLEXJOINT_COMPILE_HELPER", None)
        else:
            os.environ["FLEXJOINT_COMPILE_HELPER"] = env_old
    return out
