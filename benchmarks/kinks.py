"""The pair (method="dopri5") across the laws' kinks: RAC's Phi switch at ||s|| = l1, its norms and signs.

    python benchmarks/kinks.py

RAC on the packaged soft-joints and paper scenarios (the paper's fixed dt dropped), at the pair's defaults
and looser: max |q - q_ref| against our RK4 at a sixteenth of the automatic step (cubic splines through
every 4th step), accepted and rejected steps.  The pair has no event location: a kink is seen only through
its error estimate.  docs/fidelity.md, "Integrators by command", cites these figures.
"""
from __future__ import annotations

import warnings

import numpy as np
from scipy.interpolate import CubicSpline

from flexjoint import simulate
from flexjoint.scenarios.run import load_scenario

CASES = (("soft-joints", {}), ("paper", {"controller": {"kind": "rac"}}))
SETTINGS = ((1e-4, 1e-6), (1e-3, 1e-6), (1e-3, 1e-5))


def main() -> int:
    warnings.simplefilter("ignore")                  # the design rule's advice on soft-joints
    print("| scenario | law | rtol / atol | max error (rad) | steps | rejected | automatic RK4's error |")
    print("|---|---|---|---|---|---|---|")
    for name, sets in CASES:
        sc = load_scenario(name, dict(sets, **{"simulation.dt": None}))
        kw = dict(T=sc.model.simulation.T, x0=sc.x0, nominal=sc.nominal)
        ra = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, **kw)
        dt = ra.settings["simulation"]["dt_auto"]
        ref = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, dt=dt / 16, record_every=4, **kw)
        q_ref = CubicSpline(ref.t, ref.q)
        e_rk = np.abs(ra.q - q_ref(ra.t)).max()
        for rtol, atol in SETTINGS:
            r = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, method="dopri5", rtol=rtol,
                         atol=atol, **kw)
            s = r.settings["simulation"]
            print(f"| {name} | {sc.controller.name} | {rtol:g} / {atol:g} | {np.abs(r.q - q_ref(r.t)).max():.1e} | "
                  f"{s['steps']} | {s['rejected']} | {e_rk:.1e} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
