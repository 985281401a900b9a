"""`flexjoint tune`: search the gains for the lowest cost, subject to the Floquet test with a margin.

cost = RMS(e) (eq. 71) + weight * max |u| / 1000 Nm (the torque term; ``weight`` is an option;
the peak torque is the row of Table I that the paper's filter claim is about).  A run that diverges, or is
refused, costs PENALTY; a run whose torque leaves a URDF effort limit costs PENALTY / 4 more: divergence is a
cost, not an error.
Search space: each law's ``tuning_space`` (its registry entry).  For a law with a design rule the bounds are
factors on the rule's gains for the scenario's arm (one space fits every arm: a per-joint gain keeps the
rule's shape across joints and is scaled as a whole); for a law without one they are the gains themselves.
Search: scipy's differential evolution over the logarithms, seeded; the budget counts evaluations (runs), the
same for every law: a population of ``popsize`` members (the rule's own gains one of them), and as many
generations as the budget holds.  Every generation is evaluated as one batch (flexjoint.simulation.batch,
members grouped by their automatic step, as sweeps do).
Start: the scenario's own gains are evaluated first, whatever they are (a run that diverges only costs
PENALTY), and are the incumbent the search must beat.
Constraint: the Floquet test (stability/floquet.py, settled from the scenario's initial state) must give a
largest multiplier modulus below 1 - margin.  It is evaluated lazily, on every candidate that would become
the best so far, so the gains returned always pass it; a candidate that fails is penalised.  A reference
that is not periodic has no Floquet test: the constraint is then that the run does not diverge.
"""
from __future__ import annotations

import copy
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..scenarios.schema import build, set_path

#: the searched gains and their bounds come from each law's registry entry (Law.tuning_space); keys joined
#: by "|" take one value together (RA-OFTC's A1 = B1 = A2 = B2)
PENALTY = 1e3


@dataclass
class TuneResult:
    gains: dict                # key -> the tuned value (a number, or a list per joint)
    cost: float
    floquet: float
    data: dict                 # the scenario with the tuned gains written out
    evaluations: int           # runs of the search (the budget counts these), the start's included
    history: list
    start_cost: float = math.nan
    relative: bool = True      # the search was over factors on the design rule's gains
    floquet_tests: int = 0


def _apply(data, x, keys):
    d = data
    for k, v in zip(keys, x):
        for kk in k.split("|"):
            d = set_path(d, kk, v if isinstance(v, list) else float(v))
    return d


def _effort(data, base_dir):
    """The URDF effort limits of the scenario's arm (None: none given)."""
    try:
        sc = build(data, "tune", base_dir)
    except Exception:                  # noqa: BLE001  (the scenario's own problem is reported elsewhere)
        return None
    arm = sc.arm
    if arm is None or len(arm.effort_limit) != sc.plant.n:
        return None
    lim = np.asarray(arm.effort_limit, float)
    return np.where(np.isfinite(lim) & (lim > 0), lim, np.inf)


def cost_from_row(row, weight: float, effort=None) -> float:
    """The cost of one batch/sweep row (PENALTY for a diverged or refused run; PENALTY / 4 more for a run whose
    peak torque leaves an effort limit)."""
    if row.get("error") or row.get("diverged") or not np.isfinite(row.get("rms[all]", np.nan)):
        return PENALTY
    n = sum(1 for k in row if k.startswith("max_torque["))
    peaks = np.array([float(row[f"max_torque[{i + 1}]"]) for i in range(n)])
    c = float(row["rms[all]"]) + weight * float(peaks.max()) / 1000.0
    if effort is not None and np.any(peaks > effort):
        c += PENALTY / 4
    return c


def scenario_cost(data: dict, weight: float = 0.1, base_dir=None) -> float:
    """The cost of one scenario dict, through the same batch path as the search."""
    from ..studies.sweep import _run_chunk
    return cost_from_row(_run_chunk([{"run_id": "x", "params": {}, "data": data}], base_dir)[0], weight,
                         _effort(data, base_dir))


