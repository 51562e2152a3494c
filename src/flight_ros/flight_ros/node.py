"""``FlightNode``: the one way to be a node of the flight graph.

A FlightNode is an rclpy Node with stream publishers and subscriptions that use intra-process
delivery when the node is composed in a container with their peers (``flight_ros.intra``) and
DDS otherwise; wall time spent in its callbacks summed per tick (``tick_timer.summary()``, and a
``timing`` event on flight/events when the plant ends the flight); a warning limiter; the
``flight/ready`` announcement the launcher waits for; and events on flight/events.

Parameters every FlightNode takes (``BASE_PARAMETERS``), set by the launcher: ``faults``
(the drop / corrupt faults of the topics this node publishes, applied at the source, see
``quad_model.faults``) and ``start_after`` (a respawned node: it ignores inputs stamped before
it); a third, ``expect_subscribers``, tells a respawned node how many subscribers its streams
must have matched before it says it is ready.

A node reads its parameters at start: a ``set_parameters`` call on the running node (``ros2 param
set``) is refused with ``"<node>: parameter <name> cannot change in flight (read at start)"``, and
``ros2 param describe`` shows each as read-only (``flight_ros.params``; a ``Param(live=True)``
stays writable, for a node that applies it in flight).
"""
from __future__ import annotations

import functools
import time
from typing import Any, Callable

from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import QoSProfile
from std_msgs.msg import String

from quad_model import guard, topics

from . import intra
from .cdr import MalformedMessage, deserializer, leading_stamp_ns, serialize
from quad_model.faults import TopicFaults, decode
from .messages import EventSigner, end_event, stamp_ns
from .params import Param, declare_table, help_text, parse_counts, parse_senders, read_only_reason
from .qos import LATCHED_QOS, STREAM_QOS
from .timing import TickTimer

#: s between two takes of a node's batched subscriptions (``stream_subscription(batched=True)``):
#: a recorder's 2 s of stream history hold 400 of them
BATCH_PERIOD = 0.005


class StreamPublisher:
    """Publish to local subscribers (intra-process) and, when any is matched, to DDS ones."""

    def __init__(self, node: Node, msg_type, topic: str, qos: QoSProfile, bus: "intra.IntraProcessBus | None",
                 key: bytes = b""):
        self._pub = node.create_publisher(msg_type, topic, qos)
        self.topic = self._pub.topic_name
        self._bus = bus
        # what goes over DDS carries the run's tag (guard.StreamSigner); intra-process deliveries
        # never leave the process, so they need none. Events sign their own text (guard.sign_event).
        signer = (guard.StreamSigner(key, self.topic, node.get_name())
                  if key and topic != topics.EVENTS and signable(msg_type) else None)
        self._sign = signer.sign if signer is not None else _unsigned
        self._remote = 0
        self._next_check = 0.0
        if bus is not None:
            bus.add_publisher(self.topic)

    def subscribers(self) -> int:
        """DDS subscribers matched now (those in other processes, and any DDS one here)."""
        return self._pub.get_subscription_count()

    def acked(self) -> bool:
        """True when every matched reliable DDS subscriber has acknowledged all that was published."""
        return self._pub.wait_for_all_acked(Duration(seconds=0))

    def publish(self, msg) -> None:
        if self._bus is not None:
            self._bus.deliver(self.topic, msg)
            if self._bus.dds_always:
                self._pub.publish(self._sign(serialize(msg)))
                return
            # a DDS publish costs 10-40 us even with nobody listening: only when a subscriber in
            # another process is matched (looked up every 50 ms while there is none, then every
            # 0.5 s; what it publishes before the lookup sees a new subscriber, that one misses)
            now = time.monotonic()
            if now >= self._next_check:
                self._remote = self._pub.get_subscription_count()
                self._next_check = now + (0.5 if self._remote else 0.05)
            if not self._remote:
                return
        # CDR bytes from flight_ros.cdr: a third of what rclpy's conversion costs for these types
        self._pub.publish(self._sign(serialize(msg)))


