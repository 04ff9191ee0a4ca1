"""``ff play`` in its own process, heard by this one: recorded spacing kept (and scaled by the
rate), /clock on the bag's time, topic filter, remapping, start offset, duration and loop."""

import signal
import time

import numpy as np
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64

from ff_bag.qos import INFINITE, QosProfile
from ff_bag.reader import BagReader
from ff_bag.schema import type_description_hash
from ff_bag.writer import BagWriter, StorageOptions
from test_bag_support import ros_node, spin_until, tool

BAG_START = 1_700_000_000 * 10**9
GAPS = (0.020, 0.060)  # s, alternating: intervals that a constant-rate replay would not reproduce
A_COUNT = 24
INTERVAL_TOLERANCE = 0.008  # s, per inter-message interval as heard by a subscriber
SPAN_TOLERANCE = 0.02  # relative, first-to-last message
CLOCK_RATE = 100.0  # Hz
RECEIVE_TIMEOUT = 30.0
# What a live Fast DDS publisher offers, as the recorder stores it.
OFFER = QosProfile(
    history="unknown",
    depth=0,
    reliability="reliable",
    durability="volatile",
    deadline=INFINITE,
    lifespan=INFINITE,
    liveliness="automatic",
    liveliness_lease_duration=INFINITE,
)
RELIABLE = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
BEST_EFFORT = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)


