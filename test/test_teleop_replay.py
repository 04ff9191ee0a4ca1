"""A recorded operator session replayed through a fresh ff_teleop reproduces the recorded joint commands.

``bags/reference/teleop_session`` is a tracking-mode approach recorded by the suite (bags/README.md),
its operator without tremor: with white noise on each command the replay's commands would depend on
which of two consecutive noisy twists a cycle saw, which no replay controls.
Its inputs — joint states, base pose, target pose and twist, the operator's twists — are played back
with `ff play`; ff_teleop, switched to tracking mode at the bag time the session's was (a tracking arm
follows the target with no operator twist, so the moment tracking begins fixes its reference), answers
with joint commands that are compared with the recorded ones at the same bag time.
"""

from pathlib import Path

import numpy as np
import rclpy
import rclpy.parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from ff_bag.messages import decoded_messages
from ff_msgs.srv import SetTeleopMode
from ros_helpers import NodeProcess, spin_until

SESSION = Path(__file__).resolve().parents[1] / "bags" / "reference" / "teleop_session"
INPUTS = ["/joint_states", "/base_pose", "/target_pose", "/target_twist", "/ff_teleop/twist_cmds"]
RATE_LIMIT = np.radians(5.0)
# ff_sim, ff_teleop and the station run unsynchronised (100, 100 and 50 Hz): a cycle sees this or the
# previous joint state, target pose and operator twist, so the recorded commands themselves step by up
# to 3e-3 rad/s from one cycle to the next, and a replay meets other combinations of fresh and one-cycle-old
# inputs. A replayed command is compared with the recorded ones within +-2.5 cycles of it. Measured here:
# median 2e-4 to 4e-4 rad/s, 95th percentile 4e-3 to 5e-3 rad/s (5 % of the rate limit); a command in
# the wrong frame or mode, or without the null-space objectives, is off by a large fraction of the limit.
TIME_WINDOW_NS = 25_000_000
CLOCK_RATE = 1000.0  # Hz of /clock: ff_teleop's 100 Hz timer runs on it
PLAY_RATE = 0.25
MEDIAN_TOLERANCE = 0.01 * RATE_LIMIT
PERCENTILE_95_TOLERANCE = 0.1 * RATE_LIMIT


def recorded(topic: str):
    return [(log_time, message) for t, log_time, message in decoded_messages(SESSION, [topic]) if t == topic]


def test_replayed_session_reproduces_the_recorded_joint_commands():
    commands = recorded("/joint_velocity_commands")
    joint_states = recorded("/joint_states")
    command_times = np.array([t for t, _ in commands], dtype=np.int64)
    command_values = np.array([m.data for _, m in commands])
    assert len(commands) > 300 and np.abs(command_values).max() > 0.5 * RATE_LIMIT  # the session moved

    # The session's ff_teleop was halted in jog mode until the station's first twist arrived, and took up the
    # tracking reference at that cycle: switched here at that twist's bag time.
    switched_at = recorded("/ff_teleop/twist_cmds")[0][0]
    # On the bag's clock, as a replay must be: ff_teleop judges a twist's age by its stamp too.
    teleop = NodeProcess.ros_node("ff_teleop", "teleop_node", "-p", "use_sim_time:=true")
    teleop.wait_for_line("teleop ready")
    rclpy.init()
    # This node on the bag's clock too, so that the switch to tracking lands at the recorded bag time to
    # within a /clock tick, and the playback at a quarter of real time makes the call's own latency a quarter
    # as long in bag time (the docking point moves 0.35 mm per 10 ms of it: the reference's offset).
    node = rclpy.create_node(
        "teleop_replay_test", parameter_overrides=[rclpy.parameter.Parameter("use_sim_time", value=True)]
    )
    replayed: list[tuple[int, np.ndarray]] = []
    offsets: list[int] = []  # receive time - log time of replayed joint states, both bag time
    recorded_stamps = {(m.header.stamp.sec, m.header.stamp.nanosec): t for t, m in joint_states}
    now = lambda: node.get_clock().now().nanoseconds  # noqa: E731

    def on_joint_state(message: JointState) -> None:
        log_time = recorded_stamps.get((message.header.stamp.sec, message.header.stamp.nanosec))
        if log_time is not None:
            offsets.append(now() - log_time)

    reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    node.create_subscription(JointState, "/joint_states", on_joint_state, reliable)
    node.create_subscription(
        Float64MultiArray,
        "/joint_velocity_commands",
        lambda m: replayed.append((now(), np.array(m.data))),
        reliable,
    )
    set_mode = node.create_client(SetTeleopMode, "/ff_teleop/set_mode")
    switch: list = []  # the set_mode call, once made

    def played_and_switched() -> bool:
        if not switch and offsets and now() - int(np.median(offsets)) >= switched_at:
            switch.append(set_mode.call_async(SetTeleopMode.Request(mode=SetTeleopMode.Request.MODE_TRACK)))
        return player.process.poll() is not None

    spin_until(node, set_mode.service_is_ready, what="/ff_teleop/set_mode")
    player = NodeProcess.ff(
        "play", str(SESSION), "--topics", *INPUTS, "--wait-for-subscribers", "--clock", str(CLOCK_RATE),
        "--rate", str(PLAY_RATE),
    )  # fmt: skip
    try:
        spin_until(node, played_and_switched, timeout=120, what="the playback to end")
        assert switch and switch[0].done() and switch[0].result().success, "tracking mode was not entered"
        assert player.process.returncode == 0, "".join(player.lines)
    finally:
        node.destroy_node()
        rclpy.shutdown()
        assert teleop.stop() == 0, "".join(teleop.lines)
    offset = int(np.median(offsets))
    # Commands of the replay while its inputs were flowing, mapped to bag time.
    # ... up to the operator's last twist: the session was recorded when a tracking ff_teleop halted once the
    # operator stopped; it now holds the docking point (issue 18 section 4, tested in test_teleop_controller).
    last_twist = recorded("/ff_teleop/twist_cmds")[-1][0]
    end = min(command_times[-1], last_twist)
    moving = [(t - offset, c) for t, c in replayed if command_times[0] <= t - offset <= end]
    assert len(moving) > 0.8 * np.count_nonzero(command_times <= end)
    errors = []
    for bag_time, command in moving:
        # The recorded commands of the same moment, within the jitter of the two runs' timing.
        window = np.abs(command_times - bag_time) <= TIME_WINDOW_NS
        if window.any():
            errors.append(np.abs(command_values[window] - command).max(axis=1).min())
    errors = np.array(errors)
    assert len(errors) > 0.8 * np.count_nonzero(command_times <= end)
    assert np.percentile(errors, 95) < PERCENTILE_95_TOLERANCE, (
        f"95th percentile {np.percentile(errors, 95):.2e}"
    )
    assert np.median(errors) < MEDIAN_TOLERANCE, f"median {np.median(errors):.2e} rad/s"
