"""The paper's section-6 scenario and its published Table I.

Source of every number: the paper, section 6 and Table I, as read by the
project's SPEC (sections 1, 7 and 9); the choices the paper leaves open
(P, K, initial state, P_hat(0), a, filter initialisation, T) are SPEC's
defaults and are named as such below.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ..controllers.specs import RAC, RAOFTC
from ..metrics.table1 import MetricSettings
from ..models.plant import FlexibleJointPlant
from ..models.two_link import two_link
from ..simulation.disturbance import Disturbance, section6_disturbance
from ..simulation.reference import SumOfSines, section6_reference

#: Table I of the paper (RA-OFTC, RAC), keyed like flexjoint.metrics.table1_metrics.
#: Units: s, rad (the paper prints overshoot and deviation in 1e-3 rad), Nm.
PAPER_TABLE1 = {
    "adjusting_time[1]": (0.39, 0.42),
    "adjusting_time[2]": (0.35, 0.38),
    "overshoot[1]": (0.85e-3, 1.49e-3),
    "overshoot[2]": (0.26e-3, 1.03e-3),
    "recovery_time[1]": (0.53, 0.74),
    "recovery_time[2]": (0.50, 0.69),
    "max_deviation[1]": (2.50e-3, 2.93e-3),
    "max_deviation[2]": (1.44e-3, 1.97e-3),
    "max_torque[1]": (93.55, 348.82),
    "max_torque[2]": (60.42, 145.04),
    "rms[1]": (0.0475, 0.0527),
    "rms[2]": (0.0406, 0.0448),
    "rms[all]": (0.0625, 0.0691),
}

#: Claims of the paper's text (section 6).
PAPER_CLAIMS = {
    "rms_reduction_percent": {"rms[1]": 9.87, "rms[2]": 9.38, "rms[all]": 9.55},
    "initial_torque_percent_of_rac": {"max_torque[1]": 26.82, "max_torque[2]": 41.66},
}

#: Row labels and display scale for Table I.
TABLE1_ROWS = [
    ("adjusting_time[1]", "Adjusting time (s)", "link 1", 1.0),
    ("adjusting_time[2]", "Adjusting time (s)", "link 2", 1.0),
    ("overshoot[1]", "Overshoot (1e-3 rad)", "link 1", 1e3),
    ("overshoot[2]", "Overshoot (1e-3 rad)", "link 2", 1e3),
    ("recovery_time[1]", "Recovery time (s)", "link 1", 1.0),
    ("recovery_time[2]", "Recovery time (s)", "link 2", 1.0),
    ("max_deviation[1]", "Max deviation (1e-3 rad)", "link 1", 1e3),
    ("max_deviation[2]", "Max deviation (1e-3 rad)", "link 2", 1e3),
    ("max_torque[1]", "Max torque (Nm)", "joint 1", 1.0),
    ("max_torque[2]", "Max torque (Nm)", "joint 2", 1.0),
    ("rms[1]", "RMS (rad)", "e1", 1.0),
    ("rms[2]", "RMS (rad)", "e2", 1.0),
    ("rms[all]", "RMS (rad)", "e", 1.0),
]


@dataclass(frozen=True)
class PaperScenario:
    """Section 6 with SPEC.md's defaults for what the paper leaves open."""

    stiffness: float = 1.0e4          # SPEC default K = 10000 I (not given by the paper)
    T: float = 3.0                    # SPEC's reading of the figures' time axis
    dt: float = 1.0e-4
    P_hat0_scale: float = 1.0         # SPEC default P_hat(0) = P
    filter_init: str = "bumpless"     # SPEC default
    a: float = 0.01                   # SPEC default leakage of (37)
    metrics: MetricSettings = field(default_factory=MetricSettings)

    def plant(self) -> FlexibleJointPlant:
        return FlexibleJointPlant(two_link(), K=(self.stiffness, self.stiffness))

    def reference(self) -> SumOfSines:
        return section6_reference()

    def disturbance(self) -> Disturbance:
        return section6_disturbance()

    def controllers(self) -> dict:
        """The three columns: RA-OFTC as printed, RA-OFTC implementable, RAC."""
        P_hat0 = tuple(np.asarray(two_link().P) * self.P_hat0_scale)
        common = dict(P_hat0=P_hat0, a=self.a)
        return {
            "RA-OFTC (paper)": RAOFTC(reading="paper", filter_init=self.filter_init, **common),
            "RA-OFTC (implementable)": RAOFTC(reading="implementable", filter_init=self.filter_init, **common),
            "RAC": RAC(**common),
        }

    def settings(self) -> dict:
        d = {"stiffness": self.stiffness, "T": self.T, "dt": self.dt, "P_hat0_scale": self.P_hat0_scale,
             "filter_init": self.filter_init, "a": self.a, "metrics": self.metrics.__dict__,
             "P": list(two_link().P), "J": list(two_link().J), "g": two_link().mc[0],
             "initial_state": "rest, q(0) = 0, theta(0) = K^-1 G(0)",
             "reference": "q_d,i = 1/(10 pi) sin(10 pi t + pi/6) rad",
             "disturbance": "3 Nm (joint 1), 2 Nm (joint 2) on [1, 2) s"}
        return d

    def replace(self, **kw) -> "PaperScenario":
        return replace(self, **kw)
