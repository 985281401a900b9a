"""flexjoint: simulate, control and study flexible-joint robot manipulators.

Implements "Robust adaptive output feedback tracking control for flexible-joint
robot manipulators based on singularly perturbed decoupling" (RA-OFTC) and its
baseline RAC; see docs/fidelity.md for the equation-to-code map.
"""
from .controllers import RAC, RAOFTC, Controller
from .models import FlexibleJointPlant, two_link
from .simulation import DivergenceError, SimResult, section6_disturbance, section6_reference, simulate

__version__ = "0.1.0"
__all__ = ["RAC", "RAOFTC", "Controller", "FlexibleJointPlant", "two_link", "DivergenceError", "SimResult",
           "section6_disturbance", "section6_reference", "simulate"]
