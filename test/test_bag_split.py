"""Split bags (``ff record --max-bag-size / --max-bag-duration``): where the writer splits, computed here
from the messages' sizes and stamps and MCAP's record layout; ``metadata.yaml`` against what the files
hold, read by ``mcap`` and ``rosbags``; ``ff bag info`` totals; reading across files in time order;
``ff bag recover`` of a bag whose last file was cut off; the recorder split while recording and stopped by
SIGINT; bad values refused in one line."""

import math
import random
import signal

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from rclpy.duration import Duration
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
from std_msgs.msg import Float64

from ff_bag.info import format_info
from ff_bag.reader import BagReader
from ff_bag.recover import recover
from ff_bag.schema import type_description_hash
from ff_bag.writer import MINIMUM_SPLIT_SIZE, BagWriter, StorageOptions
from ff_bringup.cli import main as ff_main
from test_bag_support import ros_node, tool, wait_for_subscribers

JOINT_STATE = "sensor_msgs/msg/JointState"
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
MESSAGE_RECORD_OVERHEAD = 1 + 8 + 2 + 4 + 8 + 8  # MCAP spec: opcode, length, channel, sequence, two times
START = 1_700_000_000 * 10**9
# One chunk per file (chunks larger than any file, closed only when a file is): a file's size before a
# message is then the bytes ahead of its chunk plus the message records already in the chunk.
ONE_CHUNK = {"chunk_size": 2**20, "flush_period": None}
ACK_TIMEOUT = Duration(seconds=15.0)


def joint_state(index: int, joints: int) -> bytes:
    """CDR of a JointState with ``joints`` joints (sizes vary), from rosbags' serializer."""
    types = TYPESTORE.types
    message = types[JOINT_STATE](
        header=types["std_msgs/msg/Header"](
            stamp=types["builtin_interfaces/msg/Time"](sec=index, nanosec=0), frame_id="base"
        ),
        name=[f"j{i}" for i in range(joints)],
        position=np.full(joints, float(index)),
        velocity=np.zeros(joints),
        effort=np.zeros(0),
    )
    return bytes(TYPESTORE.serialize_cdr(message, JOINT_STATE))


def write_bag(directory, stream, **options) -> None:
    """``stream``: (topic, log time, bytes) in writing order."""
    with BagWriter(directory, StorageOptions(**options)) as writer:
        channels = {}
        for topic, log_time, data in stream:
            if topic not in channels:
                channels[topic] = writer.add_topic(topic, JOINT_STATE, [], type_description_hash(JOINT_STATE))
            writer.write(channels[topic], log_time, log_time - 7, data)


def random_stream(count: int, seed: int, topics=("/a", "/b")) -> list[tuple[str, int, bytes]]:
    """JointStates of 0-9 joints on ``topics`` at random gaps of 0.1-30 ms."""
    rng = random.Random(seed)
    stream, t = [], START
    for i in range(count):
        t += rng.randint(10**5, 3 * 10**7)
        stream.append((rng.choice(topics), t, joint_state(i, rng.randint(0, 9))))
    return stream


def file_messages(path) -> list[tuple[str, int, bytes]]:
    """One file's messages in file order, read by mcap."""
    with open(path, "rb") as stream:
        return [
            (c.topic, m.log_time, m.data)
            for _, c, m in make_reader(stream).iter_messages(log_time_order=False)
        ]


def chunk_indexes(path) -> list:
    """A file's chunk indexes in file order, read by mcap."""
    with open(path, "rb") as stream:
        return sorted(make_reader(stream).get_summary().chunk_indexes, key=lambda c: c.chunk_start_offset)


def bytes_before_first_chunk(path) -> int:
    return chunk_indexes(path)[0].chunk_start_offset


def metadata_node(directory) -> dict:
    return yaml.safe_load((directory / "metadata.yaml").read_text())["rosbag2_bagfile_information"]


def files_of(directory) -> list:
    return [directory / name for name in metadata_node(directory)["relative_file_paths"]]


