"""predictor_node across processes: telemetry that arrives 0.5 s after its stamp is propagated to the
present — the target by its spin (checked against the closed form of a uniform spin about its principal
axis), the arm by the commands sent but not yet seen (1 cm/s along x, uplink 0.3 s) — and each prediction
is checked against the telemetry of its time once that arrives."""

import math
import time

import numpy as np
import pinocchio as pin
import pytest
import rclpy
from geometry_msgs.msg import PoseStamped, TwistStamped
from rclpy.time import Time
from sensor_msgs.msg import JointState

from ff_kinematics import FreeFloatingRobot, TargetSatellite
from ff_msgs.msg import PredictedState
from ff_msgs_py.convert import array_to_pose, array_to_twist, pose_to_array
from ros_helpers import NodeProcess, running, spin_until

ROBOT = FreeFloatingRobot.reference("tecsas")
SATELLITE = TargetSatellite.reference()
Q = np.array([0.392, -0.475, -0.45, 1.43, -1.133, 0.497, -1.728])
BASE = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
TOOL_IN_TARGET = SATELLITE.docking_placement * pin.SE3(pin.exp3(np.array([math.pi, 0.0, 0.0])), np.zeros(3))
START = pin.XYZQUATToSE3(ROBOT.ee_pose(Q, BASE)) * TOOL_IN_TARGET.inverse()
SPIN = START.rotation @ np.array([0.0, 0.0, math.radians(4.0)])  # about its principal z axis, world axes
DOWNLINK, UPLINK = 0.5, 0.3


def target_at(t: float) -> np.ndarray:
    return pin.SE3ToXYZQUAT(pin.SE3(pin.exp3(SPIN * t) @ START.rotation, START.translation))


def test_the_predicted_state_is_the_present_of_delayed_telemetry():
    predictor = NodeProcess.ros_node(
        "ff_teleop", "predictor_node", "-p", f"expected_link_delay:={UPLINK}", "-p", "rate:=5.0"
    )
    with running(predictor):
        predictor.wait_for_line("predictor ready")
        rclpy.init()
        node = rclpy.create_node("predictor_probe")
        try:
            joints = node.create_publisher(JointState, "joint_states", 10)
            base = node.create_publisher(PoseStamped, "base_pose", 10)
            target = node.create_publisher(PoseStamped, "target_pose", 10)
            target_twist = node.create_publisher(TwistStamped, "target_twist", 10)
            twists = node.create_publisher(TwistStamped, "/ff_teleop/twist_cmds", 10)
            received: list[PredictedState] = []
            node.create_subscription(PredictedState, "/ff_predictor/predicted_state", received.append, 100)
            commanding = False

            def publish() -> None:
                now = node.get_clock().now().nanoseconds * 1e-9
                stamp = Time(seconds=now - DOWNLINK).to_msg()  # measured 0.5 s ago
                state = JointState(name=list(ROBOT.joint_names), position=[float(x) for x in Q])
                state.header.stamp = stamp
                for publisher, message in (
                    (base, PoseStamped(pose=array_to_pose(BASE))),
                    (target, PoseStamped(pose=array_to_pose(target_at(now - DOWNLINK)))),
                    (target_twist, TwistStamped(twist=array_to_twist(np.concatenate((np.zeros(3), SPIN))))),
                ):
                    message.header.stamp, message.header.frame_id = stamp, "world"
                    publisher.publish(message)
                joints.publish(state)
                if commanding:
                    twist = TwistStamped(twist=array_to_twist([0.01, 0.0, 0.0, 0.0, 0.0, 0.0]))
                    twist.header.stamp, twist.header.frame_id = Time(seconds=now).to_msg(), "world"
                    twists.publish(twist)

            last = [0.0]

            def publishing(until):
                def check():
                    if time.monotonic() - last[0] >= 0.02:
                        last[0] = time.monotonic()
                        publish()
                    return until()

                return check

            spin_until(node, publishing(lambda: len(received) >= 5), 60, "5 predictions")
            ee = ROBOT.ee_pose(Q, BASE)
            for message in received[-3:]:
                stamp = message.header.stamp.sec + message.header.stamp.nanosec * 1e-9
                # The telemetry was 0.5 s old when sent, older when propagated (by how late the node got it).
                telemetry = message.telemetry_stamp.sec + message.telemetry_stamp.nanosec * 1e-9
                assert message.downlink_delay == pytest.approx(stamp - telemetry, abs=1e-6)
                assert message.downlink_delay > 0.5, message.downlink_delay
                assert (
                    message.uplink_delay == UPLINK and message.status == "COMMAND_STALE"
                )  # jogging, no twist
                predicted = pin.XYZQUATToSE3(pose_to_array(message.target_pose))
                truth = pin.XYZQUATToSE3(target_at(stamp))
                assert np.linalg.norm(pin.log3(predicted.rotation.T @ truth.rotation)) < 1e-6
                np.testing.assert_allclose(pose_to_array(message.ee_pose), ee, atol=1e-9)  # no command: still
            spin_until(
                node, publishing(lambda: math.isfinite(received[-1].position_error)), 30, "a checked one"
            )
            assert received[-1].position_error < 1e-6  # predicted still, and still it was
            commanding = True
            received.clear()
            began = node.get_clock().now().nanoseconds * 1e-9

            def stamp(message: PredictedState) -> float:
                return message.header.stamp.sec + message.header.stamp.nanosec * 1e-9

            def late() -> list[PredictedState]:
                return [message for message in received if stamp(message) > began + 1.0]

            spin_until(
                node, publishing(lambda: len(late()) >= 5), 60, "5 predictions a second into commanding"
            )
            gaps, onward = [], []
            for message in late():
                present, arrival = pose_to_array(message.ee_pose), pose_to_array(message.ee_pose_at_arrival)
                # 1 cm/s over the downlink delay (the commands that reached the robot since the telemetry:
                # sent an uplink delay before it, up to an uplink delay before now), and over the uplink
                # delay more on arrival; less where twists were missing (a stalled probe or node on a
                # loaded machine: the arm stops between them), never more.
                gaps.append(0.01 * message.downlink_delay - (present[0] - ee[0]))
                onward.append(0.01 * UPLINK - (arrival[0] - present[0]))
            for shortfall in (gaps, onward):
                assert min(shortfall) > -0.3e-3 and min(map(abs, shortfall)) < 0.6e-3, shortfall
        finally:
            node.destroy_node()
            rclpy.try_shutdown()
