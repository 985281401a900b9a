"""One line from Python for a packaged scenario or a scenario file: ``run_scenario("paper")``."""
from __future__ import annotations

from pathlib import Path


def load_scenario(scenario: str = "paper", set: dict | None = None):
    """The validated Scenario of a packaged scenario's name (``flexjoint scenarios`` lists them) or of a TOML
    file, with ``set`` = {key path: value} applied first (as ``--set``); a ScenarioError (a ValueError, one
    line per problem) otherwise."""
    from .schema import ScenarioError, all_packaged, build, packaged_data, read_toml, set_path
    p = Path(scenario)
    if p.is_file():
        data, source, base = read_toml(p), str(p), p.parent
    elif str(scenario) in all_packaged():
        data, source, base = packaged_data(str(scenario)), f"packaged:{scenario}", None
    else:
        raise ScenarioError(f"scenario: no such file or packaged scenario {str(scenario)!r} (packaged: "
                            f"{', '.join(all_packaged())})")
    for key, value in (set or {}).items():
        data = set_path(data, key, value)
    return build(data, source, base)


def effort_excess(sc, r) -> str | None:
    """One line when run ``r`` of scenario ``sc`` applied more torque than its arm's URDF effort limits (None
    when it did not, or the arm gives none): the joint with the largest ratio, its peak and when.  The design
    rules' effort check predicts the reference and the start (docs/controllers.md, 'Design rules'); a transient
    they do not predict (an arm moving at t = 0 under a position-only law, gains written out, a disturbance)
    is reported here, after the run, instead of passing silently."""
    import numpy as np
    arm = getattr(sc, "arm", None)
    lim = np.asarray(getattr(arm, "effort_limit", ()) or (), float)
    u = r.u                     # the law's torque (continuous), the held one after the actuator model (sampled)
    if arm is None or lim.shape != (u.shape[1],) or u.shape[0] == 0:
        return None
    peak = np.abs(u).max(axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(lim > 0, peak / lim, 0.0)
    j = int(np.nanargmax(ratio))
    if not ratio[j] > 1.0:
        return None
    k = int(np.argmax(np.abs(u[:, j])))
    names = getattr(arm, "joint_names", None) or [f"{i + 1}" for i in range(lim.size)]
    return (f"the run applied {peak[j]:.4g} Nm at joint '{names[j]}' (t = {r.t[k]:.3g} s), {ratio[j]:.3g} times its "
            f"URDF effort limit of {lim[j]:g} Nm, past what the design rules' check predicted (docs/controllers.md, "
            f"'Design rules'); model the limit (actuators.torque_limit, with simulation.control_rate), or change the "
            f"start or the gains")


def run_scenario(scenario: str = "paper", set: dict | None = None):
    """Run a packaged scenario or a scenario file, as ``flexjoint run`` does, and return its SimResult::

        r = run_scenario("paper")                                   # the paper's section 6 with RA-OFTC
        r = run_scenario("paper", {"plant.stiffness": 3000.0})      # a key changed first

    The result's ``settings["scenario"]`` holds the scenario as run; ``table1_metrics(r,
    load_scenario(name).reference.peak_amplitude())`` gives its metrics.  A run past its arm's URDF effort
    limits warns in one line (:func:`effort_excess`)."""
    from ..simulation import simulate
    sc = load_scenario(scenario, set)
    r = simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, **sc.simulate_kwargs(),
                 settings={"scenario": sc.as_dict(), "controller": sc.controller.settings()})
    warn_effort_excess(sc, r)
    return r


def warn_effort_excess(sc, r) -> None:
    """The line of :func:`effort_excess` as a warning, when there is one (run_scenario, flexjoint run and
    simulate)."""
    import warnings
    excess = effort_excess(sc, r)
    if excess:
        warnings.warn(excess, stacklevel=3)
