"""A faster, exactly equivalent comparison of numba's compiler flags (compile time only).

numba looks up every ``@overload`` implementation it has built in a cache keyed on the compiler
flags in force (``numba.core.typing.templates._get_impl``), so each typed call hashes and compares
a ``Flags`` object.  ``TargetConfig.__hash__`` and ``__eq__`` go through ``values()``, which
builds a dict of all of the class's options (about 50) through one property call each.  On a cold
batch engine of the two-link arm that was 20 000 lookups and 1.7 million property calls: in the
profile, 10 % of the compile.

This module replaces ``values()`` by the same dict made from the class's defaults and the options
set, and ``__hash__`` by its value: numba's ``__hash__`` is ``hash(tuple(sorted(self.values())))``,
and sorting a dict yields its keys, which are always the class's option names, so it is one
constant per class.  Both give exactly the results of numba's own code (tests/test_jit.py compares
them on the flags of real compilations).  Installed only where numba's own methods are those
described here (numba 0.59 to 0.6x, checked on their bytecode's names); FLEXJOINT_NUMBA_FLAGS=0
leaves numba as it is.  Measured: docs/performance-notes.md, 'A warm command, a faster cold one'.
"""
from __future__ import annotations

import os

from numba.core import targetconfig as _tc

#: numba's own methods, kept for the equivalence test and for uninstall()
ORIGINAL = {"values": _tc.TargetConfig.values, "__hash__": _tc.TargetConfig.__hash__}
_DEFAULTS: dict = {}
_HASHES: dict = {}


def _defaults(cls) -> dict:
    d = _DEFAULTS.get(cls)
    if d is None:
        d = _DEFAULTS[cls] = {k: o.default for k, o in cls.options.items()}
    return d


def values(self) -> dict:
    """Every option's value, in the class's order: the defaults, then the options set (as numba's own)."""
    out = _defaults(type(self)).copy()
    for k, v in self._values.items():
        if k in out:                       # only options are ever set (numba's setter); never add a key
            out[k] = v
    return out


def hash_flags(self) -> int:
    """numba's hash(tuple(sorted(self.values()))): the hash of the sorted option names, one per class."""
    cls = type(self)
    h = _HASHES.get(cls)
    if h is None:
        h = _HASHES[cls] = hash(tuple(sorted(_defaults(cls))))
    return h


def _is_numbas_own() -> bool:
    """numba's values() and __hash__ are the ones this module reproduces (checked on the names their code uses)."""
    v, h = ORIGINAL["values"].__code__, ORIGINAL["__hash__"].__code__
    return (set(v.co_names) <= {"options", "getattr"} and set(h.co_names) <= {"hash", "tuple", "sorted", "values"}
            and "options" in v.co_names and "values" in h.co_names)


def install() -> bool:
    """Install the faster methods (once; a no-op where numba's differ or FLEXJOINT_NUMBA_FLAGS=0)."""
    if os.environ.get("FLEXJOINT_NUMBA_FLAGS", "1") == "0" or not _is_numbas_own():
        return False
    _tc.TargetConfig.values = values
    _tc.TargetConfig.__hash__ = hash_flags
    return True


def uninstall() -> None:
    _tc.TargetConfig.values = ORIGINAL["values"]
    _tc.TargetConfig.__hash__ = ORIGINAL["__hash__"]


INSTALLED = install()
