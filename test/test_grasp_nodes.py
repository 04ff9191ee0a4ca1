"""The grasp in the nodes (issue 19): ff_teleop's ``~/grasp`` and ``auto_capture``, and ff_kinematics and
ff_teleop switching to the grasped system of section 3 once ff_sim's capture status says captured.

The test stands in for ff_sim (it publishes the states and the capture status itself), so it needs no
plant: one ff_teleop (auto_capture on) and one ff_kinematics process, singular regions off. In process, the
grasped system's singular regions are compared with the chaser's (section 3: the last link's inertia does
not move the singular set).
"""

import re
import subprocess
import time

import numpy as np
import pinocchio as pin
import pytest
import rclpy
from geometry_msgs.msg import PoseStamped, TwistStamped
from scipy.spatial import cKDTree
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

import ff_kinematics
from ff_kinematics import FreeFloatingRobot, TargetSatellite, attach_target
from ff_kinematics.conventions import se3_to_pose
from ff_kinematics.grasp import SECTION3_TOLERANCE, singular_set_gap
from ff_kinematics.singular_regions import singular_regions
from ff_msgs.msg import CaptureStatus, Jacobian, TeleopStatus, ToolCommand
from ff_msgs_py.convert import array_to_pose, array_to_twist, msg_to_jacobian
from ros_helpers import NodeProcess, spin_until, wait_for_publishers, wait_for_subscribers

ROBOT = FreeFloatingRobot.reference("tecsas")
SATELLITE = TargetSatellite.reference()
Q = np.array([0.3, -0.6, 0.2, 1.4, -0.3, 0.8, 0.1])
BASE = np.array([0.1, -0.05, 0.02, 0.0, 0.0, 0.0, 1.0])
NO_REGIONS = ("-p", "singular_regions:=false")
COARSE_REGIONS = ("ff", "regions", "--robot", "tecsas", "--max-step", "0.4", "--wire-spacing", "0.8")


def target_on_the_tool(q, offset=(0.0, 0.0, 0.0)) -> np.ndarray:
    """The target pose (world) that puts the tool on the grasp pose, the docking point moved by ``offset``."""
    tool = pin.XYZQUATToSE3(ROBOT.ee_pose(q, BASE))
    return se3_to_pose(
        pin.SE3(np.eye(3), np.asarray(offset, dtype=float)) * tool * SATELLITE.grasp_placement.inverse()
    )


class FakeSim:
    """The test's ff_sim: states, target and capture status on request."""

    def __init__(self, node):
        self.node = node
        self.joint_pub = node.create_publisher(JointState, "joint_states", 10)
        self.base_pub = node.create_publisher(PoseStamped, "base_pose", 10)
        self.target_pub = node.create_publisher(PoseStamped, "target_pose", 10)
        self.target_twist_pub = node.create_publisher(TwistStamped, "target_twist", 10)
        self.capture_pub = node.create_publisher(CaptureStatus, "ff_sim/capture_status", 10)
        self.twist_pub = node.create_publisher(TwistStamped, "ff_teleop/twist_cmds", 10)
        self.q, self.target, self.capture = Q, None, None
        self.jacobians, self.statuses, self.tool_commands = [], [], []
        node.create_subscription(Jacobian, "ff_kinematics/generalized_jacobian", self.jacobians.append, 10)
        node.create_subscription(TeleopStatus, "ff_teleop/status", self.statuses.append, 10)
        node.create_subscription(ToolCommand, "tool_command", self.tool_commands.append, 10)
        self.grasp = node.create_client(Trigger, "ff_teleop/grasp")

    def publish(self) -> None:
        stamp = self.node.get_clock().now().to_msg()

        def stamped(message):
            message.header.stamp, message.header.frame_id = stamp, "world"
            return message

        self.base_pub.publish(stamped(PoseStamped(pose=array_to_pose(BASE))))
        self.joint_pub.publish(stamped(JointState(name=list(ROBOT.joint_names), position=list(self.q))))
        if self.target is not None:
            self.target_pub.publish(stamped(PoseStamped(pose=array_to_pose(self.target))))
            self.target_twist_pub.publish(stamped(TwistStamped(twist=array_to_twist(np.zeros(6)))))
        if self.capture is not None:
            state, in_tolerance = self.capture
            self.capture_pub.publish(stamped(CaptureStatus(state=state, in_tolerance=in_tolerance)))
        self.twist_pub.publish(stamped(TwistStamped()))  # a zero jog: ff_teleop resolves, status with J*

    def settle(self, what: str, condition=lambda: True, cycles: int = 20, jacobians: bool = True) -> None:
        """Publish until the nodes have acted on the current inputs (``cycles`` fresh statuses, and as many
        Jacobians unless ``jacobians`` is false: ff_kinematics publishes none for a NaN state)."""
        seen = len(self.jacobians) if jacobians else -cycles - 1, len(self.statuses)
        spin_until(
            self.node,
            lambda: (
                (self.publish() or True)
                and (len(self.jacobians) if jacobians else 0) > seen[0] + cycles
                and len(self.statuses) > seen[1] + cycles
                and condition()
            ),
            timeout=30,
            what=what,
        )

    def call_grasp(self) -> Trigger.Response:
        self.publish()
        future = self.grasp.call_async(Trigger.Request())
        spin_until(self.node, lambda: (self.publish() or True) and future.done(), what="the ~/grasp answer")
        return future.result()


