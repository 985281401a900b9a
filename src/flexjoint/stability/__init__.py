"""Stability: the paper's conditions (section 5) as a checker, and Floquet multipliers as a numerical test."""
from .conditions import ASSUMPTIONS, Condition, paper_conditions
from .floquet import FloquetResult, closed_loop_floquet, floquet_multipliers, frozen_time_eigenvalues, monodromy

__all__ = ["ASSUMPTIONS", "Condition", "paper_conditions", "FloquetResult", "closed_loop_floquet",
           "floquet_multipliers", "frozen_time_eigenvalues", "monodromy"]
