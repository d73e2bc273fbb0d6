"""Per-task timing statistics: period error, overruns, execution time.

Kept in fixed-size ring buffers so a daemon that runs for days uses constant memory;
percentiles are computed on demand (status requests, benchmarks), never in the loop.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, slots=True)
class LoopSummary:
    name: str
    rate_hz: float
    cycles: int
    overruns: int
    late_p50_ms: float
    late_p99_ms: float
    late_max_ms: float
    exec_p50_ms: float
    exec_p99_ms: float
    exec_max_ms: float

    def as_dict(self) -> dict[str, float | int | str]:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


class LoopStats:
    """Records how late each cycle started and how long it ran."""

    def __init__(self, name: str, rate_hz: float, capacity: int = 8192):
        self.name = name
        self.rate_hz = rate_hz
        self.period = 1.0 / rate_hz
        self._late = np.zeros(capacity)
        self._exec = np.zeros(capacity)
        self._n = 0
        self._cap = capacity
        self.overruns = 0
        self._max_late = 0.0
        self._max_exec = 0.0
        self._cached: LoopSummary | None = None
        self._cached_n = 0

    def record(self, late_s: float, exec_s: float) -> None:
        i = self._n % self._cap
        self._late[i] = late_s
        self._exec[i] = exec_s
        self._n += 1
        if late_s > self._max_late:
            self._max_late = late_s
        if exec_s > self._max_exec:
            self._max_exec = exec_s
        if late_s + exec_s > self.period:
            self.overruns += 1

    def record_exec(self, exec_s: float) -> None:
        """Set the execution time of the cycle recorded last (event-driven tasks)."""
        if self._n:
            self._exec[(self._n - 1) % self._cap] = exec_s
            if exec_s > self._max_exec:
                self._max_exec = exec_s

    @property
    def cycles(self) -> int:
        return self._n

    def late_samples(self) -> np.ndarray:
        return self._late[: min(self._n, self._cap)].copy()

    def reset(self) -> None:
        self._cached = None
        self._n = 0
        self.overruns = 0
        self._max_late = 0.0
        self._max_exec = 0.0

    def summary(self, *, max_stale_cycles: int | None = None) -> LoopSummary:
        """Percentiles over the ring buffer. With `max_stale_cycles`, a summary computed
        no more than that many cycles ago is reused (status is asked for often)."""
        if (max_stale_cycles is not None and self._cached is not None
                and 0 <= self._n - self._cached_n <= max_stale_cycles):
            return self._cached
        self._cached_n = self._n
        self._cached = self._summary()
        return self._cached

    def _summary(self) -> LoopSummary:
        k = min(self._n, self._cap)
        if k == 0:
            return LoopSummary(self.name, self.rate_hz, 0, 0, 0, 0, 0, 0, 0, 0)
        late = self._late[:k] * 1e3
        ex = self._exec[:k] * 1e3
        lp = np.percentile(late, [50, 99])
        ep = np.percentile(ex, [50, 99])
        return LoopSummary(
            self.name, self.rate_hz, self._n, self.overruns,
            round(float(lp[0]), 4), round(float(lp[1]), 4), round(self._max_late * 1e3, 4),
            round(float(ep[0]), 4), round(float(ep[1]), 4), round(self._max_exec * 1e3, 4),
        )