def test_size_split_puts_each_message_where_the_rule_computed_from_record_sizes_does(tmp_path):
    max_size = 6000
    stream = random_stream(400, seed=1)
    bag = tmp_path / "by_size"
    write_bag(bag, stream, max_bag_size=max_size, **ONE_CHUNK)
    files = files_of(bag)
    prefix = bytes_before_first_chunk(files[0])  # magic, header, schemas and channels
    # The rule: before a message, the file (prefix + the records already in its chunk) has reached
    # max_size and holds a message: the message opens the next file.
    expected, size = [[]], prefix
    for message in stream:
        if expected[-1] and size >= max_size:
            expected.append([])
            size = prefix
        expected[-1].append(message)
        size += MESSAGE_RECORD_OVERHEAD + len(message[2])
    assert len(expected) > 5
    assert [file.name for file in files] == [f"by_size_{i}.mcap" for i in range(len(expected))]
    assert sorted(p.name for p in bag.iterdir()) == sorted([*(f.name for f in files), "metadata.yaml"])
    for file, messages in zip(files, expected, strict=True):
        assert bytes_before_first_chunk(file) == prefix  # every file registers both topics again
        assert file_messages(file) == messages


def test_duration_split_opens_a_file_once_a_message_is_past_the_files_first_by_more_than_the_limit(tmp_path):
    max_duration = 0.25
    stream = random_stream(300, seed=2)
    bag = tmp_path / "by_duration"
    write_bag(bag, stream, max_bag_duration=max_duration)
    expected = [[]]
    for message in stream:
        if expected[-1] and message[1] - expected[-1][0][1] > max_duration * 1e9:
            expected.append([])
        expected[-1].append(message)
    assert len(expected) > 5
    assert [file_messages(f) for f in files_of(bag)] == expected


def test_with_both_limits_the_first_reached_splits(tmp_path):
    stream = random_stream(300, seed=3)
    max_size, max_duration = 4000, 0.12  # about as many messages per file either way
    bag = tmp_path / "both"
    write_bag(bag, stream, max_bag_size=max_size, max_bag_duration=max_duration, **ONE_CHUNK)
    files = files_of(bag)
    prefix = bytes_before_first_chunk(files[0])
    expected, size = [[]], prefix
    reasons = set()
    for message in stream:
        full = size >= max_size
        late = bool(expected[-1]) and message[1] - expected[-1][0][1] > max_duration * 1e9
        if expected[-1] and (full or late):
            reasons.add("size" if full else "duration")
            expected.append([])
            size = prefix
        expected[-1].append(message)
        size += MESSAGE_RECORD_OVERHEAD + len(message[2])
    assert reasons == {"size", "duration"}  # both rules were exercised
    assert [file_messages(f) for f in files] == expected


def test_metadata_lists_every_file_as_rosbags_and_mcap_read_them_and_info_sums_them(tmp_path):
    stream = random_stream(500, seed=4)
    bag = tmp_path / "listed"
    write_bag(bag, stream, max_bag_size=8192)
    node = metadata_node(bag)
    files = files_of(bag)
    assert len(files) > 3 and node["version"] == 9
    assert [entry["path"] for entry in node["files"]] == node["relative_file_paths"]
    for entry, file in zip(node["files"], files, strict=True):
        with AnyReader([file]) as reader:  # rosbags on the lone file
            times = [t for _, t, _ in reader.messages()]
        assert entry["message_count"] == len(times) == len(file_messages(file)) > 0
        assert entry["starting_time"]["nanoseconds_since_epoch"] == min(times)
        assert entry["duration"]["nanoseconds"] == max(times) - min(times)
    all_times = [t for _, t, _ in stream]
    assert node["message_count"] == len(stream)
    assert node["starting_time"]["nanoseconds_since_epoch"] == min(all_times)
    assert node["duration"]["nanoseconds"] == max(all_times) - min(all_times)
    counts = {topic: sum(1 for m in stream if m[0] == topic) for topic in ("/a", "/b")}
    assert {
        t["topic_metadata"]["name"]: t["message_count"] for t in node["topics_with_message_count"]
    } == counts

    with AnyReader([bag]) as reader:  # rosbags on the whole bag
        read = [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()]
        stamps = [reader.deserialize(raw, c.msgtype).header.stamp.sec for c, _, raw in reader.messages()]
    assert read == stream  # the stream's times increase, so time order is writing order
    assert stamps == list(range(len(stream)))

    with BagReader(bag) as reader:
        text = format_info(reader, reader.verify())
    lines = text.splitlines()
    assert f"Messages:          {len(stream)}" in lines
    for topic, count in counts.items():
        assert any(f"Topic: {topic} | Type: {JOINT_STATE} | Count: {count} |" in line for line in lines)
    listed = [line.split()[-1] for line in lines if line.endswith(".mcap")]
    assert listed == [f.name for f in files]
    chunks = sum(len(chunk_indexes(f)) for f in files)
    assert lines[-1] == f"Integrity:         {chunks} chunks, every CRC matches"


