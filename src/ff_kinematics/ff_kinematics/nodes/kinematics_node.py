"""kinematics_node: publishes the generalized Jacobian J* and its manipulability for the live robot state.

Subscribes ``joint_states`` (sensor_msgs/JointState, matched by name, any order) and ``base_pose``
(geometry_msgs/PoseStamped in ``world``). Each valid joint state, once a valid base pose is known,
yields ``~/generalized_jacobian`` (ff_msgs/Jacobian) and ``~/manipulability`` (std_msgs/Float64),
stamped with the joint state's stamp and computed with the base pose of exactly that stamp (a simulator
or estimator stamps both alike): topics are not ordered with respect to each other, so a joint state
whose pose has not arrived yet waits for it, at most ``pairing_timeout`` s (:class:`StampPairing`); one
whose pose does not come within that time yields no J* and is logged ("no base_pose of its stamp"), as
is invalid input, with its reason. An invalid base pose also forgets the recent ones, since the base
pose is then unknown.

It also publishes section 4's Cartesian singular regions of the robot once on ``~/singular_regions``
(visualization_msgs/MarkerArray in the base frame, the URDF's root link; transient-local, reliable, depth 1: late subscribers
get it too, e.g. RViz and the console), read from ``singular_regions_file`` (``ff regions --json``) or
computed at start by the library in a child process at idle priority, so J* is served meanwhile
(:mod:`ff_kinematics.nodes.regions_source`).

After the capture (paper section 3), J* and the manipulability are the grasped system's: on a
``ff_sim/capture_status`` (ff_msgs/CaptureStatus) saying ``captured`` the node switches to
``ff_kinematics.grasp.grasped_at`` of the latest state (the last link carries the target, held where it is
relative to the tool), and back to the chaser on any other state (the latch opened); each switch is
logged. On the switch it checks section 3 live when it has the chaser's singular regions: the grasped
system's singularity ratio on their configurations against the chaser's (``ff_kinematics.grasp.
singular_set_gap``, within ``SECTION3_TOLERANCE``), logged, as an error if not within.

For RViz and Foxglove (:mod:`ff_kinematics.nodes.tf_publisher`): ``/robot_description`` and
``/target_description`` (std_msgs/String, transient local), ``/tf_static``, and on ``/tf`` every link of the
chaser per joint state (``world`` to the root link from the paired base pose) and the target per
``target_pose``.
"""

import collections
import dataclasses

import numpy as np
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from visualization_msgs.msg import MarkerArray

import ff_kinematics
from ff_kinematics.conventions import as_pose, brief
from ff_kinematics.grasp import SECTION3_TOLERANCE, grasped_at, singular_set_gap
from ff_kinematics.nodes.common import REGIONS_QOS
from ff_kinematics.nodes.node_tools import NodeSettings, ReasonLog, declare_configs, run_node
from ff_kinematics.nodes.regions_markers import singular_region_markers
from ff_kinematics.nodes.regions_source import RegionsSettings, start_regions
from ff_kinematics.nodes.tf_publisher import TfPublisher
from ff_kinematics.parameters import check_fields, parameter
from ff_kinematics.singular_regions import SingularRegions
from ff_kinematics.sources import RobotSource, TargetSource
from ff_msgs.msg import CaptureStatus, Jacobian
from ff_msgs_py.convert import jacobian_to_msg, joint_positions_to_array, joint_state_from_cdr, pose_to_array


@dataclasses.dataclass(frozen=True)
class KinematicsNodeSettings(NodeSettings):
    point: tuple[float, ...] = parameter(
        (0.0, 0.0, 0.0),
        "point of the last link, in ee coordinates, where J* is evaluated; within 10 m of the tool frame",
        unit="m",
        minimum=-10.0,
        maximum=10.0,
    )
    pairing_timeout: float = parameter(
        0.1,
        "longest a joint state waits for the base pose of its stamp (none then: no J* for it)",
        unit="s",
        minimum=0.0,
        maximum=10.0,
    )

    def __post_init__(self):
        check_fields(self)
        if len(self.point) != 3:
            raise ValueError(f"point must have 3 values, got {list(self.point)}")


