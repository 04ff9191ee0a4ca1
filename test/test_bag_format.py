"""The ROS-free bag core against rosbag2's format and independent readers: QoS strings, metadata,
schema text and type hashes, storage presets, flushing, recovery of cut-off files, bag info."""

import random
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import example, given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosidl_parser.definition import Message
from rosidl_parser.parser import parse_idl_string

from ff_bag.info import format_info
from ff_bag.metadata import BagMetadata
from ff_bag.qos import (
    DURABILITY,
    HISTORY,
    INFINITE,
    LIVELINESS,
    RELIABILITY,
    QosProfile,
    profiles_from_yaml,
    profiles_to_yaml,
    publisher_for_recorded,
    subscription_for_offers,
)
from ff_bag.reader import BagReader
from ff_bag.recover import recover
from ff_bag.schema import DELIMITER_RULE, interface_file, message_definition, type_description_hash
from ff_bag.topics import TopicSelection, parse_remaps
from ff_bag.writer import BagWriter, StorageOptions, storage_options
from ff_bag.yaml_style import dump
from test_bag_support import SUITE_TYPES, TOOL

JOINT_STATE = "sensor_msgs/msg/JointState"
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
LIVE_OFFER = QosProfile(
    history="unknown",
    depth=0,
    reliability="reliable",
    durability="transient_local",
    deadline=INFINITE,
    lifespan=INFINITE,
    liveliness="automatic",
    liveliness_lease_duration=INFINITE,
)


def joint_state_bytes(index: int) -> bytes:
    """CDR from rosbags' serializer (rclpy's pads a trailing empty float64[] in a way rosbags rejects)."""
    types = TYPESTORE.types
    message = types[JOINT_STATE](
        header=types["std_msgs/msg/Header"](
            stamp=types["builtin_interfaces/msg/Time"](sec=index, nanosec=0), frame_id=""
        ),
        name=[f"joint_{i}" for i in range(7)],
        position=np.full(7, float(index)),
        velocity=np.full(7, 0.5),
        effort=np.zeros(0),
    )
    return bytes(TYPESTORE.serialize_cdr(message, JOINT_STATE))


def write_joint_states(directory, count, options=None, start=10**18, step=10**6):
    """``count`` JointStates on /js at ``step`` ns; returns the (log time, bytes) written."""
    written = []
    with BagWriter(directory, options or StorageOptions(flush_period=None)) as writer:
        channel = writer.add_topic("/js", JOINT_STATE, [LIVE_OFFER], type_description_hash(JOINT_STATE))
        for i in range(count):
            written.append((start + i * step, joint_state_bytes(i)))
            writer.write(channel, written[-1][0], written[-1][0] - 1000, written[-1][1])
    return written


# --- QoS --------------------------------------------------------------------------------------


def test_qos_string_is_the_yaml_rosbag2_writes_on_the_channel():
    # rosbag2_storage's convert<Rosbag2QoS>::encode, emitted by yaml-cpp (metadata version 9).
    expected = "\n".join(
        [
            "- history: unknown",
            "  depth: 0",
            "  reliability: reliable",
            "  durability: transient_local",
            "  deadline:",
            "    sec: 9223372036",
            "    nsec: 854775807",
            "  lifespan:",
            "    sec: 9223372036",
            "    nsec: 854775807",
            "  liveliness: automatic",
            "  liveliness_lease_duration:",
            "    sec: 9223372036",
            "    nsec: 854775807",
            "  avoid_ros_namespace_conventions: false",
        ]
    )
    assert profiles_to_yaml([LIVE_OFFER]) == expected
    assert profiles_to_yaml([LIVE_OFFER, LIVE_OFFER]) == expected + "\n" + expected
    assert profiles_to_yaml([]) == "[]"


profiles = st.builds(
    QosProfile,
    history=st.sampled_from(HISTORY),
    depth=st.integers(0, 10_000),
    reliability=st.sampled_from(RELIABILITY),
    durability=st.sampled_from(DURABILITY),
    deadline=st.tuples(st.integers(0, 2**33), st.integers(0, 999_999_999)),
    lifespan=st.tuples(st.integers(0, 2**33), st.integers(0, 999_999_999)),
    liveliness=st.sampled_from(LIVELINESS),
    liveliness_lease_duration=st.tuples(st.integers(0, 2**33), st.integers(0, 999_999_999)),
    avoid_ros_namespace_conventions=st.booleans(),
)