def test_reading_a_split_bag_merges_the_files_in_log_time_order(tmp_path):
    # Log times out of order by up to 20 ms (receive stamps of two topics): a message of a later file
    # can be older than the last ones of the file before.
    rng = random.Random(5)
    stream = [(topic, t + rng.randint(0, 2 * 10**7), data) for topic, t, data in random_stream(400, seed=5)]
    bag = tmp_path / "merged"
    write_bag(bag, stream, max_bag_size=4096)
    per_file = [file_messages(f) for f in files_of(bag)]
    assert [m for messages in per_file for m in messages] == stream
    crossing = [
        i
        for i in range(1, len(per_file))
        if min(t for _, t, _ in per_file[i]) < max(t for _, t, _ in per_file[i - 1])
    ]
    assert crossing, "no file starts before its predecessor ends: the merge is not exercised"
    in_time_order = sorted(stream, key=lambda message: message[1])
    with BagReader(bag) as reader:
        assert [(m.topic, m.log_time, m.data) for m in reader.messages()] == in_time_order
        window = [(m.topic, m.log_time) for m in reader.messages(["/b"], START + 10**9, START + 3 * 10**9)]
    assert window == [
        (topic, t)
        for topic, t, _ in in_time_order
        if topic == "/b" and START + 10**9 <= t < START + 3 * 10**9
    ]
    with AnyReader([bag]) as reader:  # rosbags reads every file (in its own order: not merged by time)
        assert sorted((t, c.topic) for c, t, _ in reader.messages()) == [
            (t, topic) for topic, t, _ in in_time_order
        ]


