"""Key bindings of the keyboard operator station (ROS-free, so the mapping is testable on its own).

Translation ``w/s`` ±x, ``a/d`` ±y, ``r/f`` ±z; rotation ``i/k`` ±x, ``j/l`` ±y, ``u/o`` ±z — in the
frame the station commands in (``world`` or ``ee``, toggled with ``e``). ``space`` stops, ``t``
toggles jog/track, ``p`` toggles pause, ``h`` prints this help, ``q`` quits.
"""

import numpy as np

LINEAR_KEYS = {"w": (0, 1.0), "s": (0, -1.0), "a": (1, 1.0), "d": (1, -1.0), "r": (2, 1.0), "f": (2, -1.0)}
ANGULAR_KEYS = {"i": (3, 1.0), "k": (3, -1.0), "j": (4, 1.0), "l": (4, -1.0), "u": (5, 1.0), "o": (5, -1.0)}
ACTIONS = {
    " ": "stop",
    "t": "toggle_mode",
    "p": "toggle_pause",
    "e": "toggle_frame",
    "h": "help",
    "q": "quit",
}
HELP = __doc__.split("\n\n", 1)[1].strip()


def twist_for_key(key: str, linear_speed: float, angular_speed: float) -> np.ndarray | None:
    """The twist a motion key commands (m/s, rad/s), or None for a key that is not a motion key."""
    binding = LINEAR_KEYS.get(key) or ANGULAR_KEYS.get(key)
    if binding is None:
        return None
    axis, sign = binding
    twist = np.zeros(6)
    twist[axis] = sign * (linear_speed if axis < 3 else angular_speed)
    return twist
