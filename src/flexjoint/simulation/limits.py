"""The one size guard: refuse a run, batch or sweep too large for this machine before anything is allocated.

Every entry point (simulate, run_batch, sweeps, the studies, the CLI) calls
:func:`check_run` for the recorded signals of its runs and :func:`check_points`
for the number of sweep points.  The limits are generous defaults that the
environment can raise:

    FLEXJOINT_MAX_MEMORY   bytes of recorded signals (default 4 GiB; "16G", "500M" are accepted)
    FLEXJOINT_MAX_STEPS    RK4 steps of one run (default 1e9)
    FLEXJOINT_MAX_POINTS   points of one sweep (default 1e6)
"""
from __future__ import annotations

import math
import os

DEFAULT_MAX_MEMORY = 4 * 2 ** 30
DEFAULT_MAX_STEPS = 10 ** 9
DEFAULT_MAX_POINTS = 10 ** 6


class SizeError(ValueError):
    """A run or sweep larger than the limits; the message is one line with the size and the limit."""


def _env_number(name: str, default: float) -> float:
    text = os.environ.get(name, "").strip()
    if not text:
        return default
    scale = {"K": 2 ** 10, "M": 2 ** 20, "G": 2 ** 30, "T": 2 ** 40}.get(text[-1].upper(), 1)
    try:
        v = float(text[:-1] if scale != 1 else text) * scale
    except ValueError:
        raise SizeError(f"{name}: must be a number (e.g. 8G), got {text!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise SizeError(f"{name}: must be a positive number, got {text!r}")
    return v


def max_memory() -> float:
    return _env_number("FLEXJOINT_MAX_MEMORY", DEFAULT_MAX_MEMORY)


def max_steps() -> float:
    return _env_number("FLEXJOINT_MAX_STEPS", DEFAULT_MAX_STEPS)


def max_points() -> float:
    return _env_number("FLEXJOINT_MAX_POINTS", DEFAULT_MAX_POINTS)


def human_bytes(b: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if b < 1024 or unit == "PiB":
            return f"{b:.3g} {unit}" if unit != "B" else f"{b:.0f} B"
        b /= 1024.0
    return f"{b:.3g} PiB"


def record_floats(n: int, n_par: int | None = None) -> int:
    """About the floats one recorded sample of simulate() holds: t, the plant state (4n), the controller state
    (filters 2n, P_hat n_par, d_hat 3), u and u_applied, tau_d, q_d and the ten recorded law signals (n each)."""
    n_par = 5 * n if n_par is None else int(n_par)
    return 1 + 4 * n + (2 * n + n_par + 3) + n * (10 + 4)


def run_steps(T: float, dt: float) -> float:
    """RK4 steps of a run of length T with steps no longer than dt (the edges add at most a few)."""
    return math.ceil(float(T) / float(dt) - 1e-9)


#: the cost of one compiled RK4 step of the paper's loop (s): what FLEXJOINT_MAX_STEPS steps take (~3 min)
STEP_SECONDS = 1.7e-7


def check_run(T: float, dt: float, *, floats_per_record: int, record_every: int = 1, runs: int = 1,
              key: str | None = None, extra_floats: float = 0.0, work_steps: float | None = None,
              work: str | None = None) -> int:
    """Refuse (SizeError) a run whose steps or recorded signals exceed the limits; returns the steps.

    ``extra_floats``: memory beyond the records (a table the run builds).  ``work_steps``: the run's cost in
    compiled RK4 steps when it is not one per step (a loop in Python, e.g. the MuJoCo plant's), and
    ``work`` the words for it; it counts against FLEXJOINT_MAX_STEPS."""
    T, dt = float(T), float(dt)
    steps = run_steps(T, dt)
    records = (steps - 1) // max(1, int(record_every)) + 2
    need = (float(runs) * records * floats_per_record + float(extra_floats)) * 8.0
    lim_mem, lim_steps = max_memory(), max_steps()
    cost = float(steps if work_steps is None else work_steps)
    if cost > lim_steps or need > lim_mem:
        key = key or ("simulation.dt" if dt < 1e-6 else "simulation.T")
        many = f" x {runs} runs" if runs > 1 else ""
        what = f"{steps:.3g} RK4 steps{many}" if work is None else work
        raise SizeError(f"{key}: T = {T:g} s at dt = {dt:g} s is {what}, "
                        f"{human_bytes(need)} of recorded signals; the limit is {lim_steps:.3g} steps and "
                        f"{human_bytes(lim_mem)} (FLEXJOINT_MAX_STEPS, FLEXJOINT_MAX_MEMORY); shorten T, "
                        "raise dt or simulation.record_every")
    return steps


def check_points(points: int, *, key: str = "sweep") -> int:
    """Refuse (SizeError) a sweep of more points than FLEXJOINT_MAX_POINTS; returns the count."""
    lim = max_points()
    if points > lim:
        raise SizeError(f"{key}: {points:,} points is more than the limit of {lim:,.0f} (FLEXJOINT_MAX_POINTS); "
                        "use fewer grid values or samples, or split the sweep")
    return int(points)
