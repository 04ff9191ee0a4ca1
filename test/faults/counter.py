"""What a host's DDS readers received, per topic: a raw reliable subscription to every topic with a publisher,
each message's (publication sequence number, source timestamp) kept, written as JSON on ``quit`` / SIGINT.

The reference a recorder on the same host is checked against: its history is deep enough for any writer's
(keep-last 6000, the sequence writers' depth; ``--keep-all`` for keep-all), and it does nothing but take.

    python -m faults.counter --output FILE [--keep-all] [TOPIC ...]
"""

import argparse
import json
import queue
import sys
import threading
import time

import rclpy
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.topic_or_service_is_hidden import topic_or_service_is_hidden

from ff_bag.messages import message_class

DEPTH = 6000  # faults.probe's SEQ_QOS: the deepest writer history of the suite


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--output", required=True)
    parser.add_argument("--keep-all", action="store_true")
    parser.add_argument("topics", nargs="*", help="only these (default: every topic with a publisher)")
    args = parser.parse_args()
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("faults_counter")
    history = HistoryPolicy.KEEP_ALL if args.keep_all else HistoryPolicy.KEEP_LAST
    qos = QoSProfile(depth=DEPTH, history=history, reliability=ReliabilityPolicy.RELIABLE)
    received: dict[str, list[tuple[int, int]]] = {}

    def on_message(topic):
        rows = received.setdefault(topic, [])
        return lambda data, info: rows.append((info["publication_sequence_number"], info["source_timestamp"]))

    def discover():
        for name, types in node.get_topic_names_and_types():
            if name in received or (args.topics and name not in args.topics) or len(types) != 1:
                continue
            if topic_or_service_is_hidden(name) or name in ("/rosout", "/parameter_events"):
                continue
            if not node.count_publishers(name):
                continue
            received.setdefault(name, [])
            node.create_subscription(message_class(types[0]), name, on_message(name), qos, raw=True)
            print(f"subscribed {name}", flush=True)

    node.create_timer(0.1, discover)
    lines: queue.Queue = queue.Queue()
    threading.Thread(
        target=lambda: [lines.put(x) for x in sys.stdin] + [lines.put("quit")], daemon=True
    ).start()
    print(f"ready {time.time_ns()}", flush=True)

    def count() -> int:
        return sum(len(rows) for rows in received.values())

    try:
        while lines.empty() or lines.get().strip() != "quit":
            rclpy.spin_once(node, timeout_sec=0.05)
        # Take what the readers hold already (acknowledged, not yet taken): until 0.5 s bring nothing.
        before = -1
        while count() != before:
            before = count()
            deadline = time.monotonic() + 0.5
            while time.monotonic() < deadline:
                rclpy.spin_once(node, timeout_sec=0.05)
    except KeyboardInterrupt:
        pass
    finally:
        with open(args.output, "w") as out:
            json.dump(received, out)
        print(f"counted {count()}", flush=True)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
