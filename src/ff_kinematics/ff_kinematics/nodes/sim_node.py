"""sim_node (node ``ff_sim``): the plant for the rest of the suite — a free-floating chaser and a tumbling target.

Subscribes ``joint_velocity_commands`` (std_msgs/Float64MultiArray, rad/s in robot.joint_names order,
the ros2_control velocity-controller convention). Every 1/publish_rate seconds it advances the
simulation (ff_kinematics.simulation) by the time elapsed on the node's clock since the last step
(at most ``max_step``, so a stalled process does not jump) and publishes ``joint_states``,
``base_pose``, ``base_twist``, ``target_pose`` and ``target_twist`` (poses in ``world``, twists in
world axes), all stamped with that instant: the plant runs in real time (or in sim time with
``use_sim_time``), and differences of its stamps are the simulated time steps.
``~/reset`` (ff_msgs/srv/ResetSimulation) sets the chaser, arm and target state; a request outside the
stated bounds (positions within ff_kinematics.conventions.MAX_POSITION, the target's rates within
ff_kinematics.target.MAX_ANGULAR_RATE and MAX_LINEAR_SPEED, joints within their limits) is refused with
the reason and changes nothing.

The ``plant`` parameter selects the plant among those registered (ff_kinematics.simulation.plant_class):
``kinematic`` (ff_kinematics.simulation.Simulation, no contact) or ``mujoco`` (ff_physics's MuJoCo plant,
with the capture tool; docs/physics.md). A plant with a capture tool (one that has ``capture_status``)
also publishes, with every state, ``~/contact_wrench`` (geometry_msgs/WrenchStamped: the tool's total
contact wrench, world axes, about the tool origin) and ``~/capture_status`` (ff_msgs/CaptureStatus, with the plant's ``tolerance``), and
closes the tool on a ``tool_command`` (ff_msgs/ToolCommand, GRASP; ff_teleop's ``~/grasp``). The
kinematic plant publishes neither (it has no contact, so no capture state to report) and logs a
tool command as refused.
"""

import dataclasses
import math

import numpy as np
from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from ff_kinematics.conventions import brief
from ff_kinematics.nodes.common import RECORDABLE_DEPTH, SERVICE_QOS
from ff_kinematics.nodes.node_tools import NodeSettings, ReasonLog, declare_configs, run_node
from ff_kinematics.parameters import check_fields, parameter
from ff_kinematics.simulation import PLANTS, PlantConfig, plant_class
from ff_kinematics.sources import RobotSource, TargetSource
from ff_kinematics.target import TumblingTarget
from ff_msgs.msg import CaptureStatus, ToolCommand
from ff_msgs.srv import ResetSimulation
from ff_msgs_py.convert import (
    array_to_pose,
    array_to_twist,
    array_to_wrench,
    capture_status_message,
    float64_multi_array_to_array,
)


@dataclasses.dataclass(frozen=True)
class SimNodeSettings(NodeSettings):
    """The plant's rate and its initial state (the command timeout is the plant's own, PlantConfig)."""

    plant: str = parameter(
        "kinematic",
        "the plant: kinematic (momentum-conserving kinematics, no contact) or mujoco (MuJoCo physics, "
        "ff_physics; docs/physics.md)",
        choices=tuple(PLANTS),
    )
    publish_rate: float = parameter(
        100.0, "simulation step and publication rate", unit="Hz", minimum=1.0, maximum=5000.0
    )
    max_step: float = parameter(
        0.05,
        "the longest step taken at once when the process was late (0 would freeze the plant)",
        unit="s",
        minimum=0.0,
        maximum=1.0,
        exclusive_minimum=True,
    )
    initial_joint_positions: tuple[float, ...] = parameter(
        (0.3, -0.6, 0.2, 1.4, -0.3, 0.8, 0.1),
        "robot.joint_names order (arm only: wheels start at 0); manipulability 0.33 on tecsas",
        unit="rad",
    )
    initial_base_pose: tuple[float, ...] = parameter(
        (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0), "[x y z qx qy qz qw] of the base in world"
    )
    momentum: tuple[float, ...] = parameter(
        (0.0,) * 6,
        "total momentum [linear (N s); angular about the CoM (N m s)], world axes; each entry within 1000 "
        "(tecsas: 1.25 m/s, about 3 rad/s)",
        minimum=-1e3,
        maximum=1e3,
    )
    target_initial_pose: tuple[float, ...] = parameter(
        (3.5, 0.8, 0.0, 0.0, 0.0, 0.0, 1.0), "[x y z qx qy qz qw] of the target in world"
    )
    target_angular_velocity: tuple[float, ...] = parameter(
        (0.0, 0.0, math.radians(4.0)),
        "initial target angular velocity, world axes; 4 deg/s about z (paper, section 5.2)",
        unit="rad/s",
    )
    target_linear_velocity: tuple[float, ...] = parameter(
        (0.0, 0.0, 0.0), "target centre-of-mass velocity, world axes", unit="m/s"
    )

    def __post_init__(self):
        check_fields(self)


