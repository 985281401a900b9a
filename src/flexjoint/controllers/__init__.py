"""Control laws, registered by name (registry.py): RA-OFTC (the paper's), RAC (its baseline), and the
standalone Controller that runs any of them in a user's loop."""
from . import registry
from .feedback_linearisation import FeedbackLinearisation
from .pd_gravity import PDGravity
from .specs import CONTROLLERS, RAC, RAOFTC, controller_from_name
from .spong_composite import SpongComposite
from .standalone import Controller

__all__ = ["CONTROLLERS", "RAC", "RAOFTC", "PDGravity", "SpongComposite", "FeedbackLinearisation",
           "controller_from_name", "Controller", "registry"]
