"""ff_teleop across processes: commands reach ff_sim as the commanded twist; every safety rule gives its
status and zero motion; tracking mode follows the docking point of the spinning target."""

import collections
import itertools
import math

import numpy as np
import pinocchio as pin
import pytest
import rclpy
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import SetBool

from ff_kinematics import FreeFloatingRobot, TargetSatellite
from ff_msgs.msg import TeleopStatus
from ff_msgs.srv import ResetSimulation, SetTeleopMode
from ff_msgs_py.convert import array_to_pose, array_to_twist, joint_state_to_arrays, pose_to_array
from ros_helpers import NodeProcess, spin_until, wait_for_publishers, wait_for_subscribers

ROBOT = FreeFloatingRobot.reference("tecsas")
SATELLITE = TargetSatellite.reference()
# Tool on the docking point, pointing into the target (as in test_teleop_tracking); manipulability 0.31.
Q_TRACK = [0.392, -0.475, -0.45, 1.43, -1.133, 0.497, -1.728]
BASE = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
TOOL_IN_TARGET = SATELLITE.docking_placement * pin.SE3(pin.exp3(np.array([math.pi, 0.0, 0.0])), np.zeros(3))
SPIN = math.radians(4.0)


def target_start(q) -> np.ndarray:
    """The target pose that puts the docking frame (tool orientation) on the end-effector at q."""
    return pin.SE3ToXYZQUAT(pin.XYZQUATToSE3(ROBOT.ee_pose(np.array(q), BASE)) * TOOL_IN_TARGET.inverse())


class Harness:
    """The test's own node: commands, statuses, and the simulator's state as it comes."""

    def __init__(self, node):
        self.node = node
        self.statuses: list[TeleopStatus] = []
        self.commands: list[np.ndarray] = []
        self.states: list[tuple[np.ndarray, np.ndarray]] = []
        self.base_poses: dict[tuple[int, int], np.ndarray] = {}
        self.target_poses: dict[tuple[int, int], np.ndarray] = {}
        node.create_subscription(TeleopStatus, "/ff_teleop/status", self.statuses.append, 100)
        node.create_subscription(
            Float64MultiArray,
            "joint_velocity_commands",
            lambda m: self.commands.append(np.array(m.data)),
            100,
        )
        node.create_subscription(JointState, "joint_states", self.on_joint_state, 100)
        node.create_subscription(PoseStamped, "base_pose", self.on_pose(self.base_poses), 100)
        node.create_subscription(PoseStamped, "target_pose", self.on_pose(self.target_poses), 100)
        self.desired_poses: dict[tuple[int, int], np.ndarray] = {}
        node.create_subscription(
            PoseStamped, "/ff_teleop/desired_pose", self.on_pose(self.desired_poses), 100
        )
        self.twist_pub = node.create_publisher(TwistStamped, "/ff_teleop/twist_cmds", 10)
        self.unstamped_pub = node.create_publisher(Twist, "/ff_teleop/twist_cmds_unstamped", 10)
        self.mode = node.create_client(SetTeleopMode, "/ff_teleop/set_mode")
        self.pause = node.create_client(SetBool, "/ff_teleop/pause")
        self.reset = node.create_client(ResetSimulation, "/ff_sim/reset")
        self.last_sent = 0

    def on_joint_state(self, message: JointState) -> None:
        q, qdot = joint_state_to_arrays(message, ROBOT.joint_names)
        self.states.append(((message.header.stamp.sec, message.header.stamp.nanosec), q, qdot))

    @staticmethod
    def on_pose(store):
        return lambda m: store.__setitem__((m.header.stamp.sec, m.header.stamp.nanosec), pose_to_array(m))

    def send(self, twist, frame="world") -> None:
        """Publish ``twist`` as an operator at 100 Hz does: at most once per 10 ms, however often called."""
        now = self.node.get_clock().now().nanoseconds
        if now - self.last_sent < 10_000_000:
            return
        self.last_sent = now
        message = TwistStamped(twist=array_to_twist(twist))
        message.header.stamp = self.node.get_clock().now().to_msg()
        message.header.frame_id = frame
        self.twist_pub.publish(message)

    def call(self, client, request):
        spin_until(self.node, client.service_is_ready, what=f"service {client.srv_name}")
        future = client.call_async(request)
        spin_until(self.node, future.done, what=f"{client.srv_name} response")
        return future.result()

    def clear(self) -> None:
        for store in (self.statuses, self.commands, self.states):
            store.clear()

    def commanding(self, twist, count: int, frame="world", what="statuses", of: str = "statuses"):
        """Send ``twist`` on every spin until ``count`` new statuses (or ``of="states"``: joint states of
        the simulator, 100 a second) arrived. ff_teleop answers every twist, so statuses come faster."""
        self.clear()
        received = getattr(self, of)

        def enough():
            self.send(twist, frame)
            return len(received) >= count

        spin_until(self.node, enough, timeout=30, what=what)

    def commanding_steadily(self, twist, count: int, frame="world", window: int = 100, attempts: int = 3):
        """:meth:`commanding` until the last ``window`` statuses carry no warning. A stale state or command
        means a process of this loaded machine stalled (the plant, ff_teleop or this harness): the safety
        reaction the fault tests check, so that window is measured again; any other warning fails."""
        for _ in range(attempts):
            self.commanding(twist, count, frame)
            warned = {s.text for s in self.statuses[-window:] if s.code != TeleopStatus.NO_WARNING}
            assert all("stale" in text for text in warned), warned
            if not warned:
                return
        raise AssertionError(f"{attempts} windows of {window} statuses, each with a stale warning: {warned}")

    def settle(self, count: int = 30, of: str = "statuses", what: str = "statuses") -> None:
        """Wait for ``count`` statuses (or ``of="states"``: joint states) without sending anything."""
        self.clear()
        received = getattr(self, of)
        spin_until(self.node, lambda: len(received) >= count, timeout=30, what=what)


