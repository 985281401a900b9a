"""Scenarios: the paper's section 6, the packaged scenario files and their schema, and one line to run one
from Python (``run_scenario``)."""
from .paper import PAPER_CLAIMS, PAPER_TABLE1, TABLE1_ROWS, PaperScenario
from .run import load_scenario, run_scenario

__all__ = ["PAPER_CLAIMS", "PAPER_TABLE1", "TABLE1_ROWS", "PaperScenario", "load_scenario", "run_scenario"]
