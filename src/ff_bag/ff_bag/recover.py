"""Rebuild a complete bag from an MCAP file whose writer was killed (no summary, no footer, perhaps a
half-written last chunk) or that was damaged: every readable record is rewritten with its schemas,
channels (QoS, type hash) and times. A bag directory (a split recording: ``<bag>_0.mcap``,
``<bag>_1.mcap``, ..., of which a killed recorder leaves every file complete but the last and no
``metadata.yaml``) is rebuilt file by file into a bag of as many files.

The file is walked record by record along its framing (opcode, length), each record parsed on its own
(chunks decompressed and checked against their CRC): a record that cannot be read (a flipped byte in a
chunk, a corrupt frame) is skipped and reported, and the walk goes on with the next one. It ends at the
last complete record (a record whose announced length runs past the end of the file is a cut-off last
write), or where the framing itself is lost (a length field that is damaged: the next record does not start
with a known opcode), which is reported too.
"""

import io
import re
import shutil
import struct
from dataclasses import dataclass
from pathlib import Path

from mcap.exceptions import EndOfFile
from mcap.opcode import Opcode
from mcap.records import Channel, Footer, Header, Message, Schema
from mcap.stream_reader import StreamReader

from ff_bag.metadata import BagMetadata
from ff_bag.qos import profiles_from_yaml
from ff_bag.reader import CORRUPTION, MAX_CHUNK_BYTES, error_reason
from ff_bag.writer import MCAP_MAGIC, BagWriter, StorageOptions

_RECORD_PREFIX = struct.Struct("<BQ")  # opcode, record length
_OPCODES = frozenset(int(opcode) for opcode in Opcode)
_CHUNK_UNCOMPRESSED_SIZE = struct.Struct("<Q")  # after the chunk's two times (16 bytes)


@dataclass(frozen=True)
class FileRecovery:
    """One source file: ``complete`` when it already had its footer, ``stopped_at`` where its walk ended,
    ``messages`` how many were salvaged from it."""

    name: str
    complete: bool
    stopped_at: str
    messages: int


@dataclass(frozen=True)
class RecoveryReport:
    """What :func:`recover` salvaged, per source file; ``skipped`` names each unreadable record (or file)
    that was passed over."""

    metadata: BagMetadata
    files: tuple[FileRecovery, ...]
    skipped: tuple[str, ...] = ()

    @property
    def complete(self) -> bool:
        """True when every source file already had its footer."""
        return all(file.complete for file in self.files)

    @property
    def stopped_at(self) -> str:
        """Where the walk of the last source file ended."""
        return self.files[-1].stopped_at


def recover(source, destination, options: StorageOptions | None = None) -> RecoveryReport:
    """Write every readable message of ``source`` into the new bag ``destination``: of the MCAP file
    ``source``, or of each file of the bag directory ``source`` in their order, one file of the new bag per
    file read."""
    source = Path(source)
    if source.is_dir():
        files = split_files(source)
    elif source.is_file():
        files = [source]
    else:
        raise ValueError(f"no MCAP file or bag directory at {source}")
    writer = BagWriter(destination, options or StorageOptions())
    topic_ids: dict[str, int] = {}
    skipped: list[str] = []
    recovered: list[FileRecovery] = []
    try:
        for file in files:
            try:
                recovered.append(_recover_file(file, writer, topic_ids, skipped))
            except _NotMcap as error:
                if source.is_file():
                    raise
                skipped.append(str(error))  # a directory's other files are still worth having
        if not recovered:
            raise ValueError(f"{source} holds no readable MCAP file")
    except ValueError:
        writer.close()
        shutil.rmtree(destination)
        raise
    metadata = writer.close()
    return RecoveryReport(metadata, tuple(recovered), tuple(skipped))


def split_files(directory: Path) -> list[Path]:
    """The MCAP files of a bag directory in their order: ``<name>_<n>.mcap`` by ``n``, as rosbag2 names
    them (the directory may have been renamed since, so ``<name>`` is not checked)."""
    numbered = sorted(
        (int(match.group(1)), path.name, path)
        for path in directory.iterdir()
        if path.is_file() and (match := _SPLIT_FILE.fullmatch(path.name))
    )
    if not numbered:
        raise ValueError(f"{directory} holds no <bag>_<n>.mcap file")
    return [path for _, _, path in numbered]


_SPLIT_FILE = re.compile(r".*_(\d+)\.mcap")


class _NotMcap(ValueError):
    """A file that does not start as an MCAP file does (magic, then a header record)."""


