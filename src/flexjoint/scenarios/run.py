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


def run_scenario(scenario: str = "paper", set: dict | None = None):
    """Run a packaged scenario or a scenario file, as ``flexjoint run`` does, and return its SimResult::

        r = run_scenario("paper")                                   # the paper's section 6 with RA-OFTC
        r = run_scenario("paper", {"plant.stiffness": 3000.0})      # a key changed first

    The result's ``settings["scenario"]`` holds the scenario as run; ``table1_metrics(r,
    load_scenario(name).reference.peak_amplitude())`` gives its metrics."""
    from ..simulation import simulate
    sc = load_scenario(scenario, set)
    return simulate(sc.plant, sc.controller, sc.reference, sc.disturbance, **sc.simulate_kwargs(),
                    settings={"scenario": sc.as_dict(), "controller": sc.controller.settings()})
