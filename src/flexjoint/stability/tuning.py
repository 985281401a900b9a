"""`flexjoint tune`: search the gains for the lowest cost, subject to the Floquet test with a margin.

cost = RMS(e) (eq. 71) + weight * RMS(u) / 1000 Nm (the torque term; ``weight`` is an option).
Search: scipy's differential evolution over the logarithms of the gains, seeded, with a
budget of generations; every generation runs as one batch (flexjoint.simulation.batch).
Constraint: the Floquet test (stability/floquet.py) must give a largest multiplier modulus
below 1 - margin.  It is evaluated lazily, on every candidate that would become the best
so far, so the gains returned always pass it; a candidate that fails is penalised.
"""
from __future__ import annotations

import copy
import json
import sys
from dataclasses import dataclass

import numpy as np

from ..scenarios.schema import ScenarioError, build, set_path

FILTER = "controller.gains.A1|controller.gains.B1|controller.gains.A2|controller.gains.B2"
#: searched gains and their bounds (the section-6 values lie inside)
SPACE_RAOFTC = {"controller.gains.Ks": (1.0, 1000.0), "controller.gains.Lambda": (2.0, 200.0),
                "controller.gains.KP": (0.1, 10.0), "controller.gains.KD": (1e-3, 0.3),
                FILTER: (50.0, 5000.0), "controller.gains.Gamma": (10.0, 1e5),
                "controller.gains.Gamma_d": (1.0, 1000.0)}
SPACE_RAC = {k: v for k, v in SPACE_RAOFTC.items() if k != FILTER}
PENALTY = 1e3


@dataclass
class TuneResult:
    gains: dict
    cost: float
    floquet: float
    data: dict
    evaluations: int
    history: list


def _apply(data, x, keys):
    d = data
    for k, v in zip(keys, x):
        for kk in k.split("|"):
            d = set_path(d, kk, float(v))
    return d


def _rms_u(t, u):
    return float(np.sqrt(np.trapezoid(np.sum(u ** 2, axis=1), t) / (t[-1] - t[0])))


def scenario_cost(sc, weight: float = 0.1) -> float:
    """RMS(e) (71) + weight * RMS(u) / 1000 Nm for one scenario (raises DivergenceError)."""
    from ..simulation import simulate
    s = sc.model.simulation
    r = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, T=s.T, x0=sc.x0, record_every=4)
    cost = float(np.sqrt(np.trapezoid(np.sum(r.e ** 2, axis=1), r.t) / (r.t[-1] - r.t[0])))
    return cost + weight * _rms_u(r.t, r.u) / 1000.0


def tune(data: dict, *, weight: float = 0.1, margin: float = 0.1, budget: int = 10, popsize: int = 4,
         seed: int = 0, progress: bool = True, T: float | None = None) -> TuneResult:
    """Differential evolution over log-gains; returns the best gains that pass the Floquet test."""
    from scipy.optimize import differential_evolution
    from tqdm import tqdm

    from ..simulation import DivergenceError
    from .floquet import closed_loop_floquet

    base = copy.deepcopy(data)
    base.get("simulation", {}).pop("dt", None)
    if T is not None:
        base = set_path(base, "simulation.T", T)
    kind = base.get("controller", {}).get("kind", "ra-oftc")
    space = SPACE_RAOFTC if kind == "ra-oftc" else SPACE_RAC
    keys = list(space)
    bounds = [(np.log10(lo), np.log10(hi)) for lo, hi in space.values()]
    best = {"cost": np.inf, "x": None, "floquet": np.nan}
    history = []
    count = [0]

    def evaluate(logx):
        count[0] += 1
        x = 10.0 ** np.asarray(logx)
        try:
            sc = build(_apply(base, x, keys))
            cost = scenario_cost(sc, weight)
        except (ScenarioError, DivergenceError, ValueError):
            return PENALTY
        if cost < best["cost"]:
            fr = closed_loop_floquet(sc.plant, sc.controller, sc.reference)
            if not fr.max_modulus < 1.0 - margin:
                return PENALTY / 2 + cost
            best.update(cost=cost, x=x.copy(), floquet=fr.max_modulus)
            history.append({"evaluation": count[0], "cost": cost, "floquet": fr.max_modulus,
                            **{k: float(v) for k, v in zip(keys, x)}})
        return cost

    bar = tqdm(total=budget, desc=f"tune {kind}", unit="gen", disable=not progress, file=sys.stderr)

    def callback(xk, convergence=None):
        bar.update(1)
        bar.set_postfix(best=f"{best['cost']:.5g}")

    # start from the scenario's own gains (they are one member of the initial population)
    sc0 = build(base)
    x0 = []
    for k in keys:
        kk = k.split("|")[0].split(".")[-1]
        v = np.atleast_1d(getattr(sc0.controller, kk))[0]
        lo, hi = space[k]
        x0.append(np.log10(np.clip(float(v), lo, hi)))
    differential_evolution(evaluate, bounds, seed=seed, maxiter=budget, popsize=popsize, polish=False,
                           init="latinhypercube", x0=np.array(x0), callback=callback, tol=0, updating="deferred")
    bar.close()
    if best["x"] is None:
        raise RuntimeError("tune: no candidate passed the Floquet test; widen the budget or the bounds")
    gains = {k: float(v) for k, v in zip(keys, best["x"])}
    return TuneResult(gains, best["cost"], best["floquet"], _apply(base, best["x"], keys), count[0], history)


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