@pytest.fixture(scope="module")
def suite():
    sim = NodeProcess.ros_node(
        "ff_kinematics",
        "sim_node",
        "-p", f"initial_joint_positions:={Q_TRACK}",
        "-p", f"target_initial_pose:={target_start(Q_TRACK).tolist()}",
        "-p", "target_angular_velocity:=[0.0, 0.0, 0.0]",
    )  # fmt: skip
    teleop = NodeProcess.ros_node("ff_teleop", "teleop_node", "-p", "log_throttle_period:=0.0")
    sim.wait_for_line("simulating")
    teleop.wait_for_line("teleop ready")
    rclpy.init()
    node = rclpy.create_node("teleop_node_test")
    harness = Harness(node)
    wait_for_subscribers(node, harness.twist_pub)
    for topic in ("/ff_teleop/status", "/joint_velocity_commands", "/joint_states", "/target_pose"):
        wait_for_publishers(node, topic)
    yield harness, sim, teleop
    node.destroy_node()
    rclpy.shutdown()
    assert teleop.stop() == 0, "".join(teleop.lines)
    assert sim.stop() == 0, "".join(sim.lines)


def restart(harness, mode=SetTeleopMode.Request.MODE_JOG, spin=0.0, q=Q_TRACK):
    harness.call(harness.pause, SetBool.Request(data=False))
    assert harness.call(harness.mode, SetTeleopMode.Request(mode=SetTeleopMode.Request.MODE_JOG)).success
    request = ResetSimulation.Request(
        joint_positions=list(q),
        base_pose=BASE.tolist(),
        target_pose=target_start(q).tolist(),
        target_angular_velocity=(pin.XYZQUATToSE3(target_start(q)).rotation @ [0.0, 0.0, spin]).tolist(),
    )
    assert harness.call(harness.reset, request).success
    if mode != SetTeleopMode.Request.MODE_JOG:
        # ff_teleop has the reset target before it locks onto the docking frame: asked before the target's
        # first pose reached it (a loaded machine), it refuses with that reason
        for _ in range(50):
            harness.settle(3)
            response = harness.call(harness.mode, SetTeleopMode.Request(mode=mode))
            if response.success:
                break
            assert "no target_pose" in response.message, response.message
        assert response.success, response.message
        # a status published before the switch may still be on its way
        spin_until(harness.node, lambda: harness.statuses and harness.statuses[-1].mode == mode, timeout=30)


