"""ROS-free writer of rosbag2 bags with MCAP storage: ``DIR/metadata.yaml`` and ``DIR/DIR_0.mcap``
(``DIR_1.mcap``, ... when the bag is split).

The file is what rosbag2_storage_mcap writes: profile ``ros2``; one schema per type
(``pkg/msg/Type``, ``ros2msg`` text from :mod:`ff_bag.schema`); one channel per topic
with encoding ``cdr`` and metadata ``offered_qos_profiles`` / ``topic_type_hash``; messages in
chunks with message indexes; at close a ``rosbag2`` metadata record, the summary (schemas,
channels, statistics, chunk and metadata indexes, summary offsets) and the footer.

Unlike rosbag2, the open chunk is also closed and handed to the operating system every
``flush_period`` seconds, so a recorder that is killed outright loses at most that much: every
earlier chunk is complete and :func:`ff_bag.recover.recover` salvages it. For the same
reason schema and channel records go to the file when a topic is added, not (as mcap's C++
writer does) into the chunk of the topic's first message.

Splitting follows rosbag2's ``SequentialWriter``: before a message is written, the current file is
finished and the next one opened (every topic registered again) when the file has reached
``max_bag_size`` bytes or the message is more than ``max_bag_duration`` seconds after the file's first
one; 0 is no splitting. The size counts the open chunk too (rosbag2 counts only what is already in the
file, so its files overshoot by up to a chunk). Each file is a complete MCAP file on its own;
``metadata.yaml`` lists them all when the bag is closed.

>>> import tempfile, pathlib
>>> from ff_bag.reader import BagReader
>>> bag = pathlib.Path(tempfile.mkdtemp()) / "demo"
>>> with BagWriter(bag) as writer:
...     channel = writer.add_topic("/x", "std_msgs/msg/Float64", [], "RIHS01_00")
...     writer.write(channel, log_time=5, publish_time=4, data=b"\\x00\\x01\\x00\\x00" + bytes(8))
>>> [(m.topic, m.log_time) for m in BagReader(bag).messages()]
[('/x', 5)]
"""

import math
import os
import struct
import time
import zlib
from dataclasses import dataclass, replace
from pathlib import Path

import lz4.frame
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    MessageIndex,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

from ff_bag.metadata import NO_MESSAGES_START, BagMetadata, FileInfo, TopicInfo
from ff_bag.qos import QosProfile, profiles_to_yaml
from ff_bag.schema import message_definition

MCAP_MAGIC = b"\x89MCAP0\r\n"
PROFILE = "ros2"
LIBRARY = "ff_bag"
SERIALIZATION_FORMAT = "cdr"
# mcap's McapWriterOptions default, which rosbag2_storage_mcap keeps.
DEFAULT_CHUNK_SIZE = 768 * 1024
DEFAULT_FLUSH_PERIOD = 0.1
# rosbag2_storage_mcap's MCAPStorage::get_minimum_split_file_size(): a smaller max_bagfile_size is refused.
MINIMUM_SPLIT_SIZE = 1024
MAX_SECONDS = (2**63 - 1) / 1e9  # the longest duration in int64 nanoseconds, rosbag2's time type

# mcap's CompressionLevel → the codec's own level (mcap C++ writer's mapping; zstd's fastest
# is ZSTD_minCLevel(), lz4's are frame acceleration levels given as negative levels).
COMPRESSION_LEVELS = {
    "zstd": {"fastest": -131072, "fast": -3, "default": 1, "slow": 3, "slowest": 22},
    "lz4": {"fastest": -65537, "fast": -32768, "default": 0, "slow": 0, "slowest": 0},
}
COMPRESSIONS = ("none", "zstd", "lz4")

_MESSAGE_HEADER = struct.Struct("<BQHIQQ")  # opcode, record length, channel, sequence, log, publish
_MESSAGE_FIELDS_SIZE = 2 + 4 + 8 + 8


