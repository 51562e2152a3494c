"""Crash-safe rosbag2 writer: a bag of closed segments, readable whatever happens to the writer.

rosbags writes a storage file's index and the bag's metadata.yaml only on close, so a killed
recorder would leave nothing readable. This writer closes a segment file every
``segment_seconds`` (wall) and rewrites metadata.yaml atomically to list every closed segment,
the way ``ros2 bag record --max-bag-duration`` splits a bag. A Ctrl-C or SIGTERM closes the
open segment too. Any rosbag2 reader (rosbags, ros2 bag) opens the result as one bag.

A killed writer used to lose its whole open segment (up to segment_seconds of wall time, several
sim seconds at the graph's speed: the 2.66 s of issue 26): its file had no index and was not
listed in metadata.yaml, so no reader found it, and rosbags keeps up to 1 MiB of it in memory.
Now the open segment reaches its file in MCAP chunks at least every CHUNK_SECONDS (wall) or
CHUNK_BYTES, and what a killed writer (a SIGKILL, its parent's death) leaves is made readable by
``repair_open_segments``, which whoever survives it calls (the recorder's ``BagSink``, the
launcher): the open segment's whole chunks become one more closed segment, rewritten with an index
and in log-time order (messages are logged at their own stamps, not in arrival order, and an
unindexed file reads only in time order), so the bag reads with plain rosbags to the last chunk
that reached the file.

Storage faults (a full disk, a directory made read-only, a file-size limit) end the bag, not the
process: the first OSError abandons the open segment (keeping its whole chunks where the file
can still be cut and closed), leaves metadata.yaml listing every segment closed before the
fault, each still readable, and raises ``BagWriteError`` with one line naming the bag, the
problem and the segments kept; every later write raises it again. ``append_messages`` adds
a closed segment to a finished bag (the launcher's ``end`` event of a run whose plant died).

One file per finished flight: ``finish`` (the normal end: the recorder closed its pipe) merges the
closed segments into one indexed file, lists it in metadata.yaml in place of them and deletes them:
a finished flight is one .mcap and metadata.yaml, which Foxglove and PlotJuggler open directly.
MCAP segments are merged chunk by chunk, the bytes copied as they are (CRCs included) and only the
index and summary written anew (``_concat_mcap``: ~0.1 s for a 20 s flight, nothing during the
flight); segments that do not share their channels (a reopened bag's), or sqlite3 ones, are
rewritten message by message. A bag that did not finish (the writer killed or stopped, a storage
fault) keeps its segments; ``merge_segments`` (``flight-analysis repair``) makes one file of them
afterwards.
"""
from __future__ import annotations

import errno
import os
import shutil
import sqlite3
import struct
import time
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from mcap.exceptions import McapError
from mcap.stream_reader import CRCValidationError
from rosbags.interfaces import Qos
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.metadata import dump_qos_v9, parse_qos
from rosbags.rosbag2.storage_mcap import McapWriter
from rosbags.typesys import Stores, get_typestore

from .bag_defaults import DEFAULT_SEGMENT_SECONDS, DEFAULT_STORAGE
from .mcap_checksums import checksum_chunks

STORAGES = {"mcap": (StoragePlugin.MCAP, ".mcap"), "sqlite3": (StoragePlugin.SQLITE3, ".db3")}
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
# what a full disk, a read-only directory or a file-size limit raises (sqlite3 storage: its own errors)
STORAGE_ERRORS = (OSError, sqlite3.Error)
_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)   # PyYAML is built with libyaml here
_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
#: the open segment's messages go to its file at least this often [wall s] and in chunks of at
#: most this size [bytes]: a killed writer's bag reads to there (repair_open_segments)
CHUNK_SECONDS = 0.1
CHUNK_BYTES = 256 * 1024
_MCAP_MAGIC = b"\x89MCAP0\r\n"
_OPEN_PREFIX = ".open_"
_MERGED = ".merged"   # the one file while it is made (finish, merge_segments), before it replaces the segments


class BagWriteError(OSError):
    """The bag cannot be written any more (one line: bag path, problem, closed segments kept)."""


def kept_segments(n: int) -> str:
    """'closed segments 0..12 kept' for n closed segments listed in metadata.yaml."""
    if n <= 0:
        return "no closed segment kept"
    return "closed segment 0 kept" if n == 1 else f"closed segments 0..{n - 1} kept"


