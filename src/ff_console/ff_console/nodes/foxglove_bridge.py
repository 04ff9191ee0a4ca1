"""The suite's topics on a Foxglove WebSocket server (``foxglove-sdk``), for Foxglove and Lichtblick.

Every topic on the ROS graph becomes a channel with the ``cdr`` encoding and its ``ros2msg`` schema
(the ``.msg`` text with its dependencies, as rosbag2 writes it in MCAP), so the apps decode the very
bytes the publishers sent: the 3D panel gets ``/tf``, ``/tf_static``, ``/robot_description`` and the
singular-regions markers; the plot panels the joint states and statuses. A topic is subscribed (raw,
no deserialization) while a client subscribes to its channel; latched topics (transient local) are
kept subscribed and their last message is sent again when a client subscribes, as a late ROS
subscriber would get it.

Client publishing, only with ``foxglove_teleop:=true`` (else the server does not offer it: Foxglove is
view-only). foxglove-sdk's server lets the application see neither the ``Host`` nor the ``Origin`` of a
connection, and browsers let any page open a WebSocket to 127.0.0.1 (WebSockets are not subject to
CORS), so any web page the operator opens while the console runs could connect and publish; loopback
binding keeps other machines out, not other pages. Enabled, a client may advertise geometry_msgs Twist
or TwistStamped (``cdr`` or ``json``) on ``/cmd_vel`` (the Teleop panel's default),
``/ff_teleop/twist_cmds_unstamped`` or ``/ff_teleop/twist_cmds``; each message is validated (size,
finite, within the console's speeds), rate-limited per client across all its channels
(:data:`CLIENT_RATE`) and by the console's :class:`ff_console.protocol.MotionControl` (one commanding
client at a time across the page and Foxglove, and one twist rate across all of them), and published on
``/ff_teleop/twist_cmds`` stamped on arrival, in ``world`` unless a TwistStamped names ``ee``. Anything
else is refused with a status message saying why (the SDK's statuses go to every client: it has no
per-client status). Set the Teleop panel's publish rate to 20 Hz or more: ff_teleop treats a command
older than 0.1 s as stale.
"""

from __future__ import annotations

import json
import math
import queue
import threading

import foxglove
from foxglove import Capability, Channel, Schema
from foxglove.websocket import StatusLevel
from geometry_msgs.msg import Twist, TwistStamped
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rclpy.topic_or_service_is_hidden import topic_or_service_is_hidden

from ff_bag.messages import message_class
from ff_bag.schema import message_definition
from ff_console.protocol import MAX_MESSAGE_BYTES, MotionControl, RateLimit

DISCOVERY_PERIOD = 1.0
"""s between two looks at the ROS graph for new topics."""
CLIENT_RATE, CLIENT_BURST = 100.0, 20
"""Client messages per second per client, across all its channels."""
MAX_CLIENT_CHANNELS = 16
"""Twist channels one client may advertise (a Teleop panel advertises one)."""
STATUS_RATE, STATUS_BURST = 10.0, 10
"""Refusal statuses per second (each goes to every client: a flood of refused messages must not become
a flood of statuses); the others are logged (throttled) only."""
TWIST_TOPICS = ("/cmd_vel", "/ff_teleop/twist_cmds_unstamped", "/ff_teleop/twist_cmds")
TWIST_SCHEMAS = {
    "geometry_msgs/msg/Twist": Twist,
    "geometry_msgs/Twist": Twist,
    "geometry_msgs/msg/TwistStamped": TwistStamped,
    "geometry_msgs/TwistStamped": TwistStamped,
}