@pytest.fixture(scope="module")
def sim():
    processes = [
        NodeProcess.ros_node(
            "ff_teleop", "teleop_node", *NO_REGIONS, "-p", "auto_capture:=true", "-p", "state_timeout:=1.0"
        ),
        NodeProcess.ros_node("ff_kinematics", "kinematics_node", *NO_REGIONS),
    ]
    rclpy.init()
    node = rclpy.create_node("grasp_nodes_test")
    try:
        processes[0].wait_for_line("teleop ready", timeout=60)
        processes[1].wait_for_line("serving J", timeout=60)
        fake = FakeSim(node)
        wait_for_subscribers(node, fake.capture_pub, count=2)
        wait_for_subscribers(node, fake.joint_pub, count=2)
        wait_for_publishers(node, "/tool_command")
        spin_until(node, fake.grasp.service_is_ready, what="/ff_teleop/grasp")
        yield fake, processes
    finally:
        node.destroy_node()
        rclpy.shutdown()
        for process in processes:
            assert process.stop() == 0, "".join(process.lines)


def test_grasp_refusals_then_commands(sim):
    fake, processes = sim
    answer = fake.call_grasp()  # no capture status yet: a plant without a capture tool
    assert not answer.success and "no capture status" in answer.message, answer.message
    fake.capture = (CaptureStatus.APPROACHING, False)
    fake.settle("valid states")
    fake.q = np.full(7, np.nan)
    mark = processes[0].mark()
    spin_until(
        fake.node,
        lambda: fake.publish() or any("joint_states rejected" in line for line in processes[0].lines[mark:]),
        what="the NaN joint states refused",
    )
    answer = fake.call_grasp()
    assert not answer.success and "arm state is unknown" in answer.message and "NaN" in answer.message, (
        answer.message
    )
    fake.q = Q
    fake.settle("valid states again")
    answer = fake.call_grasp()  # no target pose
    assert not answer.success and "no target pose" in answer.message, answer.message
    fake.target = target_on_the_tool(Q, offset=[0.3, 0.0, 0.0])  # jogging, 0.3 m from the docking point
    fake.settle("the far target")
    answer = fake.call_grasp()
    assert not answer.success and "0.300 m from the docking point" in answer.message, answer.message
    assert not fake.tool_commands
    assert processes[0].process.poll() is None  # no crash
    # 5 cm off, outside the capture tolerance: the operator insists, the tool closes (and may miss).
    fake.target = target_on_the_tool(Q, offset=[0.0, 0.05, 0.0])
    fake.settle("the near target")
    answer = fake.call_grasp()
    assert answer.success, answer.message
    spin_until(fake.node, lambda: fake.tool_commands, what="the GRASP on tool_command")
    assert fake.tool_commands[-1].command == ToolCommand.GRASP
    fake.capture = (CaptureStatus.CLOSING, False)
    fake.settle("closing")
    answer = fake.call_grasp()
    assert not answer.success and "closing already" in answer.message, answer.message


def test_auto_capture_closes_inside_the_tolerance(sim):
    fake, _ = sim
    fake.target = target_on_the_tool(Q)
    fake.capture = (CaptureStatus.APPROACHING, False)  # the tool open again
    fake.settle("approaching")
    sent = len(fake.tool_commands)
    fake.capture = (CaptureStatus.IN_TOLERANCE, True)
    spin_until(fake.node, lambda: (fake.publish() or True) and len(fake.tool_commands) > sent,
               what="auto_capture's GRASP")  # fmt: skip
    assert "auto_capture" in fake.tool_commands[-1].reason


def test_after_the_capture_both_nodes_use_the_grasped_system(sim):
    fake, _ = sim
    fake.target = target_on_the_tool(Q)
    fake.capture = (CaptureStatus.IN_TOLERANCE, True)
    fake.settle("before the capture")
    chaser = ROBOT.generalized_jacobian(Q, BASE)
    np.testing.assert_allclose(msg_to_jacobian(fake.jacobians[-1]), chaser, atol=1e-12)
    # The grasped system computed here: the target's frame in ee from the two world poses.
    target_in_ee = pin.XYZQUATToSE3(ROBOT.ee_pose(Q, BASE)).inverse() * pin.XYZQUATToSE3(fake.target)
    grasped = attach_target(ROBOT, SATELLITE, se3_to_pose(target_in_ee)).generalized_jacobian(Q, BASE)
    assert np.abs(grasped - chaser).max() > 1e-3  # the target's inertia matters to J*
    fake.capture = (CaptureStatus.CAPTURED, False)
    # Under load a cycle may halt on a late joint state (no manipulability computed: 0): the status that
    # counts is the newest one computed from a state, i.e. with a manipulability.
    fake.settle(
        "J* and ff_teleop's manipulability of the grasped system",
        lambda: (
            np.allclose(msg_to_jacobian(fake.jacobians[-1]), grasped, atol=1e-9)
            and computed_manipulability(fake.statuses)
            == pytest.approx(ff_kinematics.manipulability(grasped), rel=1e-9)
        ),
    )
    assert fake.statuses[-1].mode == TeleopStatus.MODE_JOG
    assert computed_manipulability(fake.statuses) != pytest.approx(
        ff_kinematics.manipulability(chaser), rel=1e-3
    )
    fake.capture = (CaptureStatus.RELEASED, False)  # the latch opened: the chaser alone again
    fake.settle(
        "J* and ff_teleop's manipulability of the chaser",
        lambda: (
            np.allclose(msg_to_jacobian(fake.jacobians[-1]), chaser, atol=1e-12)
            and computed_manipulability(fake.statuses)
            == pytest.approx(ff_kinematics.manipulability(chaser), rel=1e-9)
        ),
    )


