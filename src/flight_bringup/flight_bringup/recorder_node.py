"""``recorder``: writes every topic of the run to a rosbag2 bag (MCAP by default).

Messages are taken raw (serialized CDR, never deserialized; from DDS all that have come every
5 ms, in their order of arrival, not one wake-up each), logged at their own header stamp (a
/clock at its value, a /tf at its first transform's stamp; a message with no stamp, an event or
plant/applied_cmd, at the sim time of the latest /clock), and sent in batches to a writer process (``bag_sink``), so that writing runs on
another core and never on the tick's path. Nothing is dropped: when the writer falls behind, the
pipe fills and the recorder waits. The figures (messages, batches, the largest batch) go to the
log and to the bag's metadata (custom_data). The bag is crash-safe (see bag_writer): even a
SIGKILLed recorder leaves a bag with everything it had sent. The recorder finishes by itself once
the plant's ``end`` event has arrived and no message has come for ``drain_seconds``, or on
SIGINT/SIGTERM.

Storage faults: a bag that cannot be made (a read-only or full directory) is refused at start
in one line ("recorder: cannot write bag PATH: Permission denied"), before the flight; a
fault during the flight (disk full, directory made read-only, the writer process killed) is
logged once, as one error line naming the bag, the problem and the closed segments kept, and
published as a ``record_failed`` event (reason: that line) on flight/events, on which the
launcher ends the run; the recorder keeps running (dropping what it can no longer write)
until it is stopped.
"""
from __future__ import annotations

import base64
import importlib
import json
import time

from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String

from flight_ros.cdr import leading_stamp_ns, stamp_if_any, stamp_reader, string_data
from flight_ros.container import node_main
from flight_ros.messages import end_event, json_event, stamp_ns
from flight_ros.node import FlightNode
from flight_ros.params import Param
from flight_ros.qos import LATCHED_QOS, STREAM_QOS, bag_qos, qos_for
from quad_model import guard, topics

from .bag_sink import BagSink
from flight_analysis.bag_defaults import DEFAULT_REFUSED_KEPT, DEFAULT_SEGMENT_SECONDS, DEFAULT_STORAGE
from flight_analysis.bag_writer import STORAGES
from .live_sink import LiveSink, banner

#: /clock values kept waiting for a signed plant message of their stamp (and signed stamps kept)
CLOCK_PENDING = 256
# a batch goes to the writer when it holds this many messages or is this old [s]
BATCH_MESSAGES = 512
BATCH_SECONDS = 0.05
#: s of quiet that end a bag once every expected node has reported its timing
TIMING_QUIET = 0.05


def msg_class(msgtype: str):
    """'pkg/msg/Name' -> the rclpy message class."""
    pkg, _, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