def measured_ee_twists(harness):
    """(twists, rotations): ee twists of the simulated arm by finite differences of its poses between
    consecutive steps (world axes), and the ee orientation at the start of each step."""
    steps = [(stamp, q) for stamp, q, _ in harness.states if stamp in harness.base_poses]
    twists, rotations = [], []
    for (stamp_a, q_a), (stamp_b, q_b) in itertools.pairwise(steps):
        dt = (stamp_b[0] - stamp_a[0]) + (stamp_b[1] - stamp_a[1]) * 1e-9
        a = pin.XYZQUATToSE3(ROBOT.ee_pose(q_a, harness.base_poses[stamp_a]))
        b = pin.XYZQUATToSE3(ROBOT.ee_pose(q_b, harness.base_poses[stamp_b]))
        angular = a.rotation @ pin.log3(a.rotation.T @ b.rotation) / dt
        twists.append(np.concatenate(((b.translation - a.translation) / dt, angular)))
        rotations.append(a.rotation)
    return np.array(twists), rotations


@pytest.mark.parametrize("frame", ["world", "ee"])
def test_jog_twist_is_what_the_simulated_end_effector_does(suite, frame):
    harness, _, _ = suite
    restart(harness)
    command = np.array([0.01, -0.006, 0.004, 0.0, 0.01, -0.008])
    harness.commanding_steadily(command, 150, frame)
    twists, rotations = measured_ee_twists(harness)
    if frame == "ee":  # each measured twist in the ee axes of its own step (the ee turns meanwhile)
        twists = np.array(
            [np.concatenate((r.T @ t[:3], r.T @ t[3:])) for t, r in zip(twists, rotations, strict=True)]
        )
    error = np.linalg.norm(twists[-80:] - command, axis=1) / np.linalg.norm(command)  # past the start-up
    assert np.median(error) < 0.01, f"median relative twist error {np.median(error):.4f}"


def test_stale_command_brings_the_arm_smoothly_to_rest(suite):
    harness, _, _ = suite
    restart(harness)
    harness.commanding(np.array([0.01, 0.0, 0.0, 0.0, 0.0, 0.0]), 50)
    moving = np.abs(harness.commands[-1]).max()
    assert moving > 1e-4
    harness.settle(60)  # 0.6 s without commands: stale after 0.1 s, ramp over 0.2 s
    codes = [s.code for s in harness.statuses]
    assert TeleopStatus.COMMAND_STALE in codes
    # Each cycle publishes its command, then its status: from the first stale cycle on, the ramp.
    peaks = [np.abs(c).max() for c in harness.commands[codes.index(TeleopStatus.COMMAND_STALE) :]]
    assert all(b <= a + 1e-12 for a, b in itertools.pairwise(peaks)), "rates must only decrease"
    assert max(b - a for a, b in zip(peaks[1:], peaks, strict=False)) < 0.5 * moving, "no jump to zero"
    assert np.all(harness.commands[-1] == 0.0) and codes[-1] == TeleopStatus.COMMAND_STALE
    joint_rates = [qdot for _, _, qdot in harness.states[-10:]]
    assert np.all(np.array(joint_rates) == 0.0)


@pytest.mark.parametrize(
    "stamp_age, detail",
    [(1.0, "command stamped 1.0"), (-1.0, "in the future"), (None, "zero stamp")],
)
def test_a_command_stamped_long_ago_never_moves_the_arm(suite, stamp_age, detail):
    """A twist that arrives now but was stamped a second ago (resent after a partition, or queued while
    a process was frozen), one from a clock a second ahead, and an unstamped TwistStamped: the arm
    keeps at rest and the status says why."""
    harness, _, _ = suite
    restart(harness)
    harness.settle(30)
    assert np.all(harness.commands[-1] == 0.0)
    harness.clear()

    def stale_twists():
        message = TwistStamped(twist=array_to_twist([0.01, 0.0, 0.0, 0.0, 0.0, 0.0]))
        if stamp_age is not None:
            sent = harness.node.get_clock().now().nanoseconds - int(stamp_age * 1e9)
            message.header.stamp.sec, message.header.stamp.nanosec = divmod(sent, 10**9)
        message.header.frame_id = "world"
        harness.twist_pub.publish(message)
        return len(harness.statuses) >= 50

    spin_until(harness.node, stale_twists, timeout=30, what="statuses")
    assert all(np.all(c == 0.0) for c in harness.commands), "a stale twist moved a joint"
    last = harness.statuses[-20:]
    assert all(s.code == TeleopStatus.COMMAND_STALE for s in last), {s.text for s in last}
    # Why: the stamp, except where this (loaded) process let more than the timeout pass between twists.
    judged = [s.text for s in last if "no command for" not in s.text]
    assert len(judged) >= 10 and all(detail in text for text in judged), ({s.text for s in last}, set(judged))