CONFIGS = (RobotSource, TargetSource, RegionsSettings, KinematicsNodeSettings)


def stamp_ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


JOINT_STATES_DEPTH = 10
"""Queue of the joint_states reader: a node behind (a loaded machine, its start-up) takes the newest ones."""
BASE_POSE_DEPTH = 3 * JOINT_STATES_DEPTH
"""Queue of the base_pose reader, deeper than the joint_states one. Each reader drops its oldest sample when
full, and the two are drained at different moments: with equal depths a node behind by more than 10 samples
(measured at load 13: every second or so, most of all while the other nodes start) took a joint state whose
pose, published just before it, had been dropped, and logged it as unpaired. A joint state still queued is
one of the newest 10; its pose is then among the newest 30 (ten more states' worth of margin)."""


class StampPairing:
    """Joint states paired with the base pose of the same stamp, whichever arrives first.

    A joint state whose pose is not there yet waits for it, at most ``timeout`` s of arrival time (and at
    most ``history`` of them); the recent ``history`` poses are kept for states that come after them.

    >>> pairing = StampPairing(timeout=0.1)
    >>> pairing.add_state(stamp=7, state="q at 7", now=0.0)  # its pose has not arrived: it waits
    >>> pairing.add_pose(stamp=7, pose="pose at 7", now=0.01)
    [('q at 7', 'pose at 7')]
    >>> pairing.add_state(stamp=8, state="q at 8", now=0.02), pairing.expire(now=0.2)
    (None, ['q at 8'])
    """

    def __init__(self, timeout: float, history: int = BASE_POSE_DEPTH + JOINT_STATES_DEPTH):
        self.timeout = timeout
        self._poses: collections.OrderedDict[int, object] = collections.OrderedDict()
        self._waiting: collections.deque[tuple[int, float, object]] = collections.deque(maxlen=history)
        self._history = history

    def add_pose(self, stamp: int, pose, now: float) -> list[tuple[object, object]]:
        """Keep ``pose``; the waiting states of its stamp, now paired with it."""
        self._poses[stamp] = pose
        while len(self._poses) > self._history:
            self._poses.popitem(last=False)
        paired = [(state, pose) for state_stamp, _, state in self._waiting if state_stamp == stamp]
        if paired:
            self._waiting = collections.deque(
                (entry for entry in self._waiting if entry[0] != stamp), maxlen=self._history
            )
        return paired

    def has_pose(self, stamp: int) -> bool:
        return stamp in self._poses

    def add_state(self, stamp: int, state, now: float):
        """The pose of ``stamp`` if known, else None (the state then waits for it)."""
        pose = self._poses.get(stamp)
        if pose is None:
            self._waiting.append((stamp, now, state))
        return pose

    def __len__(self) -> int:
        """The joint states waiting for their pose."""
        return len(self._waiting)

    def overdue(self, now: float) -> bool:
        """Whether a waiting state's time is up."""
        return any(now - arrival > self.timeout for _, arrival, _ in self._waiting)

    def expire(self, now: float) -> list:
        """The waiting states whose pose did not come within the timeout, removed."""
        expired = [state for _, arrival, state in self._waiting if now - arrival > self.timeout]
        if expired:
            self._waiting = collections.deque(
                (entry for entry in self._waiting if now - entry[1] <= self.timeout), maxlen=self._history
            )
        return expired

    def forget_poses(self) -> None:
        """The base pose is unknown (an invalid one came): no state pairs with an earlier one any more."""
        self._poses.clear()


