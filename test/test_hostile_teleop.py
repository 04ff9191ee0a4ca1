"""Hostile state topics, twists and service calls to teleop_node (issue 15 items 2, 5, 7), from this
process to the node in its own. This process is the plant: it publishes joint states, the base pose
and the target's pose and twist at 100 Hz, and twists in ``ee`` axes, and for each case replaces one of
them with a hostile message for a while (a zero or non-unit quaternion, NaN or a position beyond
MAX_POSITION, a JointState of the wrong size or 100,000 names, a non-finite twist, ...), in jog and in
tracking mode. Every case: the node logs a reason and halts (a COMMAND_STALE or INVALID_COMMAND status
within HALT_BOUND), no command it publishes is ever non-finite or above the joint rate limit, its memory
stays within MEMORY_BOUND, and once the good input is back it commands motion again. A burst of 2,000
``~/pause`` calls is answered in full."""

import math

import numpy as np
import pinocchio as pin
import pytest
import rclpy
from geometry_msgs.msg import PoseStamped, TwistStamped
from hypothesis import given
from hypothesis import strategies as st
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import SetBool

from ff_kinematics import FreeFloatingRobot, TargetSatellite
from ff_kinematics.conventions import MAX_POSITION
from ff_msgs.msg import TeleopStatus
from ff_msgs.srv import SetTeleopMode
from ff_msgs_py.convert import array_to_pose, array_to_twist
from hostile import generated, tree_rss
from hostile.service_burst import burst
from ros_helpers import NodeProcess, spin_until, wait_for_subscribers

ROBOT = FreeFloatingRobot.reference("tecsas")
SATELLITE = TargetSatellite.reference()
Q = np.array([0.392, -0.475, -0.45, 1.43, -1.133, 0.497, -1.728])  # the tool on the docking point
BASE = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
TOOL_IN_TARGET = SATELLITE.docking_placement * pin.SE3(pin.exp3(np.array([math.pi, 0.0, 0.0])), np.zeros(3))
TARGET = pin.SE3ToXYZQUAT(pin.XYZQUATToSE3(ROBOT.ee_pose(Q, BASE)) * TOOL_IN_TARGET.inverse())
SPIN = [0.0, 0.0, 0.0, 0.0, 0.0, math.radians(4.0)]
TWIST = [0.003, 0.0, 0.0, 0.0, 0.0, 0.0]  # m/s along the tool's x axis
MAX_JOINT_RATE = math.radians(5.0)  # teleop_node's default limit
HALT_BOUND = 3.0  # s: the state or command timeout (0.3 s here) and the loaded machine's latency
RESUME_BOUND = 5.0
MEMORY_BOUND = 100e6
HALTS = (TeleopStatus.COMMAND_STALE, TeleopStatus.INVALID_COMMAND)
# The oversized message of item 5, serialized once (rclpy takes 50 ms to build it each time).
FLOOD = serialize_message(
    JointState(name=[f"joint_{i:06d}" for i in range(100_000)], position=[0.0] * 100_000)
)


class Plant:
    """This process's node: the plant's topics at 100 Hz (one of them hostile while ``hostile`` is set),
    the operator's twists, and everything ff_teleop publishes."""

    def __init__(self, node):
        self.node = node
        self.hostile: tuple[str, object] | None = None
        self.commands: list[np.ndarray] = []
        self.statuses: list[TeleopStatus] = []
        self.violations: list[str] = []
        node.create_subscription(Float64MultiArray, "/joint_velocity_commands", self.on_command, 1000)
        node.create_subscription(TeleopStatus, "/ff_teleop/status", self.statuses.append, 1000)
        self.publishers = {
            "joint_states": node.create_publisher(JointState, "/joint_states", 10),
            "base_pose": node.create_publisher(PoseStamped, "/base_pose", 10),
            "target_pose": node.create_publisher(PoseStamped, "/target_pose", 10),
            "target_twist": node.create_publisher(TwistStamped, "/target_twist", 10),
            "twist": node.create_publisher(TwistStamped, "/ff_teleop/twist_cmds", 10),
        }
        self.mode = node.create_client(SetTeleopMode, "/ff_teleop/set_mode")
        self.pause = node.create_client(SetBool, "/ff_teleop/pause", qos_profile=_deep_client_qos())
        node.create_timer(0.01, self.tick)

    def on_command(self, message: Float64MultiArray) -> None:
        command = np.array(message.data)
        if command.shape != (ROBOT.n,) or not np.isfinite(command).all():
            self.violations.append(f"malformed command {command.tolist()}")
        elif np.abs(command).max() > MAX_JOINT_RATE * (1 + 1e-9):
            self.violations.append(f"command {command.tolist()} above {MAX_JOINT_RATE} rad/s")
        self.commands.append(command)

    def good(self, topic: str, stamp):
        if topic == "joint_states":
            return JointState(header=_header(stamp, ""), name=list(ROBOT.joint_names), position=Q.tolist())
        if topic in ("base_pose", "target_pose"):
            return PoseStamped(
                header=_header(stamp), pose=array_to_pose(BASE if topic == "base_pose" else TARGET)
            )
        twist = SPIN if topic == "target_twist" else TWIST
        return TwistStamped(
            header=_header(stamp, "ee" if topic == "twist" else "world"), twist=array_to_twist(twist)
        )

    def tick(self) -> None:
        stamp = self.node.get_clock().now().to_msg()
        for topic, publisher in self.publishers.items():
            if self.hostile is not None and self.hostile[0] == topic:
                message = self.hostile[1]
                if not isinstance(message, bytes):
                    message.header.stamp = stamp
                publisher.publish(message)
            else:
                publisher.publish(self.good(topic, stamp))


