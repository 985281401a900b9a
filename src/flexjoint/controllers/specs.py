"""The registered controllers' parameter dataclasses, by name.

``RAOFTC`` is the paper's law (raoftc.py, eqs. 33-41), ``RAC`` the baseline
(rac.py, eqs. 66-69); every other registered law is here too (registry.py).
"""
from __future__ import annotations

from collections.abc import Mapping

from . import raoftc as _raoftc, rac as _rac, pd_gravity as _pdg, spong_composite as _spc, feedback_linearisation as _fl  # noqa: F401, I001, E501  (they register themselves, in this order)
from . import open_loop as _ol  # noqa: F401, E402  (the open-loop input: registered, not listed)
from .rac import RAC
from .raoftc import RAOFTC
from .registry import get, names


class _Specs(Mapping):
    """{name: parameter dataclass} of the registered controllers, read live from the registry."""

    def __getitem__(self, k):
        if k not in names():
            raise KeyError(k)
        return get(k).spec

    def __iter__(self):
        return iter(names())

    def __len__(self):
        return len(names())


CONTROLLERS = _Specs()


def controller_from_name(name: str, **kwargs):
    """Build a controller spec by name; unknown names get a one-line error."""
    return get(name).spec(**kwargs)


__all__ = ["CONTROLLERS", "RAC", "RAOFTC", "controller_from_name"]
