"""``ff link``: a one-host ground–orbit link — a bridge between two DDS domains that forwards every topic
after a delay, uplink (operator to robot) and downlink (robot to operator) separately, with jitter and
loss, the messages' bytes (and so their stamps) untouched.

    ff link --operator-domain 11 --robot-domain 12 --uplink-delay 0.3 --downlink-delay 0.3 \\
        --jitter 0.1 --loss 0.01 --seed 1 [--json delays.json] [--duration S]

Both sides are discovered on a timer (``--discovery-period``): a topic with a publisher on one side that
is not the bridge is subscribed there (serialized: ``raw=True``, the publishers' reliability and
durability, 1000 deep) and published on the other side with the same QoS, once the delay line
(:class:`ff_teleop.link.DelayLine`, seeded) releases it. Each topic goes one way, the way of its first
publisher found (one published on both sides is reported, and forwarded that way only); the bridge's own
publications are never forwarded back. ``/rosout`` and ``/parameter_events`` stay in their domains.
The services of each side's nodes (but their parameter services), and so the actions (their hidden
services and topics), are served on the other side by the bridge, each request and response delayed
by its direction's delay (a loss costs a resend: one more delay).

It reports the delays it measured, per direction — the hold in the bridge, and from the sender's
publication (its DDS source timestamp) to the release: every ``--report-period`` s a line, at the end a
JSON summary on stdout (and in ``--json``).
"""

from __future__ import annotations

import json
import pathlib
import signal
import sys
import threading
import time