CONFIGS = (RobotSource, TargetSource, PlantConfig, SimNodeSettings)


class SimNode(Node):
    default_name = "ff_sim"

    def __init__(self, **kwargs):
        super().__init__(self.default_name, **kwargs)
        robot, target, plant, settings = declare_configs(self, *CONFIGS)
        self.settings = settings
        self.robot = robot = robot.load()
        target = TumblingTarget(
            target.load(),
            settings.target_initial_pose,
            settings.target_angular_velocity,
            settings.target_linear_velocity,
        )
        self.sim = plant_class(settings.plant)(
            robot,
            target,
            self.full_joint_vector(settings.initial_joint_positions),
            np.asarray(settings.initial_base_pose, dtype=float),
            momentum=np.asarray(settings.momentum, dtype=float),
            config=plant,
        )
        self.reject = ReasonLog(self.get_logger().warning, settings.log_throttle_period)
        self.joint_state_pub = self.create_publisher(JointState, "joint_states", RECORDABLE_DEPTH)
        self.base_pose_pub = self.create_publisher(PoseStamped, "base_pose", RECORDABLE_DEPTH)
        self.base_twist_pub = self.create_publisher(TwistStamped, "base_twist", RECORDABLE_DEPTH)
        self.target_pose_pub = self.create_publisher(PoseStamped, "target_pose", RECORDABLE_DEPTH)
        self.target_twist_pub = self.create_publisher(TwistStamped, "target_twist", RECORDABLE_DEPTH)
        self.create_subscription(Float64MultiArray, "joint_velocity_commands", self.on_command, 10)
        self.has_tool = hasattr(self.sim, "capture_status")
        if self.has_tool:
            self.wrench_pub = self.create_publisher(WrenchStamped, "~/contact_wrench", RECORDABLE_DEPTH)
            self.capture_pub = self.create_publisher(CaptureStatus, "~/capture_status", RECORDABLE_DEPTH)
        self.create_subscription(ToolCommand, "tool_command", self.on_tool_command, 10)
        self.create_service(ResetSimulation, "~/reset", self.on_reset, qos_profile=SERVICE_QOS)
        self.create_timer(1.0 / settings.publish_rate, self.on_tick)
        self.last_step = self.get_clock().now()
        self.publish_state(self.last_step)
        self.get_logger().info(
            f"simulating {robot.n} joints {robot.joint_names} at {settings.publish_rate} Hz, "
            f"{settings.plant} plant"
        )

    def full_joint_vector(self, positions) -> np.ndarray:
        """Joint positions for every joint: arm-only vectors leave the wheels at zero."""
        positions = np.asarray(positions, dtype=float)
        n_arm = len(self.robot.arm_joint_names)
        if positions.shape == (n_arm,) and n_arm != self.robot.n:
            positions = np.concatenate([positions, np.zeros(self.robot.n - n_arm)])
        if positions.shape != (self.robot.n,):
            raise ValueError(
                f"expected {self.robot.n} (or {n_arm} arm) joint positions, got {positions.size}"
            )
        return positions

    def on_command(self, message: Float64MultiArray) -> None:
        try:
            self.sim.command(float64_multi_array_to_array(message, self.robot.n))
        except ValueError as error:
            self.reject(f"joint_velocity_commands rejected: {error}")

    def on_tool_command(self, message: ToolCommand) -> None:
        if message.command != ToolCommand.GRASP:
            self.reject(
                f"tool_command rejected: unknown command {message.command} (GRASP = {ToolCommand.GRASP})"
            )
        elif not self.has_tool:
            self.reject(
                f"tool_command refused: the {self.settings.plant} plant has no capture tool (plant:=mujoco)"
            )
        else:
            try:
                self.sim.command_grasp()
            except ValueError as error:
                self.reject(f"tool_command refused: {error}")
                return
            self.get_logger().info(f"grasp commanded ({brief(message.reason)}): the tool closes")

    def on_reset(self, request: ResetSimulation.Request, response: ResetSimulation.Response):
        try:
            self.sim.reset(self.requested_joint_positions(request), self.requested(request.base_pose, self.sim.state.base_pose),
                           self.requested_target(request))  # fmt: skip
        except ValueError as error:
            response.success, response.message = False, str(error)
            self.get_logger().warning(f"reset refused: {error}")
            return response
        self.publish_state(self.get_clock().now())
        response.success, response.message = True, "state set"
        return response

    @staticmethod
    def requested(values, current) -> np.ndarray:
        """A request field, or the current value where the field is empty."""
        return np.asarray(values, dtype=float) if len(values) else current

    def requested_joint_positions(self, request: ResetSimulation.Request) -> np.ndarray:
        if not len(request.joint_names):
            return (
                self.full_joint_vector(request.joint_positions)
                if len(request.joint_positions)
                else self.sim.state.q
            )
        if len(request.joint_names) != len(request.joint_positions):
            raise ValueError("joint_names and joint_positions differ in length")
        if len(set(request.joint_names)) != len(request.joint_names):
            raise ValueError("joint_names names a joint twice")
        unknown = sorted(set(request.joint_names) - set(self.robot.joint_names))
        if unknown:
            raise ValueError(f"unknown joints {brief(unknown)}")
        q = self.sim.state.q.copy()
        q[[self.robot.joint_names.index(name) for name in request.joint_names]] = request.joint_positions
        return q

    def requested_target(self, request: ResetSimulation.Request) -> TumblingTarget | None:
        fields = (request.target_pose, request.target_angular_velocity, request.target_linear_velocity)
        if not any(len(field) for field in fields):
            return None
        current = self.sim.target
        return TumblingTarget(
            current.satellite,
            self.requested(request.target_pose, current.pose()),
            self.requested(request.target_angular_velocity, current.angular_velocity),
            self.requested(request.target_linear_velocity, current.linear_velocity),
        )

    def on_tick(self) -> None:
        now = self.get_clock().now()
        elapsed = (now - self.last_step).nanoseconds * 1e-9
        if elapsed <= 0.0:
            return
        self.sim.step(min(elapsed, self.settings.max_step))
        self.last_step = now
        self.publish_state(now)

    def publish_state(self, now) -> None:
        stamp = now.to_msg()
        frame = self.settings.world_frame
        state, target = self.sim.state, self.sim.target

        def pose_message(pose):
            message = PoseStamped(pose=array_to_pose(pose))
            message.header.stamp, message.header.frame_id = stamp, frame
            return message

        def twist_message(twist):
            message = TwistStamped(twist=array_to_twist(twist))
            message.header.stamp, message.header.frame_id = stamp, frame
            return message

        # The base pose goes out first: a consumer pairing each joint state with the latest base pose
        # (the kinematics node) then always pairs states of the same instant.
        self.base_pose_pub.publish(pose_message(state.base_pose))
        self.base_twist_pub.publish(twist_message(state.base_twist))
        self.target_pose_pub.publish(pose_message(target.pose()))
        self.target_twist_pub.publish(twist_message(target.twist()))
        joint_state = JointState(
            name=list(self.robot.joint_names), position=state.q.tolist(), velocity=state.joint_rates.tolist()
        )
        joint_state.header.stamp = stamp
        self.joint_state_pub.publish(joint_state)
        if self.has_tool:
            try:  # the plant refuses a state it cannot judge (a target without a grasp fixture)
                wrench = WrenchStamped(wrench=array_to_wrench(self.sim.contact_wrench()))
                status = capture_status_message(self.sim.capture_status(), self.sim.tolerance)
            except ValueError as error:
                self.reject(f"no capture status: {error}")
                return
            wrench.header.stamp, wrench.header.frame_id = stamp, frame
            status.header.stamp, status.header.frame_id = stamp, frame
            self.wrench_pub.publish(wrench)
            self.capture_pub.publish(status)


def main(args=None) -> None:
    run_node(SimNode, args)