@dataclass
class _Topic:
    name: str
    msgtype: str
    qos: list[Qos]
    count: int = 0


@dataclass
class _Segment:
    path: str
    start_ns: int
    end_ns: int
    count: int
    #: messages per topic (empty for the segments of a reopened bag: their totals are its base counts)
    topics: dict[str, int] = field(default_factory=dict)


@dataclass
class SegmentedBagWriter:
    """Write raw CDR messages to a rosbag2 bag at ``path`` (must not exist).

    storage: 'mcap' (default) or 'sqlite3'. Timestamps are integer nanoseconds.
    segment_seconds <= 0: one segment for the whole bag, closed (indexed) at the end: one file a
    viewer opens directly, crash-safe as long as this writer gets to close it.
    """

    path: Path
    storage: str = DEFAULT_STORAGE
    segment_seconds: float = DEFAULT_SEGMENT_SECONDS
    topics: dict[str, _Topic] = field(default_factory=dict)
    #: string -> string entries for metadata.yaml's custom_data (e.g. the recorder's queue figures)
    custom_data: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.path = Path(self.path)
        if self.storage not in STORAGES:
            raise ValueError(f"unknown bag storage {self.storage!r}; use one of {sorted(STORAGES)}")
        if self.path.exists():
            raise FileExistsError(f"bag {self.path} exists already; not overwriting")
        self._segments: list[_Segment] = []
        self._writer: Writer | None = None
        self._conns: dict[str, object] = {}
        self._seg_start = self._seg_end = None
        self._seg_count = 0
        self._opened_at = 0.0
        self._synced_at = 0.0
        #: per-topic messages of closed segments not in self._segments' own counts (a reopened bag's)
        self._base_counts: dict[str, int] = {}
        self._lazy_connections = False
        #: segments listed in the metadata.yaml on disk (what a reader finds)
        self.published = 0
        #: the one-line reason once a storage fault ended the bag; None while it is healthy
        self.failed: str | None = None
        try:
            self.path.mkdir(parents=True)
            self._write_metadata()
        except STORAGE_ERRORS as exc:
            self._fail(exc, at_start=True)

    def add_topic(self, name: str, msgtype: str, qos: list[Qos] | None = None) -> None:
        """Register a topic (msgtype like 'sensor_msgs/msg/Imu') before writing to it."""
        if name in self.topics:
            return
        if msgtype not in TYPESTORE.types:
            raise ValueError(f"message type {msgtype!r} of topic {name!r} is unknown to the ROS 2 Jazzy typestore")
        self.topics[name] = _Topic(name, msgtype, list(qos or []))
        if self._writer is not None:
            self._add_connection(self.topics[name])

    def write(self, topic: str, t_ns: int, data: bytes) -> None:
        """Append one serialized message; rotates the segment when it is old enough.

        Raises BagWriteError (once the storage failed, on every call) instead of OSError."""
        if topic not in self.topics:
            raise KeyError(f"topic {topic!r} was not added to the bag")
        if self.failed:
            raise BagWriteError(self.failed)
        try:
            if self._writer is None:
                self._open_segment()
            conn = self._conns.get(topic)
            if conn is None:   # a reopened bag's new segment holds only the topics written to it
                conn = self._add_connection(self.topics[topic])
            self._writer.write(conn, int(t_ns), data)
        except STORAGE_ERRORS as exc:
            self._fail(exc)
        self.topics[topic].count += 1
        self._seg_count += 1
        self._seg_start = t_ns if self._seg_start is None else min(self._seg_start, t_ns)
        self._seg_end = t_ns if self._seg_end is None else max(self._seg_end, t_ns)
        now = time.monotonic()
        if 0 < self.segment_seconds <= now - self._opened_at:
            self.flush()
        elif now - self._synced_at >= CHUNK_SECONDS or self._pending_bytes() > CHUNK_BYTES:
            self._sync(now)

    def _pending_bytes(self) -> int:
        storage = self._writer.storage
        return storage.chunk.bio.tell() if isinstance(storage, McapWriter) else 0

    def _sync(self, now: float) -> None:
        """Put the open segment's messages in its file: close the pending MCAP chunk (or commit
        the sqlite3 transaction), so that a killed writer leaves them readable (BagWriteError on a fault)."""
        self._synced_at = now
        storage = self._writer.storage
        try:
            if isinstance(storage, McapWriter):
                if storage.chunk.bio.tell():
                    storage.close_chunk()
                storage.bio.flush()
            else:
                storage.conn.commit()
        except STORAGE_ERRORS as exc:
            self._fail(exc)

    def flush(self) -> None:
        """Close the open segment (if any) and publish it in metadata.yaml (BagWriteError on a fault)."""
        if self.failed:
            raise BagWriteError(self.failed)
        if self._writer is None:
            return
        try:
            self._close_segment()
        except STORAGE_ERRORS as exc:
            self._fail(exc)

    def _close_segment(self) -> None:
        # self._writer stays set until its file is closed, so that a fault here aborts it
        by_topic = self._open_counts()
        self._writer.close()
        self._writer = None
        index = len(self._segments)
        plugin_suffix = STORAGES[self.storage][1]
        name = f"{self.path.name}_{index}{plugin_suffix}"
        tmp_dir = self._tmp_dir(index)
        (tmp_dir / f"{tmp_dir.name}{plugin_suffix}").replace(self.path / name)
        shutil.rmtree(tmp_dir, ignore_errors=True)
        self._segments.append(_Segment(name, self._seg_start or 0, self._seg_end or 0, self._seg_count, by_topic))
        self._write_metadata()

    def _open_counts(self) -> dict[str, int]:
        """Messages per topic in the open segment."""
        counts = self._writer.counts
        return {c.topic: counts.get(c.id, 0) for c in self._writer.connections if counts.get(c.id, 0)}

    def write_metadata(self) -> None:
        """Rewrite metadata.yaml now (e.g. once the topics are added: a bag whose writer is killed
        before its first segment closes still names them). BagWriteError on a fault."""
        if self.failed:
            raise BagWriteError(self.failed)
        try:
            self._write_metadata()
        except STORAGE_ERRORS as exc:
            self._fail(exc)

    def close(self) -> None:
        """Close the open segment, keeping the segments (a bag that did not finish: see ``finish``);
        after a storage fault, nothing more to do (no error)."""
        if not self.failed:
            self.flush()

    def finish(self) -> None:
        """The normal end: close the open segment, then put one indexed file of the whole bag in place
        of its segments (BagWriteError on a fault: the segments stay)."""
        self.flush()
        if self._segments and [s.path for s in self._segments] != [self._one_file_name()]:
            try:
                self._merge()
            except STORAGE_ERRORS as exc:
                (self.path / _MERGED).unlink(missing_ok=True)
                self._fail(exc)

    def _one_file_name(self) -> str:
        """The name of a finished bag's one file: the bag's (bags/x/x.mcap)."""
        return f"{self.path.name}{STORAGES[self.storage][1]}"

    def _merge(self) -> str:
        """Merge the closed segments into one file named for the bag, listed alone in metadata.yaml
        (old files deleted after it is listed) -> its name. One segment is linked, not copied."""
        files = [self.path / seg.path for seg in self._segments]
        tmp = self.path / _MERGED
        tmp.unlink(missing_ok=True)
        if len(files) == 1:
            os.link(files[0], tmp)
            totals = {t.name: t.count for t in self.topics.values() if t.count}
        else:
            totals = _concat_mcap(files, tmp) if self.storage == "mcap" else None
            if totals is None:
                totals = _rewrite(self.path, tmp, self.storage)
        start = min((seg.start_ns for seg in self._segments if seg.count), default=0)
        end = max((seg.end_ns for seg in self._segments if seg.count), default=0)
        name = self._one_file_name()
        tmp.replace(self.path / name)
        old = [seg.path for seg in self._segments if seg.path != name]
        for topic, n in totals.items():
            if topic in self.topics:
                self.topics[topic].count = n
        self._base_counts = {}
        self._segments = [_Segment(name, start, end, sum(totals.values()), totals)]
        self._write_metadata()
        for rel in old:
            (self.path / rel).unlink(missing_ok=True)
        return name

    def _fail(self, exc: Exception, at_start: bool = False) -> None:
        """End the bag on a storage fault: drop the open segment, keep the published ones, raise.
        at_start: the bag could not even be made (no segments to speak of)."""
        if self._writer is not None:
            writer, self._writer = self._writer, None
            try:
                writer.abort()    # closes its file without writing an index: nothing more to write
            except STORAGE_ERRORS:
                pass
        try:
            os.unlink(self.path / "metadata.yaml.tmp")
        except OSError:
            pass
        if not at_start:
            # the open segment's whole chunks stay, as one more closed segment if the storage still
            # takes the few bytes that close it; else it goes (giving some space back)
            try:
                self._adopt_open_segments()
            except STORAGE_ERRORS:
                pass
        shutil.rmtree(self._tmp_dir(len(self._segments)), ignore_errors=True)
        reason = getattr(exc, "strerror", None) or str(exc)
        self.failed = f"cannot write bag {self.path}: {reason}" + ("" if at_start else
                                                                    f" ({kept_segments(self.published)})")
        err = BagWriteError(self.failed)
        err.errno = getattr(exc, "errno", None)
        raise err from None

    @property
    def message_count(self) -> int:
        return sum(t.count for t in self.topics.values())

    def _tmp_dir(self, index: int) -> Path:
        return self.path / f"{_OPEN_PREFIX}{index}"

    @classmethod
    def reopen(cls, path: str | Path) -> "SegmentedBagWriter":
        """A writer that goes on with a closed bag (one no process writes any more): its
        metadata.yaml's segments and topics are kept, what is written goes to new segments."""
        path = Path(path)
        info = read_metadata(path)
        self = cls.__new__(cls)
        self.path, self.storage = path, info.get("storage_identifier", "mcap")
        if self.storage not in STORAGES:
            raise ValueError(f"bag {path}: unknown storage {self.storage!r}")
        self.segment_seconds = 0.0
        self.topics = {}
        for entry in info.get("topics_with_message_count") or []:
            meta = entry["topic_metadata"]
            self.topics[meta["name"]] = _Topic(meta["name"], meta["type"],
                                               parse_qos(meta.get("offered_qos_profiles") or []),
                                               int(entry.get("message_count", 0)))
        self.custom_data = dict(info.get("custom_data") or {})
        files = {f["path"]: f for f in info.get("files") or []}
        self._segments = []
        for rel in info.get("relative_file_paths") or []:
            f = files.get(rel, {})
            start = int((f.get("starting_time") or {}).get("nanoseconds_since_epoch", 0))
            self._segments.append(_Segment(rel, start, start + int((f.get("duration") or {}).get("nanoseconds", 0)),
                                           int(f.get("message_count", 0))))
        self._base_counts = {name: t.count for name, t in self.topics.items()}
        self._lazy_connections = True   # an appended segment stays small: only its own topics' schemas
        self._writer, self._conns = None, {}
        self._seg_start = self._seg_end = None
        self._seg_count = 0
        self._opened_at = self._synced_at = 0.0
        self.published = len(self._segments)
        self.failed = None
        return self

    def _adopt_open_segments(self) -> list[str]:
        """Publish the whole chunks of every open segment a writer left in the bag as closed
        segments (see repair_open_segments); -> their file names."""
        adopted = []
        for tmp in sorted(self.path.glob(f"{_OPEN_PREFIX}*"), key=lambda d: _open_index(d.name)):
            name = f"{self.path.name}_{len(self._segments)}{STORAGES[self.storage][1]}"
            kept = _close_open_segment(tmp, self.path / name, self.storage)
            shutil.rmtree(tmp, ignore_errors=True)
            if kept is None:
                continue
            start, end, counts, types = kept
            for topic in counts:   # a writer killed before its first segment closed had listed no topic
                if topic not in self.topics and types.get(topic) in TYPESTORE.types:
                    self.topics[topic] = _Topic(topic, types[topic], [])
            counts = {t: n for t, n in counts.items() if t in self.topics}
            self._segments.append(_Segment(name, start, end, sum(counts.values()), counts))
            self._write_metadata()
            adopted.append(name)
        return adopted

    def _open_segment(self) -> None:
        plugin = STORAGES[self.storage][0]
        self._writer = Writer(self._tmp_dir(len(self._segments)), version=9, storage_plugin=plugin)
        self._writer.open()
        if isinstance(self._writer.storage, McapWriter):
            checksum_chunks(self._writer.storage)   # a flipped bit is then refused, not read as data
        self._conns = {}
        if not self._lazy_connections:
            for topic in self.topics.values():
                self._add_connection(topic)
        self._seg_start = self._seg_end = None
        self._seg_count = 0
        self._opened_at = self._synced_at = time.monotonic()

    def _add_connection(self, topic: _Topic):
        conn = self._conns[topic.name] = self._writer.add_connection(
            topic.name, topic.msgtype, typestore=TYPESTORE, offered_qos_profiles=topic.qos)
        return conn

    def _write_metadata(self) -> None:
        segs = self._segments
        start = min((s.start_ns for s in segs if s.count), default=0)
        end = max((s.end_ns for s in segs if s.count), default=0)
        # counts in metadata cover closed segments only: that is what a reader will find
        closed = dict(self._base_counts)
        for seg in segs:
            for topic, n in seg.topics.items():
                closed[topic] = closed.get(topic, 0) + n
        info = {
            "version": 9,
            "storage_identifier": self.storage,
            "relative_file_paths": [s.path for s in segs],
            "duration": {"nanoseconds": max(0, end - start)},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": sum(s.count for s in segs),
            "topics_with_message_count": [
                {"topic_metadata": {"name": t.name, "type": t.msgtype, "serialization_format": "cdr",
                                    "offered_qos_profiles": dump_qos_v9(t.qos),
                                    "type_description_hash": TYPESTORE.hash_rihs01(t.msgtype)},
                 "message_count": closed.get(t.name, 0)}
                for t in self.topics.values()],
            "compression_format": "",
            "compression_mode": "",
            "files": [{"path": s.path, "starting_time": {"nanoseconds_since_epoch": s.start_ns},
                       "duration": {"nanoseconds": max(0, s.end_ns - s.start_ns)}, "message_count": s.count}
                      for s in segs],
            "custom_data": dict(self.custom_data) or None,
            "ros_distro": "jazzy",
        }
        # libyaml's emitter: ruamel's pure-Python one took half the writer process's time at
        # every segment close (and grows with the segments listed)
        text = yaml.dump({"rosbag2_bagfile_information": info}, Dumper=_DUMPER, default_flow_style=False,
                         sort_keys=False)
        tmp = self.path / "metadata.yaml.tmp"
        tmp.write_text(text)
        tmp.replace(self.path / "metadata.yaml")
        self.published = len(segs)


