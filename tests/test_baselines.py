"""Cross-implementation check: the benchmark's plain-numpy closed loop against our compiled kernels.

benchmarks/baselines.py writes the section-6 closed loop from the paper's
equations without flexjoint; here it must agree with the compiled
``closed_loop_rhs`` at random states and with ``flexjoint.simulate`` along a
trajectory.  python-control (the benchmark's other baseline) is not imported.
"""
import sys
from pathlib import Path

import numpy as np
import pytest

from flexjoint import RAOFTC, simulate
from flexjoint._layout import work_layout
from flexjoint.controllers.adaptive import N_SIGNALS
from flexjoint.scenarios.paper import PaperScenario
from flexjoint.simulation.engine import closed_loop_rhs, initial_controller_state

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import baselines as bl  # noqa: E402


@pytest.fixture(scope="module")
def compiled():
    sc = PaperScenario()
    plant = sc.plant()
    pp = plant.kernel()
    lp = RAOFTC.section6().kernel(plant)
    rp = sc.reference().kernel()
    _, levels, dp = sc.disturbance().kernel(3.0)
    wl = work_layout(plant.rigid.kind, plant.n, int(lp[4]), int(lp[5]))
    w = np.zeros(wl.size)
    sig = np.zeros(N_SIGNALS * plant.n)

    def rhs(t, x, seg):
        dx = np.zeros(x.size)
        closed_loop_rhs(t, np.ascontiguousarray(x), seg, pp, lp, rp, levels, dp, dx, 0, sig, 0, w, wl)
        return dx

    return dict(sc=sc, plant=plant, pp=pp, lp=lp, rp=rp, levels=levels, rhs=rhs)


def _random_states(rng, count):
    """Random (t, x); half with ||s|| > l1 (sign branch of (34), (37)), half mostly inside the layer."""
    out = []
    for k in range(count):
        t = rng.uniform(0.0, 3.0)
        x = np.empty(bl.NX)
        x[0:2] = rng.uniform(-1.0, 1.0, 2)                        # q
        x[2:4] = x[0:2] + rng.uniform(-1e-2, 1e-2, 2)             # theta: |Z| up to 100 Nm
        x[4:8] = rng.uniform(-3.0, 3.0, 4)                        # q', theta'
        if k % 2 == 0:
            x[8:10] = rng.uniform(-100.0, 100.0, 2)               # y1: v1 = y1 + B1 e large
        else:
            e = bl.reference(t)[0] - x[0:2]
            x[8:10] = -bl.B1 * e - bl.LAM * e + rng.uniform(-1.5, 1.5, 2)  # y1: s = v1 + Lam e small
        x[10:12] = rng.uniform(-1e4, 1e4, 2)                      # y2
        x[12:17] = bl.P_TRUE * rng.uniform(0.7, 1.3, 5)           # P_hat
        x[17:20] = rng.uniform(0.0, 5.0, 3)                       # d_hat
        out.append((t, x))
    return out


def test_initial_state_matches_engine(compiled):
    c = compiled
    xp0 = c["plant"].rest_state(np.zeros(2))
    ours = np.concatenate([xp0, initial_controller_state(c["pp"], c["lp"], c["rp"], xp0)])
    np.testing.assert_allclose(bl.initial_state(), ours, rtol=1e-12, atol=1e-12)


def test_numpy_rhs_equals_compiled_rhs(compiled, rng):
    seen_outside = seen_inside = 0
    for t, x in _random_states(rng, 200):
        seg = int(t >= 1.0) + int(t >= 2.0)
        ours = compiled["rhs"](t, x, seg)
        theirs = bl.section6_rhs(t, x, compiled["levels"][seg])
        np.testing.assert_allclose(theirs, ours, rtol=1e-10, atol=1e-12 * np.max(np.abs(ours)))
        qd, qd_d, _ = bl.reference(t)
        e = qd - x[0:2]
        s = x[8:10] + bl.B1 * e + bl.LAM * e
        if np.linalg.norm(s) > bl.L1_SAT:
            seen_outside += 1
        else:
            seen_inside += 1
    assert seen_outside > 20 and seen_inside > 20


def test_comparison_discriminates(compiled, rng, monkeypatch):
    """A changed gain in the numpy loop must show: the check above is not vacuous."""
    _, x = _random_states(rng, 1)[0]
    monkeypatch.setattr(bl, "KD", 2.0 * bl.KD)
    ours = compiled["rhs"](0.5, x, 0)
    theirs = bl.section6_rhs(0.5, x, compiled["levels"][0])
    assert not np.allclose(theirs, ours, rtol=1e-6, atol=0.0)


def test_solve_ivp_trajectory_matches_simulate(compiled):
    sc = compiled["sc"]
    r = simulate(compiled["plant"], RAOFTC.section6(), sc.reference(), sc.disturbance(), T=0.3, dt=2.5e-5)
    t, x = bl.run_solve_ivp(T=0.3, method="DOP853", rtol=1e-10, atol=1e-10, t_eval=r.t)
    np.testing.assert_array_equal(t, r.t)
    assert np.max(np.abs(x[:, 0:2] - r.q)) < 1e-8
