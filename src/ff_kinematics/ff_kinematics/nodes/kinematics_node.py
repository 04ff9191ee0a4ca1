"""kinematics_node: publishes the generalized Jacobian J* and its manipulability for the live robot state.

Subscribes ``joint_states`` (sensor_msgs/JointState, matched by name, any order) and ``base_pose``
(geometry_msgs/PoseStamped in ``world``). Each valid joint state, once a valid base pose is known,
yields ``~/generalized_jacobian`` (ff_msgs/Jacobian) and ``~/manipulability`` (std_msgs/Float64),
stamped with the joint state's stamp. Invalid input is logged with its reason and yields nothing;
an invalid base pose also forgets the last one, since the base pose is then unknown.
"""

import numpy as np
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

import ff_kinematics
from ff_kinematics.conventions import as_pose
from ff_kinematics.nodes.common import ROBOT_PARAMS, load_robot
from ff_msgs.msg import Jacobian
from ff_msgs_py.convert import jacobian_to_msg, joint_positions_to_array, pose_to_array
from ff_msgs_py.node_tools import Param, ReasonLog, declare_parameters, run_node

PARAMS = (
    *ROBOT_PARAMS,
    Param("point", [0.0, 0.0, 0.0], "point of the last link, in ee coordinates (m), where J* is evaluated"),
    Param("world_frame", "world", "frame the base pose must be given in"),
)


class KinematicsNode(Node):
    default_name = "ff_kinematics"

    def __init__(self, **kwargs):
        super().__init__(self.default_name, **kwargs)
        self.params = declare_parameters(self, PARAMS)
        self.robot = load_robot(self.params)
        self.point = np.asarray(self.params["point"], dtype=float)
        if self.point.shape != (3,):
            raise ValueError(f"parameter point must have 3 values, got {self.params['point']}")
        self.base_pose: np.ndarray | None = None
        self.reject = ReasonLog(self.get_logger().warning)
        self.jacobian_pub = self.create_publisher(Jacobian, "~/generalized_jacobian", 10)
        self.manipulability_pub = self.create_publisher(Float64, "~/manipulability", 10)
        self.create_subscription(PoseStamped, "base_pose", self.on_base_pose, 10)
        self.create_subscription(JointState, "joint_states", self.on_joint_state, 10)
        self.get_logger().info(
            f"serving J* of {self.robot.n} joints {self.robot.joint_names} at point {self.point.tolist()} of ee"
        )

    def on_base_pose(self, message: PoseStamped) -> None:
        if message.header.frame_id != self.params["world_frame"]:
            self.base_pose = None
            self.reject(f"base_pose rejected: frame {message.header.frame_id!r}, expected {self.params['world_frame']!r}")
            return
        try:
            self.base_pose = as_pose("base_pose", pose_to_array(message))
        except ValueError as error:
            self.base_pose = None
            self.reject(f"base_pose rejected: {error}")

    def on_joint_state(self, message: JointState) -> None:
        try:
            q = joint_positions_to_array(message, self.robot.joint_names)
        except ValueError as error:
            self.reject(f"joint_states rejected: {error}")
            return
        if self.base_pose is None:
            self.reject("joint_states ignored: no valid base_pose received yet")
            return
        jacobian = self.robot.generalized_jacobian(q, self.base_pose, point=self.point)
        singular_values = np.linalg.svd(jacobian, compute_uv=False)
        manipulability = ff_kinematics.manipulability(jacobian)
        message.header.frame_id = self.params["world_frame"]
        self.jacobian_pub.publish(
            jacobian_to_msg(jacobian, self.robot.joint_names, manipulability, singular_values, "ee", message.header)
        )
        self.manipulability_pub.publish(Float64(data=manipulability))


def main(args=None) -> None:
    run_node(KinematicsNode, args)
