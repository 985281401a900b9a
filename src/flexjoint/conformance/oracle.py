"""The law against its own equations: the kernel against the law's numpy reference (registry.Reference).

At random measurements, references, controller states and parameters (the plant's J and K, and every
float gain of the spec, one value per joint where the spec takes that), on the robot of a case:

1. the initial state: ``law.initial_state`` (the engines' reset) against ``reference.initial_state``;
2. one evaluation of the kernel, called from Python as the engines' reset calls it (lane 0, stride 1:
   controllers/laws.py::law_eval), against ``reference.derivative``: the torque u, the derivative of the
   controller state and every signal;
3. the same kernel in the batch's lanes (stride S = 4, a different sample in each lane, the law's
   structural code given as the lanes give it), run as plain Python (NUMBA_DISABLE_JIT=1, in one
   subprocess for every job: no compilation) or, for a law its module does not register on import,
   compiled in this process;
4. ``filter_rates``: a state entry declared a filter of rate A has d(x_i')/dx_i = -A.

Every entry is compared to ``rtol`` (1e-10) relative to the larger of its two values and of the largest
reference value of its block (u, a state block, a signal).  A failure is one line that names the first
entry that differs, by the law's own names (``u[2]``, ``dxc.P_hat[4]``, ``signal theta_d[1]``,
``initial state z[1]``, counted from 1 as the joints are), with both values and the sample's variant.
"""
from __future__ import annotations

import math
import os
import pickle
import subprocess
import sys
import tempfile
import textwrap
import warnings
from dataclasses import fields, replace
from typing import NamedTuple

import numpy as np

from .._jit import call_kernel, py
from .._layout import law_code, work_layout
from ..controllers.laws import law_eval
from ..controllers.registry import get
from .model import RigidReference

RTOL = 1e-10
LANES = 4
#: how far the samples lie from the law's rest (errors 0.1 NEAR rad, states 3 NEAR % off their initial values)
NEAR = (1.0, 0.1, 0.01, 1.0)


class Point(NamedTuple):
    """What a law is handed at one instant: the measurement and the reference (n entries each)."""

    q: np.ndarray
    theta: np.ndarray
    qdot: np.ndarray | None         # None for an output-feedback law (full_state False)
    thetadot: np.ndarray | None
    q_d: np.ndarray
    dq_d: np.ndarray
    ddq_d: np.ndarray


class Sample(NamedTuple):
    variant: dict
    spec: object
    plant: object
    point: Point
    lp: np.ndarray
    xc: np.ndarray
    w: np.ndarray
    ref: tuple                      # the reference's (u, dxc, signals) at xc


def _fmt(v) -> str:
    return f"{v:.10g}" if np.isfinite(v) else str(v)


def first_difference(names, kernel, ref, rtol=RTOL, blocks=None) -> str:
    """'' or '<name>: kernel <k>, reference <r>' for the first entry of ``kernel`` that differs from ``ref``
    (and how many others do).  ``blocks``: (start, stop) ranges whose largest |reference| sets the scale."""
    kernel = np.asarray(kernel, float)
    ref = np.asarray(ref, float)
    if kernel.shape != ref.shape:
        return f"{names[0].split('[')[0]}: kernel gives {kernel.size} entries, reference {ref.size}"
    scale = np.zeros(ref.size)
    for a, b in (blocks or [(0, ref.size)]):
        finite = ref[a:b][np.isfinite(ref[a:b])]
        scale[a:b] = np.abs(finite).max() if finite.size else 0.0
    with np.errstate(invalid="ignore"):
        tol = rtol * np.maximum(np.maximum(np.abs(ref), np.abs(kernel)), scale)
        bad = ~(np.abs(kernel - ref) <= tol)
    bad &= ~((kernel == ref) | (np.isnan(kernel) & np.isnan(ref)))
    idx = np.flatnonzero(bad)
    if not idx.size:
        return ""
    i = idx[0]
    more = [names[j] for j in idx[1:4]]
    tail = f" (also {', '.join(more)}{' and more' if idx.size > 4 else ''})" if more else ""
    rel = abs(kernel[i] - ref[i]) / max(abs(ref[i]), scale[i], 1e-300) if np.isfinite(kernel[i]) else math.inf
    return (f"{names[i]}: kernel {_fmt(kernel[i])}, reference {_fmt(ref[i])} (relative difference {rel:.2g}, "
            f"tolerance {rtol:g}){tail}")


def _blocks_of(law, n, n_par):
    out, o = [], 0
    for _, size in law.state_blocks:
        m = size(n, n_par)
        out.append((o, o + m))
        o += m
    if o != law.state_size(n, n_par):
        out = [(0, law.state_size(n, n_par))]
    return out


