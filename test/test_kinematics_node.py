"""kinematics_node across processes: the Jacobian it publishes is the library's, and bad input yields nothing."""

import math
import time

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import PoseStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from ff_kinematics import FreeFloatingRobot
from ff_kinematics.nodes.kinematics_node import KinematicsNode
from ff_msgs.msg import Jacobian
from ff_msgs_py.convert import array_to_pose, msg_to_jacobian
from ros_helpers import NodeProcess, spin_until, wait_for_publishers, wait_for_subscribers

ROBOT = FreeFloatingRobot.reference("tecsas")
JACOBIAN_TOPIC = "/ff_kinematics/generalized_jacobian"


@pytest.fixture(scope="module")
def kinematics_process():
    # Every rejection logged (no throttling), so that the tests can see each one.
    process = NodeProcess.ros_node(
        "ff_kinematics", "kinematics_node", "-p", "point:=[0.0, 0.0, 0.05]", "-p", "log_throttle_period:=0.0"
    )
    process.wait_for_line("serving J\\*")
    yield process
    assert process.stop() == 0, "".join(process.lines)


@pytest.fixture(scope="module")
def bench(kinematics_process):
    rclpy.init()
    node = rclpy.create_node("kinematics_node_test")
    received: list[Jacobian] = []
    manipulabilities: list[float] = []
    node.create_subscription(Jacobian, JACOBIAN_TOPIC, received.append, 50)
    node.create_subscription(
        Float64, "/ff_kinematics/manipulability", lambda m: manipulabilities.append(m.data), 50
    )
    joint_pub = node.create_publisher(JointState, "joint_states", 50)
    pose_pub = node.create_publisher(PoseStamped, "base_pose", 50)
    wait_for_subscribers(node, joint_pub)
    wait_for_subscribers(node, pose_pub)
    wait_for_publishers(node, JACOBIAN_TOPIC)
    yield node, joint_pub, pose_pub, received, manipulabilities
    node.destroy_node()
    rclpy.shutdown()


def pose_message(pose, frame="world", sec: int = 0) -> PoseStamped:
    message = PoseStamped(pose=array_to_pose(pose))
    message.header.frame_id = frame
    message.header.stamp.sec = sec
    return message


def joint_message(names, positions, sec: int) -> JointState:
    message = JointState(name=list(names), position=[float(p) for p in positions])
    message.header.stamp.sec = sec
    return message


def random_state(rng):
    q = rng.uniform(np.maximum(ROBOT.lower, -2.5), np.minimum(ROBOT.upper, 2.5))
    quaternion = rng.normal(size=4)
    base_pose = np.concatenate([rng.normal(size=3), quaternion / np.linalg.norm(quaternion)])
    return q, base_pose


def test_published_jacobian_is_the_library_jacobian(bench):
    node, joint_pub, pose_pub, received, manipulabilities = bench
    rng = np.random.default_rng(7)
    for sec in range(1, 4):
        q, base_pose = random_state(rng)
        # Joint names in reverse order: the node must match by name, not position.
        order = np.arange(ROBOT.n)[::-1]
        count = len(received)
        pose_pub.publish(pose_message(base_pose, sec=sec))
        joint_pub.publish(joint_message(np.array(ROBOT.joint_names)[order], q[order], sec))
        spin_until(node, lambda count=count: len(received) > count, what="a Jacobian")
        message = received[-1]
        assert message.header.stamp.sec == sec
        assert message.header.frame_id == "world" and message.point_frame == "ee"
        assert list(message.column_names) == list(ROBOT.joint_names)
        expected = ROBOT.generalized_jacobian(q, base_pose, point=np.array([0.0, 0.0, 0.05]))
        np.testing.assert_allclose(msg_to_jacobian(message), expected, atol=1e-12)
        # Manipulability (5) recomputed by the determinant formula, not the node's singular values.
        expected_m = math.sqrt(np.linalg.det(expected @ expected.T))
        assert message.manipulability == pytest.approx(expected_m, rel=1e-9)
        np.testing.assert_allclose(
            message.singular_values, np.linalg.svd(expected, compute_uv=False), rtol=1e-9
        )
        spin_until(node, lambda: len(manipulabilities) >= len(received), what="manipulability")
        assert manipulabilities[-1] == pytest.approx(expected_m, rel=1e-9)


BAD_JOINT_STATES = {
    "missing": lambda names, q: (names[:-1], q[:-1], None, "missing \\['joint7'\\]"),
    "extra": lambda names, q: ([*names, "gripper"], [*q, 0.0], None, "unknown \\['gripper'\\]"),
    "unknown": lambda names, q: ([*names[:-1], "elbow"], q, None, "unknown \\['elbow'\\]"),
    "nan": lambda names, q: (names, [*q[:-1], math.nan], None, "NaN"),
    "length": lambda names, q: (names, q[:-1], None, "7 names but 6 positions"),
    "velocity_length": lambda names, q: (names, q, [0.0, 0.0], "7 names but 2 velocities"),
}


