"""A bag's ``metadata.yaml`` (rosbag2 metadata version 9), written and read as rosbag2 Jazzy does.

A bag split into two files, 3 messages from t = 10 ns to 15 ns, then 2 from 20 ns to 21 ns:

>>> topic = TopicInfo("/joint_states", "sensor_msgs/msg/JointState", [], "RIHS01_ab", message_count=5)
>>> files = [FileInfo("run_0.mcap", 10, 5, 3), FileInfo("run_1.mcap", 20, 1, 2)]
>>> meta = BagMetadata.from_files(files, [topic])
>>> meta.relative_file_paths, meta.starting_time, meta.duration, meta.message_count
(['run_0.mcap', 'run_1.mcap'], 10, 11, 5)
>>> BagMetadata.from_text(meta.to_text()) == meta
True
"""

from dataclasses import dataclass, field
from pathlib import Path

import yaml

from ff_bag.qos import QosProfile, profiles_from_yaml, profiles_to_nodes
from ff_bag.yaml_style import dump

METADATA_FILE = "metadata.yaml"
METADATA_VERSION = 9
TOP_LEVEL_KEY = "rosbag2_bagfile_information"
# rosbag2 opens a bag with starting_time = time_point::max(); an empty bag keeps it.
NO_MESSAGES_START = 2**63 - 1


@dataclass
class TopicInfo:
    """A recorded topic: what ``topics_with_message_count`` holds for it."""

    name: str
    type: str
    offered_qos_profiles: list[QosProfile]
    type_description_hash: str
    serialization_format: str = "cdr"
    message_count: int = 0

    def to_node(self) -> dict:
        return {
            "topic_metadata": {
                "name": self.name,
                "type": self.type,
                "serialization_format": self.serialization_format,
                "offered_qos_profiles": profiles_to_nodes(self.offered_qos_profiles),
                "type_description_hash": self.type_description_hash,
            },
            "message_count": self.message_count,
        }

    @classmethod
    def from_node(cls, node: dict) -> "TopicInfo":
        topic = node["topic_metadata"]
        return cls(
            name=_text(topic, "name"),
            type=_text(topic, "type"),
            offered_qos_profiles=profiles_from_yaml(topic.get("offered_qos_profiles")),
            type_description_hash=_text(topic, "type_description_hash", ""),
            serialization_format=_text(topic, "serialization_format"),
            message_count=_count(node, "message_count"),
        )


@dataclass
class FileInfo:
    """One storage file of the bag, as listed under ``files``."""

    path: str
    starting_time: int
    duration: int
    message_count: int

    def to_node(self) -> dict:
        return {
            "path": self.path,
            "starting_time": {"nanoseconds_since_epoch": self.starting_time},
            "duration": {"nanoseconds": self.duration},
            "message_count": self.message_count,
        }

    @classmethod
    def from_node(cls, node: dict) -> "FileInfo":
        return cls(
            path=_text(node, "path"),
            starting_time=_count(node["starting_time"], "nanoseconds_since_epoch"),
            duration=_count(node["duration"], "nanoseconds"),
            message_count=_count(node, "message_count"),
        )