@settings(max_examples=60, deadline=None)
@given(st.lists(profiles, max_size=3))
def test_qos_profiles_survive_the_channel_string(offers):
    assert profiles_from_yaml(profiles_to_yaml(offers)) == offers
    assert profiles_from_yaml(yaml.safe_load(profiles_to_yaml(offers))) == offers


def test_qos_of_older_bags_with_policy_numbers_and_foxy_infinity():
    # As rosbag2's own v4 test bags store it (rosbag2_cpp reindex test resources).
    old = (
        "- history: 3\n  depth: 0\n  reliability: 1\n  durability: 2\n  deadline:\n    sec: 2147483647\n"
        "    nsec: 4294967295\n  lifespan:\n    sec: 10\n    nsec: 0\n  liveliness: 1\n"
        "  liveliness_lease_duration:\n    sec: 2147483647\n    nsec: 4294967295\n"
        "  avoid_ros_namespace_conventions: false"
    )
    (profile,) = profiles_from_yaml(old)
    assert (profile.history, profile.reliability, profile.durability, profile.liveliness) == (
        "unknown",
        "reliable",
        "volatile",
        "automatic",
    )
    assert profile.deadline == INFINITE and profile.liveliness_lease_duration == INFINITE
    assert profile.lifespan == (10, 0)


def test_qos_adaptation_follows_rosbag2():
    best_effort = QosProfile(reliability="best_effort", durability="transient_local")
    assert subscription_for_offers([LIVE_OFFER], 7) == QosProfile(depth=7, durability="transient_local")
    mixed = subscription_for_offers([LIVE_OFFER, best_effort], 7)
    assert (mixed.reliability, mixed.durability) == ("best_effort", "transient_local")
    assert subscription_for_offers([LIVE_OFFER, QosProfile()], 7).durability == "volatile"
    recorded = subscription_for_offers([LIVE_OFFER], 0, "keep_all")  # ff record's reader
    assert (recorded.history, recorded.reliability) == ("keep_all", "reliable")
    played = publisher_for_recorded([LIVE_OFFER, LIVE_OFFER], 50)
    assert (played.history, played.depth, played.durability, played.deadline) == (
        "keep_last",
        50,
        "transient_local",
        INFINITE,
    )
    assert publisher_for_recorded([LIVE_OFFER, best_effort], 50) == QosProfile(depth=50)


def test_qos_rejects_unknown_policies():
    with pytest.raises(ValueError, match="reliability"):
        QosProfile(reliability="sometimes")
    with pytest.raises(ValueError, match="malformed"):
        profiles_from_yaml("- history: keep_last")


# --- YAML and metadata.yaml -------------------------------------------------------------------

scalars = st.one_of(st.none(), st.booleans(), st.integers(-(2**63), 2**64), st.text(max_size=12))
trees = st.recursive(
    scalars,
    lambda children: st.one_of(
        st.lists(children, max_size=3),
        st.dictionaries(st.from_regex(r"[a-z_]{1,8}", fullmatch=True), children, max_size=3),
    ),
    max_leaves=12,
)


@settings(max_examples=200, deadline=None)
@given(trees)
@example({"no": None, "y": [{"on": 1}]})  # keys YAML 1.1 reads as booleans (found by this test)
def test_yaml_emitter_output_loads_back_to_the_same_tree(tree):
    assert yaml.safe_load(dump(tree)) == tree


def _rosbags_qos(profile: QosProfile) -> Qos:
    return Qos(
        QosHistory[profile.history.upper()],
        profile.depth,
        QosReliability[profile.reliability.upper()],
        QosDurability[profile.durability.upper()],
        QosTime(*profile.deadline),
        QosTime(*profile.lifespan),
        QosLiveliness[profile.liveliness.upper()],
        QosTime(*profile.liveliness_lease_duration),
        profile.avoid_ros_namespace_conventions,
    )


