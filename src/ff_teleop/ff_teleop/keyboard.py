"""Key bindings of the keyboard operator station (ROS-free, so the mapping is testable on its own).

Translation ``w/s`` ±x, ``a/d`` ±y, ``r/f`` ±z; rotation ``i/k`` ±x, ``j/l`` ±y, ``u/o`` ±z — in the
frame the station commands in (``world`` or ``ee``, toggled with ``e``). ``space`` stops, ``t``
toggles jog/track, ``p`` toggles pause, ``g`` grasps (ff_teleop's ``~/grasp``), ``b`` brings the grasped target to rest
(stabilise mode, once captured; ``t`` leaves it), ``h`` prints this help, ``q`` quits.
"""

import dataclasses

import numpy as np

from ff_kinematics.parameters import check_fields, parameter

LINEAR_KEYS = {"w": (0, 1.0), "s": (0, -1.0), "a": (1, 1.0), "d": (1, -1.0), "r": (2, 1.0), "f": (2, -1.0)}
ANGULAR_KEYS = {"i": (3, 1.0), "k": (3, -1.0), "j": (4, 1.0), "l": (4, -1.0), "u": (5, 1.0), "o": (5, -1.0)}
ACTIONS = {
    " ": "stop",
    "t": "toggle_mode",
    "p": "toggle_pause",
    "e": "toggle_frame",
    "g": "grasp",
    "b": "stabilise",
    "h": "help",
    "q": "quit",
}
HELP = __doc__.split("\n\n", 1)[1].strip()


@dataclasses.dataclass(frozen=True)
class KeyboardConfig:
    """How fast the keys drive the tool, and how a station publishes."""

    rate: float = parameter(20.0, "command rate", unit="Hz", minimum=1.0)
    linear_speed: float = parameter(0.02, "speed per linear key", unit="m/s", minimum=0.0)
    angular_speed: float = parameter(0.02, "angular speed per angular key", unit="rad/s", minimum=0.0)
    key_timeout: float = parameter(
        0.6, "time a key press keeps commanding (terminal auto-repeat refreshes it)", unit="s", minimum=0.0
    )
    frame: str = parameter("world", "initial command frame", choices=("world", "ee"))
    teleop_node: str = parameter("/ff_teleop", "name of the ff_teleop node to command")

    def __post_init__(self):
        check_fields(self)


def twist_for_key(key: str, linear_speed: float, angular_speed: float) -> np.ndarray | None:
    """The twist a motion key commands (m/s, rad/s), or None for a key that is not a motion key."""
    binding = LINEAR_KEYS.get(key) or ANGULAR_KEYS.get(key)
    if binding is None:
        return None
    axis, sign = binding
    twist = np.zeros(6)
    twist[axis] = sign * (linear_speed if axis < 3 else angular_speed)
    return twist