def computed_manipulability(statuses) -> float:
    """The newest status's manipulability among those computed from a state (a halt on a stale or missing
    state computes none and reports 0)."""
    return next((status.manipulability for status in reversed(statuses) if status.manipulability > 0), 0.0)


def point_gap(a, b) -> float:
    """Symmetric Hausdorff distance (m) between two robots' singular regions, as the operator sees them
    (the traced points). The curves themselves may split differently (the tracing branches on
    tolerances), and a free joint's column holds any value, so the point sets are compared."""
    first, second = (np.vstack([curve.points for curve in regions.curves]) for regions in (a, b))
    return max(cKDTree(second).query(first)[0].max(), cKDTree(first).query(second)[0].max())


def test_the_grasped_system_has_the_chasers_singular_regions():
    """Section 3, on section 4's regions (tecsas_rw: the method needs the wheels), coarse for speed (0.5 s
    each): the traced points equal within 1e-6 m (measured 2.5e-10 m); the same target on link n-1 instead
    (its centre of mass off the joint axes) moves them by decimetres."""
    robot = FreeFloatingRobot.reference("tecsas_rw")
    held = pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.6])) * SATELLITE.grasp_placement.inverse()
    grasped = attach_target(robot, SATELLITE, se3_to_pose(held))
    assert grasped.total_mass == pytest.approx(robot.total_mass + SATELLITE.mass)
    model = robot.model.copy()
    joint = robot.last_joint_id - 1
    body = pin.Inertia(SATELLITE.mass, np.array([0.3, 0.1, 0.2]), SATELLITE.inertia)
    model.inertias[joint] = model.inertias[joint] + body
    on_another_link = FreeFloatingRobot(model, robot.ee_frame, None, "target_on_link_n-1")
    settings = {"max_step": 0.4, "wire_spacing": 0.8}
    chaser, after = singular_regions(robot, **settings), singular_regions(grasped, **settings)
    assert point_gap(chaser, after) < 1e-6
    assert point_gap(chaser, singular_regions(on_another_link, **settings)) > 0.05
    # the node's live check (kinematics_node.check_section3) tells the two apart as well
    assert singular_set_gap(robot, grasped, chaser.configurations)[0] <= SECTION3_TOLERANCE
    assert singular_set_gap(robot, on_another_link, chaser.configurations)[0] > 1e3 * SECTION3_TOLERANCE


def test_the_node_checks_section_3_live_on_the_capture(sim, tmp_path):
    """kinematics_node with the chaser's singular regions (coarse, `ff regions`) checks section 3 when the
    capture status says captured: the grasped system's singularity ratio on those configurations equals the
    chaser's within ff_kinematics.grasp.SECTION3_TOLERANCE, and they are singular for it too (ratio < 1e-6,
    the regions' own tracing tolerance being far below)."""
    fake, _ = sim
    regions = tmp_path / "regions.json"
    subprocess.run([*COARSE_REGIONS, "--json", str(regions)], check=True, capture_output=True, timeout=120)
    process = NodeProcess.ros_node(
        "ff_kinematics",
        "kinematics_node",
        "-r",
        "__node:=section3_kinematics",
        "-p",
        f"singular_regions_file:={regions}",
    )
    try:
        process.wait_for_line("published the singular regions", timeout=60)
        fake.target, fake.capture = target_on_the_tool(Q), (CaptureStatus.CAPTURED, False)
        deadline = time.monotonic() + 30.0
        while not (lines := [line for line in process.lines if "section 3:" in line]):
            assert time.monotonic() < deadline, "no section 3 check logged after the capture"
            fake.publish()
            rclpy.spin_once(fake.node, timeout_sec=0.05)
        gap, worst = (
            float(v) for v in re.search(r"by (\S+), within .* ratio there (\S+)\)", lines[0]).groups()
        )
        assert gap <= SECTION3_TOLERANCE and worst < 1e-6, lines[0]
    finally:
        fake.capture = (CaptureStatus.RELEASED, False)
        process.stop()