def test_recover_keeps_the_complete_files_and_the_chunks_before_the_cut_of_the_last(tmp_path):
    stream = random_stream(900, seed=6)
    bag = tmp_path / "cut"
    write_bag(bag, stream, max_bag_size=24_000, chunk_size=2048, flush_period=None)
    files = files_of(bag)
    assert len(files) >= 3
    last = files[-1]
    chunks = chunk_indexes(last)
    assert len(chunks) >= 4
    middle = chunks[len(chunks) // 2]
    cut = middle.chunk_start_offset + middle.chunk_length // 2  # inside a chunk's records
    kept_until = max(c.message_end_time for c in chunks if c.chunk_start_offset + c.chunk_length <= cut)
    earlier = [m for f in files[:-1] for m in file_messages(f)]
    in_last = file_messages(last)
    expected = earlier + [m for m in in_last if m[1] <= kept_until]
    assert len(earlier) < len(expected) < len(stream)
    # What a killed recorder leaves: no metadata.yaml, the last file without its end.
    (bag / "metadata.yaml").unlink()
    with open(last, "r+b") as stream_file:
        stream_file.truncate(cut)
    with pytest.raises(ValueError, match="recover"):
        BagReader(bag)

    report = recover(bag, tmp_path / "recovered")
    assert [f.complete for f in report.files] == [True] * (len(files) - 1) + [False]
    assert [f.messages for f in report.files[:-1]] == [len(file_messages(f)) for f in files[:-1]]
    recovered = tmp_path / "recovered"
    with BagReader(recovered) as reader:
        assert reader.verify().ok
        assert [(m.topic, m.log_time, m.data) for m in reader.messages()] == expected
        assert len(reader.files) == len(files)  # one recovered file per source file
    with AnyReader([recovered]) as reader:
        assert [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()] == expected

    code = ff_main(["bag", "recover", str(bag), "-o", str(tmp_path / "by_cli")])
    assert code == 0
    with BagReader(tmp_path / "by_cli") as reader:
        assert reader.message_count == len(expected)


def test_recover_of_a_split_bag_whose_last_file_holds_only_its_start(tmp_path):
    stream = random_stream(200, seed=7)
    bag = tmp_path / "short"
    write_bag(bag, stream, max_bag_size=4096)
    files = files_of(bag)
    (bag / "metadata.yaml").unlink()
    files[-1].write_bytes(files[-1].read_bytes()[:5])  # killed while the file was being opened
    report = recover(bag, tmp_path / "recovered")
    assert any(files[-1].name in reason and "not an MCAP file" in reason for reason in report.skipped)
    with BagReader(tmp_path / "recovered") as reader:
        assert [(m.topic, m.log_time, m.data) for m in reader.messages()] == [
            m for f in files[:-1] for m in file_messages(f)
        ]


@pytest.mark.parametrize(
    ("options", "reason"),
    [
        ({"max_bag_size": -1}, "whole number of bytes >= 0"),
        ({"max_bag_size": 1.5}, "whole number of bytes >= 0"),
        ({"max_bag_size": True}, "whole number of bytes >= 0"),
        ({"max_bag_size": MINIMUM_SPLIT_SIZE - 1}, f"at least {MINIMUM_SPLIT_SIZE} bytes"),
        ({"max_bag_duration": -0.5}, "seconds from 0"),
        ({"max_bag_duration": math.nan}, "seconds from 0"),
        ({"max_bag_duration": math.inf}, "seconds from 0"),
        ({"max_bag_duration": 1e308}, "seconds from 0"),
        ({"max_bag_duration": "10"}, "seconds from 0"),
    ],
)
def test_bad_split_settings_are_refused(options, reason):
    with pytest.raises(ValueError, match=reason):
        StorageOptions(**options)


@pytest.mark.parametrize(
    ("flag", "value", "reason"),
    [
        ("--max-bag-size", "-5", "whole number of bytes >= 0"),
        ("--max-bag-size", "1.5", "must be a whole number of bytes"),
        ("-b", "lots", "must be a whole number of bytes"),
        ("-b", "100", "at least 1024 bytes"),
        ("--max-bag-duration", "nan", "seconds from 0 (no splitting) to 9.22e+09"),
        ("-d", "-1", "seconds from 0"),
        ("-d", "1e308", "seconds from 0"),
        ("-d", "soon", "must be a number of seconds"),
    ],
)
def test_ff_record_refuses_bad_split_values_in_one_line_and_writes_nothing(
    tmp_path, capsys, flag, value, reason
):
    output = tmp_path / "never"
    assert ff_main(["record", "-o", str(output), "/x", flag, value]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("ff record: error: ") and reason in lines[0], lines
    assert not output.exists()


def test_recorder_splits_while_recording_and_sigint_leaves_a_readable_split_bag(tmp_path):
    count = 600
    bag = tmp_path / "recorded"
    reliable = QoSProfile(depth=count, reliability=ReliabilityPolicy.RELIABLE)
    with (
        ros_node("bag_split_publisher") as node,
        tool("record", "-o", bag, "/split/value", "--max-bag-size", 4096) as recorder,
    ):
        publisher = node.create_publisher(Float64, "/split/value", reliable)
        recorder.wait_for_line("subscribed /split/value")
        wait_for_subscribers(node, [publisher])
        for i in range(count):
            publisher.publish(Float64(data=float(i)))
        assert publisher.wait_for_all_acked(ACK_TIMEOUT)
        assert recorder.stop(signal.SIGINT) == 0
        assert f"stopped, {count} messages" in recorder.output()
    node_yaml = metadata_node(bag)
    files = files_of(bag)
    assert len(files) > 3  # 600 * 43 bytes of records at most 4 KiB a file
    assert sorted(p.name for p in bag.iterdir()) == sorted([*(f.name for f in files), "metadata.yaml"])
    per_file = [[deserialize_message(data, Float64).data for _, _, data in file_messages(f)] for f in files]
    assert [entry["message_count"] for entry in node_yaml["files"]] == [len(values) for values in per_file]
    assert [v for values in per_file for v in values] == [
        float(i) for i in range(count)
    ]  # every one, once, in order across files
    with AnyReader([bag]) as reader:
        assert reader.message_count == count
        values = [reader.deserialize(raw, c.msgtype).data for c, _, raw in reader.messages()]
    assert values == [float(i) for i in range(count)]