def check_tune_options(*, weight: float = 0.1, margin: float = 0.1, budget: int = 200, popsize: int = 16) -> None:
    """ValueError (one line naming the option) for a weight, margin, budget or population out of range."""
    if isinstance(weight, bool) or not (isinstance(weight, (int, float)) and np.isfinite(weight) and weight >= 0):
        raise ValueError(f"--weight: must be a finite number >= 0 (the weight of max|u| / 1000 Nm in the cost), "
                         f"got {weight!r}")
    if isinstance(margin, bool) or not (isinstance(margin, (int, float)) and np.isfinite(margin) and 0 <= margin < 1):
        raise ValueError(f"--margin: must be in [0, 1), got {margin!r}")
    for name, v in (("--budget", budget), ("--popsize", popsize)):
        if isinstance(v, bool) or not (isinstance(v, (int, np.integer)) and v >= 1):
            raise ValueError(f"{name}: must be a positive integer, got {v!r}")
    if popsize < 5:
        raise ValueError(f"--popsize: must be at least 5 (differential evolution's smallest population), got {popsize}")
    if budget < popsize:
        raise ValueError(f"--budget: {budget} evaluations do not fill one population of --popsize {popsize}; raise "
                         "--budget or lower --popsize")


def _gain_value(spec, key):
    return getattr(spec, key.split("|")[0].split(".")[-1])


def absolute_paths(data: dict, base_dir) -> dict:
    """``data`` with its relative file paths (plant.robot's urdf, mjcf, srdf; a CSV reference) made absolute
    against ``base_dir`` (the scenario's folder), so that a scenario written elsewhere still finds them."""
    if base_dir is None:
        return data
    out = copy.deepcopy(data)
    rob = out.get("plant", {}).get("robot")
    if isinstance(rob, dict):
        for k in ("urdf", "mjcf", "srdf"):
            if isinstance(rob.get(k), str) and not Path(rob[k]).expanduser().is_absolute():
                rob[k] = str((Path(base_dir) / rob[k]).resolve())
    ref = out.get("reference", {})
    if isinstance(ref, dict) and isinstance(ref.get("file"), str) and not Path(ref["file"]).is_absolute():
        ref["file"] = str((Path(base_dir) / ref["file"]).resolve())
    return out


