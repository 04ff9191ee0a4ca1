"""``ff record``: the thin ROS layer that feeds :class:`~ff_bag.writer.BagWriter`.

Raw (serialized) subscriptions, so the bag holds exactly the bytes the publisher sent; topics
are discovered on a timer, so ones that appear after the start are picked up; a topic's type is
fixed by its first publisher, and a later publisher of another type is reported, never mixed in.

Log time is the time the message was received, publish time the time it was sent (the rmw
message info). The default executor delivers that info; rclpy's ``EventsExecutor`` crashes when
a callback asks for it, so with ``--executor events`` the publish time is the receive time.
To keep up with high rates on the default executor, each callback drains every message already
queued on its subscription instead of returning to the executor once per message.

A bag split (``--max-bag-size`` / ``--max-bag-duration``) happens inside the writer's ``write``, on the
executor's thread, between two messages (about 1 ms); on SIGINT / SIGTERM ``run`` finishes the last file
and writes ``metadata.yaml`` listing every file.
"""

import sys
import time
from dataclasses import dataclass

import rclpy
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.topic_or_service_is_hidden import topic_or_service_is_hidden

from ff_bag.messages import message_class
from ff_bag.qos import subscription_for_offers
from ff_bag.ros_interop import qos_from_rclpy, qos_to_rclpy
from ff_bag.schema import type_description_hash
from ff_bag.topics import TopicSelection
from ff_bag.writer import BagWriter

# Reader history: keep-all (docs/bags.md#what-a-recorder-keeps). A keep-last reader that is full makes room
# by dropping its oldest sample not yet taken, and a sample older than its oldest is dropped on arrival; either
# way the sample is acknowledged, so the writer never resends it (Fast DDS DataReaderHistory). It fills when
# the executor takes less than arrives: a stall, or a reliable writer's resend after a partition (the backlog
# plus everything newer, held until the gap is repaired). Keep-last 1000 kept the newest 1000 of a 1500-sample
# burst that arrived while the executor was idle (test_bag_record); keep-all kept all. A full keep-all reader
# (Fast DDS max_samples, 5000 by default) refuses the sample unacknowledged, and the writer resends it.
READER_HISTORY = "keep_all"
EXECUTORS = ("single", "events")
_SEQUENCE_MASK = 0xFFFFFFFF  # MCAP's sequence field is 32 bits


@dataclass
class _RecordedTopic:
    type: str
    channel_id: int
    subscription: object


