"""Studies: sweeps over scenarios (grid / random, resumable, local or Dask), their plots, packaged studies."""
from .sweep import SweepSpec, expand, load_sweep, run_sweep

__all__ = ["SweepSpec", "expand", "load_sweep", "run_sweep"]
