"""The graph's wiring, read from what its nodes declare (``FlightNode.streams``): which nodes fly,
who publishes each topic, who reads it, what the recorder records and whose signed messages count.

A flight is the plant and the scenario's controller, plus every node that publishes a stream one
of them reads (``SUPPLIERS``, in that order, and again for what those read): a controller that
subscribes ``state/odom`` brings the EKF, which brings the mocap (the plant's inline one, else
``mock_optitrack``); one that subscribes ``moment_ext`` brings the moment estimator. Nothing here
names a controller: a new one declares its streams and is wired as the shipped ones are
(docs/adding_a_controller.md).
"""
from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

from quad_model import topics

#: the graph's own nodes that publish streams for others, in the order they start
SUPPLIERS = ("plant", "mock_optitrack", "ekf", "moment_estimator")


class WiringError(ValueError):
    """The declared streams do not make a graph (a stream nobody publishes, a node not installed)."""


@functools.lru_cache(maxsize=None)
def node_class(name: str) -> type:
    """The installed node class of entry point ``name`` (group flight_ros.nodes)."""
    from flight_ros.container import registered_nodes

    nodes = registered_nodes()
    if name not in nodes:
        raise WiringError(f"no installed node {name!r} (flight_ros.nodes entry points: {', '.join(sorted(nodes))})")
    return nodes[name].load()


def executable(name: str) -> str:
    """The console script that runs node ``name`` alone."""
    return node_class(name).EXECUTABLE or name


@dataclass(frozen=True)
class Wiring:
    """nodes: the graph's nodes in start order (the recorder not among them); publishes /
    subscribes: node -> its declared topics; types: topic -> message type of every topic of the
    graph that has one (quad_model.topics.TYPES and the nodes' own ``TYPES``)."""

    nodes: tuple[str, ...]
    publishes: dict[str, tuple[str, ...]]
    subscribes: dict[str, tuple[str, ...]]
    types: dict[str, str]

    def publishers(self, topic: str) -> list[str]:
        return [n for n in self.nodes if topic in self.publishes[n]]

    def subscribers(self, topic: str) -> list[str]:
        return [n for n in self.nodes if topic in self.subscribes[n]]

    def streams(self) -> dict[str, str]:
        """Stream topic (quad_model.topics.STREAMS) -> the one node of the graph publishing it."""
        return {t: pubs[0] for t in topics.STREAMS if (pubs := self.publishers(t))}

    def consumers(self) -> dict[str, tuple[str, list[str]]]:
        """Stream topic -> (its publisher, the nodes that read it; the recorder is not among them)."""
        return {t: (pub, self.subscribers(t)) for t, pub in self.streams().items()}

    def recorded(self) -> list[str]:
        """Every topic with a message type that a node of the graph publishes, in node order."""
        names = [t for n in self.nodes for t in self.publishes[n] if t in self.types]
        return list(dict.fromkeys(names))

    def senders(self) -> dict[str, str]:
        """Topic -> the node(s) whose signed messages on it count ('+' between several); events
        carry their own signature and sender (guard.EventGate)."""
        return {t: "+".join(self.publishers(t)) for t in dict.fromkeys(t for n in self.nodes for t in self.publishes[n])
                if t != topics.EVENTS}


def declared(name: str, params: dict[str, Any]) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(publishes, subscribes) node ``name`` declares under ``params``."""
    pub, sub = node_class(name).streams(params)
    return tuple(pub), tuple(sub)


def graph_wiring(controller: str, params: dict[str, dict[str, Any]]) -> Wiring:
    """The graph that flies ``controller`` (a node name): the plant, the controller and, for each
    stream one of them reads that none of them publishes, the first of SUPPLIERS that does (its
    declarations under ``params[node]``), until every stream read has its publisher."""
    decl = {n: declared(n, params.get(n, {})) for n in ("plant", controller)}
    changed = True
    while changed:
        changed = False
        have = {t for pub, _ in decl.values() for t in pub}
        for node in list(decl):
            for t in decl[node][1]:
                if t not in topics.STREAMS or t in have:
                    continue
                for s in SUPPLIERS:
                    if s not in decl and t in (d := declared(s, params.get(s, {})))[0]:
                        decl[s] = d
                        have.update(d[0])
                        changed = True
                        break
                else:
                    raise WiringError(f"{node} reads {t}, which no node of the graph publishes "
                                      f"(the graph's suppliers: {', '.join(SUPPLIERS)})")
    order = [n for n in SUPPLIERS if n in decl] + ([controller] if controller not in SUPPLIERS else [])
    types = dict(topics.TYPES)
    for n in order:
        types.update(node_class(n).TYPES)
    return Wiring(tuple(order), {n: decl[n][0] for n in order}, {n: decl[n][1] for n in order}, types)