@dataclass(frozen=True)
class StorageOptions:
    """MCAP storage settings; the defaults are rosbag2_storage_mcap's (no compression, 768 KiB chunks),
    plus the flush period (``None``: close chunks only when full, as rosbag2 does) and a CRC per chunk, so
    that ``ff play``, ``ff bag info`` and ``ff bag recover`` detect a corrupted one (0.3 ms per 768 KiB).
    ``max_bag_size`` (bytes) and ``max_bag_duration`` (seconds) split the bag as rosbag2's
    ``max_bagfile_size`` / ``max_bagfile_duration`` do; 0 (the default) is one file."""

    compression: str = "none"
    compression_level: str = "default"
    chunk_size: int = DEFAULT_CHUNK_SIZE
    chunk_crc: bool = True
    flush_period: float | None = DEFAULT_FLUSH_PERIOD
    max_bag_size: int = 0
    max_bag_duration: float = 0.0

    def __post_init__(self):
        if self.compression not in COMPRESSIONS:
            raise ValueError(f"compression {self.compression!r} is not one of {', '.join(COMPRESSIONS)}")
        if self.compression_level not in COMPRESSION_LEVELS["zstd"]:
            raise ValueError(
                f"compression level {self.compression_level!r} is not one of"
                f" {', '.join(COMPRESSION_LEVELS['zstd'])}"
            )
        if self.chunk_size <= 0:
            raise ValueError(f"chunk size must be positive, got {self.chunk_size}")
        if self.flush_period is not None and not self.flush_period > 0:
            raise ValueError(f"flush period must be positive seconds or None, got {self.flush_period}")
        size, duration = self.max_bag_size, self.max_bag_duration
        if isinstance(size, bool) or not isinstance(size, int) or size < 0:
            raise ValueError(
                f"max bag size must be a whole number of bytes >= 0 (0: no splitting), got {size!r}"
            )
        if 0 < size < MINIMUM_SPLIT_SIZE:
            raise ValueError(
                f"max bag size must be 0 (no splitting) or at least {MINIMUM_SPLIT_SIZE} bytes"
                f" (rosbag2's minimum for MCAP), got {size}"
            )
        if (
            isinstance(duration, bool)
            or not isinstance(duration, (int, float))
            or not 0 <= duration <= MAX_SECONDS
        ):
            raise ValueError(
                f"max bag duration must be seconds from 0 (no splitting) to {MAX_SECONDS:.3g}, got {duration!r}"
            )


# rosbag2_storage_mcap's storage preset profiles (``--storage-preset-profile``). Its fourth,
# ``fastwrite``, writes no chunks and hence no message index, which this writer always keeps.
STORAGE_PRESETS = {
    "none": StorageOptions(),
    "zstd_fast": StorageOptions(compression="zstd", compression_level="fastest"),
    "zstd_small": StorageOptions(compression="zstd", compression_level="slowest", chunk_size=4 * 1024 * 1024),
}


def storage_options(preset: str = "none", **overrides) -> StorageOptions:
    """A preset with explicit settings laid over it, as rosbag2 overlays a storage config on a preset."""
    if preset not in STORAGE_PRESETS:
        raise ValueError(f"storage preset {preset!r} is not one of {', '.join(STORAGE_PRESETS)}")
    return replace(STORAGE_PRESETS[preset], **overrides)


