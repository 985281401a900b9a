"""Strict JSON (RFC 8259) for every file flexjoint writes: NaN and infinities become null, numpy values plain
numbers, other objects their str().  Core: every floor may use it (report/outputs.py re-exports it)."""
from __future__ import annotations

import json
import math

import numpy as np


def finite_json(o, reason: str = "not a finite number"):
    """``o`` with every NaN / infinite float replaced by None (numpy types made plain)."""
    if isinstance(o, dict):
        return {str(k): finite_json(v, reason) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [finite_json(v, reason) for v in o]
    if isinstance(o, np.ndarray):
        return finite_json(o.tolist(), reason)
    if isinstance(o, (np.floating, np.integer, np.bool_)):
        o = o.item()
    if isinstance(o, float) and not math.isfinite(o):
        return None
    return o


def dumps(doc, **kw) -> str:
    """Strict JSON (RFC 8259): NaN and infinities become null; other objects their str()."""
    return json.dumps(finite_json(doc), allow_nan=False, default=str, **kw)