@functools.cache
def signable(msg_type) -> bool:
    """True when messages of this type can carry the trailer: Fast DDS refuses a payload larger than
    a bounded type's largest (rosgraph_msgs/Clock: a Time and nothing else), so only types with a
    string or an unbounded sequence somewhere in them can."""
    import importlib

    for t in msg_type.get_fields_and_field_types().values():
        if t == "string" or (t.startswith("sequence<") and "," not in t):   # unbounded
            return True
        if "/" in t and not t.startswith("sequence<"):
            pkg, name = t.split("/")
            if signable(getattr(importlib.import_module(f"{pkg}.msg"), name)):
                return True
    return False


def _unsigned(data: bytes) -> bytes:
    return data


class SignedPublisher:
    """A plain rclpy node's publisher whose messages carry the run's tag (the launcher's
    flight/start and flight/fault_ack, which the plant's gates check). ``key``: hex, "" for none."""

    def __init__(self, node: Node, msg_type, topic: str, qos: QoSProfile, key: str):
        self._pub = node.create_publisher(msg_type, topic, qos)
        self._sign = (guard.StreamSigner(bytes.fromhex(key), self._pub.topic_name, node.get_name()).sign
                      if key else _unsigned)

    def publish(self, msg) -> None:
        self._pub.publish(self._sign(serialize(msg)))


class FaultyPublisher:
    """A StreamPublisher whose messages pass the drop / corrupt faults of its topic first; the
    node announces each fault as a ``fault`` event on the first message it hits."""

    def __init__(self, node: "FlightNode", inner: StreamPublisher, faults: TopicFaults, key):
        self._node, self._inner, self._faults, self._key = node, inner, faults, key
        self.topic = inner.topic

    def publish(self, msg) -> None:
        ns = self._key(msg)
        f = self._faults.active(ns)
        if f is not None and f.index not in self._faults.started:
            self._faults.started.add(f.index)
            self._node.event("fault", ns * 1e-9, **f.event_fields(), by=self._node.get_name())
            self._node.get_logger().warning(f"fault {f.label()} from t = {f.at:g} s for {f.duration:g} s")
        out = self._faults.apply(msg, ns) if f is not None else msg
        if out is not None:
            self._inner.publish(out)


def _rclpy_decoder(msg_type) -> Callable[[bytes], Any]:
    """bytes -> an rclpy message of a type without a fast path (flight/start, flight/fault_ack)."""
    from rclpy.serialization import deserialize_message

    def decode(data: bytes) -> Any:
        try:
            return deserialize_message(data, msg_type)
        except Exception as exc:   # rclpy raises its own RCLError types here
            raise MalformedMessage(f"{msg_type.__name__}: {exc}") from None
    return decode


def _header_key(msg) -> int:
    return stamp_ns(msg.header.stamp)


def _clock_key(msg) -> int:
    return stamp_ns(msg.clock)


def _no_key(_msg) -> None:
    return None


def _message_key(msg_type, raw: bool = False):
    """The stamp [ns] of a message of this type: its header's, its clock's, or none; ``raw``:
    read from its CDR bytes, where a header or clock that is the first field starts."""
    fields = msg_type.get_fields_and_field_types()
    if raw:
        return leading_stamp_ns if next(iter(fields), None) in ("header", "clock") else _no_key
    return _header_key if "header" in fields else _clock_key if "clock" in fields else _no_key


