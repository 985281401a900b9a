"""Gain tuning: reproducible with a seed, never returns gains that fail the Floquet test."""
import tomllib

import numpy as np

from flexjoint.scenarios.schema import build, packaged_data
from flexjoint.stability import closed_loop_floquet
from flexjoint.scenarios.schema import set_path
from flexjoint.controllers.registry import get
from flexjoint.stability.tuning import dump_toml, scenario_cost, tune


def test_dump_toml_round_trips_the_paper_scenario():
    d = packaged_data("paper")
    assert tomllib.loads(dump_toml(d)) == d


def test_tuning_is_reproducible_and_returns_floquet_stable_gains():
    d = packaged_data("paper")
    a = tune(d, budget=11, popsize=5, seed=11, progress=False, T=1.2, margin=0.1)
    b = tune(d, budget=11, popsize=5, seed=11, progress=False, T=1.2, margin=0.1)
    assert a.gains == b.gains and a.cost == b.cost
    sc = build(a.data)
    fr = closed_loop_floquet(sc.plant, sc.controller, sc.reference, x0=sc.x0, dt=None)   # as tune does
    assert fr.max_modulus < 0.9
    assert np.isclose(fr.max_modulus, a.floquet, rtol=1e-6)
    # the scenario's own gains (section 6's) are the start, evaluated first: tuning cannot do worse
    d2 = set_path(d, "simulation.T", 1.2)
    d2["simulation"].pop("dt")
    assert np.isclose(a.start_cost, scenario_cost(d2), rtol=1e-12)
    assert a.cost <= a.start_cost + 1e-12
    # the budget counts runs: the start, one population of 5 and one generation of 5
    assert a.evaluations == 11
    assert a.relative and set(a.gains) == set(get("ra-oftc").tuning_space)