def read_metadata(path: Path) -> dict:
    """A bag's metadata.yaml (rosbag2_bagfile_information)."""
    return yaml.load((Path(path) / "metadata.yaml").read_text(), Loader=_LOADER)["rosbag2_bagfile_information"]


def _open_index(name: str) -> int:
    try:
        return int(name[len(_OPEN_PREFIX):])
    except ValueError:
        return 1 << 30


def repair_open_segments(path: str | Path) -> list[str]:
    """Make a bag whose writer was killed readable to its last whole chunk: each open segment
    it left (``.open_N``) is cut after its last whole record, closed with an MCAP footer (a
    sqlite3 one keeps its committed messages) and listed in metadata.yaml as one more segment.
    Call it only once no process writes the bag. -> the segments added (none: nothing was open).
    Raises BagWriteError (one line naming the bag) when the storage refuses even that."""
    path = Path(path)
    (path / _MERGED).unlink(missing_ok=True)   # a merge a kill cut short: the segments still hold it all
    if not any(path.glob(f"{_OPEN_PREFIX}*")) or not (path / "metadata.yaml").is_file():
        return []
    bag = SegmentedBagWriter.reopen(path)
    try:
        return bag._adopt_open_segments()
    except STORAGE_ERRORS as exc:
        raise BagWriteError(f"cannot repair bag {path}: {getattr(exc, 'strerror', None) or exc}") from None