class FlightNode(Node):
    """Base of every node of the graph (see the module docstring).

    A subclass states its parameters in ``PARAMETERS`` (name -> Param; or overrides
    ``parameter_table``) and its topics in ``PUBLISHES`` / ``SUBSCRIBES``: ``self.params`` holds
    the values in effect, and ``--help`` lists them without building the node."""

    PARAMETERS: dict[str, Param] = {}
    BASE_PARAMETERS = {
        "faults": Param("", "drop / corrupt faults of this node's topics (JSON; set by the launcher)"),
        "start_after": Param(0.0, "s (sim), ignore inputs stamped before this (a respawned node; 0: none)"),
        "expect_subscribers": Param("", "topic=n,...: a respawned node is ready once each of these streams has "
                                        "n subscribers matched (set by the launcher; default 1 each)"),
        "senders": Param("", "topic=node,...: the one node of the run that may publish each topic (set by the "
                             "launcher; a signed message from another is refused as 'unknown sender')"),
    }
    PUBLISHES: tuple[str, ...] = ()
    SUBSCRIBES: tuple[str, ...] = ()
    #: the message type ("pkg/msg/Type") of each topic this node adds to the graph's
    #: (quad_model.topics.TYPES has the rest): the recorder records them too
    TYPES: dict[str, str] = {}
    #: the console script that runs this node alone (ros2 run, the launcher's one process per
    #: node); None: the node's entry point name
    EXECUTABLE: str | None = None

    @classmethod
    def parameter_table(cls) -> dict[str, Param]:
        return cls.PARAMETERS

    @classmethod
    def streams(cls, params: dict[str, Any]) -> tuple[tuple[str, ...], tuple[str, ...]]:
        """(topics published, topics subscribed) by this node when it is given ``params`` (the
        launcher's parameters of it; absent ones take their defaults): the declarations the
        bring-up reads the graph's wiring from. A node whose streams depend on its parameters
        overrides this; by default ``PUBLISHES`` and ``SUBSCRIBES``."""
        return cls.PUBLISHES, cls.SUBSCRIBES

    @classmethod
    def help(cls, prog: str) -> str:
        import sys as _sys

        doc = (_sys.modules[cls.__module__].__doc__ or cls.__doc__ or "").strip().split("\n\n")[0]
        return help_text(prog, doc, {**cls.parameter_table(), **cls.BASE_PARAMETERS}, cls.PUBLISHES,
                         cls.SUBSCRIBES)

    def __init__(self, name: str, **kwargs: Any):
        super().__init__(name, **kwargs)
        # declared first: a misspelt -p is refused before the node does anything
        table = {**self.parameter_table(), **self.BASE_PARAMETERS}
        self.params = declare_table(self, table, composed=intra.current_bus() is not None)
        self._read_at_start = frozenset(n for n, p in table.items() if not p.live)
        self._topic_faults = decode(self.params.pop("faults"))
        self._start_after_ns = round(self.params.pop("start_after") * 1e9)
        self._expect_subscribers = parse_counts(self.params.pop("expect_subscribers"))
        self._senders = {self.resolve_topic_name(t): n for t, n in parse_senders(self.params.pop("senders")).items()}
        self._stream_inputs: set[str] = set()   # a respawned node's input streams ...
        self._heard: set[str] = set()           # ... and those a message has come on
        self.bus = intra.current_bus()
        if self.bus is not None:
            self.bus.add_node(self.get_name())
        self.tick_timer = TickTimer()
        self._warn_counts: dict[str, int] = {}
        self._pub_event: StreamPublisher | None = None
        self._streams_out: list[StreamPublisher] = []
        self._timing_reported = False
        # events are signed with the run's key, each sender numbering its own (quad_model.guard)
        self._event_key = guard.run_key()
        self.event_signer = EventSigner(self._event_key, self.get_name())
        #: resolved topic -> the gate its DDS messages pass (guard.StreamGate; none without a key)
        self.stream_gates: dict[str, guard.StreamGate] = {}
        self.dds_topics: set[str] = set()   # resolved topics this node subscribes over DDS
        self._batched: list = []   # subscriptions taken by _take_batched, not by the executor
        self._batch_timer = None

    # -- parameters
    def set_parameters_atomically(self, parameter_list):
        """rclpy's, but a parameter read at start is refused in this node's words (rclpy's parameter
        service calls this for ``set_parameters`` and ``set_parameters_atomically`` requests; its
        own read-only check would say only "Trying to set a read-only parameter: <name>.")."""
        fixed = [p.name for p in parameter_list if p.name in self._read_at_start]
        if fixed:
            from rcl_interfaces.msg import SetParametersResult

            return SetParametersResult(successful=False, reason=read_only_reason(self.get_name(), fixed))
        return super().set_parameters_atomically(parameter_list)

    def set_parameters(self, parameter_list):
        """rclpy's (each parameter set on its own), refusing as ``set_parameters_atomically`` does."""
        return [self.set_parameters_atomically([p]) for p in parameter_list]

    # -- streams
    def stream_publisher(self, msg_type, topic: str, qos: QoSProfile = STREAM_QOS,
                         intra: bool = True) -> StreamPublisher:
        """A publisher; ``intra=False`` keeps the topic on DDS even inside a container (a topic that
        nodes of several processes publish, such as flight/events)."""
        pub = StreamPublisher(self, msg_type, topic, qos, self.bus if intra else None, self._event_key)
        if qos is STREAM_QOS:
            self._streams_out.append(pub)
        mine = [f for f in self._topic_faults if self.resolve_topic_name(f.topic) == pub.topic]
        if not mine:
            return pub
        return FaultyPublisher(self, pub, TopicFaults(mine), _message_key(msg_type))

    def stream_subscription(self, msg_type, topic: str, callback: Callable[[Any], None],
                            qos: QoSProfile = STREAM_QOS, raw: bool = False, timed: bool = True,
                            intra: bool = True, batched: bool = False) -> None:
        """Subscribe ``callback``; its wall time counts to the tick of the message's stamp.

        Inside a container a topic with a publisher in the same process is served from it alone
        (intra-process); ``intra=False`` subscribes over DDS whatever the process holds. The
        callback gets the publisher's message (intra-process) or, over DDS, for the stream
        types a read-only view with the same fields (``flight_ros.cdr.deserializer``); either
        way it reads the message and copies what it keeps.

        ``batched``: over DDS, the messages are taken every BATCH_PERIOD s, all that have come, in
        the order they arrived, instead of one executor wake-up each. For a subscriber off the
        tick's path that takes many (the recorder's process: 24 % of a core instead of 34 % in
        the separate graph)."""
        resolved = self.resolve_topic_name(topic)
        if self._start_after_ns > 0 and not raw:
            # a respawned node: the stream's transient-local history (2 s) comes first and is
            # skipped here, but its arrival proves the link (announce_ready waits for it)
            key, first, inner0, heard = _message_key(msg_type), self._start_after_ns, callback, self._heard
            if qos is STREAM_QOS:
                self._stream_inputs.add(resolved)

            def callback(msg, _inner=inner0, _key=key, _first=first, _topic=resolved):
                heard.add(_topic)
                k = _key(msg)
                if k is None or k >= _first:
                    _inner(msg)

        if timed:
            key = _message_key(msg_type, raw)
            timer = self.tick_timer
            inner = callback

            def callback(msg, _inner=inner, _key=key, _add=timer.add, _now=time.perf_counter):
                t0 = _now()
                _inner(msg)
                _add(_key(msg), _now() - t0)

        decode = None if raw else deserializer(msg_type)
        if decode is None and not raw:
            decode = _rclpy_decoder(msg_type)
        gated = bool(self._event_key) and resolved != self.resolve_topic_name(topics.EVENTS) and signable(msg_type)

        def make_dds() -> None:
            # always as CDR bytes: a raw subscriber takes them as they are, the others decoded
            self.dds_topics.add(resolved)
            create = self._create_batched if batched else self.create_subscription
            inner = callback if decode is None else on_bytes
            # the run's tag checked on the bytes, before anything reads them
            create(msg_type, topic, self._gated(resolved, inner) if gated else inner, qos, raw=True)

        # the stream types come as CDR and are read into views (flight_ros.cdr): a tenth of
        # the cost of rclpy building the message (62 us for an Odometry)
        def on_bytes(data: bytes, _inner=callback, _decode=decode) -> None:
            try:
                msg = _decode(data)
            except MalformedMessage as exc:
                self.warn(f"malformed:{resolved}", f"dropped a message on {resolved}: {exc}")
                return
            _inner(msg)

        if self.bus is None or not intra:
            make_dds()
        else:
            self.bus.request_subscription(resolved, callback, raw, make_dds, self._senders.get(resolved, ()))

    def _gated(self, topic: str, inner: Callable[[bytes], None]) -> Callable[[bytes], None]:
        """``inner`` behind this topic's gate: it gets the payload of messages the run's processes
        signed (each once, in order); the others are counted by reason, logged and dropped
        (``on_refused``)."""
        gate = self.stream_gate(topic)
        check, refused = gate.check, self.on_refused

        def gated(data: bytes) -> None:
            payload = check(data)
            if payload is None:
                refused(topic, gate.last_reason, data)
            else:
                inner(payload)
        return gated

    def stream_gate(self, topic: str) -> guard.StreamGate:
        """The gate of resolved ``topic`` (made at its first use): the run's key, and the topic's
        senders where the launcher named them."""
        gate = self.stream_gates.get(topic)
        if gate is None:
            gate = self.stream_gates[topic] = guard.StreamGate(self._event_key, topic, self._senders.get(topic, ()))
        return gate

    def on_refused(self, topic: str, reason: str, data: bytes) -> None:
        """A message refused at ``topic``'s gate (already counted there): logged. Override to keep it."""
        self.warn(f"refused:{topic}:{reason}", f"refused a message on {topic} ({reason})", first=3, every=1000)

    def refused_counts(self) -> dict[str, dict[str, int]]:
        """topic -> reason -> messages this node's gates refused (empty when none was)."""
        return {t: dict(g.refused) for t, g in sorted(self.stream_gates.items()) if g.refused}

    def _create_batched(self, msg_type, topic: str, callback: Callable[[Any], None], qos: QoSProfile,
                        raw: bool) -> None:
        sub = self.create_subscription(msg_type, topic, callback, qos, raw=raw)
        # out of the executor's sight (nodes are built before they are added to one): taken by
        # _take_batched; it still is this node's subscription in the graph, destroyed with it
        self._subscriptions.remove(sub)
        self._batched.append(sub)
        if self._batch_timer is None:
            self._batch_timer = self.create_timer(BATCH_PERIOD, self._take_batched,
                                                  clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _take_batched(self) -> None:
        """Take every message waiting on the batched subscriptions; run their callbacks in the
        order the messages arrived (the recorder stamps each with the /clock received before it)."""
        got = []
        for sub in self._batched:
            take, msg_type, raw = sub.handle.take_message, sub.msg_type, sub.raw
            while (r := take(msg_type, raw)) is not None:
                got.append((r[1]["received_timestamp"], len(got), sub.callback, r[0]))
        got.sort()
        for _, _, callback, msg in got:
            callback(msg)

    def destroy_node(self) -> None:
        for sub in self._batched:
            sub.destroy()
        self._batched.clear()
        super().destroy_node()

    # -- events, warnings, readiness
    def event(self, kind: str, t: float, **fields: Any) -> None:
        """Publish a flight event {"event": kind, "t": sim s, ..., "src", "session", "seq", "sig"}
        on flight/events, signed with the run's key (guard.sign_event)."""
        self.declare_event_publisher()
        self._pub_event.publish(self.event_signer.msg(kind, t, **fields))

    def event_subscription(self, callback) -> None:
        """Subscribe flight/events: ``callback(msg)`` gets only the events a process of this run
        signed, each once and in order (a gate of its own: every subscription sees every event);
        a refused one is counted in its gate's ``refused`` and logged, never acted on."""
        gate = guard.EventGate(self._event_key)

        def trusted(msg) -> None:
            why = gate.check(msg.data)
            if why is None:
                callback(msg)
            else:
                self.warn(f"event_{why}", f"refused a flight/events message ({why}): {msg.data[:120]}")
        self.stream_subscription(String, topics.EVENTS, trusted, LATCHED_QOS, timed=False, intra=False)

    def declare_event_publisher(self) -> None:
        """Create the events publisher. Events are few and nodes of every process publish them:
        they go over DDS (also between the nodes of one container), so every subscriber sees all."""
        if self._pub_event is None:
            self._pub_event = self.stream_publisher(String, topics.EVENTS, LATCHED_QOS, intra=False)

    def warn(self, kind: str, text: str, first: int = 5, every: int = 100) -> None:
        """Log the first few warnings of each kind, then every 100th, with the running count
        (not the logger's throttle: that runs on the node clock, which is sim time here)."""
        n = self._warn_counts.get(kind, 0) + 1
        self._warn_counts[kind] = n
        if n <= first or n % every == 0:
            self.get_logger().warning(f"{text} [{kind} #{n}]")

    def report_timing_on_end(self) -> None:
        """Publish this node's compute-time figures as a ``timing`` event when the flight ends."""
        self.declare_event_publisher()
        self.event_subscription(self._on_event_for_timing)

    def _on_event_for_timing(self, msg: String) -> None:
        ev = None if self._timing_reported else end_event(msg)
        if ev is not None:
            self._timing_reported = True
            c = self.tick_timer.summary()
            self.event("timing", ev.get("t", 0.0), node=self.get_name(), compute=c, refused=self.refused_counts())
            self.get_logger().info(f"compute per tick: p50 {c['p50_ms']} ms, p99 {c['p99_ms']} ms, "
                                   f"max {c['max_ms']} ms, mean {c['mean_ms']} ms over {c['n']} ticks")

    def announce_ready(self, exclude: tuple[str, ...] = (topics.EVENTS, topics.START)) -> None:
        """Publish the node's name on flight/ready once each of its DDS subscriptions has matched a
        publisher (local ones are matched by construction). The launcher starts a flight only
        when every node has said so: with every subscription matched, every publisher-subscriber
        pair is (the launcher's own view of the graph can be seconds ahead of what two other
        processes have discovered of each other). A respawned node (``start_after``) comes into
        a running graph, where discovery is not enough: it waits until

        - a message (of the transient-local history) has come on each of its input streams: a
          link from a long-running publisher to a new subscriber sometimes stays silent for
          ~3 s after both sides report the match (seen: a respawned EKF that got no imu and no
          pose for the rest of the flight, with the plant flying on and the controller failing
          safe on every tick);
        - each of its streams has its subscribers matched (``expect_subscribers``, else one): a
          reliable publisher sends only to those it has matched (seen: a respawned EKF matched
          to the recorder but not yet to the controller)."""
        pub = self.create_publisher(String, topics.READY, LATCHED_QOS)
        skip = {self.resolve_topic_name(t) for t in exclude} | {"/parameter_events"}
        state: dict[str, Any] = {}

        def check() -> None:
            if self.bus is not None and not self.bus.finalized:
                return
            subs = [s for s in (*self.subscriptions, *self._batched) if s.topic_name not in skip]
            outs = self._streams_out if self._start_after_ns > 0 else []
            if (all(s.get_publisher_count() >= 1 for s in subs) and self._stream_inputs <= self._heard
                    and all(p.subscribers() >= self._expect_subscribers.get(p.topic, 1) for p in outs)):
                pub.publish(String(data=self.get_name()))
                self.destroy_timer(state["timer"])

        # a steady clock: sim time does not run before the flight starts
        state["timer"] = self.create_timer(0.05, check, clock=Clock(clock_type=ClockType.STEADY_TIME))

    # -- lifecycle hooks of the runner
    #: a node that can finish on its own (the recorder) sets this and answers ``done()``
    finishes = False

    def done(self) -> bool:
        """True once the node has finished its work and its process may end."""
        return False

    # -- work ahead
    def _work_ahead_step(self) -> bool:
        """Override: one bounded step (tens of us) of work that a later input will need, done now;
        -> True when a step was done. It must not change what the node will output."""
        return False

    def has_work_ahead(self) -> bool:
        """True when the node's class overrides ``_work_ahead_step``."""
        return type(self)._work_ahead_step is not FlightNode._work_ahead_step

    def work_ahead(self) -> bool:
        """One step of the node's work ahead, run by the spinner while the process would otherwise
        wait for messages (never inside a callback); its time counts to the tick in progress."""
        t0 = time.perf_counter()
        if not self._work_ahead_step():
            return False
        self.tick_timer.add(None, time.perf_counter() - t0)
        return True

    def close(self) -> None:
        """Release what the node holds (files, threads) before it is destroyed."""
