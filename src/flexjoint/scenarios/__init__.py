"""Scenarios: the paper's section 6 (and, later, packaged scenario files)."""
from .paper import PAPER_CLAIMS, PAPER_TABLE1, TABLE1_ROWS, PaperScenario

__all__ = ["PAPER_CLAIMS", "PAPER_TABLE1", "TABLE1_ROWS", "PaperScenario"]