@pytest.mark.parametrize("case", sorted(BAD_JOINT_STATES))
def test_bad_joint_state_is_logged_and_yields_nothing(bench, kinematics_process, case):
    node, joint_pub, pose_pub, received, _ = bench
    q, base_pose = random_state(np.random.default_rng(3))
    names, positions, velocities, reason = BAD_JOINT_STATES[case](list(ROBOT.joint_names), list(q))
    pose_pub.publish(pose_message(base_pose, sec=101))
    bad = joint_message(names, positions, sec=100)
    if velocities is not None:
        bad.velocity = velocities
    count = len(received)
    joint_pub.publish(bad)
    kinematics_process.wait_for_line(f"joint_states rejected: .*{reason}")
    # A good message published after the bad one: its Jacobian is the next output, so none came from the bad one.
    joint_pub.publish(joint_message(ROBOT.joint_names, q, sec=101))
    spin_until(node, lambda: len(received) > count, what="the Jacobian of the good joint state")
    assert [m.header.stamp.sec for m in received[count:]] == [101]


@pytest.mark.parametrize(
    "case, pose, frame, reason",
    [
        ("non_unit", [0, 0, 0, 0.0, 0.0, 0.0, 2.0], "world", "must be unit within"),
        ("nan", [0, 0, math.nan, 0.0, 0.0, 0.0, 1.0], "world", "NaN"),
        ("frame", [0, 0, 0, 0.0, 0.0, 0.0, 1.0], "odom", "frame 'odom'"),
    ],
)
def test_bad_base_pose_is_logged_and_yields_nothing(bench, kinematics_process, case, pose, frame, reason):
    node, joint_pub, pose_pub, received, _ = bench
    q, good_pose = random_state(np.random.default_rng(5))
    count = len(received)
    # Topics are not ordered with respect to each other: each step waits until the node has acted on
    # the previous message before the next one goes out on another topic.
    mark = kinematics_process.mark()
    pose_pub.publish(pose_message(pose, frame))
    kinematics_process.wait_for_line(f"base_pose rejected: .*{reason}", after=mark)
    mark = kinematics_process.mark()
    joint_pub.publish(joint_message(ROBOT.joint_names, q, sec=200))
    kinematics_process.wait_for_line(
        r"joint_states ignored \(stamp 200\.0+\): no valid base_pose", after=mark
    )
    pose_pub.publish(pose_message(good_pose, sec=201))

    def answered():
        joint_pub.publish(joint_message(ROBOT.joint_names, q, sec=201))
        return len(received) > count

    spin_until(node, answered, what="the Jacobian after a good base pose")
    assert {m.header.stamp.sec for m in received[count:]} == {201}
    expected = ROBOT.generalized_jacobian(q, good_pose, point=np.array([0, 0, 0.05]))
    np.testing.assert_allclose(msg_to_jacobian(received[-1]), expected, atol=1e-12)


def test_joint_state_is_paired_with_the_base_pose_of_its_stamp(bench):
    node, joint_pub, pose_pub, received, _ = bench
    rng = np.random.default_rng(11)
    q, pose_at_300 = random_state(rng)
    _, pose_at_301 = random_state(rng)
    point = np.array([0.0, 0.0, 0.05])
    expected_300 = ROBOT.generalized_jacobian(q, pose_at_300, point=point)
    expected_301 = ROBOT.generalized_jacobian(q, pose_at_301, point=point)
    assert not np.allclose(expected_300, expected_301)
    for sec, pose in ((300, pose_at_300), (301, pose_at_301)):
        message = pose_message(pose)
        message.header.stamp.sec = sec
        pose_pub.publish(message)

    def pose_301_arrived():
        joint_pub.publish(joint_message(ROBOT.joint_names, q, sec=301))
        return bool(received) and np.allclose(msg_to_jacobian(received[-1]), expected_301, atol=1e-12)

    spin_until(node, pose_301_arrived, what="the node to hold the 301 s pose")
    # The next instant's pose is the latest; the joint state of 300 s still gets the pose of 300 s.
    count = len(received)
    joint_pub.publish(joint_message(ROBOT.joint_names, q, sec=300))
    spin_until(
        node, lambda: any(m.header.stamp.sec == 300 for m in received[count:]), what="the 300 s Jacobian"
    )
    (answer,) = [m for m in received[count:] if m.header.stamp.sec == 300]
    np.testing.assert_allclose(msg_to_jacobian(answer), expected_300, atol=1e-12)


