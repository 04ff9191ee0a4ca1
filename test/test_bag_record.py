"""``ff record`` across processes: round trip of every suite type through DDS into a bag read by
three independent decoders, no loss at a stated rate, clean stops, recovery after SIGKILL, topics
that appear late and a topic whose type changes."""

import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rosbags.highlevel import AnyReader
from std_msgs.msg import Float64, String

from ff_bag.messages import message_class
from ff_bag.reader import BagReader
from test_bag_support import (
    SUITE_TYPES,
    TOOL,
    plain,
    random_message,
    ros_node,
    spin_until,
    tool,
    wait_for_subscribers,
)

MESSAGES_PER_TOPIC = 3
ACK_TIMEOUT = Duration(seconds=15.0)
FLUSH_PERIOD = 0.1  # s, the recorder's default
DELIVERY_MARGIN = 0.05  # s: publish-to-callback latency allowed on top of the flush period
RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
PACED_PUBLISHER = [sys.executable, str(Path(__file__).resolve().parents[1] / "bench" / "paced_publisher.py")]


def _by_topic(messages) -> dict[str, list]:
    grouped = {}
    for message in messages:
        grouped.setdefault(message.topic, []).append(message)
    return grouped


def test_every_suite_type_round_trips_through_dds_into_three_readers(tmp_path):
    rng = np.random.default_rng(20240)
    bag = tmp_path / "round_trip"
    topics = {f"/rt/t{i}_{name.rsplit('/', 1)[1].lower()}": name for i, name in enumerate(SUITE_TYPES)}
    published = {topic: [] for topic in topics}
    with (
        ros_node("bag_round_trip_publisher") as node,
        tool("record", "-o", bag, "--regex", "/rt/.*") as recorder,
    ):
        recorder.wait_for_line("ready")
        publishers = {}
        for i, (topic, type_name) in enumerate(topics.items()):
            durability = DurabilityPolicy.TRANSIENT_LOCAL if i % 2 else DurabilityPolicy.VOLATILE
            qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=durability)
            publishers[topic] = node.create_publisher(message_class(type_name), topic, qos)
        for topic in topics:
            recorder.wait_for_line(f"subscribed {topic} ")
        wait_for_subscribers(node, publishers.values())
        for index in range(MESSAGES_PER_TOPIC):
            for topic, type_name in topics.items():
                # First a default message: every sequence empty, so also a trailing empty float64[]
                # (JointState.effort, Jacobian.singular_values), which re-serializing pads wrongly.
                message = (
                    message_class(type_name)()
                    if index == 0
                    else random_message(message_class(type_name), rng)
                )
                before = time.time_ns()
                publishers[topic].publish(message)
                published[topic].append((message, before, time.time_ns()))
        assert all(publisher.wait_for_all_acked(ACK_TIMEOUT) for publisher in publishers.values())
        graph = {topic: node.get_publishers_info_by_topic(topic)[0] for topic in topics}
        assert recorder.stop(signal.SIGINT) == 0

    # 1. Our reader: rclpy decodes the recorded bytes to what was published; times are the
    #    send time (publish time) and a later receive time (log time).
    with BagReader(bag) as reader:
        recorded_topics = {topic.name: topic for topic in reader.topics}
        assert set(recorded_topics) == set(topics)
        for topic, info in graph.items():
            assert recorded_topics[topic].type == topics[topic]
            assert recorded_topics[topic].type_description_hash == str(info.topic_type_hash)
            (offer,) = recorded_topics[topic].offered_qos_profiles
            assert offer.reliability == "reliable"
            assert offer.durability == info.qos_profile.durability.name.lower()
        grouped = _by_topic(reader.messages())
    for topic, sent in published.items():
        assert len(grouped[topic]) == MESSAGES_PER_TOPIC
        for (message, before, after), recorded in zip(sent, grouped[topic], strict=True):
            assert plain(deserialize_message(recorded.data, message_class(topics[topic]))) == plain(message)
            assert before <= recorded.publish_time <= after
            assert recorded.publish_time <= recorded.log_time

    # 2. mcap + mcap-ros2-support, decoding from the schema text in the file alone.
    mcap_file = bag / "round_trip_0.mcap"
    with open(mcap_file, "rb") as stream:
        decoded = {}
        for schema, channel, _, message in make_reader(
            stream, decoder_factories=[DecoderFactory()]
        ).iter_decoded_messages():
            assert schema.name == topics[channel.topic] and schema.encoding == "ros2msg"
            decoded.setdefault(channel.topic, []).append(plain(message))
    assert decoded == {topic: [plain(m) for m, _, _ in sent] for topic, sent in published.items()}

    # 3. rosbags, on the directory (metadata.yaml, type hashes recomputed from our schema text)
    #    and on the lone file; a QoS mismatch between the two copies would drop messages here.
    for path in (bag, mcap_file):
        with AnyReader([path]) as reader:
            read = {}
            for connection, _, raw in reader.messages():
                read.setdefault(connection.topic, []).append(
                    plain(reader.deserialize(raw, connection.msgtype))
                )
        assert read == {topic: [plain(m) for m, _, _ in sent] for topic, sent in published.items()}, path


