"""MCAP chunks written with their CRC-32.

rosbags' MCAP writer leaves every chunk's ``uncompressed_crc`` at 0, which the MCAP spec reads as
"no checksum": a bit flipped on disk then decodes as a plausible value and enters every figure of
the flight. With the checksum, rosbags' reader and the ``mcap`` stream reader (validate_crcs) both
refuse the damaged chunk, and flight_analysis reads around it, naming the segment.
"""
from __future__ import annotations

import struct
import zlib

from rosbags.rosbag2.storage_mcap import McapWriter

#: bytes from a chunk record's start to its uncompressed_crc field (MCAP spec: opcode u8, record
#: length u64, message_start_time u64, message_end_time u64, uncompressed_size u64, then the CRC)
CRC_OFFSET = 1 + 8 + 8 + 8 + 8


def checksum_chunks(storage: McapWriter) -> None:
    """Make ``storage`` write each chunk's CRC-32 (of its uncompressed records) into the chunk."""
    close_chunk = storage.close_chunk

    def close_chunk_with_crc() -> None:
        crc = zlib.crc32(storage.chunk.bio.getbuffer())
        start = storage.bio.tell()
        close_chunk()
        if crc:   # (0 means "none" in MCAP; a chunk whose CRC is 0 stays unchecked, 1 in 2^32)
            end = storage.bio.tell()
            storage.bio.seek(start + CRC_OFFSET)
            storage.bio.write(struct.pack("<I", crc))
            storage.bio.seek(end)

    storage.close_chunk = close_chunk_with_crc
