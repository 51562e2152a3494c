"""Per-tick timing figures: compute time per node per tick, command latency. Pure (no rclpy)."""
from __future__ import annotations

from array import array

import numpy as np


def stats_ms(samples_s) -> dict:
    """Seconds samples -> {"n", "p50_ms", "p99_ms", "max_ms", "mean_ms"} (None figures when empty)."""
    a = np.frombuffer(samples_s, dtype=float) if isinstance(samples_s, array) else np.asarray(samples_s, float)
    if a.size == 0:
        return {"n": 0, "p50_ms": None, "p99_ms": None, "max_ms": None, "mean_ms": None}
    p50, p99 = np.percentile(a, [50.0, 99.0])
    return {"n": int(a.size), "p50_ms": round(1e3 * float(p50), 4), "p99_ms": round(1e3 * float(p99), 4),
            "max_ms": round(1e3 * float(a.max()), 4), "mean_ms": round(1e3 * float(a.mean()), 4)}


class TickTimer:
    """Wall time a node spends in its callbacks, summed per tick (keyed by the input's stamp).

    ``add(key, seconds)`` after each callback; a callback without a stamp (key None) counts to
    the tick in progress. A tick's sum is final once a later tick's input arrives.
    """

    def __init__(self) -> None:
        self._key: int | None = None
        self._sum = 0.0
        self.samples = array("d")
        self.total_s = 0.0

    def add(self, key: int | None, seconds: float) -> None:
        self.total_s += seconds
        if key is not None and key != self._key:
            if self._key is not None and key > self._key:
                self.samples.append(self._sum)
                self._sum = 0.0
            self._key = key if self._key is None or key > self._key else self._key
        self._sum += seconds

    def summary(self) -> dict:
        """Figures over the finished ticks (and the one in progress)."""
        samples = array("d", self.samples)
        if self._key is not None:
            samples.append(self._sum)
        return {**stats_ms(samples), "total_s": round(self.total_s, 4)}
