"""The pair (method="dopri5") across the laws' kinks: RAC's Phi switch at ||s|| = l1, its norms and signs.

    python benchmarks/kinks.py

RAC on the packaged soft-joints and paper scenarios (the paper's fixed dt dropped), at the pair's defaults
and looser: max |q - q_ref| against our RK4 at a sixteenth of the automatic step (cubic splines through
every 4th step), accepted and rejected steps.  The pair has no event location: a kink is seen only through
its error estimate.  docs/fidelity.md, "Integrators by command", cites these figures.

Then the realism models (second table): motor friction (smooth Coulomb, a steep tanh: continuous, so both
integrators run it), and a sampled-data loop at 1 kHz with noisy sensors, a torque limit that holds for
about 2 % of the samples and the same friction, without and with 2^16-count encoders.  The sampled engine steps RK4 with steps that land on
every sample instant, where the held torque, the quantised measurement and the limit change; its error is
measured against the same loop at a sixteenth of its step (the same samples, the same noise draws),
compared at the sample instants.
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
    realism()
    return 0


FRICTION = {"plant.motor_viscous": [0.05, 0.03], "plant.motor_coulomb": [0.5, 0.3]}
NOISE = {"simulation.control_rate": 1000.0, "sensors.noise_link": 1e-5, "sensors.noise_motor": 1e-5}
ENCODERS = {"sensors.counts_link": 65536.0, "sensors.counts_motor": 65536.0}


def realism() -> None:
    """The second table: friction (continuous: automatic RK4 and the pair) and the sampled realism loop."""
    print()
    print("| case | law | integrator | step | max error (rad) |")
    print("|---|---|---|---|---|")
    for law in ("rac", "ra-oftc"):
        sc = load_scenario("paper", {"controller": {"kind": law}, "simulation.dt": None, **FRICTION})
        kw = dict(T=sc.model.simulation.T, x0=sc.x0, nominal=sc.nominal)
        ra = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, **kw)
        dt = ra.settings["simulation"]["dt_auto"]
        ref = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, dt=dt / 16, record_every=4, **kw)
        q_ref = CubicSpline(ref.t, ref.q)
        pair = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, method="dopri5", **kw)
        print(f"| friction, continuous | {sc.controller.name} | automatic RK4 | {dt:.3g} s | "
              f"{np.abs(ra.q - q_ref(ra.t)).max():.1e} |")
        print(f"| friction, continuous | {sc.controller.name} | the pair, defaults | {pair.settings['simulation']['steps']}"
              f" steps | {np.abs(pair.q - q_ref(pair.t)).max():.1e} |", flush=True)
        # sampled at 1 kHz: a torque limit at the 98th percentile of |u| of the unlimited loop, so that it holds
        # for about 2 % of the samples
        base = load_scenario("paper", {"controller": {"kind": law}, **FRICTION, **NOISE})
        free = simulate(base.plant, base.controller, base.reference, base.disturbance, **base.simulate_kwargs())
        limit = [float(f"{v:.3g}") for v in np.quantile(np.abs(free.u), 0.98, axis=0)]
        for what, extra in (("noise 1e-5 rad", {}), ("encoders 2^16 and noise 1e-5 rad", ENCODERS)):
            sc = load_scenario("paper", {"controller": {"kind": law}, **FRICTION, **NOISE, **extra,
                                         "actuators.torque_limit": limit})
            kw = sc.simulate_kwargs()
            dt = float(sc.model.simulation.dt)
            every = int(round(1.0 / (kw["sampled"].rate * dt)))
            r = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, **{**kw, "record_every": every})
            ref = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance,
                           **{**kw, "dt": dt / 16, "record_every": 16 * every})
            assert np.allclose(r.t, ref.t, rtol=0, atol=1e-12)
            held = float(np.mean((np.abs(r.u) >= np.asarray(limit) * (1 - 1e-12)).any(axis=1)))
            err = np.abs(r.q - ref.q).max()
            count = f" ({err / (2 * np.pi / 65536):.2f} counts)" if extra else ""
            print(f"| sampled 1 kHz, {what}, torque limit {limit} Nm (held at {100 * held:.1f} % of the samples), "
                  f"friction | {sc.controller.name} | sampled engine, RK4 | {dt:g} s | {err:.1e}{count} |", flush=True)
            if extra:       # what a quantised loop does with a difference far below the integrator's error
                x0 = np.array(kw["x0"], float)
                x0[0] += 1e-12
                p = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance,
                             **{**kw, "x0": x0, "record_every": every})
                d = np.abs(r.q - p.q).max()
                print(f"| the same, q1(0) moved by 1e-12 rad | {sc.controller.name} | sampled engine, RK4 | {dt:g} s | "
                      f"{d:.1e} ({d / (2 * np.pi / 65536):.2f} counts) |", flush=True)


if __name__ == "__main__":
    raise SystemExit(main())