def append_messages(path: str | Path, messages: list[tuple[str, int, bytes]],
                    types: dict[str, str] | None = None) -> str:
    """Add (topic, t_ns, cdr) messages to a closed bag as one more segment (after
    repair_open_segments: a segment left open comes first); ``types``: topic -> msgtype of
    topics the bag may not list yet. -> the new segment's name.
    Raises BagWriteError (one line) when the storage refuses it."""
    path = Path(path)
    repair_open_segments(path)
    bag = SegmentedBagWriter.reopen(path)
    for topic, msgtype in (types or {}).items():
        bag.add_topic(topic, msgtype)
    for topic, t_ns, data in messages:
        bag.write(topic, t_ns, data)
    bag.close()
    if bag.failed:
        raise BagWriteError(bag.failed)
    return bag._segments[-1].path


def merge_segments(path: str | Path) -> str | None:
    """Make a closed bag of several segments (one that did not finish: see the module doc) one file:
    every message of every segment (after ``repair_open_segments``) in one indexed file listed in
    place of the segments. -> its name, or None when the bag is one file already. Call it only once
    no process writes the bag. Raises BagWriteError (one line) when the storage refuses it or a
    segment cannot be read; the segments then stay as they were."""
    path = Path(path)
    repair_open_segments(path)
    bag = SegmentedBagWriter.reopen(path)
    if len(bag._segments) <= 1:
        return None
    try:
        return bag._merge()
    except Exception as exc:   # the storage, or rosbags' reader on a damaged segment: one line
        (path / _MERGED).unlink(missing_ok=True)
        reason = getattr(exc, "strerror", None) or str(exc)
        raise BagWriteError(f"cannot merge bag {path}: {reason}") from None


