"""ff_sim across processes: joint-rate commands move the arm, momentum stays zero, the target spins, reset works."""

import itertools
import math

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import PoseStamped, TwistStamped
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from ff_kinematics import FreeFloatingRobot
from ff_kinematics.nodes.sim_node import SimNodeSettings
from ff_msgs.srv import ResetSimulation
from ff_msgs_py.convert import float64_multi_array, pose_to_array, twist_to_array
from ros_helpers import NodeProcess, spin_until, wait_for_publishers, wait_for_subscribers

ROBOT = FreeFloatingRobot.reference("tecsas")
RATE = 100.0
Q0 = [0.3, -0.6, 0.2, 1.4, -0.3, 0.8, 0.1]
TARGET_SPIN = 4.0 * math.pi / 180.0


def quaternion_angle(qa, qb) -> float:
    """Rotation angle between two (x, y, z, w) unit quaternions."""
    return 2.0 * math.acos(min(1.0, abs(float(np.dot(qa, qb)))))


@pytest.fixture(scope="module")
def sim():
    process = NodeProcess.ros_node(
        "ff_kinematics",
        "sim_node",
        "-p", f"publish_rate:={RATE}",
        "-p", f"initial_joint_positions:={Q0}",
        "-p", "command_timeout:=0.3",
        "-p", f"target_angular_velocity:=[0.0, 0.0, {TARGET_SPIN}]",
    )  # fmt: skip
    process.wait_for_line("simulating")
    rclpy.init()
    node = rclpy.create_node("sim_node_test")
    samples = {"joint_states": [], "base_pose": [], "base_twist": [], "target_pose": [], "target_twist": []}
    types = {"joint_states": JointState, "base_pose": PoseStamped, "base_twist": TwistStamped,
             "target_pose": PoseStamped, "target_twist": TwistStamped}  # fmt: skip
    for topic, message_type in types.items():
        node.create_subscription(message_type, topic, samples[topic].append, 1000)
    command_pub = node.create_publisher(Float64MultiArray, "joint_velocity_commands", 10)
    reset = node.create_client(ResetSimulation, "/ff_sim/reset")
    wait_for_subscribers(node, command_pub)
    for topic in types:
        wait_for_publishers(node, f"/{topic}")
    spin_until(node, reset.service_is_ready, what="/ff_sim/reset")
    yield node, process, samples, command_pub, reset
    node.destroy_node()
    rclpy.shutdown()
    assert process.stop() == 0, "".join(process.lines)


def states_by_stamp(samples):
    """Joint state, base pose and base twist of the same instants (the node stamps all of a step alike)."""

    def key(message):
        return (message.header.stamp.sec, message.header.stamp.nanosec)

    poses = {key(m): m for m in samples["base_pose"]}
    twists = {key(m): m for m in samples["base_twist"]}
    return [
        (j, poses[key(j)], twists[key(j)])
        for j in samples["joint_states"]
        if key(j) in poses and key(j) in twists
    ]


def call(node, client, request):
    future = client.call_async(request)
    spin_until(node, future.done, what="the reset response")
    return future.result()


def test_commanded_motion_keeps_momentum_zero_and_com_fixed(sim):
    node, _, samples, command_pub, reset = sim
    assert call(
        node, reset, ResetSimulation.Request(joint_positions=Q0, base_pose=[0, 0, 0, 0, 0, 0, 1.0])
    ).success
    command = np.array([0.05, -0.04, 0.06, 0.03, -0.05, 0.04, 0.06])  # rad/s, within the 5 deg/s limits
    for values in samples.values():
        values.clear()
    count = 0

    def send_and_count():
        command_pub.publish(float64_multi_array(command))
        return len(samples["joint_states"]) >= 200

    spin_until(node, send_and_count, timeout=30, what="200 joint states under command")
    triples = states_by_stamp(samples)
    moving = [(j, p, t) for j, p, t in triples if np.allclose(j.velocity, command)]
    assert len(moving) > 100
    com0 = None
    for joint_state, pose, twist in moving:
        q = np.array(joint_state.position)
        base_pose, base_twist = pose_to_array(pose), twist_to_array(twist)
        momentum = ROBOT.momentum(q, base_pose, np.array(joint_state.velocity), base_twist)
        assert np.linalg.norm(momentum[:3]) < 1e-9 * ROBOT.total_mass
        assert np.linalg.norm(momentum[3:]) < 1e-9 * ROBOT.total_mass
        com = ROBOT.center_of_mass(q, base_pose)
        com0 = com if com0 is None else com0
        np.testing.assert_allclose(com, com0, atol=1e-7)
        count += 1

    # Joint positions advance by command * dt per step, dt the difference of the stamps, at most max_step
    # (a process this loaded machine stalled longer does not jump): consecutive steps both under command.
    def stamp(joint_state):
        return joint_state.header.stamp.sec * 10**9 + joint_state.header.stamp.nanosec

    steps = [(a, b) for (a, _, _), (b, _, _) in itertools.pairwise(triples) if all(
        np.allclose(j.velocity, command) for j in (a, b))]  # fmt: skip
    assert len(steps) > 50
    advanced = np.array([np.subtract(b.position, a.position) for a, b in steps])
    dt = np.minimum([(stamp(b) - stamp(a)) * 1e-9 for a, b in steps], SimNodeSettings().max_step)
    np.testing.assert_allclose(advanced, np.outer(dt, command), atol=1e-12)
    assert count == len(moving)


