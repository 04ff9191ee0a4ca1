"""What a console page may send the console server, validated before anything acts on it (ROS-free).

Client messages are JSON objects of at most :data:`MAX_MESSAGE_BYTES` with a ``type`` and exactly the
fields of that type; numbers must be finite and within the configured speeds. A message that breaks a
rule raises :class:`Rejected` with the reason, which the server sends back (``{"type": "rejected",
"reason": ...}``) and otherwise ignores: nothing in a message is evaluated, looked up by name or passed
on unchecked. Rates are limited per connection by :class:`RateLimit` (token buckets), and motion by
:class:`MotionControl`: one client at a time, across the page's and Foxglove's, within the console's
rate across all of them.

>>> limits = Limits(max_linear_speed=0.1, max_angular_speed=0.1)
>>> parse('{"type": "twist", "linear": [0.02, 0, 0], "angular": [0, 0, 0], "frame": "ee"}', limits)
Twist(linear=(0.02, 0.0, 0.0), angular=(0.0, 0.0, 0.0), frame='ee')
>>> parse('{"type": "twist", "linear": [1, 0, 0], "angular": [0, 0, 0], "frame": "ee"}', limits)
Traceback (most recent call last):
...
ff_console.protocol.Rejected: twist: linear speed 1 m/s is above the console's limit of 0.1 m/s
"""

from __future__ import annotations

import json
import math
import threading
import time
from dataclasses import dataclass

MAX_MESSAGE_BYTES = 1024
"""Longest client message accepted (the longest valid one, a twist, is about 120 bytes)."""
FRAMES = ("world", "ee")
MODES = ("jog", "track")


class Rejected(ValueError):
    """A client message that breaks the protocol; ``str()`` is the reason sent back to the client."""


@dataclass(frozen=True)
class Limits:
    """Bounds the server enforces on client commands."""

    max_linear_speed: float
    """m/s: largest norm of a commanded linear velocity."""
    max_angular_speed: float
    """rad/s: largest norm of a commanded angular velocity."""


@dataclass(frozen=True)
class Twist:
    """An operator twist: m/s and rad/s in the axes of ``frame`` (world or ee)."""

    linear: tuple[float, float, float]
    angular: tuple[float, float, float]
    frame: str


@dataclass(frozen=True)
class SetMode:
    mode: str


@dataclass(frozen=True)
class Pause:
    paused: bool


@dataclass(frozen=True)
class Plan:
    """Ask ff_planner for the optimal initial configuration (its defaults: section 5.2's problem)."""


@dataclass(frozen=True)
class CancelPlan:
    pass


@dataclass(frozen=True)
class ResetToPlan:
    """Reset ff_sim to the last plan's start."""


@dataclass(frozen=True)
class Grasp:
    """Close the capture tool: ff_teleop's ``~/grasp`` (which may refuse, saying why)."""


ClientMessage = Twist | SetMode | Pause | Plan | CancelPlan | ResetToPlan | Grasp
_FIELDS = {
    "twist": {"linear", "angular", "frame"},
    "mode": {"mode"},
    "pause": {"paused"},
    "plan": set(),
    "cancel_plan": set(),
    "reset": set(),
    "grasp": set(),
}


def parse(text: str | bytes, limits: Limits) -> ClientMessage:
    """The command in a client's text frame; :class:`Rejected` with the reason if it is not a valid one."""
    if isinstance(text, bytes):
        raise Rejected("binary frames are not part of the console protocol; send JSON text")
    if len(text.encode()) > MAX_MESSAGE_BYTES:
        raise Rejected(f"message of {len(text.encode())} bytes is longer than {MAX_MESSAGE_BYTES}")
    try:
        message = json.loads(text, parse_constant=_no_constant)
    except ValueError as error:
        raise Rejected(f"not JSON: {error}") from None
    if not isinstance(message, dict) or not isinstance(message.get("type"), str):
        raise Rejected('a message must be a JSON object with a string "type"')
    kind = message.pop("type")
    if kind not in _FIELDS:
        raise Rejected(f"unknown message type {kind!r}; known: {', '.join(_FIELDS)}")
    if set(message) != _FIELDS[kind]:
        raise Rejected(f"{kind}: fields must be exactly {sorted(_FIELDS[kind])}, got {sorted(message)}")
    if kind == "twist":
        return _twist(message, limits)
    if kind == "mode":
        if message["mode"] not in MODES:
            raise Rejected(f"mode: {message['mode']!r} is not one of {', '.join(MODES)}")
        return SetMode(message["mode"])
    if kind == "pause":
        if not isinstance(message["paused"], bool):
            raise Rejected("pause: paused must be true or false")
        return Pause(message["paused"])
    return {"plan": Plan, "cancel_plan": CancelPlan, "reset": ResetToPlan, "grasp": Grasp}[kind]()