LINK_NODE_NAMES = ("ff_link_operator_side", "ff_link_robot_side")
LOCAL_TOPICS = ("/rosout", "/parameter_events")
DEPTH = 1000
SERVICE_THREADS = 8
"""Executor threads per side: service calls under way at once (each waits its delays in one)."""
NODE_SERVICES = (
    "describe_parameters",
    "get_parameter_types",
    "get_parameters",
    "list_parameters",
    "set_parameters",
    "set_parameters_atomically",
    "get_type_description",
)
"""The services every node has of its own (its parameters): not forwarded."""
ACTION_PARTS = {
    "SendGoal": "SendGoalService",
    "GetResult": "GetResultService",
    "FeedbackMessage": "FeedbackMessage",
}
MEASURED = 100_000
"""Delays kept per direction for the summary (the newest)."""


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "link",
        help="a delayed, jittered, lossy link between two DDS domains (operator and robot), on one host",
        description=__doc__.split("\n\n")[0],
    )
    parser.add_argument("--operator-domain", type=int, required=True, help="DDS domain of the operator side")
    parser.add_argument("--robot-domain", type=int, required=True, help="DDS domain of the robot side")
    parser.add_argument("--uplink-delay", type=float, default=0.0, help="s, operator to robot (default 0)")
    parser.add_argument("--downlink-delay", type=float, default=0.0, help="s, robot to operator (default 0)")
    parser.add_argument("--jitter", type=float, default=0.0, help="F: each delay uniform on delay*[1-F, 1+F]")
    parser.add_argument(
        "--loss", type=float, default=0.0, help="fraction of messages lost, each way (default 0)"
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the delays and losses (default 0)")
    parser.add_argument(
        "--discovery-period", type=float, default=0.2, help="s between graph scans (default 0.2)"
    )
    parser.add_argument(
        "--report-period", type=float, default=10.0, help="s between report lines (default 10)"
    )
    parser.add_argument("--duration", type=float, default=0.0, help="s to run (default 0: until SIGINT)")
    parser.add_argument(
        "--service-timeout", type=float, default=600.0, help="s a forwarded service call waits (default 600)"
    )
    parser.add_argument(
        "--json", type=pathlib.Path, help="write the measured delays' summary here at the end"
    )
    parser.set_defaults(func=run)


class _Direction:
    """One way of the link: its delay line, the thread that releases what is due, the measured delays."""

    def __init__(self, name: str, line):
        self.name, self.line = name, line
        self.changed = threading.Condition()
        self.held: list[float] = []  # s in the bridge
        self.from_sender: list[float] = []  # s from the sender's source timestamp to the release
        self.forwarded = self.in_flight = 0
        self.stopping = False
        self.thread = threading.Thread(target=self._release, name=f"ff link {name}", daemon=True)

    def push(self, publisher, data: bytes, source_ns: int) -> None:
        """Hold a message from the time its sender wrote it (the DDS source timestamp, this host's clock),
        as a link delays a packet from when it left: a bridge that took it late (a stall, a backlog) does
        not add its own lateness. Back-dated by at most the delay: a sender's clock far off cannot move a
        message out of the line's order of arrivals by more than one delay."""
        now = time.monotonic()
        taken_late = (time.time_ns() - source_ns) * 1e-9 if source_ns else 0.0
        sent = now - min(max(taken_late, 0.0), self.line.direction.delay)
        with self.changed:
            if self.line.push((publisher, data, now, source_ns), sent) is not None:
                self.changed.notify()

    def hold(self) -> None:
        """Wait one message's delay of this direction (a service request or response); a loss costs a
        resend, one more delay."""
        waited = 0.0
        while True:
            with self.changed:
                delay = self.line.draw()
            if delay is not None:
                time.sleep(waited + delay)
                return
            waited += self.line.direction.delay

    def _release(self) -> None:
        while True:
            with self.changed:
                while not self.stopping:
                    due = self.line.next_release()
                    wait = None if due is None else due - time.monotonic()
                    if wait is not None and wait <= 0.0:
                        break
                    self.changed.wait(wait)
                if self.stopping:
                    return
                out = self.line.due(time.monotonic())
                self.in_flight = len(out)
            for publisher, data, received, source_ns in out:
                publisher.publish(data)
                released, wall_ns = time.monotonic(), time.time_ns()
                self.held.append(released - received)
                if source_ns:
                    self.from_sender.append((wall_ns - source_ns) * 1e-9)
                with self.changed:
                    self.forwarded += 1
                    self.in_flight -= 1
            for measured in (self.held, self.from_sender):
                del measured[:-MEASURED]

    def stop(self) -> None:
        with self.changed:
            self.stopping = True
            self.changed.notify()
        self.thread.join(5.0)

    def summary(self) -> dict:
        from ff_teleop.link import delay_summary

        direction = self.line.direction
        with self.changed:
            counts = {
                "received": self.line.received,
                "lost": self.line.lost,
                "dropped_full": self.line.dropped,
                "forwarded": self.forwarded,
                "held": len(self.line) + self.in_flight,
            }
        return {
            "set": {"delay_s": direction.delay, "jitter": direction.jitter, "loss": direction.loss},
            **counts,
            "held_in_bridge": delay_summary(self.held),
            "from_sender": delay_summary(self.from_sender),
        }

    def line_text(self) -> str:
        summary = self.summary()
        sender = summary["from_sender"]
        measured = (
            f"delay from sender median {sender['median_s']:.3f} s (p5 {sender['p5_s']:.3f}, p95 "
            f"{sender['p95_s']:.3f}, max {sender['max_s']:.3f})"
            if sender["count"]
            else "no delay measured yet"
        )
        return (
            f"ff link {self.name}: {summary['forwarded']} forwarded of {summary['received']} "
            f"({summary['lost']} lost, {summary['held']} held); {measured}"
        )


class Bridge:
    """The two sides (one rclpy context and node per domain) and the routes between them."""

    def __init__(
        self, operator_domain: int, robot_domain: int, uplink, downlink, service_timeout: float, report=print
    ):
        import rclpy
        from rclpy.callback_groups import ReentrantCallbackGroup
        from rclpy.context import Context
        from rclpy.executors import MultiThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        self.report = report
        self.sides = {}
        for side, domain, name in (
            ("operator", operator_domain, LINK_NODE_NAMES[0]),
            ("robot", robot_domain, LINK_NODE_NAMES[1]),
        ):
            context = Context()
            rclpy.init(context=context, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
            node = rclpy.create_node(name, context=context)
            # Threads: a service call waits its delays in the executor's thread (see _proxy).
            executor = MultiThreadedExecutor(num_threads=SERVICE_THREADS, context=context)
            executor.add_node(node)
            self.sides[side] = (context, node, executor)
        self.directions = {
            "operator": _Direction("uplink", uplink),
            "robot": _Direction("downlink", downlink),
        }
        self.routes: dict[str, str] = {}  # topic -> the side it comes from
        self.services: dict[str, str] = {}  # service -> the side its server is on
        self.service_timeout = service_timeout
        self.service_calls = {"operator": 0, "robot": 0}  # answered, by the side the server is on
        self._group = ReentrantCallbackGroup()
        self._reported: set[str] = set()
        self._lock = threading.Lock()

    def discover(self) -> None:
        """Route every topic with a publisher that is not the bridge, from its side to the other, and
        serve every service (and action) of the other side's nodes on this one."""
        for side, (_, node, _) in self.sides.items():
            for name, types in node.get_topic_names_and_types():
                if name in LOCAL_TOPICS or not _forwarded(name):
                    continue
                publishers = [
                    info
                    for info in node.get_publishers_info_by_topic(name)
                    if info.node_name not in LINK_NODE_NAMES
                ]
                if not publishers:
                    continue
                with self._lock:
                    routed = self.routes.get(name)
                    if routed is None:
                        self._route(name, types, side, publishers)
                    elif routed != side and name not in self._reported:
                        self._reported.add(name)
                        self.report(
                            f"ff link: {name} is published on both sides; forwarded from the {routed} side only"
                        )

            for node_name, namespace in node.get_node_names_and_namespaces():
                if node_name in LINK_NODE_NAMES:
                    continue
                try:
                    services = node.get_service_names_and_types_by_node(node_name, namespace)
                except RuntimeError:  # the node left meanwhile
                    continue
                for name, types in services:
                    if name.rsplit("/", 1)[-1] in NODE_SERVICES or not _forwarded(name):
                        continue
                    with self._lock:
                        if name not in self.services:
                            self._proxy(name, types, side)

    def _proxy(self, name: str, types: list[str], side: str) -> None:
        """Serve ``name`` on the other side: a request waits the way there's delay, is passed to the
        server on ``side``, and its response waits the way back's (loss costs a resend: one more delay,
        services being reliable). The call blocks one of the executor's threads meanwhile."""
        self.services[name] = side
        try:
            cls = _interface_class(types[0])
        except ValueError as error:
            self.report(f"ff link: service {name} not forwarded: {error}")
            return
        other = "robot" if side == "operator" else "operator"
        client = self.sides[side][1].create_client(cls, name, callback_group=self._group)
        there, back = self.directions[other], self.directions[side]

        def serve(request, response):
            there.hold()
            answered = threading.Event()
            future = client.call_async(request)
            future.add_done_callback(lambda _: answered.set())
            if not answered.wait(self.service_timeout):
                self.report(
                    f"ff link: {name}: no answer from the {side} side within {self.service_timeout:g} s"
                )
                return response
            back.hold()
            self.service_calls[side] += 1
            return future.result()

        self.sides[other][1].create_service(cls, name, serve, callback_group=self._group)
        self.report(f"ff link: service {name} [{types[0]}] on the {other} side, served by the {side} side")

    def _route(self, name: str, types: list[str], side: str, publishers) -> None:
        from ff_bag.qos import subscription_for_offers
        from ff_bag.ros_interop import qos_from_rclpy, qos_to_rclpy

        if len(types) != 1:
            self.routes[name] = side
            self.report(f"ff link: {name} has several types ({', '.join(types)}); not forwarded")
            return
        try:
            cls = _interface_class(types[0])
        except ValueError as error:
            self.routes[name] = side
            self.report(f"ff link: {name} not forwarded: {error}")
            return
        qos = qos_to_rclpy(
            subscription_for_offers([qos_from_rclpy(p.qos_profile) for p in publishers], DEPTH)
        )
        other = "robot" if side == "operator" else "operator"
        publisher = self.sides[other][1].create_publisher(cls, name, qos)
        direction = self.directions[side]

        def forward(data: bytes, info: dict) -> None:
            direction.push(publisher, data, info.get("source_timestamp", 0))

        self.sides[side][1].create_subscription(cls, name, forward, qos, raw=True)
        self.routes[name] = side
        self.report(f"ff link: {name} [{types[0]}] {direction.name} ({side} to {other})")

    def spin(self, stop: threading.Event, discovery_period: float, report_period: float) -> None:
        threads = [
            threading.Thread(target=executor.spin, name=f"ff link {side}", daemon=True)
            for side, (_, _, executor) in self.sides.items()
        ]
        for thread in (*threads, *(d.thread for d in self.directions.values())):
            thread.start()
        next_report = time.monotonic() + report_period
        while not stop.is_set():
            self.discover()
            if time.monotonic() >= next_report:
                next_report += report_period
                for direction in self.directions.values():
                    self.report(direction.line_text())
            stop.wait(discovery_period)

    def close(self) -> dict:
        for direction in self.directions.values():
            direction.stop()
        for context, node, executor in self.sides.values():
            executor.shutdown(1.0)
            node.destroy_node()
            context.try_shutdown()
        summary = {direction.name: direction.summary() for direction in self.directions.values()}
        summary["service_calls_answered"] = {
            f"{side} side's servers": count for side, count in self.service_calls.items()
        }
        return summary


def _forwarded(name: str) -> bool:
    """Visible topics and services, and the hidden ones of actions (their goal, result and cancel
    services, feedback and status topics)."""
    from rclpy.topic_or_service_is_hidden import topic_or_service_is_hidden

    return not topic_or_service_is_hidden(name) or "/_action/" in name


def _interface_class(type_name: str):
    """The class of a message or service type; an action's parts (``pkg/action/Name_SendGoal``,
    ``_GetResult``, ``_FeedbackMessage``) from the action's ``Impl``."""
    import importlib

    from ff_bag.messages import message_class

    try:
        return message_class(type_name)
    except ValueError:
        package, kind, name = [*type_name.split("/"), "", "", ""][:3]
        base, _, part = name.partition("_")
        if kind != "action" or part not in ACTION_PARTS:
            raise
        try:
            return getattr(
                getattr(importlib.import_module(f"{package}.action"), base).Impl, ACTION_PARTS[part]
            )
        except (ImportError, AttributeError) as error:
            raise ValueError(f"no action type {type_name!r} importable here: {error}") from None


def run(args) -> int:
    from ff_teleop.link import DelayLine

    for name in ("operator_domain", "robot_domain"):
        if not 0 <= getattr(args, name) <= 232:
            print(f"ff link: --{name.replace('_', '-')} must be a DDS domain id, 0 to 232", file=sys.stderr)
            return 2
    if args.operator_domain == args.robot_domain:
        print("ff link: --operator-domain and --robot-domain must differ", file=sys.stderr)
        return 2
    for name in ("discovery_period", "report_period", "service_timeout"):
        if not 0.001 <= getattr(args, name) <= 3600.0:
            print(f"ff link: --{name.replace('_', '-')} must be within 0.001 to 3600 s", file=sys.stderr)
            return 2
    if not (0.0 <= args.duration <= 1e7):
        print("ff link: --duration must be within 0 and 1e7 s", file=sys.stderr)
        return 2
    try:
        uplink = DelayLine(args.uplink_delay, args.jitter, args.loss, seed=args.seed)
        downlink = DelayLine(args.downlink_delay, args.jitter, args.loss, seed=args.seed + 1)
    except ValueError as error:
        print(f"ff link: {error}", file=sys.stderr)
        return 2
    stop = threading.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.set())
    if args.duration:
        timer = threading.Timer(args.duration, stop.set)
        timer.daemon = True
        timer.start()
    bridge = Bridge(
        args.operator_domain, args.robot_domain, uplink, downlink, args.service_timeout, report=_report
    )
    _report(
        f"ff link ready: operator domain {args.operator_domain} <-> robot domain {args.robot_domain}; "
        f"uplink {args.uplink_delay:g} s, downlink {args.downlink_delay:g} s, jitter {100 * args.jitter:g} %, "
        f"loss {100 * args.loss:g} %, seed {args.seed}"
    )
    try:
        bridge.spin(stop, args.discovery_period, args.report_period)
    finally:
        summary = bridge.close()
    for direction in bridge.directions.values():
        _report(direction.line_text())
    text = json.dumps(summary, indent=1)
    print(text, flush=True)
    if args.json:
        args.json.write_text(text + "\n")
    return 0


def _report(line: str) -> None:
    print(line, file=sys.stderr, flush=True)