def test_target_spins_at_its_rate_about_its_axis(sim):
    node, _, samples, _, _ = sim
    for values in samples.values():
        values.clear()
    spin_until(node, lambda: len(samples["target_pose"]) >= 101, what="101 target poses")
    poses = samples["target_pose"][:101]
    angle = quaternion_angle(pose_to_array(poses[0])[3:], pose_to_array(poses[-1])[3:])
    # The plant's time: each step the stamps' difference, at most max_step (a stalled process does not jump).
    stamps = np.array([m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in poses])
    elapsed = np.minimum(np.diff(stamps) * 1e-9, SimNodeSettings().max_step).sum()
    assert angle == pytest.approx(TARGET_SPIN * elapsed, rel=1e-6)
    omega = twist_to_array(samples["target_twist"][-1])[3:]
    assert np.linalg.norm(omega) == pytest.approx(TARGET_SPIN, rel=1e-9)


def test_stale_command_stops_the_joints(sim):
    node, _, samples, command_pub, _ = sim
    command_pub.publish(float64_multi_array([0.02] * ROBOT.n))
    spin_until(
        node, lambda: samples["joint_states"] and np.any(samples["joint_states"][-1].velocity), what="motion"
    )
    samples["joint_states"].clear()
    # No further command: within command_timeout (0.3 s) of simulated time the joints stop.
    spin_until(node, lambda: len(samples["joint_states"]) >= 60, what="60 joint states")
    moving = [j for j in samples["joint_states"] if np.any(j.velocity)]
    assert np.all(np.array([j.velocity for j in samples["joint_states"][-20:]]) == 0.0)
    if moving:
        last_moving = moving[-1].header.stamp.sec + moving[-1].header.stamp.nanosec * 1e-9
        first = samples["joint_states"][0].header.stamp
        assert last_moving - (first.sec + first.nanosec * 1e-9) <= 0.3 + 0.05


@pytest.mark.parametrize(
    "command, reason",
    [([0.01] * 6, "expected 7 values, got 6"), ([0.01] * 6 + [math.nan], "NaN")],
)
def test_bad_command_is_logged_and_ignored(sim, command, reason):
    node, process, samples, command_pub, _ = sim
    command_pub.publish(float64_multi_array(command))
    process.wait_for_line(f"joint_velocity_commands rejected: .*{reason}")
    samples["joint_states"].clear()
    spin_until(node, lambda: len(samples["joint_states"]) >= 5, what="joint states")
    assert all(not any(math.isnan(v) for v in j.position) for j in samples["joint_states"])


@pytest.mark.parametrize(
    "request_fields, reason",
    [
        ({"joint_positions": [0.0] * 3}, "expected 7"),
        ({"joint_positions": [10.0] * 7}, "outside the joint limits"),
        ({"base_pose": [0, 0, 0, 0, 0, 0, 3.0]}, "unit"),
        ({"joint_positions": [0.1], "joint_names": ["wrist"]}, "unknown joints"),
        ({"target_angular_velocity": [math.nan, 0.0, 0.0]}, "finite"),
    ],
)
def test_malformed_reset_is_refused_and_changes_nothing(sim, request_fields, reason):
    node, _, samples, _, reset = sim
    assert call(
        node, reset, ResetSimulation.Request(joint_positions=Q0, base_pose=[0, 0, 0, 0, 0, 0, 1.0])
    ).success
    response = call(node, reset, ResetSimulation.Request(**request_fields))
    assert not response.success and reason in response.message
    samples["joint_states"].clear()
    spin_until(node, lambda: len(samples["joint_states"]) >= 1, what="a joint state")
    np.testing.assert_allclose(samples["joint_states"][-1].position, Q0, atol=1e-9)


def test_reset_sets_the_state(sim):
    node, _, samples, _, reset = sim
    q = [0.1, -0.2, 0.3, 1.0, 0.2, -0.4, 0.5]
    pose = [1.0, 2.0, 3.0, 0.0, 0.0, math.sin(0.2), math.cos(0.2)]
    response = call(
        node,
        reset,
        ResetSimulation.Request(joint_positions=q, base_pose=pose, target_pose=[3, 0, 0, 0, 0, 0, 1.0]),
    )
    assert response.success, response.message
    samples["joint_states"].clear()
    samples["base_pose"].clear()
    spin_until(
        node, lambda: len(samples["joint_states"]) >= 1 and len(samples["base_pose"]) >= 1, what="state"
    )
    np.testing.assert_allclose(samples["joint_states"][0].position, q, atol=1e-9)
    np.testing.assert_allclose(pose_to_array(samples["base_pose"][0]), pose, atol=1e-9)
