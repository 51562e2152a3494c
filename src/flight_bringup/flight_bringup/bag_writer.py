"""Crash-safe rosbag2 writer: a bag of closed segments, readable whatever happens to the writer.

rosbags writes a storage file's index and the bag's metadata.yaml only on close, so a killed
recorder would leave nothing readable. This writer closes a segment file every
``segment_seconds`` (wall) and rewrites metadata.yaml atomically to list every closed segment,
the way ``ros2 bag record --max-bag-duration`` splits a bag. A Ctrl-C or SIGTERM closes the
open segment too; a SIGKILL loses at most the open segment. Any rosbag2 reader (rosbags,
ros2 bag) opens the result as one bag.

Storage faults (a full disk, a directory made read-only, a file-size limit) end the bag, not the
process: the first OSError abandons the open segment, leaves metadata.yaml as it was (listing
every segment closed before the fault, each still readable) and raises ``BagWriteError`` with
one line naming the bag, the problem and the segments kept; every later write raises it again.
"""
from __future__ import annotations

import os
import shutil
import sqlite3
import time
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from rosbags.interfaces import Qos
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.storage_mcap import McapWriter
from rosbags.rosbag2.metadata import dump_qos_v9
from rosbags.typesys import Stores, get_typestore

from .mcap_checksums import checksum_chunks

STORAGES = {"mcap": (StoragePlugin.MCAP, ".mcap"), "sqlite3": (StoragePlugin.SQLITE3, ".db3")}
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
# what a full disk, a read-only directory or a file-size limit raises (sqlite3 storage: its own errors)
STORAGE_ERRORS = (OSError, sqlite3.Error)
_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)   # PyYAML is built with libyaml here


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


@dataclass
class SegmentedBagWriter:
    """Write raw CDR messages to a rosbag2 bag at ``path`` (must not exist).

    storage: 'mcap' (default) or 'sqlite3'. Timestamps are integer nanoseconds.
    segment_seconds <= 0: one segment for the whole bag, closed (indexed) at the end: one file a
    viewer opens directly, crash-safe as long as this writer gets to close it.
    """

    path: Path
    storage: str = "mcap"
    segment_seconds: float = 1.0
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
            self._writer.write(self._conns[topic], int(t_ns), data)
        except STORAGE_ERRORS as exc:
            self._fail(exc)
        self.topics[topic].count += 1
        self._seg_count += 1
        self._seg_start = t_ns if self._seg_start is None else min(self._seg_start, t_ns)
        self._seg_end = t_ns if self._seg_end is None else max(self._seg_end, t_ns)
        if 0 < self.segment_seconds <= time.monotonic() - self._opened_at:
            self.flush()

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
        self._writer.close()
        self._writer = None
        index = len(self._segments)
        plugin_suffix = STORAGES[self.storage][1]
        name = f"{self.path.name}_{index}{plugin_suffix}"
        tmp_dir = self._tmp_dir(index)
        (tmp_dir / f"{tmp_dir.name}{plugin_suffix}").replace(self.path / name)
        shutil.rmtree(tmp_dir, ignore_errors=True)
        self._segments.append(_Segment(name, self._seg_start or 0, self._seg_end or 0, self._seg_count))
        self._write_metadata()

    def close(self) -> None:
        """Close the open segment; after a storage fault, nothing more to do (no error)."""
        if not self.failed:
            self.flush()

    def _fail(self, exc: Exception, at_start: bool = False) -> None:
        """End the bag on a storage fault: drop the open segment, keep the published ones, raise.
        at_start: the bag could not even be made (no segments to speak of)."""
        if self._writer is not None:
            writer, self._writer = self._writer, None
            try:
                writer.abort()    # closes its file without writing an index: nothing more to write
            except STORAGE_ERRORS:
                pass
        # the half-written segment is not in metadata.yaml; removing it gives some space back
        shutil.rmtree(self._tmp_dir(len(self._segments)), ignore_errors=True)
        try:
            os.unlink(self.path / "metadata.yaml.tmp")
        except OSError:
            pass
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
        return self.path / f".open_{index}"

    def _open_segment(self) -> None:
        plugin = STORAGES[self.storage][0]
        self._writer = Writer(self._tmp_dir(len(self._segments)), version=9, storage_plugin=plugin)
        self._writer.open()
        if isinstance(self._writer.storage, McapWriter):
            checksum_chunks(self._writer.storage)   # a flipped bit is then refused, not read as data
        self._conns = {}
        for topic in self.topics.values():
            self._add_connection(topic)
        self._seg_start = self._seg_end = None
        self._seg_count = 0
        self._opened_at = time.monotonic()

    def _add_connection(self, topic: _Topic) -> None:
        self._conns[topic.name] = self._writer.add_connection(
            topic.name, topic.msgtype, typestore=TYPESTORE, offered_qos_profiles=topic.qos)

    def _write_metadata(self) -> None:
        segs = self._segments
        start = min((s.start_ns for s in segs if s.count), default=0)
        end = max((s.end_ns for s in segs if s.count), default=0)
        # counts in metadata cover closed segments only: that is what a reader will find
        closed = self._closed_counts()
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

    def _closed_counts(self) -> dict[str, int]:
        # per-topic totals minus what sits in the open segment
        if self._writer is None:
            return {t.name: t.count for t in self.topics.values()}
        open_counts = self._writer.counts
        by_topic = {c.topic: open_counts.get(c.id, 0) for c in self._writer.connections}
        return {t.name: t.count - by_topic.get(t.name, 0) for t in self.topics.values()}