class RecorderNode(FlightNode):
    PARAMETERS = {
        "bag": Param("", "the rosbag2 directory to write (must not exist); empty: bags/flight_<date>_<time>"),
        "storage": Param(DEFAULT_STORAGE, "mcap or sqlite3"),
        "topics": Param(list(topics.TYPES), "topics to record: a name of quad_model.topics, or name=pkg/msg/Type"),
        "segment_seconds": Param(DEFAULT_SEGMENT_SECONDS, "s of wall time per closed segment file; 0: one indexed file at the end"),
        "drain_seconds": Param(0.5, "s without messages after the plant's end event before finishing"),
        "expect_timing": Param("", "comma-separated nodes whose timing events, once all in, end the drain "
                                   "after TIMING_QUIET s (set by the launcher); empty: drain_seconds"),
        "refused_kept": Param(DEFAULT_REFUSED_KEPT, "refused stream messages of one topic kept on flight/refused "
                                                    "(a flood is counted, not all kept)"),
        "stop_on_end": Param(True, "finish after the plant's end event (false: run until Ctrl-C)"),
        "live_port": Param(0, "> 0: stream every recorded topic to Foxglove at ws://127.0.0.1:PORT as it "
                              "flies (best-effort, flight_bringup.live_sink); 0: no live view"),
    }
    PUBLISHES = (topics.EVENTS,)
    SUBSCRIBES = tuple(topics.TYPES)
    finishes = True

    def __init__(self):
        super().__init__("recorder")
        P = self.params
        path = P["bag"] or time.strftime("bags/flight_%Y%m%d_%H%M%S")
        storage = P["storage"]
        types = dict(topics.TYPES)
        names = []
        for entry in P["topics"]:   # "name" (a topic of quad_model.topics) or "name=pkg/msg/Type"
            name, _, typ = str(entry).partition("=")
            if typ:
                types[name] = typ
            names.append(name)
        self.drain = P["drain_seconds"]
        self.expect_timing = {n.strip() for n in P["expect_timing"].split(",") if n.strip()}
        self.timing_seen: set[str] = set()
        self.stop_on_end = P["stop_on_end"]
        names = [n for n in names if n not in (topics.EVENTS_REFUSED, topics.STREAMS_REFUSED)]   # ours, added below
        unknown = [n for n in names if n not in types]
        if unknown:
            raise ValueError(f"recorder: no known type for topic(s) {unknown}; known: {sorted(topics.TYPES)} "
                             "(another topic: name=pkg/msg/Type)")
        self.now_ns = 0   # sim time of the latest /clock: the bag's receive time
        self.end_seen_at: float | None = None
        self.last_msg_at = time.monotonic()
        self._batch: list[tuple[str, int, bytes]] = []
        self._batch_at = time.monotonic()
        self.batches = 0
        self.max_batch = 0
        if storage not in STORAGES:
            raise ValueError(f"unknown bag storage {storage!r}; use one of {sorted(STORAGES)}")
        entries = [(self.resolve_topic_name(n), types[n], [bag_qos(qos_for(n))]) for n in names]
        if topics.EVENTS in names:   # refused events are kept apart, for the record, never as events
            self._refused_topic = self.resolve_topic_name(topics.EVENTS_REFUSED)
            entries.append((self._refused_topic, topics.TYPES[topics.EVENTS_REFUSED],
                            [bag_qos(qos_for(topics.EVENTS))]))
        # stream messages the gates refuse (guard.StreamGate: not signed by the run) are kept apart too
        self._streams_refused_topic = self.resolve_topic_name(topics.STREAMS_REFUSED)
        entries.append((self._streams_refused_topic, topics.TYPES[topics.STREAMS_REFUSED],
                        [bag_qos(qos_for(topics.EVENTS))]))
        self._refused_kept: dict[str, int] = {}
        self.refused_cap = int(P["refused_kept"])
        # the live view (optional) first: a port in use is refused (LiveSinkError, one line) before
        # any bag is made; it gets the bag's batches, best-effort (see _flush)
        port = int(P["live_port"])
        if not 0 <= port <= 65535:
            raise ValueError(f"recorder: live_port {port} is not a port (0: no live view, 1..65535)")
        latched = [self.resolve_topic_name(n) for n in names if qos_for(n) is LATCHED_QOS]
        self.live = LiveSink(port, entries, latched) if port else None
        # raises BagSinkError (an OSError, one line) when the bag cannot be made: refused at start
        try:
            self.sink = BagSink(path, storage, float(P["segment_seconds"]), entries)
        except BaseException:
            if self.live is not None:
                self.live.close()
            raise
        if self.live is not None:
            self.get_logger().info(banner(port))
        self._fault_logged = False
        self._events_gate = guard.EventGate(guard.run_key())   # the bag's own check (apart from _on_event's)
        # /clock cannot carry a tag (a bounded type: guard.StreamSigner's trailer would not fit), so
        # over DDS a /clock value is recorded only once a signed message of the plant confirms it
        # (the same stamp): a forged or replayed /clock never reaches the bag or its receive times
        self._clock_topic = self.resolve_topic_name(topics.CLOCK)
        self._clock_pending: dict[int, bytes] = {}   # values not confirmed yet -> their bytes
        self._plant_stamps: dict[int, None] = {}      # recent stamps of signed plant messages (ordered)
        self._clock_last = -1
        self._clock_refused: dict[str, int] = {}
        self._write_clock = None
        confirming = {self.resolve_topic_name(t) for t in (topics.IMU, topics.ROTOR_SPEEDS, topics.GROUND_TRUTH)}
        for (resolved, msgtype, _), name in zip(entries, names):
            stream = name != topics.EVENTS
            write = self._writer_for(resolved, msgtype)
            if name == topics.CLOCK:
                write = self._clock_writer(write)
            elif resolved in confirming:
                write = self._confirming_writer(write)
            elif name == topics.EVENTS:
                write = self._events_writer(write, self._writer_for(self._refused_topic))
            self.stream_subscription(msg_class(msgtype), name, write, qos_for(name), raw=True,
                                     intra=stream, batched=stream)
        # the bag's receive times: sim time, from /clock whether or not /clock is recorded
        # (timed: its stamps give the recorder's work a tick to count to)
        if topics.CLOCK not in names:
            self.stream_subscription(Clock, topics.CLOCK, self._on_clock, STREAM_QOS, batched=True)
        if self.stop_on_end:
            self.event_subscription(self._on_event)   # only the run's events (a forged end or death)
        self.report_timing_on_end()
        self.announce_ready()
        self.get_logger().info(f"recording {len(names)} topics to {path} ({storage}); waiting for their publishers")

    def _on_clock(self, msg: Clock) -> None:
        if not (self._event_key and self._clock_topic in self.dds_topics):   # else: _confirming_writer's
            self.now_ns = stamp_ns(msg.clock)

    def _clock_writer(self, write):
        """The recorded /clock's writer, which also keeps the receive time (one subscription, not two).
        Over DDS in a signed run, a value waits for a signed plant message of the same stamp."""
        self._write_clock = write

        def write_clock(data: bytes) -> None:
            ns = leading_stamp_ns(data)
            if not (self._event_key and self._clock_topic in self.dds_topics):
                self.now_ns = ns
                write(data)
            elif ns <= self._clock_last or ns in self._clock_pending:
                self._refuse_clock("replay", data)
            elif ns in self._plant_stamps:
                self._take_clock(ns, data)
            else:
                self._clock_pending[ns] = data
                if len(self._clock_pending) > CLOCK_PENDING:   # never confirmed: not the plant's
                    old = min(self._clock_pending)
                    self._refuse_clock("off-tick", self._clock_pending.pop(old))
        return write_clock

    def _take_clock(self, ns: int, data: bytes) -> None:
        self._clock_last = ns
        self.now_ns = max(self.now_ns, ns)
        for old in [k for k in self._clock_pending if k < ns]:   # older values nothing confirmed
            self._refuse_clock("off-tick", self._clock_pending.pop(old))
        self._write_clock(data)

    def _refuse_clock(self, reason: str, data: bytes) -> None:
        self._clock_refused[reason] = self._clock_refused.get(reason, 0) + 1
        self.on_refused(self._clock_topic, reason, data)

    def _confirming_writer(self, write):
        """A signed plant stream's writer that also confirms the /clock value of its stamp."""
        stamps, pending = self._plant_stamps, self._clock_pending

        def write_confirming(data: bytes) -> None:
            ns = leading_stamp_ns(data)
            if ns not in stamps and self._clock_topic in self.dds_topics and self._event_key:
                stamps[ns] = None
                self.now_ns = max(self.now_ns, ns)
                if len(stamps) > CLOCK_PENDING:
                    del stamps[next(iter(stamps))]
                clock = pending.pop(ns, None)
                if clock is not None and ns > self._clock_last:
                    self._take_clock(ns, clock)
            write(data)
        return write_confirming

    def refused_counts(self) -> dict[str, dict[str, int]]:
        out = super().refused_counts()
        if self._clock_refused:
            out[self._clock_topic] = dict(self._clock_refused)
        return out

    def _events_writer(self, write, write_refused):
        """flight/events' writer: what the run's processes signed goes to flight/events, anything
        else (unsigned, a bad tag, a replay) to flight/events_refused, counted by reason."""
        def write_event(data: bytes) -> None:
            why = self._events_gate.check(string_data(data))
            if why is None:
                write(data)
            else:
                self.warn(f"event_{why}", f"refused a flight/events message ({why}); recorded apart")
                write_refused(data)
        return write_event

    def on_refused(self, topic: str, reason: str, data: bytes) -> None:
        """A stream message no process of the run signed: into flight/refused (JSON: topic, reason,
        its stamp where it has one, its bytes in base64; the first ``refused_kept`` of a topic), never
        onto its topic, so that no figure reads it; counted by its gate."""
        super().on_refused(topic, reason, data)
        kept = self._refused_kept.get(topic, 0)
        if kept >= self.refused_cap:
            return
        self._refused_kept[topic] = kept + 1
        text = json.dumps({"topic": topic, "reason": reason, "stamp_ns": stamp_if_any(data),
                           "cdr": base64.b64encode(data).decode()})
        self._writer_for(self._streams_refused_topic)(serialize_message(String(data=text)))

    def _writer_for(self, topic: str, msgtype: str = ""):
        """The writer of one topic's CDR bytes into the bag. Log time: the message's own stamp where
        its type has one (every stamped type, /clock, /tf), else the sim time of the latest /clock."""
        batch = self._batch
        own_stamp = stamp_reader(msgtype)

        def write(data: bytes) -> None:
            if self.sink.failed:
                return   # the bag ended on a storage fault (logged once): nothing can be written
            t_ns = own_stamp(data) if own_stamp is not None else None
            batch.append((topic, self.now_ns if t_ns is None else t_ns, data))
            now = time.monotonic()
            self.last_msg_at = now
            if len(batch) >= BATCH_MESSAGES or now - self._batch_at >= BATCH_SECONDS:
                self._flush()
        return write

    def _flush(self) -> None:
        if self._batch:
            self.max_batch = max(self.max_batch, len(self._batch))
            self.batches += 1
            self.sink.send(self._batch)
            if self.live is not None:   # best-effort: dropped (counted) rather than waited for
                self.live.send(self._batch)
            self._batch.clear()
            self._log_fault()
        self._batch_at = time.monotonic()

    def _log_fault(self) -> None:
        """The sink's one line about a storage fault, logged once."""
        if self.sink.failed and not self._fault_logged:
            self._fault_logged = True
            # the logger names the node already: "[recorder]: cannot write bag ..."
            self.get_logger().error(self.sink.failed.removeprefix("recorder: "))
            # for the launcher, which ends the run on it (the bag cannot hold it any more)
            self.event("record_failed", self.now_ns * 1e-9, reason=self.sink.failed.removeprefix("recorder: "))

    def event_seq_into_bag(self, kind: str, **fields) -> None:
        """A signed event of the recorder's written straight into the bag (not published)."""
        msg = self.event_signer.msg(kind, self.now_ns * 1e-9, **fields)
        self._writer_for(self.resolve_topic_name(topics.EVENTS))(serialize_message(msg))

    def _on_event(self, msg: String) -> None:
        if self.end_seen_at is None and end_event(msg) is not None:
            self.end_seen_at = time.monotonic()
        elif '"timing"' in msg.data:
            ev = json_event(msg) or {}
            if ev.get("event") == "timing":
                self.timing_seen.add(str(ev.get("node")))

    def done(self) -> bool:
        # called on every turn of the process's loop: a quiet stream's last batch goes out once old
        now = time.monotonic()
        if now - self._batch_at >= BATCH_SECONDS:
            self._flush()
        if self.end_seen_at is None:
            return False
        # after the end event: each node reports its timing once it has seen the end, after its last
        # message; once every expected report is in, a short quiet spell ends the bag, else (a node
        # gone, or none expected) the streams' drain seconds do
        quiet = now - self.last_msg_at
        if self.expect_timing and self.expect_timing <= self.timing_seen:
            return quiet > TIMING_QUIET
        return quiet > self.drain

    def close(self) -> None:
        refused = self._events_gate.refused
        if refused and not self.sink.failed:   # into the bag itself: the flight has ended, nobody listens
            self.event_seq_into_bag("events_refused", counts=dict(refused))
        for data in self._clock_pending.values():   # never confirmed by the flight's end
            self._refuse_clock("off-tick", data)
        self._clock_pending.clear()
        streams = self.refused_counts()
        if streams and not self.sink.failed:
            self.event_seq_into_bag("streams_refused", counts=streams, kept=dict(self._refused_kept))
        self._flush()
        custom = {"recorder_messages": str(self.sink.sent), "recorder_dropped": "0",
                  "recorder_batches": str(self.batches), "recorder_max_batch": str(self.max_batch)}
        live = ""
        if self.live is not None:
            self.live.close()
            live = f"; {self.live.summary()}"
            custom.update(live_batches=str(self.live.batches), live_dropped=str(self.live.dropped))
        rc = self.sink.close(custom)
        if self.sink.failed:
            self._log_fault()
        elif rc != 0:
            self.get_logger().error(f"cannot write bag {self.sink.path}: the writer process ended "
                                    f"(exit code {rc}); the closed segments are kept")
        else:
            self.get_logger().info(f"bag {self.sink.path}: {self.sink.sent} messages in {self.batches} batches, "
                                   f"none dropped{live}")
            live = ""
        if live:
            self.get_logger().info(live.removeprefix("; "))


def main(args=None) -> int:
    return node_main(RecorderNode, args, "recorder")


if __name__ == "__main__":
    raise SystemExit(main())