@pytest.mark.parametrize(
    "twist, frame, detail",
    [
        ([0.01, math.nan, 0.0, 0.0, 0.0, 0.0], "world", "NaN"),
        ([0.01, 0.0, math.inf, 0.0, 0.0, 0.0], "world", "NaN or Inf"),
        ([0.01, 0.0, 0.0, 0.0, 0.0, 0.0], "base_link", "unknown frame 'base_link'"),
    ],
)
def test_invalid_command_never_reaches_a_joint(suite, twist, frame, detail):
    harness, _, teleop = suite
    restart(harness)
    harness.commanding(np.array([0.01, 0.0, 0.0, 0.0, 0.0, 0.0]), 20)
    mark = teleop.mark()
    harness.commanding(np.array(twist), 20, frame)
    teleop.wait_for_line(f"command rejected: .*{detail}", after=mark)
    last = harness.statuses[-10:]
    assert all(s.code == TeleopStatus.INVALID_COMMAND for s in last), [s.text for s in last]
    assert all(np.all(c == 0.0) for c in harness.commands[-10:])
    assert all(np.all(np.isfinite(c)) for c in harness.commands)


def test_unstamped_commands_use_the_frame_parameter(suite):
    harness, _, _ = suite
    restart(harness)
    harness.clear()

    def enough():
        harness.unstamped_pub.publish(array_to_twist([0.01, 0.0, 0.0, 0.0, 0.0, 0.0]))
        return len(harness.statuses) >= 60

    spin_until(harness.node, enough, timeout=30, what="statuses")
    twists, _ = measured_ee_twists(harness)
    np.testing.assert_allclose(np.median(twists[-30:], axis=0), [0.01, 0, 0, 0, 0, 0], atol=1e-4)


def test_pause_holds_the_arm_and_resume_moves_it_again(suite):
    harness, _, _ = suite
    restart(harness)
    assert harness.call(harness.pause, SetBool.Request(data=True)).success
    harness.commanding(np.array([0.01, 0.0, 0.0, 0.0, 0.0, 0.0]), 30)
    assert all(s.code == TeleopStatus.PAUSED for s in harness.statuses[-20:])
    assert all(np.all(c == 0.0) for c in harness.commands[-20:])
    assert harness.call(harness.pause, SetBool.Request(data=False)).success
    harness.commanding(np.array([0.01, 0.0, 0.0, 0.0, 0.0, 0.0]), 30)
    assert harness.statuses[-1].code == TeleopStatus.NO_WARNING
    assert np.abs(harness.commands[-1]).max() > 1e-4


def placements_on_target(harness, after: int = 0) -> list[tuple[pin.SE3, pin.SE3]]:
    """(target, tool) world placements at each joint state stamped after ``after`` (ns), from the
    simulator's own poses."""
    return [
        (
            pin.XYZQUATToSE3(harness.target_poses[stamp]),
            pin.XYZQUATToSE3(ROBOT.ee_pose(q, harness.base_poses[stamp])),
        )
        for stamp, q, _ in harness.states
        if stamp in harness.base_poses
        and stamp in harness.target_poses
        and stamp[0] * 10**9 + stamp[1] > after
    ]


def tracking_errors(harness, after: int = 0):
    """(held, errors): the tool's placement on the target when tracking began (the first joint state
    stamped after ``after``, ns), and each later joint state's distance of the tool from that placement
    carried by the target — from the simulator's own poses."""
    placements = placements_on_target(harness, after)
    held = placements[0][0].actInv(placements[0][1])  # the tool on the target, as tracking holds it
    errors = [np.linalg.norm(tool.translation - (target * held).translation) for target, tool in placements]
    return held, errors


