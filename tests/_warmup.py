"""Compile ahead the engines that the test suite runs most, on every core, beside the tests (tests/conftest.py).

The suite needs, per registered law, the RK4 engine, the sampled-data engine and the standalone step on the
paper's two-link arm and on an n-DOF arm (the 3-link arm: every n-DOF robot shares those compilations), the
batch lanes on the two-link arm (and for two laws on the n-DOF arm), and the MuJoCo loop for a few laws.
Started in the background when a session starts, it fills numba's cache while the tests run: a test that
reaches an engine first compiles it itself, and one that reaches an engine being compiled here waits for it
(flexjoint/_cache.py's lock) instead of compiling it a second time.  On a warm cache every job is found done
(scenarios/warm.py's manifest) and this exits at once.
"""
from __future__ import annotations

import sys


def suite_jobs():
    from flexjoint.controllers.registry import names
    from flexjoint.scenarios.warm import Job
    laws = names()
    jobs = []
    for law in laws:
        jobs += [Job("paper", law, e) for e in ("simulate", "batch", "sampled", "step")]
        jobs += [Job("three-link-tracking", law, e) for e in ("simulate", "sampled", "step")]
    jobs += [Job("three-link-tracking", law, "batch") for law in ("ra-oftc", "spong-composite")]
    jobs += [Job("paper", law, "mujoco") for law in ("ra-oftc", "rac")]
    jobs += [Job("three-link-tracking", law, "mujoco") for law in ("ra-oftc", "spong-composite")]
    jobs.append(Job("paper", None, "metrics"))
    order = {"batch": 0, "sampled": 1, "simulate": 2, "step": 3, "mujoco": 4, "metrics": 5}
    return sorted(jobs, key=lambda j: (order[j.engine], j.scenario != "three-link-tracking"))


def main(processes: int) -> int:
    from flexjoint.scenarios import warm
    warm.warm(suite_jobs(), processes=processes)
    return 0


if __name__ == "__main__":
    sys.exit(main(int(sys.argv[1]) if len(sys.argv) > 1 else 2))