def _deep_client_qos():
    from rclpy.qos import QoSProfile, qos_profile_services_default

    return QoSProfile(depth=2000, reliability=qos_profile_services_default.reliability)


def _header(stamp=None, frame="world"):
    from std_msgs.msg import Header

    header = Header(frame_id=frame)
    if stamp is not None:
        header.stamp = stamp
    return header


@pytest.fixture(scope="module")
def teleop():
    process = NodeProcess.ros_node(
        "ff_teleop",
        "teleop_node",
        "-p", "singular_regions:=false",
        "-p", "log_throttle_period:=0.0",
        "-p", "state_timeout:=0.3",
        "-p", "incoming_command_timeout:=0.3",
    )  # fmt: skip
    process.wait_for_line("teleop ready", timeout=60)
    rclpy.init()
    node = rclpy.create_node("hostile_teleop_plant")
    plant = Plant(node)
    for publisher in plant.publishers.values():
        wait_for_subscribers(node, publisher)
    spin_until(node, plant.mode.service_is_ready, what="/ff_teleop/set_mode")
    state = {"node": node, "plant": plant, "process": process, "rss0": tree_rss(process.process.pid)}
    yield state
    node.destroy_node()
    rclpy.shutdown()
    assert process.stop() == 0, "".join(process.lines)
    assert not plant.violations, plant.violations[:5]


def set_mode(state, mode: int):
    future = state["plant"].mode.call_async(SetTeleopMode.Request(mode=mode))
    spin_until(state["node"], future.done, 10.0, "set_mode's answer")
    return future.result()


def moving(state) -> bool:
    plant = state["plant"]
    return (
        bool(plant.statuses)
        and plant.statuses[-1].code not in (*HALTS, TeleopStatus.PAUSED)
        and (bool(plant.commands) and np.abs(plant.commands[-1]).max() > 1e-6)
    )


def assert_halts_with_a_reason_then_serves(state, mode: int, topic: str, message, reason: str) -> None:
    node, plant, process = state["node"], state["plant"], state["process"]
    assert set_mode(state, mode).success
    plant.statuses.clear()
    spin_until(node, lambda: moving(state), RESUME_BOUND, f"motion in mode {mode} from good input")
    mark = process.mark()
    plant.hostile = (topic, message)
    plant.statuses.clear()
    try:
        spin_until(
            node,
            lambda: any(s.code in HALTS for s in plant.statuses),
            HALT_BOUND,
            f"a halt on a hostile {topic}",
        )
        line = process.wait_for_line(reason, timeout=HALT_BOUND, after=mark)
        assert len(line) < 1000, "the log line echoes the input"
        halt = next(s for s in plant.statuses if s.code in HALTS)
        assert halt.text
        # Halted: the commands come to rest (within the stop ramp) while the input stays hostile.
        spin_until(
            node,
            lambda: plant.commands and np.abs(plant.commands[-1]).max() < 1e-9,
            HALT_BOUND,
            "zero commands while halted",
        )
    finally:
        plant.hostile = None
    assert process.process.poll() is None, "".join(process.lines[-20:])
    plant.statuses.clear()
    spin_until(node, lambda: moving(state), RESUME_BOUND, "motion again once the good input is back")
    assert tree_rss(process.process.pid) - state["rss0"] < MEMORY_BOUND
    assert not plant.violations, plant.violations[:5]


def _pose_message(pose, frame="world"):
    message = PoseStamped(header=_header(frame=frame))
    position = message.pose.position
    orientation = message.pose.orientation
    position.x, position.y, position.z = (float(v) for v in pose[:3])
    orientation.x, orientation.y, orientation.z, orientation.w = (float(v) for v in pose[3:])
    return message


