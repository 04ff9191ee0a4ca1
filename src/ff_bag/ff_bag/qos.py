"""QoS profiles as rosbag2 (metadata version 9, Jazzy) stores them: ``offered_qos_profiles``.

rosbag2 keeps one profile per publisher that was live when the topic was subscribed. In
``metadata.yaml`` they are a YAML sequence; on the MCAP channel they are that same sequence
dumped to a string. Both are produced here from one list, so the two can never disagree (the
``rosbags`` reader silently drops a connection whose two copies differ).

Policies are the lower-case names rmw gives them (``keep_last``, ``reliable``, ...), durations
``(sec, nsec)`` pairs, exactly the fields of ``rmw_qos_profile_t`` that rosbag2 writes.

>>> print(profiles_to_yaml([QosProfile(history="unknown", depth=0)]).splitlines()[:4])
['- history: unknown', '  depth: 0', '  reliability: reliable', '  durability: volatile']
"""

from dataclasses import dataclass, replace

import yaml

from ff_bag.yaml_style import dump

# rmw's RMW_DURATION_INFINITE, as live Fast DDS publishers report an unset deadline/lifespan/lease.
INFINITE = (9223372036, 854775807)
UNSPECIFIED = (0, 0)

HISTORY = ("system_default", "keep_last", "keep_all", "unknown")
RELIABILITY = ("system_default", "reliable", "best_effort", "unknown", "best_available")
DURABILITY = ("system_default", "transient_local", "volatile", "unknown", "best_available")
LIVELINESS = ("system_default", "automatic", "manual_by_node", "manual_by_topic", "unknown", "best_available")

# "Infinity" as RMW implementations reported it before Galactic; rosbag2 reads them as infinite.
_FOXY_INFINITIES = {(0x7FFFFFFF, 0xFFFFFFFF), (0x7FFFFFFF, 0x7FFFFFFF), divmod(0x7FFFFFFFFFFFFFFF, 10**9)}


@dataclass(frozen=True)
class QosProfile:
    """One offered QoS profile; the defaults are rmw's ``rmw_qos_profile_default``."""

    history: str = "keep_last"
    depth: int = 10
    reliability: str = "reliable"
    durability: str = "volatile"
    deadline: tuple[int, int] = UNSPECIFIED
    lifespan: tuple[int, int] = UNSPECIFIED
    liveliness: str = "system_default"
    liveliness_lease_duration: tuple[int, int] = UNSPECIFIED
    avoid_ros_namespace_conventions: bool = False

    def __post_init__(self):
        for name, allowed in (
            ("history", HISTORY),
            ("reliability", RELIABILITY),
            ("durability", DURABILITY),
            ("liveliness", LIVELINESS),
        ):
            if getattr(self, name) not in allowed:
                raise ValueError(f"QoS {name} {getattr(self, name)!r} is not one of {', '.join(allowed)}")
        if self.depth < 0:
            raise ValueError(f"QoS depth must be >= 0, got {self.depth}")

    def to_node(self) -> dict:
        """The profile as the YAML mapping rosbag2 writes (keys in rosbag2's order)."""
        return {
            "history": self.history,
            "depth": self.depth,
            "reliability": self.reliability,
            "durability": self.durability,
            "deadline": _duration_node(self.deadline),
            "lifespan": _duration_node(self.lifespan),
            "liveliness": self.liveliness,
            "liveliness_lease_duration": _duration_node(self.liveliness_lease_duration),
            "avoid_ros_namespace_conventions": self.avoid_ros_namespace_conventions,
        }

    @classmethod
    def from_node(cls, node: dict) -> "QosProfile":
        """Parse one profile of metadata version 9 (policy names) or <= 8 (policy numbers)."""
        try:
            return cls(
                history=_policy(node["history"], HISTORY),
                depth=int(node["depth"]),
                reliability=_policy(node["reliability"], RELIABILITY),
                durability=_policy(node["durability"], DURABILITY),
                deadline=_duration(node["deadline"]),
                lifespan=_duration(node["lifespan"]),
                liveliness=_policy(node["liveliness"], LIVELINESS),
                liveliness_lease_duration=_duration(node["liveliness_lease_duration"]),
                avoid_ros_namespace_conventions=bool(node["avoid_ros_namespace_conventions"]),
            )
        except (KeyError, TypeError) as error:
            raise ValueError(f"malformed QoS profile {node!r}: {error!r}") from None


def profiles_to_nodes(profiles: list[QosProfile]) -> list[dict]:
    """The sequence written under ``offered_qos_profiles`` in ``metadata.yaml``."""
    return [profile.to_node() for profile in profiles]


def profiles_to_yaml(profiles: list[QosProfile]) -> str:
    """The string written in the MCAP channel's ``offered_qos_profiles`` metadata."""
    return dump(profiles_to_nodes(profiles))


def profiles_from_yaml(value: str | list | None) -> list[QosProfile]:
    """Parse ``offered_qos_profiles`` given as a YAML string (channel, v<=8) or a sequence (v9)."""
    if value is None or value == "":
        return []
    nodes = yaml.safe_load(value) if isinstance(value, str) else value
    if not isinstance(nodes, list):
        raise ValueError(f"offered_qos_profiles must be a sequence, got {nodes!r}")
    return [QosProfile.from_node(node) for node in nodes]


def _duration_node(duration: tuple[int, int]) -> dict:
    return {"sec": duration[0], "nsec": duration[1]}


def _duration(node: dict) -> tuple[int, int]:
    duration = (int(node["sec"]), int(node["nsec"]))
    return INFINITE if duration in _FOXY_INFINITIES else duration


def _policy(value, names: tuple[str, ...]) -> str:
    if isinstance(value, int):
        if not 0 <= value < len(names):
            raise ValueError(f"QoS policy number {value} is out of range for {names}")
        return names[value]
    return str(value)


def subscription_for_offers(offers: list[QosProfile], depth: int, history: str = "keep_last") -> QosProfile:
    """The QoS to subscribe with so every offering publisher connects (rosbag2's
    ``adapt_request_to_offers``): reliable / transient-local only if all publishers offer it; the reader's
    ``history`` is the caller's (``keep_all`` ignores ``depth``)."""
    reliable = bool(offers) and all(offer.reliability == "reliable" for offer in offers)
    transient_local = bool(offers) and all(offer.durability == "transient_local" for offer in offers)
    return QosProfile(
        history=history,
        depth=depth,
        reliability="reliable" if reliable else "best_effort",
        durability="transient_local" if transient_local else "volatile",
    )


def publisher_for_recorded(offers: list[QosProfile], depth: int) -> QosProfile:
    """The QoS to play a topic back with (rosbag2's ``adapt_offer_to_recorded_offers``): the
    recorded offer when all publishers agreed on the policies that decide compatibility, else
    rmw's default; the history is a keep-last of ``depth`` (live publishers do not report theirs)."""
    decisive = {
        (
            offer.reliability,
            offer.durability,
            offer.deadline,
            offer.liveliness,
            offer.liveliness_lease_duration,
        )
        for offer in offers
    }
    base = offers[0] if len(decisive) == 1 else QosProfile()
    return replace(base, history="keep_last", depth=depth)