def random_plant(plant, rng):
    """``plant`` with its motor inertias J and stiffnesses K scaled by 0.8-1.25, a different factor per joint."""
    n = plant.n
    return replace(plant, J=tuple(np.asarray(plant.J) * rng.uniform(0.8, 1.25, n)),
                   K=tuple(np.asarray(plant.K) * rng.uniform(0.8, 1.25, n)))


def random_spec(spec, plant, rng):
    """``spec`` with every positive float field scaled by 0.8-1.25: one value per joint where the spec takes
    that (n entries, or n_par), else one value; a field the spec refuses so changed keeps its value."""
    n, n_par = plant.n, plant.rigid.n_par
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for f in fields(spec):
            v = getattr(spec, f.name)
            if type(v) is not float or not (math.isfinite(v) and 0 < v < 1e100):
                continue
            for size in (n, n_par, 0):
                new = tuple(float(x) for x in v * rng.uniform(0.8, 1.25, size)) if size else v * rng.uniform(0.8, 1.25)
                try:
                    cand = replace(spec, **{f.name: new})
                    cand.kernel(plant)
                except (ValueError, TypeError):
                    continue
                spec = cand
                break
    return spec


def random_point(plant, rng, full_state: bool, near: float = 1.0) -> Point:
    """A measurement about a random configuration (springs wound against gravity, plus noise) and a reference
    about 0.1 ``near`` rad from it; velocities None for an output-feedback law."""
    n = plant.n
    q = rng.uniform(-1.0, 1.0, n)
    theta = q + plant.rigid.G(q) / np.asarray(plant.K) + 0.01 * rng.normal(size=n)
    qdot = rng.normal(size=n)
    thetadot = qdot + 0.1 * rng.normal(size=n)
    return Point(q, theta, qdot if full_state else None, thetadot if full_state else None,
                 q + 0.1 * near * rng.normal(size=n), rng.normal(size=n), 3.0 * rng.normal(size=n))


def work_space(plant, point: Point):
    """The work space w (and its layout) with the point's measurement and reference (NaN velocities if None)."""
    r = plant.rigid
    n = r.n
    wl = py(work_layout)(r.kind, n, r.n_par, len(r.mc))
    w = np.zeros(wl.size)
    nan = np.full(n, np.nan)
    w[wl.meas:wl.meas + 4 * n] = np.concatenate([point.q, point.theta, nan if point.qdot is None else point.qdot,
                                                  nan if point.thetadot is None else point.thetadot])
    w[wl.ref:wl.ref + 3 * n] = np.concatenate([point.q_d, point.dq_d, point.ddq_d])
    return w, wl


def _reference(law, spec, plant, xc, point, model):
    u, dxc, sig = law.reference.derivative(spec, plant, np.array(xc, float), point, model)
    n = plant.n
    u = np.asarray(u, float).reshape(-1)
    dxc = np.asarray(dxc, float).reshape(-1)
    missing = [s for s in law.signals if s not in sig]
    if missing:
        raise AssertionError(f"the reference gives no signal {missing[0]!r} (law.signals: {', '.join(law.signals)})")
    s = np.concatenate([np.broadcast_to(np.asarray(sig[k], float), (n,)) for k in law.signals]) if law.signals \
        else np.zeros(0)
    return u, dxc, s


def _names(law, n, n_par):
    st = law.state_names(n, n_par)
    return ([f"u[{i + 1}]" for i in range(n)], [f"dxc.{s}" for s in st],
            [f"signal {s}[{i + 1}]" for s in law.signals for i in range(n)], st)


def _compare(law, n, n_par, got, want, rtol):
    u_names, dx_names, sig_names, _ = _names(law, n, n_par)
    blocks = _blocks_of(law, n, n_par)
    for names, k, r, b in ((u_names, got[0], want[0], None), (dx_names, got[1], want[1], blocks),
                           (sig_names, got[2], want[2], [(j * n, (j + 1) * n) for j in range(len(law.signals))])):
        d = first_difference(names, k, r, rtol, b)
        if d:
            return d
    return ""


def _variant_label(variant) -> str:
    return "defaults" if not variant else ", ".join(f"{k} = {v!r}" for k, v in variant.items())