class KinematicsNode(Node):
    default_name = "ff_kinematics"

    def __init__(self, **kwargs):
        super().__init__(self.default_name, **kwargs)
        source, target, regions, settings = declare_configs(self, *CONFIGS)
        self.settings = settings
        self.robot = source.load()
        self.satellite = target.load()
        self.system = self.robot
        """The robot J* is computed for: the chaser, or after the capture the grasped system."""
        self.latest_state = self.target_pose = None  # (q, base_pose) of the latest J*; the target's pose
        self.point = np.asarray(settings.point, dtype=float)
        self.pairing = StampPairing(settings.pairing_timeout)
        # A joint state left waiting is reported once its time is up, also when nothing else arrives.
        self.create_timer(max(settings.pairing_timeout, 0.01) / 2.0, self.report_expired)
        self.reject = ReasonLog(self.get_logger().warning, settings.log_throttle_period)
        self.jacobian_pub = self.create_publisher(Jacobian, "~/generalized_jacobian", 10)
        self.manipulability_pub = self.create_publisher(Float64, "~/manipulability", 10)
        self.base_pose_sub = self.create_subscription(
            PoseStamped, "base_pose", self.on_base_pose, BASE_POSE_DEPTH
        )
        # Serialized: an oversized joint state is refused by its length before rclpy builds it.
        self.create_subscription(
            JointState, "joint_states", self.on_joint_state, JOINT_STATES_DEPTH, raw=True
        )
        self.tf = TfPublisher(self, self.robot, source.urdf(), target.urdf(), settings.world_frame)
        self.create_subscription(PoseStamped, "target_pose", self.on_target_pose, 10)
        self.create_subscription(CaptureStatus, "ff_sim/capture_status", self.on_capture_status, 10)
        self.regions_pub = self.create_publisher(MarkerArray, "~/singular_regions", REGIONS_QOS)
        self.regions: SingularRegions | None = None  # the chaser's, once delivered
        self.regions_job = start_regions(
            self, regions, source, self.robot, self.regions_markers, self.publish_regions
        )
        self.get_logger().info(
            f"serving J* of {self.robot.n} joints {self.robot.joint_names} at point {self.point.tolist()} of "
            f"{self.robot.ee_frame}"
        )

    # --------------------------------------------------------------------------- singular regions
    def regions_markers(self, regions: SingularRegions) -> MarkerArray:
        return singular_region_markers(self.robot, regions, self.get_clock().now().to_msg())

    def publish_regions(self, regions: SingularRegions, markers: MarkerArray) -> None:
        self.regions = regions
        self.regions_pub.publish(markers)
        self.get_logger().info(
            f"published the singular regions of {regions.robot}: {len(regions.curves)} curves, "
            f"{len(regions.points)} configurations, on {self.regions_pub.topic_name}"
        )

    def destroy_node(self) -> None:
        if self.regions_job is not None:
            self.regions_job.cancel()
        super().destroy_node()

    def now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def world_pose(self, name: str, message: PoseStamped):
        if message.header.frame_id != self.settings.world_frame:
            raise ValueError(
                f"frame {brief(message.header.frame_id)}, expected {self.settings.world_frame!r}"
            )
        return as_pose(name, pose_to_array(message))

    def on_base_pose(self, message: PoseStamped) -> None:
        self.pair_base_pose(message)
        self.report_expired()

    def pair_base_pose(self, message: PoseStamped) -> None:
        try:
            pose = self.world_pose("base_pose", message)
        except ValueError as error:
            self.pairing.forget_poses()
            self.reject(f"base_pose rejected: {error}")
            return
        for (q, header), base_pose in self.pairing.add_pose(stamp_ns(message.header.stamp), pose, self.now()):
            self.publish_jacobian(q, base_pose, header)

    def on_target_pose(self, message: PoseStamped) -> None:
        try:
            self.target_pose = None
            self.target_pose = self.world_pose("target_pose", message)
            self.tf.publish_target(self.target_pose, message.header.stamp)
        except ValueError as error:
            self.reject(f"target_pose rejected: {error}")

    def on_capture_status(self, message: CaptureStatus) -> None:
        captured = message.state == CaptureStatus.CAPTURED
        if captured and self.system is self.robot:
            if self.latest_state is None or self.target_pose is None:
                self.reject("captured, but no joint state or target pose yet: J* stays the chaser's")
                return
            self.system = grasped_at(self.robot, self.satellite, *self.latest_state, self.target_pose)
            self.get_logger().info(f"target captured: J* of the grasped system {self.system.name}")
            self.check_section3()
        elif not captured and self.system is not self.robot:
            self.system = self.robot
            self.get_logger().info(f"target {message.state} ({message.reason}): J* of the chaser again")

    def check_section3(self) -> None:
        """Section 3, live: the grasped system's singularity ratio on the chaser's singular regions equals
        the chaser's (ff_kinematics.grasp.singular_set_gap), logged; an error beyond SECTION3_TOLERANCE."""
        if self.regions is None:
            self.get_logger().info("section 3: not checked, no singular regions")
            return
        gap, worst = singular_set_gap(self.robot, self.system, self.regions.configurations)
        verdict = "within" if gap <= SECTION3_TOLERANCE else "NOT within"
        report = self.get_logger().info if gap <= SECTION3_TOLERANCE else self.get_logger().error
        report(
            f"section 3: the grasped system's singularity ratio on the chaser's singular regions differs from "
            f"the chaser's by {gap:.3e}, {verdict} {SECTION3_TOLERANCE:g} (largest ratio there {worst:.3e})"
        )

    def on_joint_state(self, serialized: bytes) -> None:
        try:
            message = joint_state_from_cdr(serialized, self.robot.n)
            q = joint_positions_to_array(message, self.robot.joint_names)
        except ValueError as error:
            self.reject(f"joint_states rejected: {error}")
            return
        stamp = stamp_ns(message.header.stamp)
        if not self.pairing.has_pose(stamp):  # its pose, published before it, may be queued still
            self.take_received_poses()
        base_pose = self.pairing.add_state(stamp, (q, message.header), self.now())
        if base_pose is not None:
            self.publish_jacobian(q, base_pose, message.header)
        self.report_expired()

    def report_expired(self) -> None:
        if self.pairing.overdue(self.now()):
            self.take_received_poses()
        for _, header in self.pairing.expire(self.now()):
            stamp = header.stamp
            self.reject(
                f"joint_states ignored (stamp {stamp.sec}.{stamp.nanosec:09d}): no valid base_pose of that "
                f"stamp within pairing_timeout ({self.pairing.timeout:g} s)",
                kind="joint_states unpaired",
            )

    def take_received_poses(self) -> None:
        """Pair the base poses already received but not yet handed to a callback: after a stall (a loaded
        machine) the executor may run this timer, or the joint state's callback, before the subscription
        that holds the awaited pose; the executor takes one sample per reader and wait, so the pose reader
        would stay as far behind as a stall left it."""
        handle, received = self.base_pose_sub.handle, []
        with handle:
            while (taken := handle.take_message(PoseStamped, False)) is not None:
                received.append(taken[0])
        for message in received:
            self.pair_base_pose(message)

    def publish_jacobian(self, q: np.ndarray, base_pose: np.ndarray, header) -> None:
        """J* of the state ``q`` with the base pose of its stamp, and the /tf of that instant."""
        self.latest_state = q, base_pose
        jacobian = self.system.generalized_jacobian(q, base_pose, point=self.point)
        singular_values = np.linalg.svd(jacobian, compute_uv=False)
        manipulability = ff_kinematics.manipulability(jacobian)
        header.frame_id = self.settings.world_frame
        self.jacobian_pub.publish(
            jacobian_to_msg(
                jacobian, self.robot.joint_names, manipulability, singular_values, self.robot.ee_frame, header
            )
        )
        self.manipulability_pub.publish(Float64(data=manipulability))
        self.tf.publish_state(q, base_pose, header.stamp)


def main(args=None) -> None:
    run_node(KinematicsNode, args)
