"""The one exception of a wrong argument type: a TypeError that is also a ValueError, so that the command
line (which turns every ValueError into one line) and a caller who catches either see it."""
from __future__ import annotations


class ArgumentTypeError(TypeError, ValueError):
    """An argument of the wrong type (a string for a number, a complex, a bool, None for an object); the
    message names the argument, as every flexjoint error does."""
