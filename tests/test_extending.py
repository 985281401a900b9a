"""docs/extending.md's worked example, exactly as printed: a controller added in one file runs everywhere."""
from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

DOC = Path(__file__).resolve().parents[1] / "docs" / "extending.md"

_DRIVER = textwrap.dedent("""
    import sys
    import numpy as np
    sys.path.insert(0, sys.argv[1])
    from motor_pd import MotorPD
    from flexjoint import Controller, FlexibleJointPlant, simulate, two_link, section6_reference
    from flexjoint.controllers import registry
    from flexjoint.scenarios.schema import build, packaged_data, set_path
    from flexjoint.simulation.sampled import Sampled, Sensors
    from flexjoint.simulation.batch import BatchRun, run_batch
    from flexjoint.studies.sweep import _for_controller
    plant = FlexibleJointPlant(two_link(), K=1e4)
    ref = section6_reference()
    assert "motor-pd" in registry.names()
    r = simulate(plant, MotorPD(), ref, T=0.2, dt=1e-4)
    assert set(r.signals) == {"theta_d", "v"} and r.x.shape[1] == 10
    assert np.all(np.isfinite(r.x)) and np.abs(r.e).max() < 0.1
    assert np.array_equal(r.xc[0], r.theta[0])                 # z(0) = theta(0), (W2)
    # the engine's closed loop is the plant under (W1)-(W3): RK4 by hand over plant.rhs and the law in numpy
    x = r.x[0].copy()
    h = 1e-4
    def f(t, X):
        q_d = ref(t)[0]
        G = plant.rigid.G(q_d)
        theta = X[2:4]
        v = 200.0 * (theta - X[8:10])
        u = 400.0 * (q_d + G / 1e4 - theta) - 20.0 * v + G
        return np.concatenate([plant.rhs(X[:8], u), v])
    for k in range(200):
        t = k * h
        k1 = f(t, x); k2 = f(t + h / 2, x + h / 2 * k1); k3 = f(t + h / 2, x + h / 2 * k2); k4 = f(t + h, x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    assert np.abs(x - r.x[200]).max() < 1e-9, np.abs(x - r.x[200]).max()
    # the standalone controller gives the engine's torque at the engine's states; its state block z by name
    c = Controller(MotorPD(), plant, ref)
    c.reset(0.0, r.q[0], r.theta[0])
    assert np.array_equal(c.z, r.theta[0])
    for k in (0, 500, 1999):
        u, _, _ = c.derivative(r.t[k], r.xc[k], r.q[k], r.theta[k])
        assert np.allclose(u, r.u[k], rtol=1e-12, atol=1e-9), (k, u, r.u[k])
    s = simulate(plant, MotorPD(), ref, T=0.2, dt=1e-4, sampled=Sampled(2000, discretisation="zoh"))
    assert np.all(np.isfinite(s.x))
    b = run_batch([BatchRun(plant, MotorPD(), ref), BatchRun(plant, MotorPD(KP=(800.0, 600.0)), ref)], T=0.2, dt=1e-4)
    assert not b.table["diverged"].any()
    sc = build(_for_controller(set_path(packaged_data("paper"), "simulation.T", 0.2), "motor-pd"))
    assert isinstance(sc.controller, MotorPD)
    try:
        MotorPD(KP=-1.0).kernel(plant)
    except ValueError as e:
        assert str(e).startswith("controller.gains.KP: needs 1 or 2 positive numbers"), e
    else:
        raise AssertionError("a negative gain was accepted")
    print("ok")
""")


def test_the_worked_example_runs_everywhere(tmp_path):
    text = DOC.read_text()
    i = text.index("# motor_pd.py:")
    code = text[i:text.index("```", i)]
    (tmp_path / "motor_pd.py").write_text(code)
    p = subprocess.run([sys.executable, "-c", _DRIVER, str(tmp_path)], capture_output=True, text=True,
                       timeout=600, env=dict(os.environ, MPLBACKEND="Agg"))
    assert p.returncode == 0 and p.stdout.strip().endswith("ok"), p.stderr[-3000:]
