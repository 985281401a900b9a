"""The benchmarks' one timer: the median wall time of a call, after a warm-up call."""
from __future__ import annotations

import statistics
import time


def median_time(fn, repeat: int) -> float:
    """Median wall time (s) of ``fn()`` over ``repeat`` calls, after one warm-up call (compile, caches)."""
    fn()
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)