def _no_constant(name: str):
    raise ValueError(f"{name} is not a number")


def _vector(message: dict, name: str) -> tuple[float, float, float]:
    value = message[name]
    if (
        not isinstance(value, list)
        or len(value) != 3
        or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
    ):
        raise Rejected(f"twist: {name} must be a list of 3 numbers")
    try:
        vector = tuple(float(v) for v in value)
    except OverflowError:  # an integer beyond a double (10**400): JSON integers have no bound
        raise Rejected(f"twist: {name} holds an integer too large for a number (a double)") from None
    if not all(math.isfinite(v) for v in vector):
        raise Rejected(f"twist: {name} must be finite")
    return vector


def _twist(message: dict, limits: Limits) -> Twist:
    linear, angular = _vector(message, "linear"), _vector(message, "angular")
    if message["frame"] not in FRAMES:
        raise Rejected(f"twist: frame {message['frame']!r} is not one of {', '.join(FRAMES)}")
    for name, vector, bound, unit in (
        ("linear", linear, limits.max_linear_speed, "m/s"),
        ("angular", angular, limits.max_angular_speed, "rad/s"),
    ):
        speed = math.sqrt(sum(v * v for v in vector))
        if speed > bound * (1.0 + 1e-9):
            raise Rejected(
                f"twist: {name} speed {speed:g} {unit} is above the console's limit of {bound:g} {unit}"
            )
    return Twist(linear, angular, message["frame"])


class RateLimit:
    """A token bucket: ``burst`` messages at once, ``rate`` per second sustained.

    >>> bucket = RateLimit(rate=10.0, burst=2, clock=iter([0.0, 0.0, 0.0, 0.1]).__next__)
    >>> [bucket.allow() for _ in range(4)]
    [True, True, False, True]
    """

    def __init__(self, rate: float, burst: int, clock=time.monotonic):
        self.rate, self.burst, self.clock = rate, float(burst), clock
        self.tokens = float(burst)
        self.last = None

    def allow(self) -> bool:
        now = self.clock()
        if self.last is not None:
            self.tokens = min(self.burst, self.tokens + (now - self.last) * self.rate)
        self.last = now
        if self.tokens >= 1.0:
            self.tokens -= 1.0
            return True
        return False


class MotionControl:
    """Which client commands motion, one at a time across the page's WebSockets and Foxglove's clients,
    and the console's twist rate across all of them (thread-safe: both servers call it from their
    threads). A client keeps control until ``hold`` s after its last twist; another one's twist is
    :class:`Rejected` meanwhile, saying who holds it.

    >>> now = [0.0]
    >>> control = MotionControl(hold=1.0, rate=100.0, burst=20, clock=lambda: now[0])
    >>> control.take("page 1"); now[0] = 0.5; control.take("page 1")
    >>> now[0] = 1.6; control.take("Foxglove client 2")  # page 1's last twist was 1.1 s ago
    >>> now[0] = 1.7; control.take("page 1")
    Traceback (most recent call last):
    ...
    ff_console.protocol.Rejected: twist: another console (Foxglove client 2) is commanding the arm; \
a console takes over 1 s after its last twist
    """

    def __init__(self, hold: float, rate: float, burst: int, clock=time.monotonic):
        self.hold, self.rate, self.clock = hold, rate, clock
        self.bucket = RateLimit(rate, burst, clock)
        self.holder: str | None = None
        self.last = -math.inf
        self._lock = threading.Lock()

    def take(self, client: str) -> None:
        """Let ``client``'s twist through (it then holds control), or :class:`Rejected` with the reason."""
        with self._lock:
            now = self.clock()
            if self.holder not in (None, client) and now - self.last < self.hold:
                raise Rejected(
                    f"twist: another console ({self.holder}) is commanding the arm; a console takes over "
                    f"{self.hold:g} s after its last twist"
                )
            if not self.bucket.allow():
                raise Rejected(
                    f"twist: more than the console's rate of {self.rate:g} twists/s across all its clients"
                )
            self.holder, self.last = client, now

    def release(self, client: str) -> None:
        """``client`` is gone: another may take control at once."""
        with self._lock:
            if self.holder == client:
                self.holder = None
