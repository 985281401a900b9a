"""Reports: Table I beside the paper's, the metrics JSON, Figs. 3-6."""
from .paper import run_paper, write_paper_outputs

__all__ = ["run_paper", "write_paper_outputs"]
