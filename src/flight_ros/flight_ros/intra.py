"""Intra-process delivery between the nodes of one container, as rclcpp's intra-process comms.

Inside a container, a message published on a topic that has subscribers in the same process is
handed to them as the Python object (no serialization, no DDS round trip), through a FIFO that
the container's spinner drains; subscribers that want raw CDR (the recorder) get the bytes,
serialized once per message. The DDS publisher still exists (the graph shows it) and publishes
too whenever a subscriber outside the process is matched. Received messages are shared between
the subscribers of one process: treat them as read-only.

A subscription is local when its topic has a publisher in the same container and every node that
publishes it in the run (the ``senders`` the launcher names) is a node of the container; otherwise
it is a plain DDS subscription (e.g. a composed estimator fed by ``replay`` from another process,
or the recorder's /tf when the EKF, one of its two publishers, runs apart).
"""
from __future__ import annotations

import contextlib
from collections import deque
from typing import Any, Callable

from .cdr import serialize

_ACTIVE: list["IntraProcessBus"] = []


def current_bus() -> "IntraProcessBus | None":
    """The bus of the container building nodes now (None: a node in its own process)."""
    return _ACTIVE[-1] if _ACTIVE else None


@contextlib.contextmanager
def building(bus: "IntraProcessBus"):
    """Nodes constructed inside this block join ``bus``."""
    _ACTIVE.append(bus)
    try:
        yield bus
    finally:
        _ACTIVE.pop()


class IntraProcessBus:
    """Topic -> local subscribers, and the FIFO of deliveries not yet run."""

    def __init__(self, dds_always: bool = False) -> None:
        #: publish every message on DDS too, from the first (for subscribers in other processes that
        #: must miss nothing, e.g. a recorder apart); else only while one is matched
        self.dds_always = dds_always
        self.queue: deque[tuple[Callable[[Any], None], Any]] = deque()
        self.publishers: set[str] = set()   # topics with a publisher in this process
        self.nodes: set[str] = set()        # the names of this container's nodes
        self.subscribers: dict[str, list[tuple[Callable[[Any], None], bool]]] = {}
        # (topic, callback, raw, make_dds, senders) of subscriptions made before finalize()
        self._requests: list[tuple] = []
        self.finalized = False

    def add_publisher(self, topic: str) -> None:
        self.publishers.add(topic)

    def add_node(self, name: str) -> None:
        self.nodes.add(name)

    def request_subscription(self, topic: str, callback: Callable[[Any], None], raw: bool,
                             make_dds: Callable[[], None], senders: tuple[str, ...] = ()) -> None:
        """Route ``topic`` to ``callback`` locally if a local publisher exists once every node is
        built (``finalize``) and all of the topic's ``senders`` are nodes here; otherwise
        ``make_dds()`` creates the DDS subscription."""
        if self.finalized:
            self._route(topic, callback, raw, make_dds, senders)
        else:
            self._requests.append((topic, callback, raw, make_dds, senders))

    def finalize(self) -> None:
        self.finalized = True
        for request in self._requests:
            self._route(*request)
        self._requests.clear()

    def _route(self, topic: str, callback, raw: bool, make_dds, senders: tuple[str, ...] = ()) -> None:
        if topic in self.publishers and self.nodes.issuperset(senders):
            self.subscribers.setdefault(topic, []).append((callback, raw))
        else:
            make_dds()

    def deliver(self, topic: str, msg: Any) -> None:
        subs = self.subscribers.get(topic)
        if not subs:
            return
        data = None
        for callback, raw in subs:
            if raw:
                if data is None:
                    data = serialize(msg)
                self.queue.append((callback, data))
            else:
                self.queue.append((callback, msg))

    def drain(self) -> int:
        """Run every queued delivery (and those they cause), in FIFO order; -> how many ran."""
        q = self.queue
        n = 0
        while q:
            callback, msg = q.popleft()
            callback(msg)
            n += 1
        return n