def test_a_pose_that_comes_after_its_joint_state_is_still_the_one_paired_with_it(bench, kinematics_process):
    """Each joint state goes out before the base pose of its stamp (which follows the next joint state):
    every J* is the one of the pose of its own stamp, none of an earlier one; the last joint state, whose
    pose never comes, yields no J* and is logged once pairing_timeout is up."""
    node, joint_pub, pose_pub, received, _ = bench
    rng = np.random.default_rng(13)
    q = random_state(rng)[0]
    poses = {sec: random_state(rng)[1] for sec in range(400, 416)}
    count = len(received)
    mark = kinematics_process.mark()
    joint_pub.publish(joint_message(ROBOT.joint_names, q, sec=400))
    for sec in range(401, 417):
        joint_pub.publish(joint_message(ROBOT.joint_names, q, sec=sec))
        pose_pub.publish(pose_message(poses[sec - 1], sec=sec - 1))  # the previous instant's, late
        spin_until(
            node,
            lambda sec=sec: any(m.header.stamp.sec == sec - 1 for m in received[count:]),
            what=f"the Jacobian of {sec - 1} s",
        )
    kinematics_process.wait_for_line(
        r"joint_states ignored \(stamp 416\.0+\): no valid base_pose", after=mark
    )
    answers = received[count:]
    assert sorted(m.header.stamp.sec for m in answers) == list(range(400, 416))
    point = np.array([0.0, 0.0, 0.05])
    for message in answers:
        expected = ROBOT.generalized_jacobian(q, poses[message.header.stamp.sec], point=point)
        np.testing.assert_allclose(msg_to_jacobian(message), expected, atol=1e-12)


def test_a_pose_received_while_the_node_stalled_still_pairs_with_its_waiting_joint_state(bench):
    """rclpy's executor runs due timers before subscriptions: after a stall longer than pairing_timeout (a
    loaded machine), the pose that was received meanwhile still pairs with the joint state waiting for it,
    and is not given up by the expiry timer that runs first. The node runs in this process, so that the
    test makes the stall: it does not spin the node's executor."""
    node, *_ = bench
    stalled = KinematicsNode(
        namespace="/stalled",
        parameter_overrides=[
            Parameter("singular_regions", value=False),
            Parameter("point", value=[0.0, 0.0, 0.05]),
        ],
    )
    received: list[Jacobian] = []
    node.create_subscription(Jacobian, "/stalled/ff_kinematics/generalized_jacobian", received.append, 10)
    joint_pub = node.create_publisher(JointState, "/stalled/joint_states", 10)
    pose_pub = node.create_publisher(PoseStamped, "/stalled/base_pose", 10)
    q, pose = random_state(np.random.default_rng(17))
    try:
        joint_pub.publish(joint_message(ROBOT.joint_names, q, sec=500))
        spin_until(stalled, lambda: len(stalled.pairing) == 1, timeout=10, what="the joint state to wait")
        pose_pub.publish(pose_message(pose, sec=500))  # same participant: in the node's reader on return
        time.sleep(3 * stalled.pairing.timeout)  # the stall (the fault itself, not a synchronisation)
        executor = SingleThreadedExecutor()
        executor.add_node(stalled)

        def answered():
            executor.spin_once(timeout_sec=0.0)
            return bool(received)

        spin_until(node, answered, timeout=5, what="the Jacobian of the stalled joint state")
        executor.shutdown()
    finally:
        stalled.destroy_node()
    expected = ROBOT.generalized_jacobian(q, pose, point=np.array([0.0, 0.0, 0.05]))
    np.testing.assert_allclose(msg_to_jacobian(received[0]), expected, atol=1e-12)


def test_a_node_behind_its_inputs_still_pairs_every_joint_state_it_takes(bench):
    """ff_sim's 100 Hz state into a kinematics_node frozen 0.2 s in every 0.5 s (SIGSTOP/SIGCONT: what a
    loaded machine does to it, most of all while the other nodes start): each reader then drops its oldest
    samples, but no joint state the node takes lacks its base pose — "joint_states ignored" is logged only
    for a pose that never came (the test above), not for a node that fell behind. (Equal reader depths
    and one sample per reader and wait, as before: 9 to 13 of these warnings in 20 s.)"""
    import signal

    node, *_ = bench
    answers: list[Jacobian] = []
    node.create_subscription(Jacobian, "/frozen" + JACOBIAN_TOPIC, answers.append, 10)
    names = ("-r", "__ns:=/frozen")
    sim = NodeProcess.ros_node("ff_kinematics", "sim_node", *names)
    kinematics = NodeProcess.ros_node(
        "ff_kinematics",
        "kinematics_node",
        *names,
        "-p",
        "singular_regions:=false",
        "-p",
        "log_throttle_period:=0.0",
    )
    try:
        sim.wait_for_line("simulating")
        kinematics.wait_for_line("serving J\\*")
        spin_until(node, lambda: len(answers) > 10, timeout=30, what="J* of the simulated state")
        for _ in range(30):
            kinematics.process.send_signal(signal.SIGSTOP)
            time.sleep(0.2)  # the stall (the fault itself, not a synchronisation)
            kinematics.process.send_signal(signal.SIGCONT)
            time.sleep(0.3)  # running between two stalls (part of the fault pattern, as above)
        served = len(answers)
        spin_until(node, lambda: len(answers) > served + 10, timeout=30, what="J* after the stalls")
    finally:
        assert kinematics.stop() == 0, "".join(kinematics.lines)
        assert sim.stop() == 0, "".join(sim.lines)
    ignored = [line for line in kinematics.lines if "joint_states ignored" in line]
    assert ignored == [], ignored