def _recorded_indices(bag_path) -> list[int]:
    with BagReader(bag_path) as reader:
        return [
            deserialize_message(m.data, message_class("sensor_msgs/msg/JointState")).header.stamp.sec
            for m in reader.messages()
        ]


def test_no_loss_at_2_khz_from_another_process_and_sigint_finishes_the_bag(tmp_path):
    count, rate = 4000, 2000.0
    bag = tmp_path / "no_loss"
    with tool("record", "-o", bag, "/load/no_loss") as recorder:
        recorder.wait_for_line("ready")
        publisher = subprocess.run(
            [*PACED_PUBLISHER, "--count", str(count), "--rate", str(rate), "--topic", "/load/no_loss"],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert publisher.returncode == 0, publisher.stderr
        assert "acked=True" in publisher.stdout
        achieved = float(publisher.stdout.split("(")[1].split(" Hz")[0])
        assert achieved > 0.9 * rate, publisher.stdout
        assert recorder.stop(signal.SIGINT) == 0
    assert _recorded_indices(bag) == list(range(count))


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_sigint_and_sigterm_leave_a_complete_bag(tmp_path, signum):
    count = 300
    bag = tmp_path / f"stopped_{signum.name.lower()}"
    with ros_node("bag_stop_publisher") as node, tool("record", "-o", bag, "/stop/value") as recorder:
        publisher = node.create_publisher(Float64, "/stop/value", RELIABLE)
        recorder.wait_for_line("subscribed /stop/value")
        wait_for_subscribers(node, [publisher])
        for i in range(count):
            publisher.publish(Float64(data=float(i)))
        assert publisher.wait_for_all_acked(ACK_TIMEOUT)
        assert recorder.stop(signum) == 0
        assert f"stopped, {count} messages" in recorder.output()
    mcap_file = bag / f"{bag.name}_0.mcap"
    with open(mcap_file, "rb") as stream:
        summary = make_reader(stream).get_summary()  # footer, summary and statistics are there
        assert summary.statistics.message_count == count
        assert [c.topic for c in summary.channels.values()] == ["/stop/value"]
    with BagReader(bag) as reader:  # metadata.yaml is there and agrees with the file
        assert reader.message_count == count
        values = [deserialize_message(m.data, Float64).data for m in reader.messages()]
    assert values == [float(i) for i in range(count)]


def test_sigkill_loses_at_most_one_flush_period_and_recover_rebuilds_the_bag(tmp_path):
    rate, minimum_sent = 1000.0, 1500
    bag = tmp_path / "killed"
    sent_at: list[int] = []
    with ros_node("bag_kill_publisher") as node, tool("record", "-o", bag, "/kill/joint_states") as recorder:
        joint_state = message_class("sensor_msgs/msg/JointState")
        publisher = node.create_publisher(joint_state, "/kill/joint_states", RELIABLE)
        recorder.wait_for_line("subscribed /kill/joint_states")
        wait_for_subscribers(node, [publisher])
        message = joint_state(name=["joint_1"], position=[0.0])
        start = time.monotonic()

        def publish_due():
            while len(sent_at) < int((time.monotonic() - start) * rate) + 1:
                message.header.stamp.sec = len(sent_at)
                sent_at.append(time.time_ns())
                publisher.publish(message)

        timer = node.create_timer(0.001, publish_due)
        spin_until(node, lambda: len(sent_at) >= minimum_sent, 30.0, f"{minimum_sent} messages published")
        killed_at = time.time_ns()
        recorder.process.send_signal(signal.SIGKILL)
        recorder.process.wait(10)
        node.destroy_timer(timer)

    mcap_file = bag / "killed_0.mcap"
    with pytest.raises(ValueError, match="recover"):
        BagReader(bag)
    with pytest.raises(ValueError, match="recover"):
        BagReader(mcap_file)
    recovered = tmp_path / "recovered"
    result = subprocess.run(
        [*TOOL, "bag", "recover", str(mcap_file), "-o", str(recovered)], capture_output=True, text=True
    )
    assert result.returncode == 0, result.stderr
    indices = _recorded_indices(recovered)
    assert indices == list(range(len(indices)))  # every message up to the last flushed one, in order
    deadline = killed_at - int((FLUSH_PERIOD + DELIVERY_MARGIN) * 1e9)
    must_have = sum(1 for t in sent_at if t < deadline)
    assert must_have > 1000
    assert must_have <= len(indices) <= len(sent_at)


def test_topics_appearing_later_are_recorded_and_a_type_change_is_reported_not_mixed(tmp_path):
    bag = tmp_path / "late"
    with ros_node("bag_late_publisher") as node, tool("record", "-o", bag, "--regex", "/late/.*") as recorder:
        recorder.wait_for_line("ready")
        publisher = node.create_publisher(Float64, "/late/value", RELIABLE)
        recorder.wait_for_line("subscribed /late/value [std_msgs/msg/Float64]")
        wait_for_subscribers(node, [publisher])
        for i in range(5):
            publisher.publish(Float64(data=float(i)))
        with ros_node("bag_other_type_publisher") as other:  # own participant: DDS allows the second type
            string_publisher = other.create_publisher(String, "/late/value", RELIABLE)
            line = recorder.wait_for_line("changed type")
            assert "std_msgs/msg/String" in line and "keeping std_msgs/msg/Float64" in line
            for i in range(5):
                string_publisher.publish(String(data=f"not a float {i}"))
            for i in range(5, 10):
                publisher.publish(Float64(data=float(i)))
            assert publisher.wait_for_all_acked(ACK_TIMEOUT)
        second = node.create_publisher(Float64, "/late/second", RELIABLE)
        recorder.wait_for_line("subscribed /late/second")
        wait_for_subscribers(node, [second])
        second.publish(Float64(data=42.0))
        assert second.wait_for_all_acked(ACK_TIMEOUT)
        assert recorder.stop(signal.SIGINT) == 0
    with BagReader(bag) as reader:
        assert {topic.name: topic.type for topic in reader.topics} == {
            "/late/value": "std_msgs/msg/Float64",
            "/late/second": "std_msgs/msg/Float64",
        }
        grouped = _by_topic(reader.messages())
    assert [deserialize_message(m.data, Float64).data for m in grouped["/late/value"]] == [
        float(i) for i in range(10)
    ]
    assert [deserialize_message(m.data, Float64).data for m in grouped["/late/second"]] == [42.0]


def test_record_rejects_a_selection_of_nothing_and_an_existing_output(tmp_path):
    empty = subprocess.run([*TOOL, "record", "-o", str(tmp_path / "x")], capture_output=True, text=True)
    assert empty.returncode == 2 and "nothing to record" in empty.stderr
    assert not (tmp_path / "x").exists()
    occupied = tmp_path / "occupied"
    occupied.mkdir()
    (occupied / "keep.txt").write_text("mine")
    taken = subprocess.run([*TOOL, "record", "-o", str(occupied), "--all"], capture_output=True, text=True)
    assert taken.returncode == 2 and "already exists" in taken.stderr
    assert sorted(p.name for p in Path(occupied).iterdir()) == ["keep.txt"]


BURST = 1500  # more than the recorder's old keep-last depth (1000), less than a keep-all reader holds (5000)


def test_a_burst_that_reached_the_recorders_host_while_its_executor_was_busy_is_recorded_whole(tmp_path):
    """The defect of issue 22: a reliable writer delivers more than a keep-last reader history holds before
    the recorder's executor takes them (after a partition, a repair burst plus every newer sample held back
    until the gap is filled; here: the executor not spun while the burst arrives). Every sample the reader
    acknowledged is the host's: the bag must hold all of them (with keep-last 1000 it held the newest 1000)."""
    from rclpy.qos import HistoryPolicy
    from std_msgs.msg import UInt64

    from ff_bag.recorder import Recorder
    from ff_bag.topics import TopicSelection
    from ff_bag.writer import BagWriter

    deep = QoSProfile(depth=6000, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
    bag = tmp_path / "burst"
    with ros_node("bag_burst_publisher") as node, ros_node("bag_burst_recorder") as recorder_node:
        publisher = node.create_publisher(UInt64, "/burst/seq", deep)
        writer = BagWriter(bag)
        recorder = Recorder(recorder_node, writer, TopicSelection(("/burst/seq",)), report=lambda line: None)
        spin_until(recorder_node, lambda: "/burst/seq" in recorder.topics, 30.0, "the recorder subscribed")
        wait_for_subscribers(node, [publisher])
        for value in range(BURST):
            publisher.publish(UInt64(data=value))
        # The recorder's executor is idle until its reader acknowledged every sample of the burst: then
        # everything is in the reader's history, and one drain takes what that history kept.
        assert publisher.wait_for_all_acked(ACK_TIMEOUT)
        recorder.drain()
        writer.close()
    recorded = [deserialize_message(m.data, UInt64).data for m in BagReader(bag).messages(["/burst/seq"])]
    assert sorted(recorded) == list(range(BURST)), f"{BURST - len(set(recorded))} of {BURST} not recorded"
