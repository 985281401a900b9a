"""All of Table I's criteria for one run (SPEC section 8)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .tracking import (NotMet, adjusting_time, band, max_deviation, max_torque, overshoot, recovery_time, rms,
                       rms_as_tabulated)


@dataclass(frozen=True)
class MetricSettings:
    """Band and windows of the criteria; defaults are SPEC section 8's and section 6's."""

    band_frac: float = 0.05
    t_dist_on: float = 1.0
    t_dist_off: float = 2.0
    rms_sample: float = 1e-3


def table1_metrics(result, amplitude, settings: MetricSettings = MetricSettings()) -> dict:
    """Every Table I criterion of ``result`` (a SimResult), keyed 'criterion[link]'.

    ``amplitude``: the reference amplitude per joint (band = band_frac * amplitude).
    Values are floats or NotMet.  Errors in rad, torques in Nm, times in s.
    """
    t, e, u = result.t, result.e, result.u
    n = e.shape[1]
    amp = np.broadcast_to(np.asarray(amplitude, float), (n,))
    out = {}
    for i in range(n):
        b = band(amp[i], settings.band_frac)
        ei = e[:, i]
        out[f"adjusting_time[{i + 1}]"] = adjusting_time(t, ei, b, settings.t_dist_on)
        out[f"overshoot[{i + 1}]"] = overshoot(t, ei, b, settings.t_dist_on)
        out[f"recovery_time[{i + 1}]"] = recovery_time(t, ei, b, settings.t_dist_off)
        out[f"max_deviation[{i + 1}]"] = max_deviation(t, ei, b, settings.t_dist_on, settings.t_dist_off)
        out[f"max_torque[{i + 1}]"] = max_torque(u[:, i])
    for i in range(n):
        out[f"rms[{i + 1}]"] = rms(t, e[:, i])
    out["rms[all]"] = rms(t, e)
    for i in range(n):
        out[f"rms_as_tabulated[{i + 1}]"] = rms_as_tabulated(t, e[:, i], settings.rms_sample)
    out["rms_as_tabulated[all]"] = rms_as_tabulated(t, e, settings.rms_sample)
    return out


def to_jsonable(metrics: dict) -> dict:
    """NotMet -> {"met": false, "reason": ...}; numbers stay numbers."""
    return {k: ({"met": False, "reason": v.reason} if isinstance(v, NotMet) else v) for k, v in metrics.items()}