def test_tracking_mode_follows_the_docking_point_of_the_spinning_target(suite):
    """Section 5.2: target at 4 deg/s, operator idle (zero relative twist); until a limit acts the tool
    stays where tracking took it on the target — the docking frame, give or take how far the docking point
    turned while tracking was being entered — measured from the simulator's own poses, not ff_teleop's.

    A window of 10 s is held to that only while no limit acted in it: a process of this loaded machine
    that stalls makes a state stale, the arm halts and then catches up at its rate limit (the safety
    reaction the fault tests check); then the approach is flown again from the reset (later on the same
    arc the arm would meet its joint margins)."""
    harness, _, _ = suite
    for _ in range(4):
        restart(harness, SetTeleopMode.Request.MODE_TRACK, spin=SPIN)
        harness.commanding(np.zeros(6), 1000, what="10 s of tracking", of="states")
        statuses = list(harness.statuses)
        assert all(s.mode == TeleopStatus.MODE_TRACK for s in statuses), collections.Counter(
            (s.mode, s.code, s.text[:60]) for s in statuses
        )
        clean = all(s.code == TeleopStatus.NO_WARNING and s.flags == 0 for s in statuses)
        if clean:
            break
        # a limit acted (a stale state's halt, the catch-up's rate scaling or a bound on the way): never an
        # invalid command or a pause, which nothing here sends
        acted = collections.Counter(
            (s.code, s.text.split(" (")[0]) for s in statuses if s.code != TeleopStatus.NO_WARNING
        )
        assert not {TeleopStatus.INVALID_COMMAND, TeleopStatus.PAUSED} & {code for code, _ in acted}, acted
    assert clean, acted
    held, _ = tracking_errors(harness)  # the placement tracking took: at the window's first joint state
    entry = next(stamp for stamp, _, _ in harness.states if stamp in harness.target_poses)
    # Entered where the arm stood: at rest on the docking frame at the reset, the tool sits on the target
    # as far from it as the docking point turned away from the arm until the entry (the target's poses).
    docking = [
        pin.XYZQUATToSE3(pose) * TOOL_IN_TARGET
        for pose in (target_start(Q_TRACK), harness.target_poses[entry])
    ]
    turned = np.linalg.norm(docking[1].translation - docking[0].translation)
    assert abs(np.linalg.norm(held.translation - TOOL_IN_TARGET.translation) - turned) < 2e-3
    # The docking point moves at 0.4 m * 4 deg/s = 28 mm/s; one 10 ms step of lag is 0.3 mm.
    errors = [
        np.linalg.norm(tool.translation - (target * held).translation)
        for target, tool in placements_on_target(harness)
    ]
    assert len(errors) > 800 and max(errors) < 2e-3, f"max tracking error {max(errors):.4f} m"
    # ~/desired_pose: that held placement carried by the target pose of its stamp.
    desired = [
        (stamp, pose) for stamp, pose in harness.desired_poses.items() if stamp in harness.target_poses
    ]
    assert len(desired) > 200, len(desired)
    for stamp, pose in desired[-200:]:
        expected = pin.XYZQUATToSE3(harness.target_poses[stamp]) * held
        assert np.linalg.norm(pose[:3] - expected.translation) < 2e-3
    assert all(s.position_error < 2e-3 for s in statuses), (
        [(i, round(s.position_error * 1e3, 2)) for i, s in enumerate(statuses) if s.position_error > 1.5e-3][
            :30
        ],
        len(statuses),
    )


