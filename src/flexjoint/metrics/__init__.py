"""Table I's criteria: adjusting time, overshoot, recovery time, max deviation, max torque, RMS (70)-(71)."""
from .table1 import MetricSettings, table1_metrics, to_jsonable
from .tracking import (NotMet, adjusting_time, band, max_deviation, max_torque, overshoot, recovery_time, rms,
                       rms_as_tabulated)

__all__ = ["MetricSettings", "table1_metrics", "to_jsonable", "NotMet", "adjusting_time", "band",
           "max_deviation", "max_torque", "overshoot", "recovery_time", "rms", "rms_as_tabulated"]
