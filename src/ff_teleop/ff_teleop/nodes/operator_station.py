"""operator_station: a scripted operator station publishing Twist commands to ff_teleop.

Sees what an operator sees — ``joint_states`` and ``base_pose`` (hence the end-effector, through the
kinematic model) and ``target_pose`` / ``target_twist`` (hence the docking point) — and publishes
geometry_msgs/TwistStamped (frame ``world``) on ``/ff_teleop/twist_cmds`` at ``rate`` Hz, as modelled by
ff_teleop.operator_model (reaction delay, gain, saturation, tremor noise). With ``set_teleop_mode``
it first switches ff_teleop to the mode its behaviour needs (approach → track, follow → jog). It
does not command while its view of the robot (the newest joint state, by arrival and by stamp) is older
than ``view_timeout``, and it stops publishing and exits after ``duration`` s (0: never), which lets a
launch end the run.
"""

import dataclasses

from geometry_msgs.msg import PoseStamped, TwistStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState

from ff_kinematics.nodes.node_tools import ReasonLog, declare_configs, run_node
from ff_kinematics.parameters import check_fields, parameter
from ff_kinematics.sources import RobotSource, TargetSource
from ff_msgs.srv import SetTeleopMode
from ff_msgs_py.convert import (
    array_to_twist,
    joint_positions_to_array,
    pose_to_array,
    stamp_seconds,
    twist_to_array,
)
from ff_teleop import docking_frame
from ff_teleop.command_age import staleness
from ff_teleop.nodes.qos import OPERATOR_LINK_QOS
from ff_teleop.operator_model import OperatorConfig, OperatorModel


@dataclasses.dataclass(frozen=True)
class StationSettings:
    rate: float = parameter(50.0, "command rate", unit="Hz", minimum=1.0)
    duration: float = parameter(
        0.0, "time of commanding before the station exits (0: run until stopped)", unit="s", minimum=0.0
    )
    view_timeout: float = parameter(
        0.5,
        "the station does not command from a view of the robot (joint states) older than this, by arrival or stamp (at most 10 s)",
        unit="s",
        minimum=0.0,
        maximum=10.0,
    )
    view_clock_offset: float = parameter(
        0.0,
        "added to the robot's stamps to put them on this host's clock (this host's minus the robot's)",
        unit="s",
    )
    set_teleop_mode: bool = parameter(
        True, "switch ff_teleop to the mode the behaviour needs before commanding"
    )
    teleop_node: str = parameter("/ff_teleop", "name of the ff_teleop node to command")

    def __post_init__(self):
        check_fields(self)


CONFIGS = (RobotSource, TargetSource, OperatorConfig, StationSettings)


class OperatorStation(Node):
    default_name = "operator_station"

    def __init__(self, **kwargs):
        super().__init__(self.default_name, **kwargs)
        robot, target, operator, self.settings = declare_configs(self, *CONFIGS)
        self.robot, target = robot.load(), target.load()
        self.grasp = target.grasp_pose  # the tool's pose at the grasp, target frame
        self.model = OperatorModel(operator)
        self.q = self.base_pose = self.target_pose = self.target_twist = None
        self.view_arrival = self.view_stamp = None  # s: when the newest joint state arrived, its stamp
        self.reject = ReasonLog(self.get_logger().warning)
        teleop = self.settings.teleop_node.rstrip("/")
        link = OPERATOR_LINK_QOS  # the view comes over the link: only the newest state is of use
        self.publisher = self.create_publisher(TwistStamped, f"{teleop}/twist_cmds", link)
        self.create_subscription(JointState, "joint_states", self.on_joint_state, link)
        self.create_subscription(
            PoseStamped, "base_pose", lambda m: setattr(self, "base_pose", pose_to_array(m)), link
        )
        self.create_subscription(
            PoseStamped, "target_pose", lambda m: setattr(self, "target_pose", pose_to_array(m)), link
        )
        self.create_subscription(
            TwistStamped, "target_twist", lambda m: setattr(self, "target_twist", twist_to_array(m)), link
        )
        self.mode_client = self.create_client(SetTeleopMode, f"{teleop}/set_mode")
        self.mode_request = None
        self.mode_set = not self.settings.set_teleop_mode
        self.start = None
        self.create_timer(1.0 / self.settings.rate, self.on_tick)
        self.get_logger().info(f"operator station: {operator.behaviour} at {self.settings.rate} Hz")

    def on_joint_state(self, message: JointState) -> None:
        self.q = joint_positions_to_array(message, self.robot.joint_names)
        self.view_arrival = self.get_clock().now().nanoseconds * 1e-9
        self.view_stamp = stamp_seconds(message.header.stamp)

    def on_tick(self) -> None:
        if any(value is None for value in (self.q, self.base_pose, self.target_pose, self.target_twist)):
            return
        if not self.mode_set:
            self.request_mode()
            return
        now = self.get_clock().now().nanoseconds * 1e-9
        # An operator looking at a frozen picture must not go on commanding from it (a link that fails
        # towards the operator only): no twist, and ff_teleop brings the arm to rest.
        settings = self.settings
        view = staleness(
            now, self.view_arrival, self.view_stamp, settings.view_timeout, settings.view_clock_offset
        )
        if view.reason:
            self.reject(
                f"not commanding: view of the robot stale ({view.reason.replace('command', 'joint state')})",
                kind="view stale",
            )
            return
        self.start = now if self.start is None else self.start
        if self.settings.duration and now - self.start >= self.settings.duration:
            self.get_logger().info(f"operator station finished after {now - self.start:.1f} s")
            raise SystemExit(0)
        docking_pose, docking_twist = docking_frame(
            self.target_pose, self.target_twist, self.grasp[:3], self.grasp[3:]
        )
        twist = self.model.command(
            now, self.robot.ee_pose(self.q, self.base_pose), docking_pose, docking_twist
        )
        if twist is None:
            return
        message = TwistStamped(twist=array_to_twist(twist))
        message.header.stamp = self.get_clock().now().to_msg()
        message.header.frame_id = "world"
        self.publisher.publish(message)

    def request_mode(self) -> None:
        """Ask ff_teleop for the behaviour's mode once its service is up; go on when it accepted."""
        if self.mode_request is None:
            if not self.mode_client.service_is_ready():
                return
            mode = (
                SetTeleopMode.Request.MODE_TRACK
                if self.model.config.behaviour == "approach"
                else SetTeleopMode.Request.MODE_JOG
            )
            self.mode_request = self.mode_client.call_async(SetTeleopMode.Request(mode=mode))
        elif self.mode_request.done():
            response = self.mode_request.result()
            self.mode_request = None
            if response.success:
                self.mode_set = True
                self.get_logger().info(f"ff_teleop: {response.message}")
            else:
                self.get_logger().warning(f"ff_teleop refused the mode ({response.message}); asking again")


def main(args=None) -> None:
    run_node(OperatorStation, args)