class Recorder:
    """Subscribes the selected topics of ``node``'s graph and writes them to ``writer``."""

    def __init__(
        self,
        node: Node,
        writer: BagWriter,
        selection: TopicSelection,
        with_message_info: bool = True,
        discovery_period: float = 0.1,
        report=print,
    ):
        self.node = node
        self.writer = writer
        self.selection = selection
        self.with_message_info = with_message_info
        self.report = report
        self.topics: dict[str, _RecordedTopic] = {}
        self._reported_conflicts: set[tuple[str, str]] = set()
        self.discover()
        self._discovery_timer = node.create_timer(discovery_period, self.discover)
        if writer.options.flush_period is not None:
            # write() flushes when it is due; the timer covers quiet periods with no write.
            self._flush_timer = node.create_timer(writer.options.flush_period, writer.flush)

    def discover(self) -> None:
        """Subscribe every selected topic that has a publisher and is not recorded yet."""
        for name, types in self.node.get_topic_names_and_types():
            if topic_or_service_is_hidden(name) or not self.selection.matches(name):
                continue
            recorded = self.topics.get(name)
            if recorded is not None:
                for other in types:
                    if other != recorded.type:
                        self._report_conflict(name, other, f"changed type from {recorded.type} to {other}")
                continue
            if len(types) > 1:
                self._report_conflict(name, ",".join(types), f"has several types ({', '.join(types)})")
                continue
            try:
                self._subscribe(name, types[0])
            except ValueError as error:  # e.g. a type whose package is not installed here
                self._report_conflict(name, types[0], f"cannot be recorded ({error})")

    def drain(self) -> int:
        """Write every message already received but not yet taken; returns how many."""
        return sum(self._take_all(name, recorded) for name, recorded in self.topics.items())

    def _subscribe(self, name: str, type_name: str) -> None:
        publishers = [
            info for info in self.node.get_publishers_info_by_topic(name) if info.topic_type == type_name
        ]
        if not publishers:
            return  # only subscribers so far: the offered QoS is not known until a publisher appears
        msg_class = message_class(type_name)
        offers = [qos_from_rclpy(info.qos_profile) for info in publishers]
        if len({offer.reliability for offer in offers}) > 1:
            self.report(f"ff record: publishers of {name} differ in reliability; recording it best effort")
        type_hash = str(publishers[0].topic_type_hash)
        if not type_hash.startswith("RIHS"):
            type_hash = type_description_hash(type_name)
        channel_id = self.writer.add_topic(name, type_name, offers, type_hash)
        subscription = self.node.create_subscription(
            msg_class,
            name,
            self._callback(name, channel_id),
            qos_to_rclpy(subscription_for_offers(offers, 0, READER_HISTORY)),
            # No event handlers: the QoS is made from the publishers' offers (it cannot be incompatible), and
            # rclpy's two default handlers per subscription joined every wait (--all beside ff_sim and
            # ff_teleop, 20 s: 10.3-10.9 s of CPU with them, 6.8-8.7 s without)
            event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False),
            raw=True,
        )
        self.topics[name] = _RecordedTopic(type_name, channel_id, subscription)
        self.report(f"ff record: subscribed {name} [{type_name}]")

    def _callback(self, name: str, channel_id: int):
        write = self.writer.write
        if not self.with_message_info:

            def on_message(data: bytes) -> None:
                now = time.time_ns()
                write(channel_id, now, now, data)

            return on_message

        def on_message_with_info(data: bytes, info: dict) -> None:
            _write_with_info(write, channel_id, data, info)
            self._take_all(name, self.topics[name])

        return on_message_with_info

    def _take_all(self, name: str, recorded: _RecordedTopic) -> int:
        handle = recorded.subscription.handle
        taken = 0
        with handle:
            while (message := handle.take_message(recorded.subscription.msg_type, True)) is not None:
                data, info = message
                if self.with_message_info:
                    _write_with_info(self.writer.write, recorded.channel_id, data, info)
                else:
                    now = time.time_ns()
                    self.writer.write(recorded.channel_id, now, now, data)
                taken += 1
        return taken

    def _report_conflict(self, name: str, key: str, what: str) -> None:
        if (name, key) not in self._reported_conflicts:
            self._reported_conflicts.add((name, key))
            kept = f"; keeping {self.topics[name].type}" if name in self.topics else "; not recorded"
            self.report(f"ff record: topic {name} {what}{kept}")


def _write_with_info(write, channel_id: int, data: bytes, info: dict) -> None:
    write(
        channel_id,
        info["received_timestamp"],
        info["source_timestamp"],
        data,
        (info.get("publication_sequence_number") or 0) & _SEQUENCE_MASK,
    )


def run(
    writer: BagWriter,
    selection: TopicSelection,
    stop,
    executor: str = "single",
    discovery_period: float = 0.1,
) -> int:
    """Record until ``stop`` (a ``threading.Event``) is set, then finish the bag; returns the count."""
    if executor not in EXECUTORS:
        raise ValueError(f"executor {executor!r} is not one of {', '.join(EXECUTORS)}")
    context = rclpy.Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = Node("ff_recorder", context=context, start_parameter_services=False)
        if executor == "events":
            from rclpy.experimental import EventsExecutor

            spinner = EventsExecutor(context=context)
        else:
            spinner = SingleThreadedExecutor(context=context)
        recorder = Recorder(node, writer, selection, executor == "single", discovery_period, report=_report)
        spinner.add_node(node)
        _report(f"ff record: ready, recording to {writer.directory}")
        while not stop.is_set():
            spinner.spin_once(timeout_sec=0.05)
        recorder.drain()
        spinner.shutdown()
        node.destroy_node()
    finally:
        metadata = writer.close()
        rclpy.shutdown(context=context)
    files = len(metadata.relative_file_paths)
    _report(
        f"ff record: stopped, {metadata.message_count} messages in {writer.directory}"
        + (f" ({files} files)" if files > 1 else "")
    )
    return metadata.message_count


def _report(line: str) -> None:
    print(line, flush=True, file=sys.stdout)