def test_a_silent_link_in_tracking_mode_holds_the_docking_point(suite):
    """Issue 20: no operator command at all (never one since tracking began) is no halt in tracking mode:
    the on-board loop holds the tool on the spinning target's docking frame — measured from the
    simulator's poses — and the status is no warning, saying there is no correction.

    A joint state or base pose gone stale (a process of this loaded machine stalled) halts the arm; it
    keeps its reference and catches up with the docking point at its rate limit. Such a window is held
    to the 90th percentile of its errors; a clean one to its largest."""
    harness, _, _ = suite
    restart(harness, SetTeleopMode.Request.MODE_TRACK, spin=SPIN)
    window = harness.node.get_clock().now().nanoseconds  # states stamped later: tracking, not pre-reset
    harness.settle(400, of="states", what="4 s of tracking without a command")
    statuses = [s for s in harness.statuses if s.header.stamp.sec * 10**9 + s.header.stamp.nanosec > window]
    assert statuses and all(s.mode == TeleopStatus.MODE_TRACK for s in statuses)
    halts = {s.text for s in statuses if s.code == TeleopStatus.COMMAND_STALE}
    odd = {text for text in halts if "joint_states stale" not in text and "base_pose stale" not in text}
    assert not odd, f"halted for want of a command: {odd}"
    calm = [s for s in statuses if s.code == TeleopStatus.NO_WARNING]
    assert len(calm) > len(statuses) / 2 and all(
        "no operator correction" in s.text and "(no command" in s.text for s in calm
    )
    held, errors = tracking_errors(harness, after=window)
    assert len(errors) > 300
    if halts:
        # (an arm halted for want of a command would be 5 cm behind within 2 s, 11 cm at the end)
        assert np.percentile(errors, 90) < 1e-2, (np.percentile(errors, 90), halts)
    else:
        assert max(errors) < 2e-3, f"max tracking error {max(errors):.4f} m"
    # The held point moved at least 11 cm meanwhile (4 s of the target's turn): a halted arm would be off.
    stamps = [
        stamp
        for stamp, _, _ in harness.states
        if stamp in harness.target_poses and stamp[0] * 10**9 + stamp[1] > window
    ]
    first, last = (pin.XYZQUATToSE3(harness.target_poses[stamps[k]]) * held for k in (0, -1))
    assert np.linalg.norm(last.translation - first.translation) > 0.1
    assert np.median([np.abs(c).max() for c in harness.commands]) > 1e-3, "the arm must follow, not halt"


def test_unknown_mode_is_refused(suite):
    harness, _, _ = suite
    response = harness.call(harness.mode, SetTeleopMode.Request(mode=7))
    assert not response.success and "unknown mode" in response.message


@pytest.fixture()
def teleop_without_sim():
    """ff_teleop fed by this test's own joint states, so that the test can stop them."""
    teleop = NodeProcess.ros_node("ff_teleop", "teleop_node", "-r", "__ns:=/lonely")
    teleop.wait_for_line("teleop ready")
    yield teleop
    assert teleop.stop() == 0, "".join(teleop.lines)


def test_stale_joint_states_halt_the_arm(suite, teleop_without_sim):
    harness, _, _ = suite
    node = harness.node
    statuses, commands = [], []
    node.create_subscription(TeleopStatus, "/lonely/ff_teleop/status", statuses.append, 100)
    node.create_subscription(
        Float64MultiArray, "/lonely/joint_velocity_commands", lambda m: commands.append(np.array(m.data)), 100
    )
    joint_pub = node.create_publisher(JointState, "/lonely/joint_states", 10)
    pose_pub = node.create_publisher(PoseStamped, "/lonely/base_pose", 10)
    twist_pub = node.create_publisher(TwistStamped, "/lonely/ff_teleop/twist_cmds", 10)
    wait_for_subscribers(node, joint_pub)
    wait_for_subscribers(node, twist_pub)
    twist = TwistStamped(twist=array_to_twist([0.01, 0, 0, 0, 0, 0]))
    twist.header.frame_id = "world"
    pose = PoseStamped(pose=array_to_pose(BASE))
    pose.header.frame_id = "world"

    def send_twist():
        twist.header.stamp = node.get_clock().now().to_msg()  # judged by its stamp as well as its arrival
        twist_pub.publish(twist)

    def live():
        joint_pub.publish(JointState(name=list(ROBOT.joint_names), position=Q_TRACK))
        pose_pub.publish(pose)
        send_twist()
        return len(statuses) > 20 and statuses[-1].code == TeleopStatus.NO_WARNING

    spin_until(node, live, what="ff_teleop commanding from live joint states")
    mode = node.create_client(SetTeleopMode, "/lonely/ff_teleop/set_mode")
    refused = harness.call(mode, SetTeleopMode.Request(mode=SetTeleopMode.Request.MODE_TRACK))
    assert not refused.success and "no target_pose" in refused.message
    assert np.abs(commands[-1]).max() > 1e-4
    stopped_ns = node.get_clock().now().nanoseconds

    def joint_states_stopped():  # for 0.3 s of status stamps: three times state_timeout
        send_twist()  # the operator goes on commanding
        last = statuses[-1].header.stamp
        return last.sec * 10**9 + last.nanosec > stopped_ns + 300_000_000

    spin_until(node, joint_states_stopped, what="statuses after the joint states stopped")
    assert statuses[-1].code == TeleopStatus.COMMAND_STALE and "stale" in statuses[-1].text
    assert all(np.all(c == 0.0) for c in commands[-10:])