def _concat_mcap(files: list[Path], dest: Path) -> dict[str, int] | None:
    """MCAP segment files (closed, indexed) -> one file ``dest`` holding all their chunks, copied as
    they are (records, message indexes, CRCs), with a new chunk index, statistics and summary.
    -> messages per topic; None (nothing written) when the files do not share their channels
    and schemas (same ids, same definitions), which the chunks' records rely on."""
    from mcap.data_stream import RecordBuilder
    from mcap.reader import make_reader
    from mcap.records import ChunkIndex, DataEnd, Footer, Header, Opcode, Statistics, SummaryOffset

    summaries = []
    for file in files:
        with open(file, "rb") as f:
            summary = make_reader(f).get_summary()
        if summary is None or summary.statistics is None:
            return None
        summaries.append(summary)
    schemas, channels = {}, {}
    for summary in summaries:
        for sid, sc in summary.schemas.items():
            if schemas.setdefault(sid, sc) != sc:
                return None
        for cid, ch in summary.channels.items():
            if channels.setdefault(cid, ch) != ch:
                return None
    counts: dict[int, int] = {}
    starts, ends, indexes = [], [], []
    with open(dest, "wb") as out:
        out.write(_MCAP_MAGIC)
        head = RecordBuilder()
        Header(profile="ros2", library="flight_analysis.bag_writer (merged rosbags segments)").write(head)
        out.write(head.end())
        for file, summary in zip(files, summaries):
            st = summary.statistics
            for cid, n in st.channel_message_counts.items():
                counts[cid] = counts.get(cid, 0) + n
            if st.message_count:
                starts.append(st.message_start_time)
                ends.append(st.message_end_time)
            with open(file, "rb") as f:
                for ci in summary.chunk_indexes:
                    f.seek(ci.chunk_start_offset)
                    span = f.read(ci.chunk_length + ci.message_index_length)   # the chunk and its indexes
                    shift = out.tell() - ci.chunk_start_offset
                    out.write(span)
                    indexes.append(ChunkIndex(
                        message_start_time=ci.message_start_time, message_end_time=ci.message_end_time,
                        chunk_start_offset=ci.chunk_start_offset + shift, chunk_length=ci.chunk_length,
                        message_index_offsets={c: o + shift for c, o in ci.message_index_offsets.items()},
                        message_index_length=ci.message_index_length, compression=ci.compression,
                        compressed_size=ci.compressed_size, uncompressed_size=ci.uncompressed_size))
        # no "rosbag2" metadata record: the bag's metadata.yaml describes the merged file
        rec = RecordBuilder()
        DataEnd(data_section_crc=0).write(rec)
        out.write(rec.end())
        summary_start = out.tell()
        sb = RecordBuilder()
        groups = []

        def group(opcode, records) -> None:
            begin = sb.count
            for r in records:
                r.write(sb)
            if sb.count > begin:
                groups.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + begin,
                                            group_length=sb.count - begin))

        group(Opcode.SCHEMA, [schemas[k] for k in sorted(schemas)])
        group(Opcode.CHANNEL, [channels[k] for k in sorted(channels)])
        group(Opcode.STATISTICS, [Statistics(
            message_count=sum(counts.values()), schema_count=len(schemas), channel_count=len(channels),
            attachment_count=0, metadata_count=0, chunk_count=len(indexes),
            message_start_time=min(starts, default=0), message_end_time=max(ends, default=0),
            channel_message_counts=dict(sorted(counts.items())))])
        group(Opcode.CHUNK_INDEX, indexes)
        offsets_at = summary_start + sb.count
        for g in groups:
            g.write(sb)
        out.write(sb.end())
        foot = RecordBuilder()
        Footer(summary_start=summary_start, summary_offset_start=offsets_at, summary_crc=0).write(foot)
        out.write(foot.end())
        out.write(_MCAP_MAGIC)
    return {channels[cid].topic: n for cid, n in counts.items() if n}


