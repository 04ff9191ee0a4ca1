"""keyboard_station: drive ff_teleop from a terminal (keys in ff_teleop.keyboard; ``h`` shows them).

Publishes geometry_msgs/TwistStamped on ``/ff_teleop/twist_cmds`` at ``rate`` Hz: the twist of the
motion key last pressed while its auto-repeat keeps arriving (``key_timeout``), zero otherwise. Mode (jog/track; stabilise once the target is grasped), pause and grasp keys call ff_teleop's
``~/set_mode``, ``~/pause`` and ``~/grasp`` (the mode's and the grasp's answers printed). Needs a terminal
on stdin.
"""

import select
import sys
import termios
import tty

import numpy as np
from geometry_msgs.msg import TwistStamped
from rclpy.node import Node
from std_srvs.srv import SetBool, Trigger

from ff_kinematics.nodes.node_tools import declare_configs, run_node
from ff_msgs.srv import SetTeleopMode
from ff_msgs_py.convert import array_to_twist
from ff_teleop.keyboard import ACTIONS, HELP, KeyboardConfig, twist_for_key
from ff_teleop.nodes.qos import OPERATOR_LINK_QOS

CONFIGS = (KeyboardConfig,)


class KeyboardStation(Node):
    default_name = "keyboard_station"

    def __init__(self, **kwargs):
        super().__init__(self.default_name, **kwargs)
        self.config = config = declare_configs(self, *CONFIGS)
        if not sys.stdin.isatty():
            raise ValueError("keyboard_station needs a terminal on stdin")
        teleop = config.teleop_node.rstrip("/")
        self.publisher = self.create_publisher(TwistStamped, f"{teleop}/twist_cmds", OPERATOR_LINK_QOS)
        self.mode_client = self.create_client(SetTeleopMode, f"{teleop}/set_mode")
        self.pause_client = self.create_client(SetBool, f"{teleop}/pause")
        self.grasp_client = self.create_client(Trigger, f"{teleop}/grasp")
        self.frame = config.frame
        self.mode = SetTeleopMode.Request.MODE_JOG
        self.paused = False
        self.twist = np.zeros(6)
        self.pressed_at = -np.inf
        self.terminal_settings = termios.tcgetattr(sys.stdin)
        tty.setcbreak(sys.stdin.fileno())
        self.create_timer(1.0 / config.rate, self.on_tick)
        print(HELP, flush=True)

    def destroy_node(self):
        termios.tcsetattr(sys.stdin, termios.TCSADRAIN, self.terminal_settings)
        return super().destroy_node()

    def on_tick(self) -> None:
        now = self.get_clock().now().nanoseconds * 1e-9
        while select.select([sys.stdin], [], [], 0.0)[0]:
            self.on_key(sys.stdin.read(1), now)
        twist = self.twist if now - self.pressed_at <= self.config.key_timeout else np.zeros(6)
        message = TwistStamped(twist=array_to_twist(twist))
        message.header.stamp = self.get_clock().now().to_msg()
        message.header.frame_id = self.frame
        self.publisher.publish(message)

    def on_key(self, key: str, now: float) -> None:
        twist = twist_for_key(key, self.config.linear_speed, self.config.angular_speed)
        if twist is not None:
            self.twist, self.pressed_at = twist, now
            return
        action = ACTIONS.get(key)
        if action == "stop":
            self.twist = np.zeros(6)
        elif action == "toggle_frame":
            self.frame = "ee" if self.frame == "world" else "world"
            print(f"commanding in {self.frame}", flush=True)
        elif action == "toggle_mode":
            track = self.mode != SetTeleopMode.Request.MODE_TRACK
            self.request_mode(SetTeleopMode.Request.MODE_TRACK if track else SetTeleopMode.Request.MODE_JOG)
        elif action == "stabilise":
            self.request_mode(SetTeleopMode.Request.MODE_STABILISE)
        elif action == "toggle_pause":
            self.paused = not self.paused
            self.pause_client.call_async(SetBool.Request(data=self.paused))
            print("paused" if self.paused else "resumed", flush=True)
        elif action == "grasp":
            self.grasp_client.call_async(Trigger.Request()).add_done_callback(print_answer("grasp"))
        elif action == "help":
            print(HELP, flush=True)
        elif action == "quit":
            raise SystemExit(0)

    def request_mode(self, mode: int) -> None:
        """Ask ff_teleop for ``mode``; its answer (the mode, or why it refused) is printed."""
        before, self.mode = self.mode, mode

        def answered(future) -> None:
            print_answer("set_mode")(future)
            if future.result() is None or not future.result().success:
                self.mode = before  # refused: ff_teleop stays in the mode it had

        self.mode_client.call_async(SetTeleopMode.Request(mode=mode)).add_done_callback(answered)


def print_answer(service: str):
    """A done callback printing a service's answer (or why there was none)."""
    return lambda future: print(
        future.result().message if future.result() is not None else f"{service}: {future.exception()}",
        flush=True,
    )


def main(args=None) -> None:
    run_node(KeyboardStation, args)