class FoxgloveBridge:
    """Channels for the graph of ``node`` and client twists onto ``twist_topic``; runs its server at once."""

    def __init__(self, node, host: str, port: int, limits, twist_topic: str, motion: MotionControl | None):
        self.node = node
        self.limits = limits
        self.motion = motion  # None: view-only
        self.world_frame = node.params["world_frame"]
        self.twist_pub = node.create_publisher(TwistStamped, twist_topic, 10)
        self.channels: dict[str, Channel] = {}
        self.by_id: dict[int, str] = {}
        self.types: dict[str, str] = {}
        self.latched: dict[str, bytes] = {}
        self.subscribers: dict[str, set[int]] = {}
        self.subscriptions: dict[str, object] = {}
        # per client: its rate limit (all its channels) and its twist channels (id: type, encoding)
        self.clients: dict[int, tuple[RateLimit, dict[int, tuple[type, str]]]] = {}
        self.lock = threading.Lock()
        self.statuses = RateLimit(STATUS_RATE, STATUS_BURST)
        self.pending: queue.SimpleQueue = queue.SimpleQueue()
        self.wake = node.create_guard_condition(self.run_pending)
        self.server = foxglove.start_server(
            name="ff",
            host=host,
            port=port,
            capabilities=[Capability.ClientPublish] if motion is not None else [],
            supported_encodings=["cdr", "json"],
            server_listener=self,
        )
        self.port = self.server.port
        self.discover()
        self.timer = node.create_timer(DISCOVERY_PERIOD, self.discover)

    def stop(self) -> None:
        self.server.stop()

    # ----------------------------------------------------------------------------- ROS -> clients
    def discover(self) -> None:
        for topic, types in self.node.get_topic_names_and_types():
            if topic in self.channels or topic_or_service_is_hidden(topic) or len(types) != 1:
                continue
            try:
                encoding, text = message_definition(types[0])
                message_class(types[0])
            except ValueError:
                continue  # a type this process cannot describe or import: no channel
            self.types[topic] = types[0]
            channel = Channel(
                topic,
                message_encoding="cdr",
                schema=Schema(name=types[0], encoding=encoding, data=text.encode()),
            )
            self.channels[topic] = channel
            self.by_id[channel.id()] = topic
            if self.is_latched(topic):
                self.subscribe(topic, latched=True)

    def is_latched(self, topic: str) -> bool:
        return any(
            info.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
            for info in self.node.get_publishers_info_by_topic(topic)
        )

    def subscribe(self, topic: str, latched: bool = False) -> None:
        if topic in self.subscriptions:
            return
        qos = (
            QoSProfile(
                depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL, reliability=ReliabilityPolicy.RELIABLE
            )
            if latched
            else QoSProfile(depth=10)
        )
        channel = self.channels[topic]

        def forward(data: bytes) -> None:
            if latched:
                self.latched[topic] = data
            channel.log(data, log_time=self.node.get_clock().now().nanoseconds)

        self.subscriptions[topic] = self.node.create_subscription(
            message_class(self.types[topic]), topic, forward, qos, raw=True
        )

    def run_pending(self) -> None:
        """Subscription changes asked from the server's thread, made in the executor's."""
        while not self.pending.empty():
            action, topic = self.pending.get()
            with self.lock:
                wanted = bool(self.subscribers.get(topic))
            if action == "subscribe":
                self.subscribe(topic)
                if topic in self.latched:
                    self.channels[topic].log(
                        self.latched[topic], log_time=self.node.get_clock().now().nanoseconds
                    )
            elif not wanted and topic in self.subscriptions and topic not in self.latched:
                self.node.destroy_subscription(self.subscriptions.pop(topic))

    # ------------------------------------------------------------------ server listener (its thread)
    def on_subscribe(self, client, channel) -> None:
        with self.lock:
            self.subscribers.setdefault(channel.topic, set()).add(client.id)
        self.pending.put(("subscribe", channel.topic))
        self.wake.trigger()

    def on_unsubscribe(self, client, channel) -> None:
        with self.lock:
            self.subscribers.get(channel.topic, set()).discard(client.id)
        self.pending.put(("unsubscribe", channel.topic))
        self.wake.trigger()

    def on_client_advertise(self, client, channel) -> None:
        message_type = TWIST_SCHEMAS.get(channel.schema_name)
        reason = None
        if self.motion is None:
            reason = "Foxglove clients are view-only here (console parameter foxglove_teleop:=false)"
        elif channel.topic not in TWIST_TOPICS:
            reason = (
                f"topic {channel.topic!r} is not one the suite takes from clients ({', '.join(TWIST_TOPICS)})"
            )
        elif message_type is None:
            reason = (
                f"{channel.topic}: schema {channel.schema_name!r} is not geometry_msgs Twist or TwistStamped"
            )
        elif channel.encoding not in ("cdr", "json"):
            reason = f"{channel.topic}: encoding {channel.encoding!r} is not cdr or json"
        with self.lock:
            _, channels = self.clients.setdefault(client.id, (RateLimit(CLIENT_RATE, CLIENT_BURST), {}))
            if not reason and len(channels) >= MAX_CLIENT_CHANNELS:
                reason = (
                    f"{channel.topic}: a client may advertise at most {MAX_CLIENT_CHANNELS} twist channels"
                )
            if not reason:
                channels[channel.id] = (message_type, channel.encoding)
            elif not channels:
                del self.clients[client.id]
        if reason:
            self.refuse(reason)

    def on_client_unadvertise(self, client, client_channel_id: int) -> None:
        with self.lock:
            _, channels = self.clients.get(client.id, (None, {}))
            channels.pop(client_channel_id, None)
            if channels or client.id not in self.clients:
                return
            del self.clients[client.id]  # its last channel (also when it disconnects)
        self.motion.release(f"Foxglove client {client.id}")

    def on_message_data(self, client, client_channel_id: int, data: bytes) -> None:
        with self.lock:
            bucket, channels = self.clients.get(client.id, (None, {}))
            advertised = channels.get(client_channel_id)
        if advertised is None:
            return  # refused at advertisement; the client was told why
        message_type, encoding = advertised
        try:
            if len(data) > MAX_MESSAGE_BYTES:
                raise ValueError(f"message of {len(data)} bytes is longer than {MAX_MESSAGE_BYTES}")
            if not bucket.allow():
                raise ValueError(f"more than {CLIENT_RATE:g} messages/s from one client (all its channels)")
            twist, frame = self.decode(message_type, encoding, data)
            self.motion.take(f"Foxglove client {client.id}")
        except ValueError as error:  # Rejected is one
            self.refuse(f"twist refused: {error}")
            return
        message = TwistStamped(twist=twist)
        message.header.stamp = self.node.get_clock().now().to_msg()
        message.header.frame_id = frame
        self.twist_pub.publish(message)

    def decode(self, message_type: type, encoding: str, data: bytes) -> tuple[Twist, str]:
        """The Twist and its frame in a client message; ValueError with the reason if it is not valid."""
        if encoding == "cdr":
            try:
                message = deserialize_message(data, message_type)
            except Exception as error:  # rclpy raises a bare RuntimeError-like error on bad CDR
                raise ValueError(f"not a CDR {message_type.__name__}: {error}") from None
        else:
            message = json_twist(data, message_type)
        if isinstance(message, TwistStamped):
            frame = message.header.frame_id or self.world_frame
            twist = message.twist
        else:
            frame, twist = self.world_frame, message
        if frame not in (self.world_frame, "ee"):
            raise ValueError(f"frame {frame!r} is not {self.world_frame} or ee")
        for name, vector, bound in (
            ("linear", twist.linear, self.limits.max_linear_speed),
            ("angular", twist.angular, self.limits.max_angular_speed),
        ):
            values = (vector.x, vector.y, vector.z)
            if not all(math.isfinite(v) for v in values):
                raise ValueError(f"{name} is not finite")
            if math.sqrt(sum(v * v for v in values)) > bound * (1.0 + 1e-9):
                raise ValueError(f"{name} speed above the console's limit of {bound:g}")
        return twist, frame

    def refuse(self, reason: str) -> None:
        self.node.reject(f"Foxglove client: {reason}")
        with self.lock:
            allowed = self.statuses.allow()
        if allowed:
            self.server.publish_status(reason, StatusLevel.Warning)