def _rewrite(bag: Path, dest: Path, storage: str) -> dict[str, int]:
    """Every message of bag (any segments) into one new file ``dest`` through rosbags, in log-time
    order -> messages per topic."""
    from rosbags.rosbag2 import Reader

    out = bag / f"{_MERGED}_bag"
    shutil.rmtree(out, ignore_errors=True)
    totals: dict[str, int] = {}
    writer = Writer(out, version=9, storage_plugin=STORAGES[storage][0])
    writer.open()
    if isinstance(writer.storage, McapWriter):
        checksum_chunks(writer.storage)
    try:
        conns = {}
        with Reader(bag) as reader:
            for c in reader.connections:
                if c.topic not in conns:
                    conns[c.topic] = writer.add_connection(c.topic, c.msgtype, typestore=TYPESTORE,
                                                           offered_qos_profiles=c.ext.offered_qos_profiles)
            for c, t_ns, data in reader.messages():
                writer.write(conns[c.topic], t_ns, data)
                totals[c.topic] = totals.get(c.topic, 0) + 1
        writer.close()
        (out / f"{out.name}{STORAGES[storage][1]}").replace(dest)
    finally:
        shutil.rmtree(out, ignore_errors=True)
    return totals


_REC = struct.Struct("<BQ")            # an MCAP record: opcode, length


