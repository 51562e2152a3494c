"""Stamp-keyed input join: a node computes tick t_k once every input stamped t_k is in hand.

Pure (no rclpy). Ticks are keyed by their integer-nanosecond stamp, so the result never depends
on the order in which a node's inputs arrive: lockstep flights are reproducible whatever the
process arrangement.
"""
from __future__ import annotations

from typing import Any, Iterable


class StampJoin:
    """Inputs of each tick by kind. ``kinds``: the inputs a tick needs; ``max_pending``: ticks
    kept waiting for their other inputs (older ones are forgotten first)."""

    def __init__(self, kinds: Iterable[str], max_pending: int = 500):
        self.kinds = frozenset(kinds)
        self.max_pending = max_pending
        self.last_done = -1
        self._pending: dict[int, dict[str, Any]] = {}

    def add(self, ns: int, kind: str, value: Any) -> bool:
        """Store one input; False (and nothing stored) when tick ``ns`` was already answered."""
        if ns <= self.last_done:
            return False
        entry = self._pending.get(ns)
        if entry is None:
            entry = self._pending[ns] = {}
            if len(self._pending) > self.max_pending:
                # e.g. sensors of ticks whose state never comes (estimator not initialised)
                for k in sorted(self._pending)[: len(self._pending) - self.max_pending]:
                    del self._pending[k]
        entry[kind] = value
        return True

    def has(self, ns: int, kind: str) -> bool:
        return kind in self._pending.get(ns, ())

    def complete(self, ns: int) -> bool:
        """True when tick ``ns`` is unanswered and holds every kind."""
        entry = self._pending.get(ns)
        return entry is not None and self.kinds <= entry.keys()

    def get(self, ns: int) -> dict[str, Any]:
        """The inputs of tick ``ns`` in hand so far (a copy-free view; do not keep it)."""
        return self._pending.get(ns, {})

    def done(self, ns: int) -> dict[str, Any]:
        """Mark tick ``ns`` answered: -> its inputs; it and every older tick are forgotten."""
        entry = self._pending.pop(ns, {})
        for k in [k for k in self._pending if k < ns]:
            del self._pending[k]
        self.last_done = max(self.last_done, ns)
        return entry

    def oldest(self) -> int:
        """The oldest unanswered tick holding an input (-1: none). Not the newest: an input stamped
        in the future (a corrupted message) must not be answered before the ticks it skips."""
        return min(self._pending, default=-1)

    def missing(self, ns: int) -> list[str]:
        """The kinds tick ``ns`` still lacks, sorted."""
        return sorted(self.kinds - self._pending.get(ns, {}).keys())

    def discard(self, ns: int) -> None:
        """Forget tick ``ns`` without answering it."""
        self._pending.pop(ns, None)
