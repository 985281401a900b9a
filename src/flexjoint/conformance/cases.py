"""The robots the conformance checker runs a law on: the paper's two-link arm, the 3-link arm, the Panda, and any
URDF or MJCF file (docs/extending.md, 'Conformance').

A case is a plant, a reference and two disturbances, and the law's parameters for that robot: on the two-link
arm the controller of a packaged scenario named like the law (a law whose defaults are not meant for the
paper's arm ships its tuned gains there), else its defaults, every gain they leave unset set by the law's
design rule for the case's plant, start pose q = 0, reference and the user loop's rate :data:`RATE`
(docs/controllers.md, 'Design rules'), so that every engine and the reference see the same gains.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..controllers import registry
from ..models import FlexibleJointPlant, two_link
from ..simulation import Disturbance, Pulse, section6_disturbance, section6_reference
from ..simulation.reference import SumOfSines

#: the robots every law is checked on
ROBOTS = ("two-link", "three-link", "panda")

#: the controller rate (Hz) of the checks' user loop and Sampled engine, which the design rule designs for
RATE = 2000


@dataclass
class Case:
    """One robot of the checks: the plant (the law's nominal model too), reference, disturbances, gains."""

    robot: str
    plant: FlexibleJointPlant
    ref: object
    dist: object                     # the engine runs' disturbance
    pulse: object                    # a pulse inside the short NUMBA_DISABLE_JIT run
    gains: dict = field(default_factory=dict)
    packaged_gains: bool = False     # the two-link arm: a packaged scenario named like the law gives its gains

    @property
    def n(self) -> int:
        return self.plant.n

    @property
    def n_par(self) -> int:
        return self.plant.rigid.n_par

    @property
    def n_mc(self) -> int:
        return len(self.plant.rigid.mc)

    def spec_of(self, name):
        """The law's parameters on this robot (module docstring)."""
        law = registry.get(name)
        if self.packaged_gains:
            from ..scenarios.schema import build, packaged, packaged_data
            if name in packaged():
                sc = build(packaged_data(name), f"packaged:{name}")
                if type(sc.controller) is law.spec:
                    return sc.controller
        from ..controllers.design import resolve
        return resolve(law.spec(**self.gains.get(name, {})), self.plant, np.zeros(self.n), reference=self.ref,
                       control_rate=RATE)


def two_link_case() -> Case:
    return Case("two-link", FlexibleJointPlant(two_link(), K=1e4), section6_reference(), section6_disturbance(),
                Disturbance(n=2, pulses=(Pulse(0.0041, 0.0077, (3.0, 2.0)),)), packaged_gains=True)


def arm_case(arm, label: str, J=0.1, K=1e4) -> Case:
    """The case of an ArmModel: base parameters, one sine per joint about q = 0 (distinct frequencies), a pulse."""
    plant = FlexibleJointPlant(arm.rigid_model(J=J, base=True), K=K)
    n = plant.n
    rng = np.random.default_rng(n)
    ref = SumOfSines([[0.2]] * n, [[float(w)] for w in rng.uniform(4.0, 8.0, n)], [[0.0]] * n, (0.0,) * n)
    dist = Disturbance(n=n, pulses=(Pulse(0.05, 0.1, tuple(rng.uniform(-3, 3, n))),))
    pulse = Disturbance(n=n, pulses=(Pulse(0.0041, 0.0077, tuple(rng.uniform(-3, 3, n))),))
    return Case(label, plant, ref, dist, pulse)


def check_robot(robot: str) -> str:
    """``robot`` if it names a packaged robot or an existing URDF / MJCF file; else a one-line ValueError."""
    p = Path(robot)
    if robot in ROBOTS or (p.suffix.lower() in (".urdf", ".xml", ".mjcf") and p.is_file()):
        return robot
    raise ValueError(f"--robot: {robot!r} is neither a packaged robot ({', '.join(ROBOTS)}) nor a URDF or MJCF "
                     "file")


def robot_case(robot: str) -> Case:
    """The case of a packaged robot (two-link, three-link, panda) or of a URDF / MJCF file (its path).

    Raises ImportError when the robot needs what is not installed (Pinocchio, example-robot-data), ValueError
    (one line) for a name that is neither.
    """
    if robot == "two-link":
        return two_link_case()
    from ..models import robots
    if robot == "three-link":
        return arm_case(robots.three_link_arm(), robot)
    if robot == "panda":
        return arm_case(robots.panda(), robot, J=[0.3] * 4 + [0.1] * 3, K=[1e4] * 4 + [5e3] * 3)
    p = Path(check_robot(robot))
    from ..models.urdf import load_mjcf, load_urdf
    arm = load_urdf(p) if p.suffix.lower() == ".urdf" else load_mjcf(p)
    return arm_case(arm, robot)
