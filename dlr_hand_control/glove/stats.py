"""Small running statistics for diagnostics (latency percentiles over a sliding window)."""

from __future__ import annotations

import numpy as np


class LatencyWindow:
    """The last ``capacity`` latencies [ns]; percentiles in microseconds for diagnostics."""

    def __init__(self, capacity: int = 4096) -> None:
        self._values = np.zeros(capacity, dtype=np.int64)
        self._count = 0
        self._next = 0

    def add(self, latency_ns: int) -> None:
        """Record one latency [ns]."""
        self._values[self._next] = latency_ns
        self._next = (self._next + 1) % self._values.size
        self._count = min(self._count + 1, self._values.size)

    def __len__(self) -> int:
        return self._count

    def percentiles_us(self, *quantiles: float) -> tuple[float, ...]:
        """Percentiles (0-100) of the window in microseconds; NaN while empty."""
        if self._count == 0:
            return tuple(float('nan') for _ in quantiles)
        data = self._values[: self._count] / 1e3
        return tuple(float(value) for value in np.percentile(data, quantiles))