class BagWriter:
    """Writes one bag directory. Not thread-safe: call it from one thread (the recorder's executor)."""

    def __init__(self, directory, options: StorageOptions | None = None, ros_distro: str | None = None):
        directory = Path(directory)
        if directory.exists() and (not directory.is_dir() or any(directory.iterdir())):
            raise ValueError(f"output {directory} already exists and is not an empty directory")
        directory.mkdir(parents=True, exist_ok=True)
        self.directory = directory
        self.options = options = options or StorageOptions()
        self.ros_distro = ros_distro or os.environ.get("ROS_DISTRO") or "jazzy"
        self._compress = _compressor(options.compression, options.compression_level)
        self._max_size = options.max_bag_size or math.inf
        self._max_duration = round(options.max_bag_duration * 1e9) or math.inf  # ns
        self._schemas: dict[str, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._topics: dict[int, TopicInfo] = {}
        self._files: list[FileInfo] = []  # the finished files, in order
        self._closed = False
        self._open_file()

    @property
    def paths(self) -> list[Path]:
        """Every file of the bag so far; the last one is :attr:`path`, the one being written."""
        return [self.directory / file.path for file in self._files] + ([] if self._closed else [self.path])

    def _open_file(self) -> None:
        """Start ``<bag>_<n>.mcap`` with every topic known so far (what rosbag2 registers again on a split)."""
        self.path = self.directory / f"{self.directory.name}_{len(self._files)}.mcap"
        self._file = open(self.path, "xb")
        self._position = 0
        self._chunk_indexes: list[ChunkIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._channel_counts: dict[int, int] = {}
        self._message_count = 0
        self._start_time = NO_MESSAGES_START
        self._end_time = 0
        self._chunk_count = 0
        self._reset_chunk()
        self._next_flush = self._flush_deadline()
        self._emit(MCAP_MAGIC)
        self._emit_record(Header(profile=PROFILE, library=LIBRARY))
        for record in [*self._schemas.values(), *self._channels.values()]:
            self._emit_record(record)
        self._file.flush()  # from the start, a kill leaves a file recognisable as MCAP

    def add_topic(
        self,
        name: str,
        type_name: str,
        offered_qos_profiles: list[QosProfile],
        type_description_hash: str,
        definition: tuple[str, str] | None = None,
    ) -> int:
        """Register a topic and return its channel id for :meth:`write`.

        ``definition`` is ``(encoding, text)`` of the schema; by default it is built from the
        installed interface files, as rosbag2 does.
        """
        self._check_open()
        if any(topic.name == name for topic in self._topics.values()):
            raise ValueError(f"topic {name!r} is already in the bag")
        if type_name not in self._schemas:
            encoding, text = definition or message_definition(type_name)
            schema = Schema(id=len(self._schemas) + 1, name=type_name, encoding=encoding, data=text.encode())
            self._schemas[type_name] = schema
            self._emit_record(schema)
        channel_id = len(self._channels) + 1
        channel = Channel(
            id=channel_id,
            topic=name,
            message_encoding=SERIALIZATION_FORMAT,
            schema_id=self._schemas[type_name].id,
            metadata={
                "offered_qos_profiles": profiles_to_yaml(offered_qos_profiles),
                "topic_type_hash": type_description_hash,
            },
        )
        # Written at once, outside any chunk: a recording killed before this topic's first flushed
        # message still names the topic, its QoS and its type.
        self._emit_record(channel)
        self._file.flush()
        self._channels[channel_id] = channel
        self._topics[channel_id] = TopicInfo(
            name, type_name, list(offered_qos_profiles), type_description_hash
        )
        return channel_id

    def write(
        self, channel_id: int, log_time: int, publish_time: int, data: bytes, sequence: int = 0
    ) -> None:
        """Append one serialized message (times in nanoseconds since the epoch), in the next file when the
        current one is due to be split."""
        if channel_id not in self._topics:
            raise ValueError(f"unknown channel id {channel_id}")
        self._check_open()
        if self._message_count and (
            self._position + len(self._chunk_records) >= self._max_size
            or log_time - self._start_time > self._max_duration
        ):
            self.split()
        offsets = self._chunk_index.setdefault(channel_id, [])
        offsets.append(log_time)
        offsets.append(len(self._chunk_records))
        self._chunk_records += _MESSAGE_HEADER.pack(
            Opcode.MESSAGE, _MESSAGE_FIELDS_SIZE + len(data), channel_id, sequence, log_time, publish_time
        )
        self._chunk_records += data
        self._chunk_start = min(self._chunk_start, log_time)
        self._chunk_end = max(self._chunk_end, log_time)
        self._start_time = min(self._start_time, log_time)
        self._end_time = max(self._end_time, log_time)
        self._channel_counts[channel_id] = self._channel_counts.get(channel_id, 0) + 1
        self._topics[channel_id].message_count += 1
        self._message_count += 1
        if len(self._chunk_records) >= self.options.chunk_size or time.monotonic() >= self._next_flush:
            self.flush()

    def flush(self) -> None:
        """Close the open chunk and hand everything written so far to the operating system."""
        self._check_open()
        if self._chunk_index:
            self._write_chunk()
        self._file.flush()
        self._next_flush = self._flush_deadline()

    def split(self) -> None:
        """Finish the current file and go on in the next one, as rosbag2's ``split_bagfile``; a file that
        holds no message yet is kept instead (a bag never gets an empty file in its middle)."""
        self._check_open()
        if self._message_count:
            self._finish_file()
            self._open_file()

    def close(self) -> BagMetadata:
        """Finish the last file (chunk, metadata, summary, footer) and write ``metadata.yaml`` listing every
        file."""
        self._check_open()
        self._finish_file()
        self._closed = True
        metadata = self._bag_metadata()
        metadata.save(self.directory)
        return metadata

    def __enter__(self) -> "BagWriter":
        return self

    def __exit__(self, *exc_info) -> None:
        if not self._closed:
            self.close()

    def _check_open(self) -> None:
        if self._closed:
            raise ValueError(f"bag {self.directory} is already closed")

    def _flush_deadline(self) -> float:
        period = self.options.flush_period
        return time.monotonic() + period if period is not None else float("inf")

    def _reset_chunk(self) -> None:
        self._chunk_records = bytearray()
        self._chunk_index: dict[int, list[int]] = {}
        self._chunk_start = 2**64 - 1
        self._chunk_end = 0

    def _write_chunk(self) -> None:
        records = bytes(self._chunk_records)
        compression, compressed = self._compress(records)
        chunk = Chunk(
            compression=compression,
            data=compressed,
            message_start_time=self._chunk_start,
            message_end_time=self._chunk_end,
            uncompressed_crc=zlib.crc32(records) if self.options.chunk_crc else 0,
            uncompressed_size=len(records),
        )
        chunk_offset = self._position
        chunk_bytes = _record_bytes(chunk)
        index_offsets = {}
        index_bytes = bytearray()
        for channel_id, flat in self._chunk_index.items():
            index_offsets[channel_id] = chunk_offset + len(chunk_bytes) + len(index_bytes)
            entries = list(zip(flat[0::2], flat[1::2], strict=True))
            index_bytes += _record_bytes(MessageIndex(channel_id=channel_id, records=entries))
        # One write per chunk: a kill lands between complete chunks or truncates the last one.
        self._emit(chunk_bytes + index_bytes)
        self._chunk_indexes.append(
            ChunkIndex(
                message_start_time=chunk.message_start_time,
                message_end_time=chunk.message_end_time,
                chunk_start_offset=chunk_offset,
                chunk_length=len(chunk_bytes),
                message_index_offsets=index_offsets,
                message_index_length=len(index_bytes),
                compression=compression,
                compressed_size=len(compressed),
                uncompressed_size=len(records),
            )
        )
        self._chunk_count += 1
        self._reset_chunk()

    def _finish_file(self) -> None:
        """Close the open chunk, then write the ``rosbag2`` metadata record (the bag as it stands, this
        file included), the summary and the footer; the file joins the finished ones."""
        if self._chunk_index:
            self._write_chunk()
        duration = self._end_time - self._start_time if self._message_count else 0
        self._files.append(FileInfo(self.path.name, self._start_time, duration, self._message_count))
        metadata = self._bag_metadata()
        metadata_record = Metadata(name="rosbag2", metadata={"serialized_metadata": metadata.serialized()})
        metadata_offset = self._position
        metadata_bytes = _record_bytes(metadata_record)
        self._emit(metadata_bytes)
        self._metadata_indexes.append(
            MetadataIndex(offset=metadata_offset, length=len(metadata_bytes), name="rosbag2")
        )
        self._emit_record(DataEnd(data_section_crc=0))
        self._write_summary()
        self._file.close()

    def _write_summary(self) -> None:
        summary_start = self._position
        groups = [
            (Opcode.SCHEMA, list(self._schemas.values())),
            (Opcode.CHANNEL, list(self._channels.values())),
            (Opcode.STATISTICS, [self._statistics()]),
            (Opcode.CHUNK_INDEX, self._chunk_indexes),
            (Opcode.METADATA_INDEX, self._metadata_indexes),
        ]
        summary = bytearray()
        offsets = []
        for opcode, records in groups:
            if not records:
                continue
            group = b"".join(_record_bytes(record) for record in records)
            offsets.append(
                SummaryOffset(
                    group_opcode=opcode, group_start=summary_start + len(summary), group_length=len(group)
                )
            )
            summary += group
        summary_offset_start = summary_start + len(summary)
        for offset in offsets:
            summary += _record_bytes(offset)
        footer_prefix = struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4, summary_start, summary_offset_start)
        summary_crc = zlib.crc32(footer_prefix, zlib.crc32(summary))
        self._emit(bytes(summary))
        self._emit_record(
            Footer(
                summary_start=summary_start,
                summary_offset_start=summary_offset_start,
                summary_crc=summary_crc,
            )
        )
        self._emit(MCAP_MAGIC)

    def _statistics(self) -> Statistics:
        return Statistics(
            message_count=self._message_count,
            schema_count=len(self._schemas),
            channel_count=len(self._channels),
            attachment_count=0,
            metadata_count=len(self._metadata_indexes),
            chunk_count=self._chunk_count,
            message_start_time=self._start_time if self._message_count else 0,
            message_end_time=self._end_time,
            channel_message_counts=dict(self._channel_counts),
        )

    def _bag_metadata(self) -> BagMetadata:
        """The bag made of the finished files."""
        topics = [replace(topic) for topic in self._topics.values()]
        return BagMetadata.from_files(list(self._files), topics, ros_distro=self.ros_distro)

    def _emit(self, data: bytes) -> None:
        self._file.write(data)
        self._position += len(data)

    def _emit_record(self, record) -> None:
        self._emit(_record_bytes(record))


def _record_bytes(record) -> bytes:
    builder = RecordBuilder()
    record.write(builder)
    return builder.end()


def _compressor(compression: str, level_name: str):
    """``records -> (mcap compression name, compressed records)`` for a chunk."""
    if compression == "zstd":
        zstd = zstandard.ZstdCompressor(level=COMPRESSION_LEVELS["zstd"][level_name])
        return lambda records: ("zstd", zstd.compress(records))
    if compression == "lz4":
        level = COMPRESSION_LEVELS["lz4"][level_name]
        return lambda records: ("lz4", lz4.frame.compress(records, compression_level=level))
    return lambda records: ("", records)
