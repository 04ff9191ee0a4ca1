"""teleop_node (node ``ff_teleop``): operator Twist commands become joint-rate commands for the free-floating arm.

Subscribes ``~/twist_cmds`` (geometry_msgs/TwistStamped, ``header.frame_id`` ``world`` or ``ee``),
``~/twist_cmds_unstamped`` (geometry_msgs/Twist, frame by the ``unstamped_frame`` parameter),
``joint_states``, ``base_pose``, ``base_twist`` (while a target is held, for stabilise mode: with the joint
states' velocities, the momentum the law brings to rest), ``target_pose`` and ``target_twist``. Section 4's singular regions, for
the status's distance to them, are read from ``singular_regions_file`` (``ff regions --json``) or
computed at start by the library in a child process (shared with kinematics_node through the library's
cache). It publishes ``joint_velocity_commands`` (std_msgs/Float64MultiArray, robot.joint_names order)
and ``~/status`` (ff_msgs/TeleopStatus; in tracking mode also ``~/desired_pose``, geometry_msgs/PoseStamped:
the reference (13) drives the end-effector to, stamped as the joint state it was computed for) the moment a twist arrives (and, in tracking mode, new joint
states), at most ``max_command_rate`` times a second, and at least every 1/``publish_rate`` s (the
watchdog that applies the timeouts and the stop ramp when nothing arrives). ``~/joint_rate_limits``
(sensor_msgs/JointState, transient local, once at start: ``velocity`` holds the rate limit enforced on
each joint, the smaller of ``max_joint_rate`` and the URDF's velocity limit, rad/s) is what a display
shows joint rates against. Services: ``~/set_mode``
(ff_msgs/srv/SetTeleopMode: jog, track, or stabilise once the target is grasped) and ``~/pause``
(std_srvs/SetBool).

The grasp (issue 19): ``~/grasp`` (std_srvs/Trigger) publishes a GRASP on ``tool_command``
(ff_msgs/ToolCommand, to ff_sim), or refuses with the reason: no capture status heard from ff_sim (a plant
without a capture tool), the tool already closing or captured, the arm's state unknown (missing, NaN,
stale), no target pose, or the tool farther than ``grasp_max_distance`` from the docking point. With
``auto_capture`` the node commands it itself when ``ff_sim/capture_status`` (ff_msgs/CaptureStatus) turns
in_tolerance. Once it says captured, the controller resolves for the grasped system (section 3,
``ff_kinematics.grasp.grasped_at``; the status's manipulability is the grasped system's), in jog mode;
any other state returns it to the chaser (and stabilise mode to jog). In stabilise mode
(MODE_STABILISE, refused with the reason while no target is grasped) each cycle runs ff_teleop.stabilise's
law on the grasped system (the arm to rest; with reaction wheels the wheels absorbing the momentum, the bus
to rest), a new command at each joint state as in tracking; the status carries the law's
``wheel_speed_ratio`` and ``bus_rate_left`` (NaN in the other modes).

Everything that decides is ff_teleop.controller.Controller (the safety precedence and the tracking
step, shared with ff_planner); this node keeps only callbacks and message translation.
"""

import dataclasses
import math
import time

from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from rclpy.node import Node
from rclpy.time import Time
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import SetBool, Trigger

from ff_kinematics import SingularRegionDistance
from ff_kinematics.conventions import brief
from ff_kinematics.grasp import grasped_at
from ff_kinematics.nodes.common import RECORDABLE_DEPTH, SERVICE_QOS
from ff_kinematics.nodes.node_tools import NodeSettings, ReasonLog, declare_configs, run_node
from ff_kinematics.nodes.regions_source import RegionsSettings, start_regions
from ff_kinematics.nodes.tf_publisher import LATCHED_QOS
from ff_kinematics.parameters import check_fields, parameter
from ff_kinematics.sources import RobotSource, TargetSource
from ff_msgs.msg import CaptureStatus, TeleopStatus, ToolCommand
from ff_msgs.srv import SetTeleopMode
from ff_msgs_py.convert import (
    array_to_pose,
    float64_multi_array,
    joint_state_from_cdr,
    joint_state_to_arrays,
    pose_to_array,
    stamp_seconds,
    twist_to_array,
)
from ff_teleop import COMMAND_FRAMES, ControllerConfig, Mode, Resolution, Resolver, ResolverConfig
from ff_teleop.controller import Controller, GraspConfig
from ff_teleop.nodes.qos import LATEST_STATE_QOS, OPERATOR_LINK_QOS


