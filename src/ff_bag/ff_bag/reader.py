"""ROS-free reader of rosbag2 MCAP bags: a bag directory (``metadata.yaml`` + ``.mcap`` files) or a
lone ``.mcap`` file. Messages come out serialized (CDR), in log-time order.

Decoding is left to the caller: ``rclpy.serialization.deserialize_message`` in a ROS process,
``mcap_ros2.decoder.DecoderFactory`` or ``rosbags`` anywhere else.

A malformed or corrupted bag (cut short, bytes flipped, a bad ``metadata.yaml``) is a ValueError naming
the file and what is wrong, never another exception; no record is read past the file's end nor decompressed
beyond :data:`MAX_CHUNK_BYTES`, so memory stays bounded. :meth:`BagReader.verify` checks every chunk
against its CRC (``ff bag info`` reports it, ``ff play`` refuses a bag that fails).
"""

import heapq
import io
import struct
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import yaml
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.reader import SeekingReader
from mcap.records import Chunk
from mcap.stream_reader import StreamReader, breakup_chunk

from ff_bag.metadata import NO_MESSAGES_START, BagMetadata, FileInfo, TopicInfo
from ff_bag.qos import profiles_from_yaml

MAX_CHUNK_BYTES = 256 * 2**20
"""The largest uncompressed chunk read (rosbag2 writes 768 KiB to 4 MiB ones); a larger size field is
corruption, refused before anything is allocated."""
CORRUPTION = (
    McapError,
    OSError,
    EOFError,
    struct.error,
    KeyError,
    IndexError,
    TypeError,
    ValueError,
    OverflowError,
    MemoryError,
    zstandard.ZstdError,
    RuntimeError,  # lz4's error for a corrupt frame
    yaml.YAMLError,
)
"""What mcap, the codecs, YAML and the file system raise on a malformed or corrupted file (found by the
generated bags of test_hostile_files.py); each is reported as a ValueError naming the file."""


@dataclass(frozen=True)
class Integrity:
    """What :meth:`BagReader.verify` found: chunks read, those whose writer recorded no CRC, the bad ones."""

    chunks: int
    without_crc: int
    problems: tuple[str, ...]

    @property
    def ok(self) -> bool:
        return not self.problems

    def __str__(self) -> str:
        if self.problems:
            return f"{len(self.problems)} of {self.chunks} chunks corrupted: " + "; ".join(self.problems[:3])
        unchecked = f" ({self.without_crc} without a CRC: not checked)" if self.without_crc else ""
        return f"{self.chunks} chunks, every CRC matches{unchecked}"


@dataclass(frozen=True)
class BagMessage:
    """One recorded message: times in nanoseconds since the epoch, ``data`` serialized CDR."""

    topic: str
    type: str
    log_time: int
    publish_time: int
    data: bytes
    sequence: int = 0


