"""track_start: sets ff_sim's target turning the moment ff_teleop tracks, so that tracking begins where a plan
assumed it does — the end-effector on the docking point, the target at its initial attitude.

The planner's optimal start is optimal for tracking that begins at t = 0 with the target at its initial pose;
a target already turning while the station connects and switches ff_teleop to TRACK (seconds, under load
more) would leave the end-effector far off the docking point when tracking begins. So the scenario holds the
target at rest (ff_sim's ``target_angular_velocity`` zero) and this node waits for the first status of a
tracking step that ran (mode TRACK, not stale, paused or invalid), then calls ``/ff_sim/reset`` with the
target's ``target_angular_velocity`` and ``target_linear_velocity`` (the rest of the state as it is), logs
the end-effector's distance to the docking point at that instant, and exits.
"""

import dataclasses

import numpy as np
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState

from ff_kinematics.nodes.node_tools import declare_configs, run_node
from ff_kinematics.parameters import check_fields, parameter
from ff_kinematics.sources import RobotSource, TargetSource
from ff_msgs.msg import TeleopStatus
from ff_msgs.srv import ResetSimulation
from ff_msgs_py.convert import joint_positions_to_array, pose_to_array
from ff_teleop.nodes.qos import LATEST_STATE_QOS
from ff_teleop.tracking import docking_frame

NOT_TRACKING = (TeleopStatus.COMMAND_STALE, TeleopStatus.INVALID_COMMAND, TeleopStatus.PAUSED)


@dataclasses.dataclass(frozen=True)
class TrackStartSettings:
    target_angular_velocity: tuple[float, ...] = parameter(
        (0.0, 0.0, 0.0), "the target's angular velocity set when tracking begins, world axes", unit="rad/s"
    )
    target_linear_velocity: tuple[float, ...] = parameter(
        (0.0, 0.0, 0.0),
        "the target's centre-of-mass velocity set when tracking begins, world axes",
        unit="m/s",
    )
    teleop_node: str = parameter("/ff_teleop", "name of the ff_teleop node whose status is watched")
    sim_node: str = parameter("/ff_sim", "name of the ff_sim node to reset")

    def __post_init__(self):
        check_fields(self)
        for name in ("target_angular_velocity", "target_linear_velocity"):
            if len(getattr(self, name)) != 3:
                raise ValueError(f"{name} must have 3 values, got {len(getattr(self, name))}")


CONFIGS = (RobotSource, TargetSource, TrackStartSettings)


class TrackStart(Node):
    default_name = "track_start"

    def __init__(self, **kwargs):
        super().__init__(self.default_name, **kwargs)
        robot, target, self.settings = declare_configs(self, *CONFIGS)
        self.robot, self.grasp = robot.load(), target.load().grasp_pose
        self.q = self.base_pose = self.target_pose = None
        self.request = None
        settings = self.settings
        self.create_subscription(
            TeleopStatus, f"{settings.teleop_node.rstrip('/')}/status", self.on_status, LATEST_STATE_QOS
        )
        self.create_subscription(JointState, "joint_states", self.on_joint_state, LATEST_STATE_QOS)
        self.create_subscription(
            PoseStamped, "base_pose", lambda m: setattr(self, "base_pose", pose_to_array(m)), LATEST_STATE_QOS
        )
        self.create_subscription(
            PoseStamped,
            "target_pose",
            lambda m: setattr(self, "target_pose", pose_to_array(m)),
            LATEST_STATE_QOS,
        )
        self.reset = self.create_client(ResetSimulation, f"{settings.sim_node.rstrip('/')}/reset")
        self.create_timer(0.01, self.on_tick)
        self.get_logger().info("track start: waiting for ff_teleop to track")

    def on_joint_state(self, message: JointState) -> None:
        self.q = joint_positions_to_array(message, self.robot.joint_names)

    def on_status(self, message: TeleopStatus) -> None:
        if (
            self.request is not None
            or message.mode != TeleopStatus.MODE_TRACK
            or message.code in NOT_TRACKING
        ):
            return
        if not self.reset.service_is_ready():
            self.get_logger().warning("ff_teleop tracks but ff_sim/reset is not up yet: waiting for it")
            return
        distance = self.docking_distance()
        settings = self.settings
        self.request = self.reset.call_async(
            ResetSimulation.Request(
                target_angular_velocity=list(settings.target_angular_velocity),
                target_linear_velocity=list(settings.target_linear_velocity),
            )
        )
        self.get_logger().info(
            "ff_teleop tracks: setting the target in motion; ee to docking point "
            + ("unknown (no state yet)" if distance is None else f"{1e3 * distance:.1f} mm")
        )

    def docking_distance(self) -> float | None:
        """m between the end-effector and the docking point in the newest state heard (None: none yet)."""
        if any(value is None for value in (self.q, self.base_pose, self.target_pose)):
            return None
        docking, _ = docking_frame(self.target_pose, np.zeros(6), self.grasp[:3], self.grasp[3:])
        return float(np.linalg.norm(self.robot.ee_pose(self.q, self.base_pose)[:3] - docking[:3]))

    def on_tick(self) -> None:
        if self.request is None or not self.request.done():
            return
        response = self.request.result()
        if not response.success:
            self.get_logger().error(f"ff_sim refused the target's motion: {response.message}")
            raise SystemExit(1)
        self.get_logger().info("target in motion")
        raise SystemExit(0)


def main(args=None) -> None:
    run_node(TrackStart, args)