def tune(data: dict, *, weight: float = 0.1, margin: float = 0.1, budget: int = 200, popsize: int = 16,
         seed: int = 0, progress: bool = True, T: float | None = None, base_dir=None) -> TuneResult:
    """Differential evolution over log-gains (module docstring); returns the best gains that pass the Floquet
    test.  ``base_dir``: the scenario's folder (its relative paths); ``budget``: evaluations."""
    check_tune_options(weight=weight, margin=margin, budget=budget, popsize=popsize)
    from scipy.optimize import differential_evolution
    from scipy.stats import qmc
    from tqdm import tqdm

    from ..controllers.registry import get
    from ..studies.sweep import _run_chunk
    from .floquet import closed_loop_floquet, reference_period

    base = absolute_paths(copy.deepcopy(data), base_dir)
    base.get("simulation", {}).pop("dt", None)
    if T is not None:
        base = set_path(base, "simulation.T", T)
    kind = base.get("controller", {}).get("kind", "ra-oftc")
    law = get(kind)
    space = law.tuning_space
    if not space:
        raise ValueError(f"controller.kind: {kind} registers no gains to tune (its tuning_space is empty)")
    keys = list(space)
    relative = law.design is not None
    sc0 = build(base, "tune")                               # the scenario's own gains (any: evaluated, not trusted)
    effort = _effort(base, None)
    if relative:              # the rule's gains for this arm: the scenario with the searched gains left to the rule
        free = copy.deepcopy(base)
        g = free.get("controller", {}).get("gains", {})
        for k in keys:
            for kk in k.split("|"):
                g.pop(kk.split(".")[-1], None)
        centre = [np.asarray(_gain_value(build(free, "tune").controller, k), float) for k in keys]
    else:
        centre = [np.ones(1) for _ in keys]

    def values(x):
        """Gains at the search point x (log10 factors, or log10 gains): a number or a per-joint list."""
        out = []
        for c, xi in zip(centre, x):
            v = c * 10.0 ** float(xi)
            out.append(float(v) if v.size == 1 else [float(e) for e in v])
        return out

    bounds = [(np.log10(lo), np.log10(hi)) for lo, hi in space.values()]
    periodic = reference_period(sc0.reference) is not None
    best = {"cost": np.inf, "x": None, "floquet": np.nan, "data": None}
    history = []
    count = [0]
    tests = [0]
    bar = tqdm(total=budget, desc=f"tune {kind}", unit="run", disable=not progress, file=sys.stderr)

    def constraint(d):
        """(passes, largest modulus) of the Floquet test for scenario data d."""
        sc = build(d, "tune")
        if not periodic:
            return True, math.nan
        tests[0] += 1
        fr = closed_loop_floquet(sc.plant, sc.controller, sc.reference, x0=sc.x0, nominal=sc.nominal, dt=None)
        return fr.max_modulus < 1.0 - margin, fr.max_modulus

    def consider(costs, datas, X=None):
        for m in np.argsort(costs):
            if not costs[m] < best["cost"] or costs[m] >= PENALTY / 4:
                break
            ok, mod = constraint(datas[m])
            if ok:
                best.update(cost=float(costs[m]), x=None if X is None else X[:, m].copy(), floquet=mod, data=datas[m])
                history.append({"evaluation": count[0], "cost": float(costs[m]), "floquet": mod,
                                **({"gains": "the scenario's own"} if X is None else
                                   dict(zip(keys, values(X[:, m]))))})
                break
            costs[m] = PENALTY / 2 + costs[m]         # fails the Floquet test: penalised
        return costs

    def evaluate(logX):
        """One generation: logX has shape (n_gains, S); returns S costs."""
        X = np.atleast_2d(np.asarray(logX)).reshape(len(keys), -1)
        datas = [_apply(base, values(X[:, m]), keys) for m in range(X.shape[1])]
        points = [{"run_id": str(m), "params": {}, "data": d} for m, d in enumerate(datas)]
        rows = {r["run_id"]: r for r in _run_chunk(points, None)}
        costs = np.array([cost_from_row(rows[str(m)], weight, effort) for m in range(X.shape[1])])
        count[0] += X.shape[1]
        bar.update(X.shape[1])
        costs = consider(costs, datas, X)
        bar.set_postfix(best=f"{best['cost']:.5g}")
        return costs

    # the start: the scenario's own gains, whatever they are
    start_rows = _run_chunk([{"run_id": "start", "params": {}, "data": base}], None)
    start_cost = cost_from_row(start_rows[0], weight, effort)
    count[0] += 1
    bar.update(1)
    consider(np.array([start_cost]), [base])
    # the population: a seeded Latin hypercube over the box, the rule's own gains (factor 1) its first member
    P = int(popsize)
    lo = np.array([b[0] for b in bounds])
    hi = np.array([b[1] for b in bounds])
    init = qmc.scale(qmc.LatinHypercube(d=len(keys), seed=seed).random(P), lo, hi)
    x_rule = np.clip(np.zeros(len(keys)) if relative else
                     np.log10([float(np.atleast_1d(_gain_value(sc0.controller, k))[0]) for k in keys]), lo, hi)
    init[0] = x_rule
    generations = max(0, (budget - 1) // P - 1)
    differential_evolution(evaluate, bounds, seed=seed, maxiter=generations, popsize=1, polish=False, init=init,
                           tol=0, updating="deferred", vectorized=True)
    bar.close()
    if best["data"] is None:
        raise ValueError("tune: no candidate passed the Floquet test (nor did the scenario's own gains); raise "
                         "--budget or lower --margin")
    if best["x"] is None:
        gains = {k: _plain(_gain_value(sc0.controller, k)) for k in keys}
    else:
        gains = dict(zip(keys, values(best["x"])))
    return TuneResult(gains, best["cost"], best["floquet"], best["data"], count[0], history, start_cost, relative,
                      tests[0])


def _plain(v):
    a = np.asarray(v, float)
    return float(a) if a.ndim == 0 or a.size == 1 else [float(e) for e in a.ravel()]


def dump_toml(d: dict, prefix: str = "") -> str:
    """A minimal TOML writer for scenario dicts (tables, numbers, strings, booleans, lists)."""
    def val(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, (int, float)):
            return repr(float(v)) if isinstance(v, float) else str(v)
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, list):
            if v and all(isinstance(x, dict) for x in v):
                raise TypeError
            return "[" + ", ".join(val(x) for x in v) + "]"
        raise TypeError(type(v))
    lines, tables, arrays = [], [], []
    for k, v in d.items():
        if v is None:
            continue
        if isinstance(v, dict):
            tables.append((k, v))
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            arrays.append((k, v))
        else:
            lines.append(f"{k} = {val(v)}")
    out = "\n".join(lines)
    for k, v in tables:
        name = f"{prefix}{k}"
        body = dump_toml(v, prefix=name + ".")
        out += f"\n\n[{name}]\n{body}" if not body.startswith("\n") else f"\n\n[{name}]{body}"
    for k, v in arrays:
        for item in v:
            out += f"\n\n[[{prefix}{k}]]\n" + dump_toml(item, prefix=f"{prefix}{k}.")
    return out.strip("\n") if not prefix else out
