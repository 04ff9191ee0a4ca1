"""What the recorder and the player share on the ROS side: QoS translation, type import, and a
clean stop on SIGINT / SIGTERM."""

import importlib
import signal
import threading

from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy

from ff_msgs_py.bag.qos import QosProfile
from ff_msgs_py.bag.schema import split_type_name

_POLICIES = {
    "history": HistoryPolicy,
    "reliability": ReliabilityPolicy,
    "durability": DurabilityPolicy,
    "liveliness": LivelinessPolicy,
}
_DURATIONS = ("deadline", "lifespan", "liveliness_lease_duration")


def qos_from_rclpy(profile: QoSProfile) -> QosProfile:
    """An rclpy profile (e.g. a live publisher's, from ``get_publishers_info_by_topic``) as rosbag2 stores it."""
    fields = {name: getattr(profile, name).name.lower() for name in _POLICIES}
    fields.update({name: divmod(getattr(profile, name).nanoseconds, 10**9) for name in _DURATIONS})
    return QosProfile(
        depth=profile.depth, avoid_ros_namespace_conventions=profile.avoid_ros_namespace_conventions, **fields
    )


def qos_to_rclpy(profile: QosProfile) -> QoSProfile:
    fields = {name: policy[getattr(profile, name).upper()] for name, policy in _POLICIES.items()}
    fields.update({name: Duration(seconds=getattr(profile, name)[0], nanoseconds=getattr(profile, name)[1]) for name in _DURATIONS})
    return QoSProfile(depth=profile.depth, avoid_ros_namespace_conventions=profile.avoid_ros_namespace_conventions, **fields)


def message_class(type_name: str):
    """The generated Python class of ``pkg/msg/Type`` (needed for its type support, even raw)."""
    package, namespace, name = split_type_name(type_name)
    try:
        return getattr(importlib.import_module(f"{package}.{namespace}"), name)
    except (ImportError, AttributeError):
        raise ValueError(f"type {type_name!r} is not importable: is its package built and sourced?") from None


def stop_on_signals() -> threading.Event:
    """An event set by SIGINT or SIGTERM, so a tool can finish its work before it exits."""
    stop = threading.Event()

    def handle(signum, frame):
        stop.set()

    signal.signal(signal.SIGINT, handle)
    signal.signal(signal.SIGTERM, handle)
    return stop
