"""Approximate differential filters (eqs. 19-21, 38, 41)."""
from .differential import DifferentialFilter, filter_derivative, filter_output

__all__ = ["DifferentialFilter", "filter_derivative", "filter_output"]
