"""Simulation: references, disturbances, the compiled RK4 engine and its result object."""
from .disturbance import Disturbance, Pulse, section6_disturbance
from .reference import Quintic, SampledReference, SumOfSines, section6_reference
from .result import DivergenceError, SimResult
from .simulate import simulate

__all__ = ["Disturbance", "Pulse", "section6_disturbance", "SumOfSines", "Quintic", "SampledReference", "section6_reference",
           "DivergenceError", "SimResult", "simulate"]
