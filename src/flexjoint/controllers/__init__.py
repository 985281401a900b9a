"""Control laws, registered by name (registry.py): RA-OFTC (the paper's), RAC (its baseline), and the
standalone Controller that runs any of them in a user's loop."""
from . import registry
from .specs import CONTROLLERS, RAC, RAOFTC, controller_from_name  # noqa: I001  (first: the laws register in its order)
from .feedback_linearisation import FeedbackLinearisation
from .open_loop import OpenLoop
from .pd_gravity import PDGravity
from .spong_composite import SpongComposite
from .standalone import Controller

__all__ = ["CONTROLLERS", "RAC", "RAOFTC", "OpenLoop", "PDGravity", "SpongComposite", "FeedbackLinearisation",
           "controller_from_name", "Controller", "registry"]