def json_twist(data: bytes, message_type: type):
    """A Twist or TwistStamped from the JSON a Foxglove client sends (field names as in the message)."""
    try:
        value = json.loads(data)
    except ValueError as error:
        raise ValueError(f"not JSON: {error}") from None
    if not isinstance(value, dict):
        raise ValueError("a JSON message must be an object")
    frame = ""
    if message_type is TwistStamped:
        header = value.get("header", {})
        frame = header.get("frame_id", "") if isinstance(header, dict) else None
        if not isinstance(frame, str):
            raise ValueError("header.frame_id must be a string")
        value = value.get("twist")
        if not isinstance(value, dict):
            raise ValueError("twist must be an object")
    twist = Twist()
    for part in ("linear", "angular"):
        vector = value.get(part, {})
        if not isinstance(vector, dict) or set(vector) - {"x", "y", "z"}:
            raise ValueError(f"{part} must be an object with x, y, z")
        for axis in "xyz":
            component = vector.get(axis, 0.0)
            if isinstance(component, bool) or not isinstance(component, int | float):
                raise ValueError(f"{part}.{axis} must be a number")
            try:
                setattr(getattr(twist, part), axis, float(component))
            except OverflowError:  # a JSON integer beyond a double (10**400)
                raise ValueError(f"{part}.{axis} is an integer too large for a number (a double)") from None
    if message_type is TwistStamped:
        stamped = TwistStamped(twist=twist)
        stamped.header.frame_id = frame
        return stamped
    return twist