# The issue's cases: each killed teleop_node (item 2) or starved it (item 5).
ISSUE_CASES = [
    (
        SetTeleopMode.Request.MODE_JOG,
        "base_pose",
        _pose_message([0, 0, 0, 0, 0, 0, 0]),
        "base_pose rejected.*norm 0",
    ),
    (
        SetTeleopMode.Request.MODE_JOG,
        "base_pose",
        _pose_message([0, 0, 0, 0, 0, 0, 2]),
        "base_pose rejected.*norm 2",
    ),
    (
        SetTeleopMode.Request.MODE_TRACK,
        "base_pose",
        _pose_message([0, 0, 0, 0, 0, 0, 2]),
        "base_pose rejected",
    ),
    (
        SetTeleopMode.Request.MODE_TRACK,
        "target_pose",
        _pose_message([*TARGET[:3], 0, 0, 0, 0]),
        "target_pose rejected",
    ),
    (
        SetTeleopMode.Request.MODE_TRACK,
        "target_pose",
        _pose_message([*TARGET[:3], 0, 0, 0, 2]),
        "target_pose rejected",
    ),
    (SetTeleopMode.Request.MODE_JOG, "joint_states", FLOOD, "joint_states rejected.*100000"),
    (SetTeleopMode.Request.MODE_TRACK, "joint_states", FLOOD, "joint_states rejected"),
]


@pytest.mark.parametrize(("mode", "topic", "message", "reason"), ISSUE_CASES, ids=lambda v: str(v)[:20])
def test_the_issues_hostile_states_halt_with_a_reason_and_the_node_serves_on(
    teleop, mode, topic, message, reason
):
    assert_halts_with_a_reason_then_serves(teleop, mode, topic, message, reason)


_BAD_FLOATS = st.sampled_from([math.nan, math.inf, -math.inf])


@st.composite
def hostile_states(draw):
    """(topic, message, the reason the log must give): a pose with a non-unit, zero or non-finite
    quaternion, a non-finite or too distant position, a wrong frame; a joint state with a wrong size, wrong
    or duplicate names, a non-finite position; a twist with a non-finite entry."""
    topic = draw(st.sampled_from(["base_pose", "target_pose", "joint_states", "twist"]))
    if topic in ("base_pose", "target_pose"):
        pose = (BASE if topic == "base_pose" else TARGET).tolist()
        kind = draw(st.sampled_from(["quaternion_norm", "non_finite", "far", "frame"]))
        if kind == "quaternion_norm":
            norm = draw(st.one_of(st.just(0.0), st.floats(1.01, 1e6), st.floats(0.0, 0.99)))
            pose[3:] = (np.array(pose[3:]) * norm).tolist()
        elif kind == "non_finite":
            pose[draw(st.integers(0, 6))] = draw(_BAD_FLOATS)
        elif kind == "far":
            pose[draw(st.integers(0, 2))] = draw(st.floats(MAX_POSITION * 1.01, 1e300)) * draw(
                st.sampled_from([1, -1])
            )
        else:
            return (
                topic,
                _pose_message(pose, draw(st.sampled_from(["", "map", "x" * 100_000]))),
                f"{topic} rejected",
            )
        return topic, _pose_message(pose), f"{topic} rejected"
    if topic == "joint_states":
        names, positions = list(ROBOT.joint_names), Q.tolist()
        kind = draw(st.sampled_from(["size", "names", "duplicate", "non_finite", "lengths"]))
        if kind == "size":
            count = draw(st.integers(0, 40).filter(lambda n: n != ROBOT.n))
            names, positions = [f"joint{k}" for k in range(count)], [0.0] * count
        elif kind == "names":
            names[draw(st.integers(0, 6))] = draw(
                st.text(max_size=20).filter(lambda n: n not in ROBOT.joint_names)
            )
        elif kind == "duplicate":
            names[1] = names[0]
        elif kind == "non_finite":
            positions[draw(st.integers(0, 6))] = draw(_BAD_FLOATS)
        else:
            positions = positions[: draw(st.integers(0, 6))]
        return (
            topic,
            JointState(header=_header(frame=""), name=names, position=positions),
            "joint_states rejected",
        )
    twist = list(TWIST)
    twist[draw(st.integers(0, 5))] = draw(_BAD_FLOATS)
    return topic, TwistStamped(header=_header(frame="ee"), twist=array_to_twist(twist)), "command rejected"


@generated(quick=6, exhaustive=200)
@given(
    mode=st.sampled_from([SetTeleopMode.Request.MODE_JOG, SetTeleopMode.Request.MODE_TRACK]),
    case=hostile_states(),
)
def test_generated_hostile_states_halt_with_a_reason_and_the_node_serves_on(teleop, mode, case):
    topic, message, reason = case
    assert_halts_with_a_reason_then_serves(teleop, mode, topic, message, reason)


@generated(quick=10, exhaustive=200)
@given(mode=st.integers(3, 255))
def test_an_unknown_mode_is_refused_with_a_reason(teleop, mode):
    answer = set_mode(teleop, mode)
    assert not answer.success and f"unknown mode {mode}" in answer.message


def test_a_burst_of_2000_pause_calls_is_answered_in_full(teleop):
    node, plant = teleop["node"], teleop["plant"]
    result = burst(node, plant.pause, 2000, timeout=20.0)
    assert result["answered"] == result["calls"] == 2000, result
    assert result["wrong answers"] == 0, result
    # ended resumed: the node moves the arm again
    assert set_mode(teleop, SetTeleopMode.Request.MODE_JOG).success
    spin_until(node, lambda: moving(teleop), RESUME_BOUND, "motion after the burst")
    assert teleop["process"].process.poll() is None