@dataclasses.dataclass(frozen=True)
class TeleopNodeSettings(NodeSettings):
    """teleop_node's own parameters (the resolver's and the controller's come from their dataclasses)."""

    publish_rate: float = parameter(
        100.0, "least joint command rate: the watchdog's", unit="Hz", minimum=1.0, maximum=2000.0
    )
    max_command_rate: float = parameter(
        800.0,
        "most joint commands per second; twists arriving faster merge into the next command (500 Hz input "
        "passes, a 1 kHz operator is capped)",
        unit="Hz",
        minimum=1.0,
        maximum=5000.0,
    )
    unstamped_frame: str = parameter("world", "frame of ~/twist_cmds_unstamped", choices=COMMAND_FRAMES)

    def __post_init__(self):
        check_fields(self)


DEADLINE_MARGIN = 1e-4
"""s past a timeout's expiry at which its command is scheduled."""

CONFIGS = (
    RobotSource,
    TargetSource,
    ResolverConfig,
    ControllerConfig,
    GraspConfig,
    RegionsSettings,
    TeleopNodeSettings,
)
"""The dataclasses teleop_node's parameters are derived from."""


class TeleopNode(Node):
    default_name = "ff_teleop"

    def __init__(self, **kwargs):
        super().__init__(self.default_name, **kwargs)
        robot, target, resolver_config, controller_config, grasp, regions, settings = declare_configs(
            self, *CONFIGS
        )
        self.settings, self.grasp = settings, grasp
        self.capture_state: str | None = None  # ff_sim's latest capture state (None: none heard)
        self.grasp_commanded = False  # a GRASP sent since the tool was last open and approaching
        # Why the latest joint state / base pose was refused (e.g. NaN; empty: it was valid). The controller
        # goes on with the last valid one until state_timeout; a grasp is refused meanwhile.
        self.rejected_state = {"joint_states": "", "base_pose": ""}
        self.robot, self.target = robot.load(), target.load()
        self.controller = Controller(Resolver(self.robot, resolver_config, self.target), controller_config)
        # Frame names a command may give: the world frame's own name, and "ee" or the robot's tool frame.
        self.command_frames = {
            settings.world_frame: "world",
            "world": "world",
            self.robot.ee_frame: "ee",
            "ee": "ee",
        }
        self.reject = ReasonLog(self.get_logger().warning, settings.log_throttle_period)
        self.region_distance = None  # SingularRegionDistance once the regions are known
        self.last_publish = -math.inf
        self.min_interval = 1.0 / settings.max_command_rate

        self.command_pub = self.create_publisher(
            Float64MultiArray, "joint_velocity_commands", RECORDABLE_DEPTH
        )
        self.status_pub = self.create_publisher(TeleopStatus, "~/status", RECORDABLE_DEPTH)
        self.desired_pub = self.create_publisher(PoseStamped, "~/desired_pose", RECORDABLE_DEPTH)
        self.joint_state_stamp = Time().to_msg()  # of the newest joint state accepted
        self.rate_limits_pub = self.create_publisher(JointState, "~/joint_rate_limits", LATCHED_QOS)
        limits = JointState(name=list(self.robot.joint_names))
        limits.velocity = self.controller.resolver.rate_limits.tolist()
        limits.header.stamp = self.get_clock().now().to_msg()
        self.rate_limits_pub.publish(limits)
        self.create_subscription(TwistStamped, "~/twist_cmds", self.on_twist_stamped, OPERATOR_LINK_QOS)
        self.create_subscription(Twist, "~/twist_cmds_unstamped", self.on_twist_unstamped, OPERATOR_LINK_QOS)
        # The newest state only (LATEST_STATE_QOS says why). Serialized joint states: an oversized one is
        # refused by its length before rclpy builds it.
        self.create_subscription(JointState, "joint_states", self.on_joint_state, LATEST_STATE_QOS, raw=True)
        self.create_subscription(PoseStamped, "base_pose", self.on_base_pose, LATEST_STATE_QOS)
        # base_twist only while a target is held (stabilise needs it, nothing else does): a 100 Hz callback
        # less in every other cycle, where the latency bounds of docs/faults.md are measured.
        self.base_twist_subscription = None
        self.create_subscription(PoseStamped, "target_pose", self.on_target_pose, LATEST_STATE_QOS)
        self.create_subscription(TwistStamped, "target_twist", self.on_target_twist, LATEST_STATE_QOS)
        self.create_service(SetTeleopMode, "~/set_mode", self.on_set_mode, qos_profile=SERVICE_QOS)
        self.create_service(SetBool, "~/pause", self.on_pause, qos_profile=SERVICE_QOS)
        self.create_service(Trigger, "~/grasp", self.on_grasp, qos_profile=SERVICE_QOS)
        self.tool_pub = self.create_publisher(ToolCommand, "tool_command", 10)
        self.create_subscription(CaptureStatus, "ff_sim/capture_status", self.on_capture_status, 10)
        # The watchdog: a command at least every 1/publish_rate (reset by every command published).
        self.watchdog_period = 1.0 / settings.publish_rate
        self.watchdog = self.create_timer(self.watchdog_period, self.publish_command)
        self.deadline = None  # a one-shot timer at the next timeout that expires before the watchdog
        # The rate cap: a command due too soon after the last one goes out min_interval after it (a
        # one-shot timer, created when needed).
        self.deferred = None
        self.regions_job = start_regions(
            self,
            regions,
            robot,
            self.robot,
            lambda loaded: SingularRegionDistance(self.robot, loaded),
            self.on_regions,
        )
        self.get_logger().info(
            f"teleop ready: mode {controller_config.initial_mode}, {settings.publish_rate} Hz at least, "
            f"joints {self.robot.joint_names}"
        )

    def now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def arrival(self, info: dict) -> float:
        """When the middleware received a message (s, the node's clock), from which its state timeout
        counts: its callback runs later behind a busy executor's cycles (measured: up to 22 ms at 100 Hz
        on a 2-core VM), and timed from the callback a state went stale that much late."""
        now = self.now()
        received = info["received_timestamp"]  # system clock, ns (0: the middleware did not say)
        return now - max(time.time_ns() - received, 0) * 1e-9 if received else now

    # ------------------------------------------------------------------------------------ inputs
    def on_twist_stamped(self, message: TwistStamped) -> None:
        stamp = message.header.stamp
        self.accept_command(message.twist, message.header.frame_id, stamp, stamp_seconds(stamp))

    def on_twist_unstamped(self, message: Twist, info: dict) -> None:
        # No header: the DDS source timestamp (the sender's clock when it published) is the stamp judged.
        self.accept_command(message, self.settings.unstamped_frame, sent=info["source_timestamp"] * 1e-9)

    def accept_command(self, twist: Twist, frame: str, stamp=None, sent: float | None = None) -> None:
        """``stamp``: the header stamp the status reports while the command is in effect (None: the
        arrival); ``sent``: the same in s on the sender's clock, by which the Controller judges the
        command's age as well as by its arrival, and over a delayed link when it takes effect."""
        now = self.now()
        stamp = stamp if stamp is not None else self.get_clock().now().to_msg()
        try:
            twist = twist_to_array(twist)
        except ValueError as error:
            self.controller.reject_command(str(error), now, stamp)
        else:
            try:
                frame = self.command_frames.get(frame, frame)
                self.controller.update_command(twist, frame, now, sent, tag=stamp)
            except ValueError:
                pass  # the controller keeps the reason: every step is INVALID_COMMAND until a valid one
        if self.controller.command_problem:
            self.reject(self.controller.command_problem)
        self.command_due()

    def on_joint_state(self, serialized: bytes, info: dict) -> None:
        try:
            message = joint_state_from_cdr(serialized, self.robot.n)
            positions, rates = joint_state_to_arrays(message, self.robot.joint_names)
            self.controller.update_joint_positions(
                positions, self.arrival(info), stamp_seconds(message.header.stamp) or None, rates
            )
            self.joint_state_stamp = message.header.stamp
            self.rejected_state["joint_states"] = ""
        except ValueError as error:
            self.rejected_state["joint_states"] = f"joint_states rejected: {error}"
            self.reject(self.rejected_state["joint_states"])
        if self.controller.mode in (Mode.TRACK, Mode.STABILISE):  # the docking frame moved, or the
            self.command_due()  # grasped system: a new tracking or stabilise step is due

    def on_base_pose(self, message: PoseStamped, info: dict) -> None:
        try:
            self.controller.update_base_pose(self.world_pose(message), self.arrival(info))
            self.rejected_state["base_pose"] = ""
        except ValueError as error:
            self.rejected_state["base_pose"] = f"base_pose rejected: {error}"
            self.reject(self.rejected_state["base_pose"])

    def on_base_twist(self, message: TwistStamped, info: dict) -> None:
        try:
            if message.header.frame_id != self.settings.world_frame:
                raise ValueError(
                    f"frame {brief(message.header.frame_id)}, expected {self.settings.world_frame!r}"
                )
            self.controller.update_base_twist(
                twist_to_array(message), self.arrival(info), stamp_seconds(message.header.stamp) or None
            )
        except ValueError as error:
            self.reject(f"base_twist rejected: {error}")
        if self.controller.mode is Mode.STABILISE:  # the joint state of its stamp may be waiting for it
            self.command_due()

    def on_target_pose(self, message: PoseStamped) -> None:
        try:
            pose = self.world_pose(message)
        except ValueError as error:
            self.controller.reject_target(str(error))
            self.reject(f"target_pose rejected: {error}")
            return
        try:
            self.controller.update_target(pose=pose, stamp=stamp_seconds(message.header.stamp) or None)
        except ValueError as error:
            self.reject(f"target_pose rejected: {error}")

    def on_target_twist(self, message: TwistStamped) -> None:
        try:
            self.controller.update_target(twist=twist_to_array(message))
        except ValueError as error:
            self.reject(f"target_twist rejected: {error}")

    def on_regions(self, regions, distance: SingularRegionDistance) -> None:
        self.region_distance = distance
        self.get_logger().info(f"singular regions known: {len(regions.curves)} curves")

    def destroy_node(self) -> None:
        if self.regions_job is not None:
            self.regions_job.cancel()
        super().destroy_node()

    def world_pose(self, message: PoseStamped):
        if message.header.frame_id != self.settings.world_frame:
            raise ValueError(
                f"frame {brief(message.header.frame_id)}, expected {self.settings.world_frame!r}"
            )
        return pose_to_array(message)

    # ---------------------------------------------------------------------------------- services
    def on_set_mode(self, request: SetTeleopMode.Request, response: SetTeleopMode.Response):
        if request.mode not in {mode.value for mode in Mode}:
            known = ", ".join(f"{mode.value} = {mode.name.lower()}" for mode in Mode)
            response.success, response.message = False, f"unknown mode {request.mode}; {known}"
            return response
        try:
            self.controller.set_mode(Mode(request.mode))
        except ValueError as error:
            response.success, response.message = False, str(error)
            return response
        name = Mode(request.mode).name.lower()
        response.success, response.message = True, f"mode {name}"
        self.get_logger().info(f"mode {name}")
        return response

    def on_pause(self, request: SetBool.Request, response: SetBool.Response):
        self.controller.set_paused(request.data)
        response.success, response.message = True, "paused" if request.data else "resumed"
        self.command_due()
        return response

    # ------------------------------------------------------------------------------------- grasp
    def grasp_refusal(self) -> str:
        """Why the tool may not be closed now (empty: it may)."""
        if self.capture_state is None:
            return "no capture status from ff_sim: its plant has no capture tool (run it with plant:=mujoco)"
        if self.capture_state in (CaptureStatus.CLOSING, CaptureStatus.CAPTURED):
            return f"the tool is {self.capture_state} already"
        rejected = "; ".join(filter(None, self.rejected_state.values()))
        if rejected:
            return f"the arm state is unknown: {rejected}"
        return self.controller.grasp_problem(self.now(), self.grasp.grasp_max_distance)

    def command_grasp(self, reason: str) -> None:
        message = ToolCommand(command=ToolCommand.GRASP, reason=reason)
        message.header.stamp = self.get_clock().now().to_msg()
        self.tool_pub.publish(message)
        self.grasp_commanded = True
        self.get_logger().info(f"grasp commanded: {reason}")

    def on_grasp(self, request: Trigger.Request, response: Trigger.Response):
        refusal = self.grasp_refusal()
        if refusal:
            response.success, response.message = False, f"grasp refused: {refusal}"
            self.get_logger().warning(response.message)
            return response
        self.command_grasp(f"~/grasp, capture state {self.capture_state}")
        response.success, response.message = True, f"grasp commanded (capture state {self.capture_state})"
        return response

    def on_capture_status(self, message: CaptureStatus) -> None:
        self.capture_state = message.state
        controller = self.controller
        if message.state == CaptureStatus.APPROACHING:
            self.grasp_commanded = False
        if message.state == CaptureStatus.CAPTURED and not controller.holding_target:
            state = (controller.joint_positions, controller.base_pose, controller.target_pose)
            if any(value is None for value in state):
                self.reject(
                    "captured, but the arm's or the target's state is unknown: the chaser's model stays"
                )
                return
            controller.hold_target(grasped_at(self.robot, self.target, *state))
            self.base_twist_subscription = self.create_subscription(
                TwistStamped, "base_twist", self.on_base_twist, LATEST_STATE_QOS
            )
            self.get_logger().info(f"target captured: resolving for {controller.robot.name}, jog mode")
        elif message.state != CaptureStatus.CAPTURED and controller.holding_target:
            controller.release_target()
            self.destroy_subscription(self.base_twist_subscription)
            self.base_twist_subscription = None
            self.get_logger().info(
                f"target {message.state} ({message.reason}): resolving for the chaser, "
                f"{controller.mode.name.lower()} mode"
            )
        if (
            self.grasp.auto_capture
            and message.state == CaptureStatus.IN_TOLERANCE
            and message.in_tolerance
            and not self.grasp_commanded
            and not self.grasp_refusal()
        ):
            self.command_grasp("auto_capture: inside the capture tolerance")

    # ----------------------------------------------------------------------------------- commands
    def command_due(self) -> None:
        """Publish a command now, or as soon as the rate cap allows (twists arriving meanwhile merge)."""
        wait = self.last_publish + self.min_interval - self.now()
        if wait <= 0.0:
            self.publish_command()
        elif self.deferred is None:
            self.deferred = self.create_timer(wait, self.on_deferred)

    def on_deferred(self) -> None:
        self.destroy_timer(self.deferred)
        self.deferred = None
        self.command_due()  # the watchdog may have published meanwhile

    def publish_command(self) -> None:
        now = self.get_clock().now()
        result = self.controller.step(now.nanoseconds * 1e-9)
        self.command_pub.publish(float64_multi_array(result.joint_rates))
        self.publish_status(now, result)
        if self.controller.desired_pose is not None:  # tracking: where (13) drives the end-effector
            desired = PoseStamped(pose=array_to_pose(self.controller.desired_pose))
            # stamped as the joint state the step aligned the target to: a viewer pairs it with the target
            # pose of that time, not a newer one
            stamp = self.joint_state_stamp
            desired.header.stamp = stamp if stamp_seconds(stamp) else now.to_msg()
            desired.header.frame_id = self.settings.world_frame
            self.desired_pub.publish(desired)
        self.last_publish = now.nanoseconds * 1e-9
        self.watchdog.reset()
        self.schedule_deadline()

    def schedule_deadline(self) -> None:
        """A timeout that expires before the watchdog's next command (the state or the command going stale,
        a stop ramp ending) gets a command at that instant: each acts on time, not up to a cycle late."""
        if self.deadline is not None:
            self.destroy_timer(self.deadline)
            self.deadline = None
        deadline = self.controller.next_deadline(self.last_publish)
        if deadline is not None and deadline - self.last_publish < self.watchdog_period:
            # Just past it: the timeouts are strict (stale once older than the timeout).
            self.deadline = self.create_timer(
                deadline - self.last_publish + DEADLINE_MARGIN, self.on_deadline
            )

    def on_deadline(self) -> None:
        self.destroy_timer(self.deadline)
        self.deadline = None
        self.command_due()

    def singular_region_distance(self) -> float:
        """From the latest configuration's n-th joint axis point to the nearest region; NaN: unknown."""
        q = self.controller.joint_positions
        if self.region_distance is None or q is None:
            return math.nan
        return self.region_distance(q)

    def publish_status(self, now: Time, result: Resolution) -> None:
        status = TeleopStatus(
            code=int(result.status),
            flags=int(result.flags),
            text=result.text,
            mode=int(self.controller.mode),
            manipulability=float(result.manipulability),
            min_distance=float(result.min_distance),
            scale=float(result.scale),
            position_error=float(result.position_error),
            orientation_error=float(result.orientation_error),
            singular_region_distance=self.singular_region_distance(),
            locked_joints=list(result.locked_joints),
        )
        law = self.controller.stabilisation  # the stabilise law's outcome (stabilise mode only)
        status.wheel_speed_ratio = math.nan if law is None else float(law.wheel_speed_ratio)
        status.bus_rate_left = [math.nan] * 3 if law is None else [float(v) for v in law.bus_rate_left]
        if self.controller.command_tag is not None:  # the stamp of the command in effect
            status.command_stamp = self.controller.command_tag
        status.header.stamp = now.to_msg()
        self.status_pub.publish(status)


def main(args=None) -> None:
    run_node(TeleopNode, args)
