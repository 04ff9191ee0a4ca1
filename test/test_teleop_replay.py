"""A recorded operator session replayed through a fresh ff_teleop reproduces the recorded joint commands.

``bags/reference/teleop_session`` is a tracking-mode approach recorded by the suite (bags/README.md).
Its inputs — joint states, base pose, target pose and twist, the operator's twists — are played back
with `ff play`; ff_teleop, started in tracking mode as the session's was switched to, answers with
joint commands that are compared with the recorded ones at the same bag time.
"""

from pathlib import Path

import numpy as np
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from ros_helpers import NodeProcess, spin_until
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from ff_msgs_py.messages import decoded_messages

SESSION = Path(__file__).resolve().parents[1] / "bags" / "reference" / "teleop_session"
INPUTS = ["/joint_states", "/base_pose", "/target_pose", "/target_twist", "/ff_teleop/twist_cmds"]
RATE_LIMIT = np.radians(5.0)
# Replay timing differs from the recording by a DDS hop and scheduling (a few ms); the commands change
# by < 1e-3 rad/s per 10 ms cycle while tracking, so the same inputs must give commands this close.
TOLERANCE = 0.05 * RATE_LIMIT


def recorded(topic: str):
    return [(log_time, message) for t, log_time, message in decoded_messages(SESSION, [topic]) if t == topic]


def test_replayed_session_reproduces_the_recorded_joint_commands():
    commands = recorded("/joint_velocity_commands")
    joint_states = recorded("/joint_states")
    command_times = np.array([t for t, _ in commands], dtype=np.int64)
    command_values = np.array([m.data for _, m in commands])
    assert len(commands) > 300 and np.abs(command_values).max() > 0.5 * RATE_LIMIT  # the session moved

    teleop = NodeProcess.ros_node("ff_teleop", "teleop_node", "-p", "initial_mode:=track")
    teleop.wait_for_line("teleop ready")
    rclpy.init()
    node = rclpy.create_node("teleop_replay_test")
    replayed: list[tuple[int, np.ndarray]] = []
    offsets: list[int] = []  # receive time - log time of replayed joint states: bag time -> now
    recorded_stamps = {(m.header.stamp.sec, m.header.stamp.nanosec): t for t, m in joint_states}
    now = lambda: node.get_clock().now().nanoseconds  # noqa: E731

    def on_joint_state(message: JointState) -> None:
        log_time = recorded_stamps.get((message.header.stamp.sec, message.header.stamp.nanosec))
        if log_time is not None:
            offsets.append(now() - log_time)

    reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    node.create_subscription(JointState, "/joint_states", on_joint_state, reliable)
    node.create_subscription(
        Float64MultiArray, "/joint_velocity_commands", lambda m: replayed.append((now(), np.array(m.data))), reliable
    )
    player = NodeProcess.ff("play", str(SESSION), "--topics", *INPUTS, "--wait-for-subscribers")
    try:
        spin_until(node, lambda: player.process.poll() is not None, timeout=120, what="the playback to end")
        assert player.process.returncode == 0, "".join(player.lines)
    finally:
        node.destroy_node()
        rclpy.shutdown()
        assert teleop.stop() == 0, "".join(teleop.lines)
    offset = int(np.median(offsets))
    # Commands of the replay while its inputs were flowing, mapped to bag time.
    moving = [(t - offset, c) for t, c in replayed if command_times[0] <= t - offset <= command_times[-1]]
    assert len(moving) > 0.8 * len(commands)
    errors = []
    for bag_time, command in moving:
        i = int(np.clip(np.searchsorted(command_times, bag_time), 1, len(commands) - 1))
        nearest = min((i - 1, i), key=lambda k: abs(command_times[k] - bag_time))
        errors.append(np.abs(command - command_values[nearest]).max())
    errors = np.array(errors)
    assert np.percentile(errors, 95) < TOLERANCE, f"95th percentile {np.percentile(errors, 95):.2e} rad/s"
    assert np.median(errors) < 0.2 * TOLERANCE, f"median {np.median(errors):.2e} rad/s"