class BagReader:
    """Read a finished bag. ``topics`` and the times come from ``metadata.yaml`` for a directory
    (as ``ros2 bag info`` does) and from the MCAP summary for a lone file."""

    def __init__(self, path):
        path = Path(path)
        if path.is_dir():
            metadata = BagMetadata.load(path)
            if metadata.storage_identifier != "mcap":
                raise ValueError(
                    f"{path} uses storage {metadata.storage_identifier!r}; only mcap is supported"
                )
            # The bag's own directory only: a listed path never leads the reader elsewhere.
            self.files = [path / Path(name).name for name in metadata.relative_file_paths]
        elif path.is_file():
            metadata = None
            self.files = [path]
        else:
            raise ValueError(f"no bag at {path}")
        self.path = path
        self._streams = []
        try:
            for file in self.files:
                self._streams.append(open(file, "rb"))
            self._sizes = [file.stat().st_size for file in self.files]
            self._readers = [
                SeekingReader(stream, validate_crcs=True, record_size_limit=size)
                for stream, size in zip(self._streams, self._sizes, strict=True)
            ]
            self._summaries = [
                _summary_of(reader, file) for reader, file in zip(self._readers, self.files, strict=True)
            ]
            self.metadata = metadata or self._metadata_from_summary()
        except CORRUPTION as error:
            self.close()
            raise ValueError(f"cannot read {path}: {error_reason(error)}") from None
        self.topics: list[TopicInfo] = self.metadata.topics

    @property
    def message_count(self) -> int:
        return self.metadata.message_count

    @property
    def start_time(self) -> int:
        """Log time of the first message (ns); ``2**63 - 1`` for an empty bag, as rosbag2 writes."""
        return self.metadata.starting_time

    @property
    def duration(self) -> int:
        return self.metadata.duration

    @property
    def end_time(self) -> int:
        """Log time of the last message (ns)."""
        return self.start_time + self.duration

    def messages(
        self, topics: Iterable[str] | None = None, start_time: int | None = None, end_time: int | None = None
    ) -> Iterator[BagMessage]:
        """Messages in log-time order, optionally only ``topics`` and log times in [start, end).
        ValueError at a record that cannot be read (chunk CRCs are checked as chunks are read)."""
        topics = None if topics is None else list(topics)
        per_file = [
            self._file_messages(reader, file, topics, start_time, end_time)
            for reader, file in zip(self._readers, self.files, strict=True)
        ]
        yield from heapq.merge(*per_file, key=lambda message: message.log_time)

    def verify(self) -> Integrity:
        """Read every chunk of every file (bounded by the file and :data:`MAX_CHUNK_BYTES`), decompress it
        and check it against its CRC: what a corrupted payload cannot pass. One pass over the files."""
        chunks, without_crc, problems = 0, 0, []
        for stream, size, summary, file in zip(
            self._streams, self._sizes, self._summaries, self.files, strict=True
        ):
            for number, index in enumerate(summary.chunk_indexes, start=1):
                chunks += 1
                try:
                    chunk = _read_chunk(stream, index.chunk_start_offset, index.chunk_length, size)
                    without_crc += chunk.uncompressed_crc == 0
                    breakup_chunk(chunk, validate_crc=True)
                except CORRUPTION as error:
                    problems.append(
                        f"{file.name} chunk {number} at offset {index.chunk_start_offset}: {error_reason(error)}"
                    )
            if not summary.chunk_indexes and summary.statistics.message_count:  # messages outside chunks
                try:
                    stream.seek(0)
                    for _ in StreamReader(stream, validate_crcs=True, record_size_limit=size).records:
                        pass
                except CORRUPTION as error:
                    problems.append(f"{file.name}: {error_reason(error)}")
        return Integrity(chunks, without_crc, tuple(problems))

    def close(self) -> None:
        for stream in self._streams:
            stream.close()

    def __enter__(self) -> "BagReader":
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    @staticmethod
    def _file_messages(reader, file, topics, start_time, end_time) -> Iterator[BagMessage]:
        records = reader.iter_messages(topics=topics, start_time=start_time, end_time=end_time)
        while True:
            try:
                schema, channel, message = next(records)
            except StopIteration:
                return
            except CORRUPTION as error:
                raise ValueError(f"cannot read {file}: {error_reason(error)}") from None
            yield BagMessage(
                topic=channel.topic,
                type=schema.name if schema is not None else "",
                log_time=message.log_time,
                publish_time=message.publish_time,
                data=message.data,
                sequence=message.sequence,
            )

    def _metadata_from_summary(self) -> BagMetadata:
        topics, files = [], []
        for summary, file in zip(self._summaries, self.files, strict=True):
            statistics = summary.statistics
            for channel_id, channel in summary.channels.items():
                schema = summary.schemas.get(channel.schema_id)
                topics.append(
                    TopicInfo(
                        name=channel.topic,
                        type=schema.name if schema is not None else "",
                        offered_qos_profiles=profiles_from_yaml(channel.metadata.get("offered_qos_profiles")),
                        type_description_hash=channel.metadata.get("topic_type_hash", ""),
                        serialization_format=channel.message_encoding,
                        message_count=statistics.channel_message_counts.get(channel_id, 0),
                    )
                )
            count = statistics.message_count
            start = statistics.message_start_time if count else NO_MESSAGES_START
            duration = statistics.message_end_time - start if count else 0
            files.append(FileInfo(file.name, start, duration, count))
        return BagMetadata.from_files(files, topics, ros_distro=self._recorded_ros_distro())

    def _recorded_ros_distro(self) -> str:
        """``ros_distro`` of the ``rosbag2`` metadata record rosbag2 (and our writer) put in the file."""
        for record in self._readers[0].iter_metadata():
            if record.name == "rosbag2" and "serialized_metadata" in record.metadata:
                return BagMetadata.from_node(
                    yaml.safe_load(record.metadata["serialized_metadata"])
                ).ros_distro
        return ""


def _summary_of(reader: SeekingReader, file: Path):
    try:
        summary = reader.get_summary()
    except CORRUPTION:
        summary = None
    if summary is None or summary.statistics is None:
        raise ValueError(
            f"{file} has no readable summary: the recording did not finish or the file is damaged "
            f"(rebuild it with `ff bag recover {file} -o DIR`)"
        )
    return summary


def _read_chunk(stream, offset: int, length: int, file_size: int) -> Chunk:
    """The chunk record at ``offset``, read from its ``length`` bytes only (checked against the file)."""
    if not (0 <= offset and 9 <= length <= file_size - offset):
        raise ValueError(f"chunk index points outside the file (offset {offset}, length {length})")
    stream.seek(offset)
    record = stream.read(length)
    opcode, record_length = struct.unpack_from("<BQ", record)
    if opcode != 0x06 or record_length != length - 9:
        raise ValueError(f"no chunk record at offset {offset}")
    chunk = Chunk.read(ReadDataStream(io.BytesIO(record[9:])))
    if chunk.uncompressed_size > MAX_CHUNK_BYTES:
        raise ValueError(
            f"chunk claims {chunk.uncompressed_size} bytes uncompressed; at most {MAX_CHUNK_BYTES}"
        )
    return chunk


def error_reason(error: BaseException) -> str:
    """An exception as one short line: its type where the message alone is unclear."""
    text = " ".join(str(error).split())[:300]
    return f"{type(error).__name__}: {text}" if text else type(error).__name__