@dataclass
class BagMetadata:
    """Everything ``metadata.yaml`` holds; times in nanoseconds since the epoch."""

    relative_file_paths: list[str]
    starting_time: int
    duration: int
    message_count: int
    topics: list[TopicInfo]
    files: list[FileInfo]
    storage_identifier: str = "mcap"
    compression_format: str = ""
    compression_mode: str = ""
    custom_data: dict[str, str] = field(default_factory=dict)
    ros_distro: str = "jazzy"
    version: int = METADATA_VERSION

    @classmethod
    def from_files(
        cls, files: list[FileInfo], topics: list[TopicInfo], ros_distro: str = "jazzy"
    ) -> "BagMetadata":
        """Metadata of a bag made of ``files`` (in their order), as rosbag2's writer keeps it: the bag starts
        at its earliest message and lasts to its latest (files without messages do not count), the total
        is summed from ``topics``."""
        used = [file for file in files if file.message_count]
        start = min((file.starting_time for file in used), default=NO_MESSAGES_START)
        end = max((file.starting_time + file.duration for file in used), default=start)
        return cls(
            relative_file_paths=[file.path for file in files],
            starting_time=start,
            duration=end - start,
            message_count=sum(topic.message_count for topic in topics),
            topics=topics,
            files=list(files),
            ros_distro=ros_distro,
        )

    def to_node(self) -> dict:
        """The mapping under ``rosbag2_bagfile_information``, keys in rosbag2's order."""
        return {
            "version": self.version,
            "storage_identifier": self.storage_identifier,
            "duration": {"nanoseconds": self.duration},
            "starting_time": {"nanoseconds_since_epoch": self.starting_time},
            "message_count": self.message_count,
            "topics_with_message_count": [topic.to_node() for topic in self.topics],
            "compression_format": self.compression_format,
            "compression_mode": self.compression_mode,
            "relative_file_paths": list(self.relative_file_paths),
            "files": [file.to_node() for file in self.files],
            "custom_data": dict(self.custom_data) or None,
            "ros_distro": self.ros_distro,
        }

    def to_text(self) -> str:
        """The text of ``metadata.yaml``."""
        return dump({TOP_LEVEL_KEY: self.to_node()})

    def serialized(self) -> str:
        """The MCAP ``rosbag2`` metadata record's ``serialized_metadata`` value."""
        return dump(self.to_node())

    @classmethod
    def from_node(cls, node: dict) -> "BagMetadata":
        """ValueError naming what is wrong for anything but a well-formed mapping (every field of its type,
        counts and times non-negative integers, file paths strings)."""
        try:
            version = _count(node, "version")
            if version > METADATA_VERSION:
                raise ValueError(f"rosbag2 metadata version {version} is newer than {METADATA_VERSION}")
            paths = node["relative_file_paths"]
            if not isinstance(paths, list) or not all(isinstance(path, str) and path for path in paths):
                raise ValueError(f"relative_file_paths must be a list of file names, got {_shown(paths)}")
            return cls(
                relative_file_paths=list(paths),
                starting_time=_count(node["starting_time"], "nanoseconds_since_epoch"),
                duration=_count(node["duration"], "nanoseconds"),
                message_count=_count(node, "message_count"),
                topics=[TopicInfo.from_node(topic) for topic in _list(node, "topics_with_message_count")],
                files=[FileInfo.from_node(file) for file in _list(node, "files")],
                storage_identifier=_text(node, "storage_identifier"),
                compression_format=_text(node, "compression_format", ""),
                compression_mode=_text(node, "compression_mode", ""),
                custom_data={str(key): str(value) for key, value in (node.get("custom_data") or {}).items()},
                ros_distro=_text(node, "ros_distro", ""),
                version=version,
            )
        except (KeyError, TypeError, AttributeError) as error:
            raise ValueError(f"malformed rosbag2 metadata: missing or invalid {error}") from None

    @classmethod
    def from_text(cls, text: str) -> "BagMetadata":
        try:
            document = yaml.safe_load(text)  # safe: a python tag is refused, never executed
        except yaml.YAMLError as error:
            raise ValueError(f"malformed rosbag2 metadata: {' '.join(str(error).split())}") from None
        if not isinstance(document, dict) or TOP_LEVEL_KEY not in document:
            raise ValueError(f"not rosbag2 metadata: no {TOP_LEVEL_KEY!r} mapping")
        return cls.from_node(document[TOP_LEVEL_KEY])

    def save(self, directory: Path) -> None:
        """Write ``directory/metadata.yaml`` (via a temporary file, so a reader never sees half of it)."""
        target = Path(directory) / METADATA_FILE
        temporary = target.with_suffix(".yaml.tmp")
        temporary.write_text(self.to_text())
        temporary.replace(target)

    @classmethod
    def load(cls, directory: Path) -> "BagMetadata":
        path = Path(directory) / METADATA_FILE
        if not path.is_file():
            raise ValueError(
                f"{directory} has no {METADATA_FILE}: not a finished bag "
                f"(a recording that was killed can be rebuilt with `ff bag recover {directory} -o NEW_DIR`)"
            )
        try:
            if path.stat().st_size > MAX_METADATA_BYTES:
                raise ValueError(f"larger than {MAX_METADATA_BYTES // 2**20} MiB")
            text = path.read_text()
        except (OSError, ValueError) as error:  # a UnicodeDecodeError is a ValueError
            raise ValueError(f"cannot read {path}: {error}") from None
        return cls.from_text(text)


MAX_METADATA_BYTES = 64 * 2**20
"""The largest metadata.yaml read (a bag of a thousand topics writes about 1 MB)."""


def _count(node: dict, key: str) -> int:
    value = node[key]
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise ValueError(
            f"malformed rosbag2 metadata: {key} must be a non-negative integer, got {_shown(value)}"
        )
    return value


def _text(node: dict, key: str, default: str | None = None) -> str:
    value = node[key] if default is None else node.get(key, default)
    if value is None and default is not None:
        return default
    if not isinstance(value, str):
        raise ValueError(f"malformed rosbag2 metadata: {key} must be a string, got {_shown(value)}")
    return value


def _list(node: dict, key: str) -> list:
    value = node.get(key) or []
    if not isinstance(value, list):
        raise ValueError(f"malformed rosbag2 metadata: {key} must be a list, got {_shown(value)}")
    return value


def _shown(value) -> str:
    """A value as a reason quotes it: its type and the start of its repr (a hostile file must not make the
    message its size)."""
    return f"{type(value).__name__} {repr(value)[:60]}"
