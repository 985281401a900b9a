"""The paper's section-6 scenario and its published Table I.

Source of every number: the paper, section 6 and Table I, as read by the
project as docs/fidelity.md states it ('Plant and section-6 model', 'Section-6
simulation', 'Table I as printed'); the choices the paper leaves open (P, K,
initial state, P_hat(0), a, filter initialisation, T) are the defaults named
there and marked as such below.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ..metrics.table1 import MetricSettings
from ..models.plant import FlexibleJointPlant
from ..simulation.disturbance import Disturbance
from ..simulation.reference import SumOfSines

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
    """Section 6 as the packaged ``paper.toml`` states it, with the overrides that
    `flexjoint paper` offers.  Three controller columns: RA-OFTC as printed,
    RA-OFTC implementable, RAC (same gains: section 6, 'same value for the same
    parameters')."""

    stiffness: float = 1.0e4          # default K = 10000 I (not given by the paper)
    T: float = 3.0                    # our reading of the figures' time axis
    dt: float = 1.0e-4
    P_hat0_scale: float = 1.0         # default P_hat(0) = P
    filter_init: str = "bumpless"     # default
    a: float = 0.01                   # default leakage of (37)
    metrics: MetricSettings = field(default_factory=MetricSettings)

    def data(self, controller: str = "ra-oftc", reading: str | None = "implementable") -> dict:
        from .schema import packaged_data, set_path
        d = packaged_data("paper")
        for path, v in (("plant.stiffness", [self.stiffness, self.stiffness]), ("simulation.T", self.T),
                        ("simulation.dt", self.dt), ("controller.P_hat0_scale", self.P_hat0_scale),
                        ("controller.gains.a", self.a), ("controller.kind", controller),
                        ("metrics.band_frac", self.metrics.band_frac), ("metrics.t_dist_on", self.metrics.t_dist_on),
                        ("metrics.t_dist_off", self.metrics.t_dist_off)):
            d = set_path(d, path, v)
        from .schema import switch_law
        d = set_path(d, "controller.kind", "ra-oftc")
        d = set_path(d, "controller.reading", reading)
        d = set_path(d, "controller.filter_init", self.filter_init)
        # RAC keeps the gains it shares with RA-OFTC (section 6: 'same value for the same parameters') and takes
        # its own defaults for its choices (the standard regressor of (68)); see schema.py::switch_law
        d = switch_law(d, controller)[0]
        if controller == "rac":
            d = set_path(d, "controller.h0_filter", 1000.0)     # section 6's filter rate (used by h0dot = 'filter')
        return d

    def scenario(self, controller: str = "ra-oftc", reading: str | None = "implementable"):
        from .schema import build
        return build(self.data(controller, reading), "packaged:paper")

    def plant(self) -> FlexibleJointPlant:
        return self.scenario().plant

    def reference(self) -> SumOfSines:
        return self.scenario().reference

    def disturbance(self) -> Disturbance:
        return self.scenario().disturbance

    def x0(self) -> np.ndarray:
        return self.scenario().x0

    def controllers(self) -> dict:
        """The three columns: RA-OFTC as printed, RA-OFTC implementable, RAC."""
        return {
            "RA-OFTC (paper)": self.scenario("ra-oftc", "paper").controller,
            "RA-OFTC (implementable)": self.scenario("ra-oftc", "implementable").controller,
            "RAC": self.scenario("rac", None).controller,
        }

    def settings(self) -> dict:
        d = {"stiffness": self.stiffness, "T": self.T, "dt": self.dt, "P_hat0_scale": self.P_hat0_scale,
             "filter_init": self.filter_init, "a": self.a, "metrics": self.metrics.__dict__,
             "scenario_file": "packaged:paper (src/flexjoint/scenarios/files/paper.toml)",
             "initial_state": "rest, q(0) = 0, theta(0) = K^-1 G(0)",
             "reference": "q_d,i = 1/(10 pi) sin(10 pi t + pi/6) rad",
             "disturbance": "3 Nm (joint 1), 2 Nm (joint 2) on [1, 2) s",
             "scenario": self.data()}
        return d

    def replace(self, **kw) -> "PaperScenario":
        return replace(self, **kw)
