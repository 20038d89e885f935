"""Shared helpers of the benchmarks: a timer and the result record.

Each ``bench/bench_*.py`` module exposes ``run() -> list[Result]``; ``bench/run.py``
imports them all, prints one table and writes ``bench/results.json``.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass


@dataclass
class Result:
    """One figure of a benchmark, with the baseline it is compared against.

    ``ratio`` is ``value / baseline_value``: below 1 means we are faster (for times).
    """

    figure: str
    value: float
    unit: str
    baseline: str | None = None
    baseline_value: float | None = None
    target: str | None = None

    @property
    def ratio(self) -> float | None:
        if self.baseline_value in (None, 0):
            return None
        return self.value / self.baseline_value  # type: ignore[operator]


def median_time(fn: Callable[[], object], repeat: int, warmup: int = 1) -> float:
    """Median wall time of one call of ``fn``, in seconds, over ``repeat`` calls."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)