class Oracle:
    """The checks of the module docstring for one law on one case; :meth:`run` returns the problems found
    (one line each: the first per kind of check)."""

    def __init__(self, name, case, samples: int = 4, seed: int = 0, rtol: float = RTOL, lanes: bool = True):
        """``rtol``: the tolerance, or the law's own (Reference.rtol) where that is larger."""
        self.law = get(name)
        self.case = case
        self.samples = samples
        self.rng = np.random.default_rng(seed)
        self.rtol = rtol if self.law.reference is None else max(rtol, self.law.reference.rtol)
        self.lanes = lanes
        self.jobs: list = []
        self.where = f"{self.law.name} on {case.robot}"

    def variants(self):
        return [{}] + [dict(v) for v in self.law.reference.variants]

    def run(self) -> list[str]:
        law = self.law
        if law.reference is None:
            return [f"{self.where}: the law has no reference (Law.reference: its equations in plain numpy, "
                    "docs/extending.md, 'Its reference')"]
        problems = []
        model = RigidReference(self.case.plant.rigid)
        for variant in self.variants():
            samples, problem = self._samples(variant, model)
            if problem:
                problems.append(problem)
                break
            if self.lanes and samples:
                self.jobs.append((variant, samples))
        if not problems:
            problems += self._lanes()
        if not problems:
            problems += self._rates()
        return problems

    def _samples(self, variant, model):
        law = self.law
        label = f"{self.where} ({_variant_label(variant)})"
        base = self.case.spec_of(law.name)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                base = replace(base, **variant)
        except TypeError as exc:
            return [], f"{label}: the variant is not the law's parameters ({exc})"
        out = []
        for k in range(self.samples):
            near = NEAR[k % len(NEAR)]             # small errors too: both branches of a law's switches
            for attempt in range(8):
                plant = random_plant(self.case.plant, self.rng)
                spec = random_spec(base, plant, self.rng)
                point = random_point(plant, self.rng, bool(law.full_state), near)
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    lp = spec.kernel(plant)
                w, wl = work_space(plant, point)
                n, n_par = plant.n, plant.rigid.n_par
                xc0 = np.zeros(law.state_size(n, n_par))
                law.initial_state(lp, xc0, w, wl)
                xr0 = np.asarray(law.reference.initial_state(spec, plant, point, model), float).reshape(-1)
                d = first_difference([f"initial state {s}" for s in law.state_names(n, n_par)], xc0, xr0,
                                     self.rtol, _blocks_of(law, n, n_par))
                if d:
                    return out, f"{label}, sample {k}: {d}"
                xc = xr0 * (1.0 + 0.03 * near * self.rng.normal(size=xr0.size)) + np.where(
                    xr0 == 0.0, 0.05 * self.rng.normal(size=xr0.size), 0.0)
                with np.errstate(all="ignore"):
                    want = _reference(law, spec, plant, xc, point, model)
                if all(np.all(np.isfinite(a)) for a in want):
                    break
            else:
                return out, f"{label}: the reference is not finite at any of 8 random states"
            dxc = np.zeros_like(xc)
            sig = np.zeros(len(law.signals) * n)
            w2 = w.copy()
            law_eval(lp, xc.copy(), 0, dxc, 0, sig, 0, w2, wl)
            got = (w2[wl.u:wl.u + n].copy(), dxc, sig)
            d = _compare(law, n, n_par, got, want, self.rtol)
            if d:
                hint = ""
                if not law.full_state and not all(np.all(np.isfinite(a)) for a in got):
                    hint = (" (NaN: the law is output feedback, full_state = False, and was handed NaN velocities: "
                            "it reads q' or theta')")
                return out, f"{label}, sample {k}: {d}{hint}"
            out.append(Sample(variant, spec, plant, point, lp, xc, w, want))
        return out, ""

    # ---- the lanes
    def _lane_arrays(self, samples):
        """The samples interleaved as the batch's lanes hold them: entry k of lane j at j + k S."""
        S = LANES
        picks = [samples[j % len(samples)] for j in range(S)]

        def inter(arrs):
            a = np.stack(arrs)                  # (S, m)
            return np.ascontiguousarray(a.T.reshape(-1))
        n = picks[0].plant.n
        nc = picks[0].xc.size
        lp = inter([p.lp for p in picks])
        xc = inter([p.xc for p in picks])
        w = inter([p.w for p in picks])
        code = law_code(picks[0].lp, picks[0].plant.kernel())
        return picks, dict(lp=lp, xc=xc, w=w, dxc=np.zeros(nc * S), sig=np.zeros(len(self.law.signals) * n * S),
                           S=S, code=int(code), kind=int(picks[0].lp[2]), n=n, n_par=int(picks[0].lp[4]),
                           n_mc=int(picks[0].lp[5]))

    def _lanes(self) -> list[str]:
        if not self.jobs:
            return []
        arrays = [self._lane_arrays(samples) for _, samples in self.jobs]
        results = run_lanes_python(self.law.name, _modules(self.law), [a for _, a in arrays])
        problems = []
        for (variant, _), (picks, a), res in zip(self.jobs, arrays, results):
            if res is None:                      # the law is not registered by importing its module
                res = _lanes_compiled(self.law, a)
            d = self._compare_lanes(picks, a, res)
            if d:
                problems.append(f"{self.where} ({_variant_label(variant)}), in the batch's lanes (stride S = "
                                f"{a['S']}, lane {d[0]}): {d[1]}")
                break
        return problems

    def _compare_lanes(self, picks, a, res):
        w, dxc, sig = res
        S = a["S"]
        law = self.law
        for j, p in enumerate(picks):
            wl = py(work_layout)(a["kind"], a["n"], a["n_par"], a["n_mc"], S, j)
            n = a["n"]
            u = np.array([w[wl.u + i * S] for i in range(n)])
            got = (u, dxc[j::S], sig[j::S])
            d = _compare(law, n, a["n_par"], got, p.ref, self.rtol)
            if d:
                return j, d
        return None

    # ---- filter rates
    def _rates(self) -> list[str]:
        law = self.law
        if law.filter_rates is None or not self.jobs:
            return []
        for variant, samples in self.jobs:
            p = samples[0]
            rates = law.rates(p.lp)
            n, n_par = p.plant.n, p.plant.rigid.n_par
            wl = py(work_layout)(p.plant.rigid.kind, n, n_par, len(p.plant.rigid.mc))
            names = law.state_names(n, n_par)
            for i in np.flatnonzero(rates):
                h = 1e-2 * max(1.0, abs(p.xc[i]))          # x_i' is linear in x_i for a filter: no truncation
                lo, hi = p.xc.copy(), p.xc.copy()
                lo[i] -= h
                hi[i] += h
                slope = (self._dx(p, hi, wl)[i] - self._dx(p, lo, wl)[i]) / (2 * h)
                if not abs(slope + rates[i]) <= 1e-6 * rates[i]:
                    return [f"{self.where} ({_variant_label(variant)}): filter_rates gives {names[i]} the rate "
                            f"{rates[i]:.6g} 1/s, but d({names[i]}')/d{names[i]} = {slope:.6g} (a filter of rate A "
                            "has -A there)"]
        return []

    def _dx(self, p, xc, wl):
        dxc = np.zeros_like(xc)
        sig = np.zeros(len(self.law.signals) * p.plant.n)
        law_eval(p.lp, xc.copy(), 0, dxc, 0, sig, 0, p.w.copy(), wl)
        return dxc


