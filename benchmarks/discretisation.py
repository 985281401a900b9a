"""The law's sampled-data discretisations compared on the paper scenario (the table of docs/realism.md).

    python benchmarks/discretisation.py [--T 3] [--dt 1e-5]

For RA-OFTC (both readings) and RAC and each discretisation of
controllers/discrete.py: RMS(e) (eq. (71)) of the Sampled engine at 10, 2 and
1 kHz against the continuous simulate(), and the largest stable sample period,
found by bisection on the plant grid (a run is stable when it does not diverge
within T and its max |e| over the last second stays below 0.1 rad).  RAC is
handed the true velocities (``ideal_velocity``) so that only the law's
discretisation differs; the engine equals a plain Python loop over
Controller.step (tests/test_sampled_control.py).
"""
from __future__ import annotations

import argparse
import sys

import numpy as np

from flexjoint import RAC, RAOFTC, FlexibleJointPlant, section6_disturbance, section6_reference, simulate, two_link
from flexjoint.controllers.discrete import DISCRETISATIONS
from flexjoint.metrics import rms
from flexjoint.simulation import DivergenceError
from flexjoint.simulation.sampled import Sampled, Sensors

SPECS = {"RA-OFTC (paper)": RAOFTC.section6(reading="paper"), "RA-OFTC (implementable)": RAOFTC.section6(reading="implementable"),
         "RAC": RAC.section6()}


def sampled_rms(plant, spec, ref, dist, T, dt, every, method):
    """RMS(e) of the sampled loop with Ts = every dt, or None when it diverges / loses track."""
    s = Sampled(1.0 / (every * dt), sensors=Sensors(ideal_velocity=True), discretisation=method)
    try:
        r = simulate(plant, spec, ref, dist, T=T, dt=dt, sampled=s, record_every=max(1, every // 10))
    except DivergenceError:
        return None
    late = r.t >= T - 1.0
    if not np.all(np.isfinite(r.e)) or np.abs(r.e[late]).max() > 0.1:
        return None
    return rms(r.t, r.e)


def largest_stable(plant, spec, ref, dist, T, dt, method, lo=1, hi=400):
    """Largest multiple m of dt (lo <= m <= hi) with a stable loop, by bisection (lo stable, hi not)."""
    if sampled_rms(plant, spec, ref, dist, T, dt, lo, method) is None:
        return 0
    while sampled_rms(plant, spec, ref, dist, T, dt, hi, method) is not None:
        lo, hi = hi, 2 * hi
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if sampled_rms(plant, spec, ref, dist, T, dt, mid, method) is None:
            hi = mid
        else:
            lo = mid
    return lo


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--T", type=float, default=3.0)
    ap.add_argument("--dt", type=float, default=1e-5, help="plant step: the resolution of the sample period")
    a = ap.parse_args(argv)
    plant = FlexibleJointPlant(two_link(), K=1e4)
    ref, dist = section6_reference(), section6_disturbance()
    print("| law | discretisation | RMS(e) 10 kHz | 2 kHz | 1 kHz | largest stable Ts |")
    print("|---|---|---|---|---|---|")
    for name, spec in SPECS.items():
        base = rms(*(lambda r: (r.t, r.e))(simulate(plant, spec, ref, dist, T=a.T, dt=1e-4)))
        for method in DISCRETISATIONS:
            cells = []
            for rate in (10000, 2000, 1000):
                v = sampled_rms(plant, spec, ref, dist, a.T, a.dt, int(round(1 / (rate * a.dt))), method)
                cells.append("diverges" if v is None else f"{v:.5f} ({100 * (v / base - 1):+.2f} %)")
            m = largest_stable(plant, spec, ref, dist, a.T, a.dt, method)
            print(f"| {name} (simulate {base:.5f}) | {method} | {' | '.join(cells)} | {m * a.dt * 1e3:.2f} ms |",
                  flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
