"""Control laws: RA-OFTC (the paper's) and RAC (the baseline), and the standalone Controller."""
from .specs import CONTROLLERS, RAC, RAOFTC, controller_from_name
from .standalone import Controller

__all__ = ["CONTROLLERS", "RAC", "RAOFTC", "controller_from_name", "Controller"]