def _modules(law) -> list[str]:
    mods = {getattr(py(law.kernel), "__module__", None), getattr(law.spec, "__module__", None)}
    return sorted(m for m in mods if m and m != "__main__")


_LANES_SCRIPT = textwrap.dedent("""
    import importlib, pickle, sys
    import numpy as np
    import numba
    assert numba.config.DISABLE_JIT, "NUMBA_DISABLE_JIT not honoured"
    from flexjoint.controllers import registry
    with open(sys.argv[1], "rb") as fh:
        job = pickle.load(fh)
    for m in job["modules"]:
        try:
            importlib.import_module(m)
        except Exception:
            pass
    try:
        law = registry.get(job["law"])
    except ValueError:
        law = None
    out = []
    for a in job["arrays"]:
        if law is None:
            out.append(None)
            continue
        w, dxc, sig = a["w"].copy(), a["dxc"].copy(), a["sig"].copy()
        for l in range(a["S"]):
            law.kernel(a["lp"], a["xc"], 0, dxc, 0, sig, 0, w, l, a["S"], a["code"], a["kind"], a["n"],
                       a["n_par"], a["n_mc"])
        out.append((w, dxc, sig))
    with open(sys.argv[2], "wb") as fh:
        pickle.dump(out, fh)
""")


def run_lanes_python(name, modules, arrays):
    """The law's kernel in lanes as plain Python (NUMBA_DISABLE_JIT=1), for every array set; None where the
    subprocess could not find the law (or failed)."""
    with tempfile.TemporaryDirectory() as d:
        job, out = os.path.join(d, "job.pkl"), os.path.join(d, "out.pkl")
        with open(job, "wb") as fh:
            pickle.dump({"law": name, "modules": modules, "arrays": arrays}, fh)
        env = dict(os.environ, NUMBA_DISABLE_JIT="1", PYTHONPATH=os.pathsep.join(p for p in sys.path if p))
        proc = subprocess.run([sys.executable, "-c", _LANES_SCRIPT, job, out], env=env, capture_output=True,
                              text=True, timeout=600)
        if proc.returncode != 0:
            return [None] * len(arrays)
        with open(out, "rb") as fh:
            return pickle.load(fh)


def _lanes_compiled(law, a):
    """The kernel in lanes, compiled (stride and code literal: a compilation of its own)."""
    w, dxc, sig = a["w"].copy(), a["dxc"].copy(), a["sig"].copy()
    for lane in range(a["S"]):
        call_kernel(law.kernel, a["lp"], a["xc"], 0, dxc, 0, sig, 0, w, lane, a["S"], a["code"], a["kind"], a["n"],
                    a["n_par"], a["n_mc"])
    return w, dxc, sig
