"""flexjoint: simulate, control and study flexible-joint robot manipulators.

Implements "Robust adaptive output feedback tracking control for flexible-joint
robot manipulators based on singularly perturbed decoupling" (RA-OFTC) and its
baseline RAC; see docs/fidelity.md for the equation-to-code map.
"""
from importlib.metadata import PackageNotFoundError, version as _version

from .controllers import RAC, RAOFTC, Controller, FeedbackLinearisation, OpenLoop, PDGravity, SpongComposite
from .models import FlexibleJointPlant, two_link
from .simulation import DivergenceError, SimResult, section6_disturbance, section6_reference, simulate
from .simulation.sampled import Actuators, Sampled, Sensors
from .scenarios import load_scenario, run_scenario

try:
    __version__ = _version("flexjoint")
except PackageNotFoundError:          # a source tree that was never installed
    __version__ = "0.1.0"
__all__ = ["RAC", "RAOFTC", "OpenLoop", "PDGravity", "SpongComposite", "FeedbackLinearisation", "Controller",
           "FlexibleJointPlant", "two_link", "DivergenceError", "SimResult", "section6_disturbance",
           "section6_reference", "simulate", "Sampled", "Sensors", "Actuators", "load_scenario", "run_scenario"]