def _mcap_scan(data: bytes | memoryview, start: int, end: int, channels: dict[int, tuple[str, str]],
               counts: dict[str, int], span: list[int], top: bool = True) -> int:
    """Walk MCAP records from ``start``; count messages per topic (channels: id -> (topic, type);
    schema names under negative ids), widen span [min, max] log time. -> the offset after the last
    whole record (top level: before a cut one, or the DataEnd of a closed file)."""
    pos = start
    while pos + _REC.size <= end:
        op, length = _REC.unpack_from(data, pos)
        body, nxt = pos + _REC.size, pos + _REC.size + length
        if nxt > end or op == 0x0F:    # cut short, or the data section's end
            break
        if op == 0x03:                 # schema: id u16, name string
            sid, n = struct.unpack_from("<HI", data, body)
            channels[-sid - 1] = ("", bytes(data[body + 6: body + 6 + n]).decode())
        elif op == 0x04:               # channel: id u16, schema u16, topic string
            cid, sid, n = struct.unpack_from("<HHI", data, body)
            channels[cid] = (bytes(data[body + 8: body + 8 + n]).decode(), channels.get(-sid - 1, ("", ""))[1])
        elif op == 0x05:               # message: channel u16, sequence u32, log time u64
            cid, _, t = struct.unpack_from("<HIQ", data, body)
            topic = channels.get(cid, ("", ""))[0]
            counts[topic] = counts.get(topic, 0) + 1
            span[0], span[1] = min(span[0], t), max(span[1], t)
        elif op == 0x06 and top:       # chunk: start, end, size u64, crc u32, compression, records
            (n,) = struct.unpack_from("<I", data, body + 28)
            if bytes(data[body + 32: body + 32 + n]):
                raise ValueError("compressed MCAP chunks are not repaired")
            (size,) = struct.unpack_from("<Q", data, body + 32 + n)
            records = body + 32 + n + 8
            # a chunk is whole only with all its records: count into copies, keep them if so
            c_channels, c_counts, c_span = dict(channels), dict(counts), list(span)
            if records + size > nxt or _mcap_scan(data, records, records + size, c_channels, c_counts,
                                                  c_span, top=False) != records + size:
                break
            channels.update(c_channels)
            counts.update(c_counts)
            span[:] = c_span
        pos = nxt
    return pos


