"""The singular regions shown to the operator, across processes: ff_kinematics publishes the library's
curves as a transient-local MarkerArray (computed by its child process, or read from `ff regions --json`),
refuses a file of another robot, and ff_teleop's status carries the distance to them."""

import json
import math

import numpy as np
import pinocchio as pin
import pytest
from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import JointState
from visualization_msgs.msg import MarkerArray

from ff_kinematics import FreeFloatingRobot, distance_to_singular_regions, singular_regions
from ff_kinematics.nodes.common import REGIONS_QOS, REGIONS_TOPIC
from ff_kinematics.nodes.regions_markers import region_polylines
from ff_kinematics.singular_regions import IDENTITY_POSE
from ff_msgs.msg import TeleopStatus
from ff_msgs_py.convert import array_to_pose
from ros_helpers import NodeProcess, running
from test_bag_support import ros_node, spin_until

ROBOT = FreeFloatingRobot.reference("tecsas_rw")
# Coarser than the defaults, so that the node's child process and the test's own computation are quick.
COARSE = {"max_step": 0.1, "wire_spacing": 0.2}
REGIONS_TIMEOUT = 180.0  # s: the child process at low priority on a loaded 2-core machine
# Two arm configurations (wheels at 0) at clearly different distances from the regions.
Q_FAR = np.array([0.3, -0.6, 0.2, 1.4, -0.3, 0.8, 0.1, 0.0, 0.0, 0.0])
Q_NEAR = np.array([0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])


@pytest.fixture(scope="module")
def regions():
    return singular_regions(ROBOT, **COARSE)


@pytest.fixture(scope="module")
def regions_file(regions, tmp_path_factory):
    path = tmp_path_factory.mktemp("regions") / "tecsas_rw.json"
    path.write_text(json.dumps(regions.to_json()))
    return path


def expected_polylines(regions) -> list[np.ndarray]:
    """The order region_polylines reads them back in: the curves, then the single points."""
    lines = [c.points for c in regions.curves if len(c.points) > 1]
    return lines + [c.points for c in regions.curves if len(c.points) == 1]


def received_markers(node) -> MarkerArray:
    arrays: list[MarkerArray] = []
    node.create_subscription(MarkerArray, REGIONS_TOPIC, arrays.append, REGIONS_QOS)
    spin_until(node, lambda: arrays, 30.0, f"a MarkerArray on {REGIONS_TOPIC}")
    return arrays[0]


def kinematics_node(*parameters: str) -> NodeProcess:
    arguments = [item for parameter in ("robot:=tecsas_rw", *parameters) for item in ("-p", parameter)]
    return NodeProcess.ros_node("ff_kinematics", "kinematics_node", *arguments)


def test_computed_regions_reach_a_late_subscriber_and_are_the_librarys(regions):
    settings = [f"singular_regions_{name}:={value}" for name, value in COARSE.items()]
    with running(kinematics_node(*settings)) as process:
        process.wait_for_line("published the singular regions", timeout=REGIONS_TIMEOUT)
        with ros_node("regions_late_subscriber") as node:  # joins after the one publication
            polylines = region_polylines(received_markers(node))
    expected = expected_polylines(regions)
    assert len(polylines) == len(expected)
    for got, want in zip(polylines, expected, strict=True):
        assert got.shape == want.shape and np.allclose(got, want, rtol=0.0, atol=1e-9)


def test_regions_file_of_another_robot_or_malformed_is_refused(regions, tmp_path):
    other = tmp_path / "other.json"
    other.write_text(json.dumps({**regions.to_json(), "robot": "tecsas"}))
    garbage = tmp_path / "garbage.json"
    garbage.write_text("{not json")
    for path, reason in ((other, "holds the regions of 'tecsas'"), (garbage, "garbage.json")):
        process = kinematics_node(f"singular_regions_file:={path}")
        assert process.process.wait(30.0) == 2
        assert process.stop() == 2
        assert any(reason in line for line in process.lines), "".join(process.lines)


def traced_point_distance(regions, q) -> float:
    """Independent of the node: the traced point from Pinocchio's placement of link n-1."""
    placement = pin.XYZQUATToSE3(ROBOT.frame_pose(regions.point_joint, q, IDENTITY_POSE))
    return distance_to_singular_regions(regions, placement.act(regions.point_in_joint_frame))


def test_teleop_status_carries_the_distance_to_the_published_regions(regions, regions_file):
    teleop = NodeProcess.ros_node("ff_teleop", "teleop_node", "-p", "robot:=tecsas_rw", "-r", "__ns:=/rw")
    with running(teleop), ros_node("regions_distance_test") as node:
        teleop.wait_for_line("teleop ready")
        statuses: list[TeleopStatus] = []
        node.create_subscription(TeleopStatus, "/rw/ff_teleop/status", statuses.append, 100)
        joint_pub = node.create_publisher(JointState, "/rw/joint_states", 10)
        pose_pub = node.create_publisher(PoseStamped, "/rw/base_pose", 10)
        spin_until(node, lambda: joint_pub.get_subscription_count() > 0, 30.0, "ff_teleop's joint_states")
        pose = PoseStamped(pose=array_to_pose(IDENTITY_POSE))
        pose.header.frame_id = "world"

        def feeding(q, done):
            def step():
                joint_pub.publish(JointState(name=list(ROBOT.joint_names), position=q.tolist()))
                pose_pub.publish(pose)
                return bool(statuses) and done(statuses[-1].singular_region_distance)

            return step

        # Joint states known, no regions yet: the distance is unknown (NaN), not a number.
        spin_until(node, feeding(Q_NEAR, math.isnan), 30.0, "a status before the regions")
        with running(kinematics_node(f"singular_regions_file:={regions_file}")):
            near, far = traced_point_distance(regions, Q_NEAR), traced_point_distance(regions, Q_FAR)
            assert far - near > 0.1
            for q, expected in ((Q_NEAR, near), (Q_FAR, far)):
                spin_until(
                    node,
                    feeding(q, lambda d, e=expected: abs(d - e) < 1e-9),
                    30.0,
                    f"status distance {expected:.4f} m at q = {q.tolist()}",
                )
    assert teleop.process.returncode == 0, "".join(teleop.lines)
