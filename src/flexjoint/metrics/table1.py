"""All of Table I's criteria for one run (docs/fidelity.md, 'Metrics')."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import kernels
from .tracking import NotMet


@dataclass(frozen=True)
class MetricSettings:
    """Band and windows of the criteria; defaults as in docs/fidelity.md, 'Metrics' (section 6 of the paper)."""

    band_frac: float = 0.05
    t_dist_on: float = 1.0
    t_dist_off: float = 2.0
    rms_sample: float = 1e-3


def table1_metrics(result, amplitude, settings: MetricSettings = MetricSettings()) -> dict:
    """Every Table I criterion of ``result`` (a SimResult), keyed 'criterion[link]'.

    ``amplitude``: the reference amplitude per joint (band = band_frac * amplitude).
    Values are floats or NotMet.  Errors in rad, torques in Nm, times in s.
    Computed by the same compiled kernel as the batch engine (metrics/kernels.py).
    """
    t = np.ascontiguousarray(result.t, dtype=float)
    E = np.ascontiguousarray(result.e, dtype=float)
    U = np.ascontiguousarray(result.u, dtype=float)
    n = E.shape[1]
    amp = np.array(np.broadcast_to(np.asarray(amplitude, float), (n,)))     # writable: the batch's types
    return row_to_dict(*compute_row(t, E, U, amp, settings), n)


def compute_row(t, E, U, amp, settings: MetricSettings):
    n = E.shape[1]
    vals = np.zeros(7 * n + 2)
    codes = np.zeros(7 * n + 2, dtype=np.int64)
    kernels.table1_row(t, E, U, amp, float(settings.band_frac), float(settings.t_dist_on),
                       float(settings.t_dist_off), float(settings.rms_sample), vals, codes)
    return vals, codes


def metric_names(n: int) -> list[str]:
    names = [f"{c}[{i + 1}]" for i in range(n) for c in kernels.JOINT_CRITERIA]
    return names + ["rms[all]", "rms_as_tabulated[all]"]


def row_to_dict(vals, codes, n) -> dict:
    out = {}
    for name, v, c in zip(metric_names(n), vals, codes):
        out[name] = NotMet(kernels.REASONS[int(c)]) if c != kernels.OK else float(v)
    return out


#: the unit of each criterion (metric_names: 'criterion[joint]', joints counted from 1 as in the paper)
UNITS = {"adjusting_time": "s", "overshoot": "rad", "recovery_time": "s", "max_deviation": "rad",
         "max_torque": "Nm", "rms": "rad", "rms_as_tabulated": "rad"}


def unit_of(name: str) -> str:
    """The unit of metric ``name`` ('rms[1]' -> 'rad')."""
    return UNITS.get(name.split("[", 1)[0], "")


def format_metrics(metrics: dict, digits: int = 4) -> list[str]:
    """One line per metric, rounded to ``digits`` significant digits, with its unit:
    ``rms[1]                     4.982e-05 rad`` (a criterion never met: ``not met (reason)``)."""
    lines = []
    for k, v in metrics.items():
        if isinstance(v, NotMet):
            text = str(v)
        else:
            text = f"{float(v):.{digits}g} {unit_of(k)}".rstrip()
        lines.append(f"{k:26s} {text}")
    return lines


def to_jsonable(metrics: dict) -> dict:
    """NotMet -> {"met": false, "reason": ...}; a NaN or infinite value -> {"value": null, "reason": ...};
    finite numbers stay numbers (strict JSON never holds NaN)."""
    def one(v):
        if isinstance(v, NotMet):
            return {"met": False, "reason": v.reason}
        if isinstance(v, (float, int, np.floating, np.integer)) and not np.isfinite(v):
            return {"value": None, "reason": f"not a finite number ({float(v)})"}
        return float(v) if isinstance(v, (np.floating, np.integer)) else v
    return {k: one(v) for k, v in metrics.items()}