def _close_open_segment(tmp: Path, dest: Path, storage: str
                        ) -> tuple[int, int, dict[str, int], dict[str, str]] | None:
    """Close the segment file a writer left in ``tmp`` as ``dest`` -> (start_ns, end_ns, {topic:
    messages}, {topic: msgtype}), or None when it holds no whole message."""
    suffix = STORAGES[storage][1]
    file = tmp / f"{tmp.name}{suffix}"
    if not file.is_file():
        return None
    if storage == "sqlite3":
        # sqlite rolls a killed writer's transaction back on open: what was committed stays
        con = sqlite3.connect(f"file:{file}", uri=True)
        try:
            rows = con.execute("SELECT topics.name, COUNT(*), MIN(timestamp), MAX(timestamp), topics.type FROM "
                               "messages JOIN topics ON messages.topic_id = topics.id GROUP BY topics.name").fetchall()
            con.commit()
        finally:
            con.close()
        if not rows:
            return None
        file.replace(dest)
        return min(r[2] for r in rows), max(r[3] for r in rows), {r[0]: r[1] for r in rows}, {r[0]: r[4] for r in rows}
    with open(file, "rb") as f:
        data = f.read()
    if len(data) < 8 or data[:8] != _MCAP_MAGIC:
        return None
    closed = data.endswith(_MCAP_MAGIC) and len(data) >= 8 + 37
    limit = len(data)
    while True:
        counts: dict[str, int] = {}
        channels: dict[int, tuple[str, str]] = {}
        span = [2 ** 63 - 1, 0]
        end = _mcap_scan(data, 8, limit, channels, counts, span)
        if not counts:
            return None
        if closed:
            break
        # cut after the last whole record; a footer without summary, which readers take by a scan
        tail = struct.pack("<BQI", 0x0F, 4, 0) + struct.pack("<BQQQI", 0x02, 20, 0, 0, 0) + _MCAP_MAGIC
        try:
            with open(file, "r+b") as f:
                f.truncate(end)
                f.seek(end)
                f.write(tail)
            break
        except OSError as exc:
            if exc.errno not in (errno.EFBIG, errno.ENOSPC):
                raise
            limit = end - 1    # no room for the footer: drop the last whole record, try again
    if not closed:
        try:
            _index_mcap(file)
        except (McapError, CRCValidationError):   # a chunk failing its CRC: keep the file unindexed, its CRCs as written
            file.with_name(file.name + ".indexed").unlink(missing_ok=True)
    file.replace(dest)
    return span[0], span[1], counts, {topic: msgtype for cid, (topic, msgtype) in channels.items() if cid >= 0}


def _index_mcap(file: Path) -> None:
    """Rewrite a cut-and-footed MCAP file (no summary) as an indexed one, messages in log-time
    order: the recorder logs each message at its own stamp, so arrival order is not time order,
    and readers (rosbags) take an unindexed file only in time order. Chunks keep their CRCs."""
    from mcap.records import Channel, Header, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader
    from mcap.writer import CompressionType, Writer as McapFileWriter

    header, schemas, channels, metadata, messages = None, {}, {}, [], []
    with open(file, "rb") as f:
        for record in StreamReader(f, validate_crcs=True).records:
            if isinstance(record, Header):
                header = record
            elif isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
                channels[record.id] = record
            elif isinstance(record, Metadata):
                metadata.append(record)
            elif isinstance(record, Message):
                messages.append(record)
    messages.sort(key=lambda m: m.log_time)
    tmp = file.with_name(file.name + ".indexed")
    with open(tmp, "wb") as out:
        w = McapFileWriter(out, chunk_size=CHUNK_BYTES, compression=CompressionType.NONE)
        w.start(header.profile if header else "ros2", header.library if header else "")
        schema_ids = {sid: w.register_schema(sc.name, sc.encoding, sc.data) for sid, sc in schemas.items()}
        channel_ids = {cid: w.register_channel(ch.topic, ch.message_encoding, schema_ids.get(ch.schema_id, 0),
                                               dict(ch.metadata)) for cid, ch in channels.items()}
        for m in messages:
            w.add_message(channel_ids[m.channel_id], m.log_time, m.data, m.publish_time, m.sequence)
        for md in metadata:
            w.add_metadata(md.name, dict(md.metadata))
        w.finish()
    tmp.replace(file)
