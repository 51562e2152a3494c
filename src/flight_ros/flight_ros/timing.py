"""Per-tick timing figures: compute time per node per tick, command latency. Pure (no rclpy).

Figures are kept in a fixed log-spaced histogram (``TimingHistogram``: 1 % wide bins from 1 us
to 100 s, exact count, mean and max), not as one sample per tick, so that a node's memory does
not grow with the length of its flight (a 10-minute soak is 300,000 ticks); p50 and p99 are
read from it to within one bin (1 %).
"""
from __future__ import annotations

import math
from collections import deque

import numpy as np

_LO, _HI, _RATIO = 1e-6, 100.0, 1.01
_NBINS = int(math.ceil(math.log(_HI / _LO) / math.log(_RATIO))) + 2   # + under- and overflow
_LOG_LO, _LOG_R = math.log(_LO), math.log(_RATIO)


class TimingHistogram:
    """Durations [s] in log-spaced bins; ``stats()`` -> {"n", "p50_ms", "p99_ms", "max_ms", "mean_ms"}."""

    def __init__(self) -> None:
        self.counts = np.zeros(_NBINS, dtype=np.int64)
        self.n = 0
        self.total = 0.0
        self.max = 0.0
        self.last = 0.0

    def add(self, seconds: float) -> None:
        self.n += 1
        self.total += seconds
        self.last = seconds
        if seconds > self.max:
            self.max = seconds
        i = 0 if seconds <= _LO else min(_NBINS - 1, 1 + int((math.log(seconds) - _LOG_LO) / _LOG_R))
        self.counts[i] += 1

    def __len__(self) -> int:
        return self.n

    def quantile(self, q: float) -> float:
        """The q-quantile [s] (the geometric middle of its bin; exact max for q = 1)."""
        if not self.n:
            return math.nan
        k = int(np.searchsorted(np.cumsum(self.counts), q * self.n, side="left"))
        if k == 0:
            return min(_LO, self.max)
        return min(self.max, math.exp(_LOG_LO + (k - 0.5) * _LOG_R))

    def stats(self) -> dict:
        if not self.n:
            return {"n": 0, "p50_ms": None, "p99_ms": None, "max_ms": None, "mean_ms": None}
        return {"n": self.n, "p50_ms": round(1e3 * self.quantile(0.5), 4), "p99_ms": round(1e3 * self.quantile(0.99), 4),
                "max_ms": round(1e3 * self.max, 4), "mean_ms": round(1e3 * self.total / self.n, 4)}


def stats_ms(samples) -> dict:
    """A TimingHistogram, or seconds samples -> {"n", "p50_ms", "p99_ms", "max_ms", "mean_ms"}
    (None figures when empty)."""
    if isinstance(samples, TimingHistogram):
        return samples.stats()
    a = np.asarray(samples, float)
    if a.size == 0:
        return {"n": 0, "p50_ms": None, "p99_ms": None, "max_ms": None, "mean_ms": None}
    p50, p99 = np.percentile(a, [50.0, 99.0])
    return {"n": int(a.size), "p50_ms": round(1e3 * float(p50), 4), "p99_ms": round(1e3 * float(p99), 4),
            "max_ms": round(1e3 * float(a.max()), 4), "mean_ms": round(1e3 * float(a.mean()), 4)}


class CommandLatency:
    """Latency from each tick's publish to the first command stamped for it [s], late ones included.

    ``sent(ns, t)`` when tick ns goes out at perf_counter time t [s]; ``answer(ns, t)`` when a command
    stamped ns arrives at t: the first answer of a tick among the last ``window`` sent adds t - sent
    to ``hist`` and is returned; a repeat, or a tick not sent or forgotten, returns None. A command
    that comes after its deadline counts with its true latency, so p99 and the missed deadlines
    describe the same commands (counting only the answers that came in time would hide the late
    ones from the percentiles)."""

    def __init__(self, window: int = 500) -> None:
        self.hist = TimingHistogram()
        self.window = window
        self._sent: dict[int, float] = {}
        self._order: deque[int] = deque()

    def sent(self, ns: int, t: float) -> None:
        self._sent[ns] = t
        self._order.append(ns)
        if len(self._order) > self.window:
            self._sent.pop(self._order.popleft(), None)

    def answer(self, ns: int, t: float) -> float | None:
        t0 = self._sent.pop(ns, None)
        if t0 is None:
            return None
        self.hist.add(t - t0)
        return t - t0


class TickTimer:
    """Wall time a node spends in its callbacks, summed per tick (keyed by the input's stamp).

    ``add(key, seconds)`` after each callback; a callback without a stamp (key None) counts to
    the tick in progress. A tick's sum is final once a later tick's input arrives.
    """

    def __init__(self) -> None:
        self._key: int | None = None
        self._sum = 0.0
        self.samples = TimingHistogram()
        self.total_s = 0.0

    def add(self, key: int | None, seconds: float) -> None:
        self.total_s += seconds
        if key is not None and key != self._key:
            if self._key is not None and key > self._key:
                self.samples.add(self._sum)
                self._sum = 0.0
            self._key = key if self._key is None or key > self._key else self._key
        self._sum += seconds

    def summary(self) -> dict:
        """Figures over the finished ticks (and the one in progress)."""
        h = self.samples
        if self._key is not None:
            h = _copy(h)
            h.add(self._sum)
        return {**h.stats(), "total_s": round(self.total_s, 4)}


def _copy(h: TimingHistogram) -> TimingHistogram:
    c = TimingHistogram()
    c.counts, c.n, c.total, c.max, c.last = h.counts.copy(), h.n, h.total, h.max, h.last
    return c