def test_metadata_yaml_holds_what_the_rosbags_writer_puts_in_a_version_9_bag(tmp_path):
    written = write_joint_states(tmp_path / "ours", 20)
    theirs = tmp_path / "theirs"
    with Writer(theirs, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connection = writer.add_connection(
            "/js", JOINT_STATE, typestore=TYPESTORE, offered_qos_profiles=[_rosbags_qos(LIVE_OFFER)]
        )
        for log_time, data in written:
            writer.write(connection, log_time, data)

    def comparable(directory):
        node = yaml.safe_load((directory / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        for key in ("relative_file_paths", "files", "ros_distro", "custom_data"):
            node.pop(key)  # file names, the writer's name and an empty map differ by design
        return node

    assert comparable(tmp_path / "ours") == comparable(theirs)


def test_metadata_text_round_trips_and_reports_bad_input(tmp_path):
    write_joint_states(tmp_path / "bag", 3)
    text = (tmp_path / "bag" / "metadata.yaml").read_text()
    assert text.startswith("rosbag2_bagfile_information:\n  version: 9\n  storage_identifier: mcap\n")
    assert BagMetadata.from_text(text).to_text() == text
    with pytest.raises(ValueError, match="rosbag2_bagfile_information"):
        BagMetadata.from_text("something: else")
    with pytest.raises(ValueError, match="newer"):
        BagMetadata.from_text(text.replace("version: 9", "version: 10"))
    with pytest.raises(ValueError, match=r"no metadata\.yaml"):
        BagMetadata.load(tmp_path)


# --- schema text ------------------------------------------------------------------------------


@pytest.mark.parametrize("type_name", SUITE_TYPES)
def test_schema_text_is_each_msg_file_once_and_hashes_like_rosidl(type_name):
    encoding, text = message_definition(type_name)
    assert encoding == "ros2msg"
    root, *dependencies = text.split(f"\n{DELIMITER_RULE}\n")
    assert root == interface_file(type_name, ".msg").read_text()
    names = []
    for block in dependencies:
        header, body = block.split("\n", 1)
        assert header.startswith("MSG: ")
        names.append(header[len("MSG: ") :])
        assert body == interface_file(names[-1], ".msg").read_text()
    assert len(names) == len(set(names))
    # rosbags parses the text and recomputes RIHS01; rosidl wrote the reference into the .json.
    typestore = get_typestore(Stores.EMPTY)
    typestore.register(get_types_from_msg(text, type_name))
    assert typestore.hash_rihs01(type_name) == type_description_hash(type_name)


def _fake_package(prefix: Path, package: str, files: dict[str, str]) -> None:
    (prefix / "share" / "ament_index" / "resource_index" / "packages").mkdir(parents=True, exist_ok=True)
    (prefix / "share" / "ament_index" / "resource_index" / "packages" / package).write_text("")
    for name, text in files.items():
        path = prefix / "share" / package / "msg" / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)


def test_types_without_a_msg_file_fall_back_to_idl_as_rosbag2_does(tmp_path, monkeypatch):
    inner = "module fake_msgs {\n  module msg {\n    struct Inner {\n      double value;\n    };\n  };\n};\n"
    outer = (
        '#include "fake_msgs/msg/Inner.idl"\n\nmodule fake_msgs {\n  module msg {\n    struct Outer {\n'
        "      fake_msgs::msg::Inner inner;\n      string label;\n    };\n  };\n};\n"
    )
    _fake_package(tmp_path, "fake_msgs", {"Inner.idl": inner, "Outer.idl": outer})
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(tmp_path))
    encoding, text = message_definition("fake_msgs/msg/Outer")
    rule = DELIMITER_RULE
    assert encoding == "ros2idl"
    assert text == f"{rule}\nIDL: fake_msgs/msg/Outer\n{outer}\n{rule}\nIDL: fake_msgs/msg/Inner\n{inner}"
    parsed = []  # each section is an IDL file rosidl's own parser reads
    for section in text.split(f"{rule}\n")[1:]:
        content = parse_idl_string(section.split("\n", 1)[1])
        parsed += [
            message.structure.namespaced_type.name for message in content.get_elements_of_type(Message)
        ]
    assert parsed == ["Outer", "Inner"]
    with pytest.raises(ValueError, match=r"no \.msg or \.idl"):
        message_definition("fake_msgs/msg/Missing")
    with pytest.raises(ValueError, match="not on AMENT_PREFIX_PATH"):
        message_definition("absent_msgs/msg/Thing")
    with pytest.raises(ValueError, match="not a ROS interface type name"):
        message_definition("no slashes")


# --- writer presets, flushing and the three readers ----------------------------------------------


@pytest.mark.parametrize(
    "preset, overrides, compression",
    [
        ("none", {}, ""),
        ("none", {"compression": "zstd"}, "zstd"),
        ("zstd_fast", {}, "zstd"),
        ("zstd_small", {}, "zstd"),
        ("none", {"compression": "lz4"}, "lz4"),
        ("none", {"compression": "lz4", "compression_level": "fastest"}, "lz4"),
    ],
)
def test_storage_presets_chunk_and_compress_as_configured_and_read_back_everywhere(
    tmp_path, preset, overrides, compression
):
    options = storage_options(preset, flush_period=None, **overrides)
    written = write_joint_states(tmp_path / "bag", 6000, options)
    with open(tmp_path / "bag" / "bag_0.mcap", "rb") as stream:
        chunks = make_reader(stream).get_summary().chunk_indexes
    assert {chunk.compression for chunk in chunks} == {compression}
    largest_record = max(len(data) for _, data in written) + 9 + 22
    for chunk in chunks[:-1]:  # a chunk closes at the first record that reaches the chunk size
        assert options.chunk_size <= chunk.uncompressed_size < options.chunk_size + largest_record
    if compression and options.compression_level != "fastest":  # zstd's fastest level barely compresses
        assert sum(c.compressed_size for c in chunks) < sum(c.uncompressed_size for c in chunks)
    with BagReader(tmp_path / "bag") as reader:
        assert [(m.log_time, m.data) for m in reader.messages()] == written
    with AnyReader([tmp_path / "bag"]) as reader:
        stamps = [reader.deserialize(raw, c.msgtype).header.stamp.sec for c, _, raw in reader.messages()]
    assert stamps == list(range(len(written)))


def _recovered_count(source: Path, destination: Path) -> int:
    """Messages recovered from a copy of ``source`` taken now (as a kill would leave it)."""
    snapshot = destination.with_suffix(".copy.mcap")
    shutil.copyfile(source, snapshot)
    return recover(snapshot, destination).metadata.message_count


def test_flush_hands_complete_chunks_to_the_file_and_the_period_triggers_it(tmp_path):
    never = BagWriter(tmp_path / "never", StorageOptions(flush_period=None))
    channel = never.add_topic("/js", JOINT_STATE, [LIVE_OFFER], type_description_hash(JOINT_STATE))
    for i in range(100):
        never.write(channel, i + 1, i, joint_state_bytes(i))
    assert _recovered_count(never.path, tmp_path / "r1") == 0  # all still in the open chunk
    never.flush()
    for i in range(100, 150):
        never.write(channel, i + 1, i, joint_state_bytes(i))
    assert _recovered_count(never.path, tmp_path / "r2") == 100
    never.close()

    always = BagWriter(tmp_path / "always", StorageOptions(flush_period=1e-9))
    channel = always.add_topic("/js", JOINT_STATE, [LIVE_OFFER], type_description_hash(JOINT_STATE))
    for i in range(37):
        always.write(channel, i + 1, i, joint_state_bytes(i))
    assert _recovered_count(always.path, tmp_path / "r3") == 37
    always.close()


def test_recovering_a_file_cut_anywhere_keeps_exactly_the_chunks_before_the_cut(tmp_path):
    written = write_joint_states(
        tmp_path / "full", 3000, StorageOptions(chunk_size=16 * 1024, flush_period=None)
    )
    source = tmp_path / "full" / "full_0.mcap"
    with open(source, "rb") as stream:
        summary = make_reader(stream).get_summary()
    chunk_ends = sorted(
        (c.chunk_start_offset + c.chunk_length, c.message_end_time) for c in summary.chunk_indexes
    )
    data = source.read_bytes()
    rng = random.Random(7)
    cuts = [end for end, _ in chunk_ends[:3]] + [end - 1 for end, _ in chunk_ends[:3]]
    cuts += rng.sample(range(9, chunk_ends[-1][0]), 20)
    for i, cut in enumerate(cuts):
        truncated = tmp_path / f"cut_{i}.mcap"
        truncated.write_bytes(data[:cut])
        report = recover(truncated, tmp_path / f"recovered_{i}")
        last_complete = max((end_time for end, end_time in chunk_ends if end <= cut), default=None)
        expected = [(t, d) for t, d in written if last_complete is not None and t <= last_complete]
        assert not report.complete
        with BagReader(tmp_path / f"recovered_{i}") as reader:
            assert [(m.log_time, m.data) for m in reader.messages()] == expected, cut
            assert [t.name for t in reader.topics] == ["/js"]  # the topic survives even with no message


def test_recovering_a_complete_file_reproduces_the_bag(tmp_path):
    written = write_joint_states(tmp_path / "full", 500)
    report = recover(tmp_path / "full" / "full_0.mcap", tmp_path / "again")
    assert report.complete
    original = BagMetadata.load(tmp_path / "full")
    assert report.metadata.topics == original.topics
    assert (report.metadata.starting_time, report.metadata.duration) == (
        original.starting_time,
        original.duration,
    )
    with BagReader(tmp_path / "again") as reader:
        assert [(m.log_time, m.publish_time, m.data) for m in reader.messages()] == [
            (t, t - 1000, d) for t, d in written
        ]


def test_bad_input_is_refused_and_leaves_nothing_behind(tmp_path):
    not_mcap = tmp_path / "notes.mcap"
    not_mcap.write_text("hello")
    with pytest.raises(ValueError, match="not an MCAP file"):
        recover(not_mcap, tmp_path / "out")
    assert not (tmp_path / "out").exists()
    write_joint_states(tmp_path / "taken", 2)
    with pytest.raises(ValueError, match="already exists"):
        recover(tmp_path / "taken" / "taken_0.mcap", tmp_path / "taken")
    with pytest.raises(ValueError, match="no bag at"):
        BagReader(tmp_path / "absent")
    with pytest.raises(ValueError, match="compression"):
        StorageOptions(compression="gzip")
    with pytest.raises(ValueError, match="flush period"):
        StorageOptions(flush_period=0)
    with pytest.raises(ValueError, match="storage preset"):
        storage_options("fastest")
    with pytest.raises(ValueError, match="nothing to record"):
        TopicSelection()
    with pytest.raises(ValueError, match="regular expression"):
        TopicSelection(regex="(")
    with pytest.raises(ValueError, match="FROM:=TO"):
        parse_remaps(["/a=/b"])
    with BagWriter(tmp_path / "twice") as writer:
        writer.add_topic("/js", JOINT_STATE, [], type_description_hash(JOINT_STATE))
        with pytest.raises(ValueError, match="already in the bag"):
            writer.add_topic("/js", JOINT_STATE, [], type_description_hash(JOINT_STATE))
        with pytest.raises(ValueError, match="unknown channel"):
            writer.write(9, 0, 0, b"")


def test_topic_selection_matches_whole_names_as_rosbag2():
    selection = TopicSelection(names=("js",), regex="/ff_[a-z]+/.*", exclude=".*/debug")
    assert selection.matches("/js")
    assert selection.matches("/ff_teleop/status")
    assert not selection.matches("/ff_teleop/debug")
    assert not selection.matches("/x/ff_teleop/status")  # a full match, not a search
    everything = TopicSelection(all_topics=True, exclude="/rosout")
    assert everything.matches("/anything") and not everything.matches("/rosout")


# --- bag info ---------------------------------------------------------------------------------


def test_bag_info_reports_times_counts_types_and_qos(tmp_path):
    written = write_joint_states(tmp_path / "info", 250, step=3_000_001)
    first, last = written[0][0], written[-1][0]
    with BagReader(tmp_path / "info") as reader:
        text = format_info(reader, reader.verify())
    lines = text.splitlines()
    assert lines[-1].startswith("Integrity:") and lines[-1].endswith("chunks, every CRC matches")
    assert f"Duration:          {(last - first) // 10**9}.{(last - first) % 10**9:09d}s" in lines
    assert any(
        line.startswith("Start:") and line.endswith(f"({first // 10**9}.{first % 10**9:09d})")
        for line in lines
    )
    assert any(
        line.startswith("End:") and line.endswith(f"({last // 10**9}.{last % 10**9:09d})") for line in lines
    )
    assert "Messages:          250" in lines
    assert (
        f"Topic information: Topic: /js | Type: {JOINT_STATE} | Count: 250 | Serialization Format: cdr"
        in lines
    )
    assert any(
        "QoS: reliability=reliable durability=transient_local" in line and "deadline=infinite" in line
        for line in lines
    )
    cli = subprocess.run([*TOOL, "bag", "info", str(tmp_path / "info")], capture_output=True, text=True)
    assert cli.returncode == 0 and cli.stdout.strip() == text.strip()
    lone = subprocess.run(
        [*TOOL, "bag", "info", str(tmp_path / "info" / "info_0.mcap")], capture_output=True, text=True
    )
    assert "Messages:          250" in lone.stdout and "ROS Distro:        jazzy" in lone.stdout
    missing = subprocess.run(
        [*TOOL, "bag", "info", str(tmp_path / "nothing")], capture_output=True, text=True
    )
    assert missing.returncode == 2 and "no bag at" in missing.stderr


def test_empty_bag_is_valid_for_every_reader(tmp_path):
    with BagWriter(tmp_path / "empty") as writer:
        writer.add_topic("/js", JOINT_STATE, [LIVE_OFFER], type_description_hash(JOINT_STATE))
    with BagReader(tmp_path / "empty") as reader:
        assert reader.message_count == 0 and list(reader.messages()) == []
        assert [topic.message_count for topic in reader.topics] == [0]
        assert "Messages:          0" in format_info(reader).splitlines()
    with AnyReader([tmp_path / "empty"]) as reader:
        assert [c.topic for c in reader.connections] == ["/js"] and list(reader.messages()) == []