def _recover_file(
    file: Path, writer: BagWriter, topic_ids: dict[str, int], skipped: list[str]
) -> FileRecovery:
    """Walk ``file`` into ``writer``; ``topic_ids`` maps the topics already in the new bag to their channel
    ids (a channel id is the file's own: each file of a split bag has its channel records)."""
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    new_channel_ids: dict[int, int] = {}
    complete, messages = False, 0
    with open(file, "rb") as stream:
        if stream.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise _NotMcap(f"{file} is not an MCAP file (no MCAP magic at its start)")
        size = stream.seek(0, io.SEEK_END)
        walk = _records(stream, size, skipped, file.name)
        if not walk.header():
            raise _NotMcap(f"{file} has no readable MCAP header")
        for record in walk:
            if isinstance(record, Schema):
                schemas.setdefault(record.id, record)
            elif isinstance(record, Channel):
                channels.setdefault(record.id, record)
            elif isinstance(record, Message):
                if record.channel_id not in new_channel_ids:
                    new_channel_ids[record.channel_id] = _add_channel(
                        writer, channels, schemas, record.channel_id, topic_ids
                    )
                if not messages:
                    writer.split()  # this file's messages in a file of their own (a no-op for the first)
                writer.write(
                    new_channel_ids[record.channel_id],
                    record.log_time,
                    record.publish_time,
                    record.data,
                    record.sequence,
                )
                messages += 1
            elif isinstance(record, Footer):
                complete = True
    # Topics recorded without messages still belong in the bag.
    for channel_id in sorted(channels.keys() - new_channel_ids.keys()):
        _add_channel(writer, channels, schemas, channel_id, topic_ids)
    return FileRecovery(file.name, complete, walk.stopped_at, messages)


class _records:
    """The records of ``file`` after its magic, in order, along the framing; unreadable ones are appended
    to ``skipped`` (with their offset and reason) and passed over. ``stopped_at`` says where the walk ended."""

    def __init__(self, file, size: int, skipped: list[str], name: str):
        self.file, self.size, self.skipped, self.name = file, size, skipped, name
        self.offset = len(MCAP_MAGIC)
        self.stopped_at = "end of file"
        self._pending: list = []

    def header(self) -> bool:
        """Read the first record: True if it is a readable MCAP header."""
        self.file.seek(self.offset)
        prefix = self.file.read(_RECORD_PREFIX.size)
        if len(prefix) < _RECORD_PREFIX.size or prefix[0] != Opcode.HEADER or not self._advance():
            return False
        return bool(self._pending) and isinstance(self._pending.pop(0), Header)

    def __iter__(self):
        return self

    def __next__(self):
        while not self._pending:
            if not self._advance():
                raise StopIteration
        return self._pending.pop(0)

    def _advance(self) -> bool:
        """Parse the next top-level record into ``_pending``; False once the walk is over."""
        offset, size = self.offset, self.size
        if offset + _RECORD_PREFIX.size > size:
            if offset != size and size - offset != len(MCAP_MAGIC):
                self.stopped_at = "end of the last complete record"
            return False
        self.file.seek(offset)
        opcode, length = _RECORD_PREFIX.unpack(self.file.read(_RECORD_PREFIX.size))
        if opcode not in _OPCODES:
            self.stopped_at = (
                f"offset {offset}: no record starts there (opcode {opcode}): the framing is lost"
            )
            return False
        end = offset + _RECORD_PREFIX.size + length
        if end > size:
            self.stopped_at = "end of the last complete record"
            return False
        self.file.seek(offset)
        data = self.file.read(end - offset)
        self.offset = end
        try:
            self._pending = _parse(opcode, data)
        except CORRUPTION as error:
            self.skipped.append(
                f"{Opcode(opcode).name} record at offset {offset} of {self.name}: {error_reason(error)}"
            )
        return True


def _parse(opcode: int, data: bytes) -> list:
    """The records one top-level record holds (a chunk's, decompressed and CRC-checked)."""
    if opcode == Opcode.CHUNK:
        (uncompressed,) = _CHUNK_UNCOMPRESSED_SIZE.unpack_from(data, _RECORD_PREFIX.size + 16)
        if uncompressed > MAX_CHUNK_BYTES:
            raise ValueError(f"chunk claims {uncompressed} bytes uncompressed; at most {MAX_CHUNK_BYTES}")
    records = []
    reader = StreamReader(io.BytesIO(data), skip_magic=True, validate_crcs=True, record_size_limit=len(data))
    try:
        for record in reader.records:
            records.append(record)
    except EndOfFile:
        pass  # the one record was read; after a footer, mcap looks for the closing magic
    return records


def _add_channel(writer: BagWriter, channels: dict, schemas: dict, channel_id: int, topic_ids: dict) -> int:
    """The new bag's channel id for the file's ``channel_id`` (its topic added to the bag the first time)."""
    channel = channels.get(channel_id)
    if channel is None:
        raise ValueError(f"message on channel {channel_id} comes before that channel's record")
    if channel.topic in topic_ids:
        return topic_ids[channel.topic]
    schema = schemas.get(channel.schema_id)
    if schema is None:
        raise ValueError(f"channel {channel.topic!r} refers to schema {channel.schema_id}, which is missing")
    topic_ids[channel.topic] = writer.add_topic(
        channel.topic,
        schema.name,
        profiles_from_yaml(channel.metadata.get("offered_qos_profiles")),
        channel.metadata.get("topic_type_hash", ""),
        definition=(schema.encoding, schema.data.decode()),
    )
    return topic_ids[channel.topic]