def write_bag(directory, options: StorageOptions | None = None) -> dict[str, list[int]]:
    """/p/a at alternating gaps, /p/b between its messages; returns each topic's log times (ns)."""
    times_a = [BAG_START]
    for i in range(A_COUNT - 1):
        times_a.append(times_a[-1] + round(GAPS[i % 2] * 1e9))
    times_b = [(earlier + later) // 2 for earlier, later in zip(times_a[::2], times_a[1::2], strict=False)]
    stream = sorted(
        [(t, "/p/a", i) for i, t in enumerate(times_a)]
        + [(t, "/p/b", 100 + i) for i, t in enumerate(times_b)]
    )
    with BagWriter(directory, options) as writer:
        float64_hash = type_description_hash("std_msgs/msg/Float64")
        channels = {
            topic: writer.add_topic(topic, "std_msgs/msg/Float64", [OFFER], float64_hash)
            for topic in ("/p/a", "/p/b")
        }
        for log_time, topic, value in stream:
            writer.write(channels[topic], log_time, log_time, serialize_message(Float64(data=float(value))))
    return {"/p/a": times_a, "/p/b": times_b}


class Listener:
    """Subscriptions on this process's node; each message kept as (value, its publish time in s) or, on
    /clock, (clock ns, monotonic s of arrival)."""

    def __init__(self, node, topics):
        self.node = node
        self.heard = {topic: [] for topic in topics}
        self.subscriptions = [
            node.create_subscription(Clock, topic, self._on_clock, BEST_EFFORT)
            if topic == "/clock"
            else node.create_subscription(Float64, topic, self._on_value(topic), RELIABLE)
            for topic in topics
        ]

    def _on_value(self, topic):
        # The player's timing is when it publishes: the DDS source timestamp. Arrival times would add
        # delivery's own jitter, such as the burst in which a reliable reader that matched the player's
        # writer a moment after the writer matched it receives the first messages again.
        return lambda message, info: self.heard[topic].append((message.data, info["source_timestamp"] * 1e-9))

    def _on_clock(self, message):
        self.heard["/clock"].append((message.clock.sec * 10**9 + message.clock.nanosec, time.monotonic()))

    def wait_for(self, topic, count):
        spin_until(
            self.node,
            lambda: len(self.heard[topic]) >= count,
            RECEIVE_TIMEOUT,
            f"{count} messages on {topic}",
        )


def _play(bag, listener, *options, expect):
    with tool("play", bag, "--wait-for-subscribers", *options) as player:
        for topic, count in expect.items():
            listener.wait_for(topic, count)
        assert player.wait() == 0
        assert f"done, published {sum(expect.values())} messages" in player.output()


def _assert_timing(arrivals, log_times, rate):
    expected = np.diff(np.array(log_times) / 1e9) / rate
    heard = np.diff(arrivals)
    assert np.max(np.abs(heard - expected)) < INTERVAL_TOLERANCE, heard - expected
    span, expected_span = arrivals[-1] - arrivals[0], (log_times[-1] - log_times[0]) / 1e9 / rate
    assert abs(span - expected_span) < SPAN_TOLERANCE * expected_span, (span, expected_span)


def test_playback_keeps_recorded_spacing_and_publishes_the_bag_time_on_clock(tmp_path):
    bag = tmp_path / "timing"
    times = write_bag(bag)
    with ros_node("bag_play_listener") as node:
        listener = Listener(node, ["/p/a", "/p/b", "/clock"])
        _play(bag, listener, "--clock", CLOCK_RATE, expect={"/p/a": A_COUNT, "/p/b": len(times["/p/b"])})
    values = [value for value, _ in listener.heard["/p/a"]]
    assert values == [float(i) for i in range(A_COUNT)]
    _assert_timing([t for _, t in listener.heard["/p/a"]], times["/p/a"], rate=1.0)

    # /clock: bag time, never backwards, from the first message's time to the last one's,
    # advancing at the playback rate.
    clock = np.array([ns for ns, _ in listener.heard["/clock"]])
    clock_wall = np.array([t for _, t in listener.heard["/clock"]])
    tick = round(1e9 / CLOCK_RATE)
    bag_end = times["/p/a"][-1]
    assert np.all(np.diff(clock) >= 0)
    assert BAG_START <= clock[0] <= BAG_START + 3 * tick
    assert bag_end - 3 * tick <= clock[-1] <= bag_end
    bag_seconds, wall_seconds = (clock[-1] - clock[0]) / 1e9, clock_wall[-1] - clock_wall[0]
    assert abs(bag_seconds / wall_seconds - 1.0) < SPAN_TOLERANCE


def test_a_split_bag_plays_as_one_in_time_order_with_its_spacing_across_the_files(tmp_path):
    bag = tmp_path / "split"
    times = write_bag(bag, StorageOptions(max_bag_duration=0.1))
    with BagReader(bag) as reader:
        assert len(reader.files) > 5
    with ros_node("bag_split_listener") as node:
        listener = Listener(node, ["/p/a", "/p/b"])
        _play(bag, listener, expect={"/p/a": A_COUNT, "/p/b": len(times["/p/b"])})
    assert [value for value, _ in listener.heard["/p/a"]] == [float(i) for i in range(A_COUNT)]
    assert [value for value, _ in listener.heard["/p/b"]] == [100.0 + i for i in range(len(times["/p/b"]))]
    heard = sorted((t, value) for topic in ("/p/a", "/p/b") for value, t in listener.heard[topic])
    recorded = sorted(
        [(t, float(i)) for i, t in enumerate(times["/p/a"])]
        + [(t, 100.0 + i) for i, t in enumerate(times["/p/b"])]
    )
    assert [value for _, value in heard] == [value for _, value in recorded]  # one stream across the files
    _assert_timing([t for _, t in listener.heard["/p/a"]], times["/p/a"], rate=1.0)


def test_rate_two_halves_the_intervals(tmp_path):
    bag = tmp_path / "rate"
    times = write_bag(bag)
    with ros_node("bag_rate_listener") as node:
        listener = Listener(node, ["/p/a", "/p/b"])
        _play(bag, listener, "--rate", 2, expect={"/p/a": A_COUNT, "/p/b": len(times["/p/b"])})
    _assert_timing([t for _, t in listener.heard["/p/a"]], times["/p/a"], rate=2.0)


def test_topic_filter_remap_start_offset_and_duration(tmp_path):
    bag = tmp_path / "window"
    times = write_bag(bag)
    offset, duration = 0.3, 0.4
    window = (BAG_START + round(offset * 1e9), BAG_START + round((offset + duration) * 1e9))
    expected = [float(i) for i, t in enumerate(times["/p/a"]) if window[0] <= t < window[1]]
    assert 0 < len(expected) < A_COUNT
    with ros_node("bag_window_listener") as node:
        listener = Listener(node, ["/q/a", "/p/a", "/p/b"])
        with tool(
            "play",
            bag,
            "--wait-for-subscribers",
            "--topics",
            "/p/a",
            "--remap",
            "/p/a:=/q/a",
            "--start-offset",
            offset,
            "--duration",
            duration,
        ) as player:
            player.wait_for_line("playing")
            # The player saw the listener; the listener's graph may hear of the player a moment later.
            spin_until(
                node, lambda: node.count_publishers("/q/a") >= 1, RECEIVE_TIMEOUT, "the player in the graph"
            )
            assert node.count_publishers("/q/a") == 1
            listener.wait_for("/q/a", len(expected))
            # Only /p/a, renamed: the player never advertised the recorded names.
            assert node.count_publishers("/p/a") == 0 and node.count_publishers("/p/b") == 0
            assert player.wait() == 0
            assert f"done, published {len(expected)} messages" in player.output()
    assert [value for value, _ in listener.heard["/q/a"]] == expected
    assert listener.heard["/p/a"] == [] and listener.heard["/p/b"] == []


def test_loop_replays_until_interrupted(tmp_path):
    bag = tmp_path / "loop"
    times = write_bag(bag)
    once = [float(i) for i, t in enumerate(times["/p/a"]) if t < BAG_START + round(0.2e9)]
    with ros_node("bag_loop_listener") as node:
        listener = Listener(node, ["/p/a"])
        with tool(
            "play", bag, "--wait-for-subscribers", "--topics", "/p/a", "--duration", 0.2, "--loop"
        ) as player:
            listener.wait_for("/p/a", 3 * len(once))
            assert player.stop(signal.SIGINT) == 0
            assert "done, published" in player.output()
    heard = [value for value, _ in listener.heard["/p/a"]]
    assert heard[: 3 * len(once)] == once * 3


def test_play_rejects_a_missing_bag_and_a_bad_rate(tmp_path):
    bag = tmp_path / "present"
    write_bag(bag)
    for args, message in (
        ((tmp_path / "absent",), "no bag at"),
        ((bag, "--rate", 0), "rate must be positive"),
    ):
        with tool("play", *args) as player:
            assert player.wait() == 2
            assert message in player.output()


def test_recorded_bytes_are_played_unchanged(tmp_path):
    bag = tmp_path / "bytes"
    write_bag(bag)
    with ros_node("bag_bytes_listener") as node:
        raw = []
        node.create_subscription(Float64, "/p/b", raw.append, RELIABLE, raw=True)
        with tool("play", bag, "--wait-for-subscribers", "--topics", "/p/b") as player:
            spin_until(node, lambda: len(raw) >= A_COUNT // 2, RECEIVE_TIMEOUT, "raw /p/b messages")
            assert player.wait() == 0
    assert [deserialize_message(data, Float64).data for data in raw] == [
        100.0 + i for i in range(A_COUNT // 2)
    ]
    assert raw == [serialize_message(Float64(data=100.0 + i)) for i in range(A_COUNT // 2)]
