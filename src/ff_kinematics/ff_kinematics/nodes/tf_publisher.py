"""The suite on RViz's and Foxglove's terms: ``/tf``, ``/tf_static`` and ``/robot_description`` of a node.

What ``robot_state_publisher`` does for a fixed-base robot, for the free-floating chaser and the target:

- ``/robot_description`` (std_msgs/String, transient local): the chaser's URDF text, and
  ``/target_description`` the target's, so RViz's RobotModel or Foxglove's 3D panel draws both from a topic;
- ``/tf_static`` (tf2_msgs/TFMessage, transient local): the fixed joints of both (``link7 → ee``,
  ``target → docking_point``), once;
- ``/tf``: per joint state, ``world → <root link>`` from the paired base pose and every movable joint's
  ``parent → child``; per target pose, ``world → <target root link>``. Stamped as the input was.

The computation is :class:`ff_kinematics.frames.LinkTree`; this module only translates.
"""

from __future__ import annotations

import numpy as np
from geometry_msgs.msg import TransformStamped
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from ff_kinematics.description import build_models
from ff_kinematics.frames import WORLD_FRAME, LinkTree
from ff_kinematics.robot import FreeFloatingRobot
from tf2_msgs.msg import TFMessage

TF_TOPIC = "/tf"
TF_STATIC_TOPIC = "/tf_static"
ROBOT_DESCRIPTION_TOPIC = "/robot_description"
TARGET_DESCRIPTION_TOPIC = "/target_description"
TF_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
"""tf2's TransformBroadcaster QoS."""
LATCHED_QOS = QoSProfile(
    depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL, reliability=ReliabilityPolicy.RELIABLE
)
"""tf2's StaticTransformBroadcaster QoS, also robot_state_publisher's for robot_description."""


def transform(parent: str, child: str, pose: np.ndarray, stamp) -> TransformStamped:
    """A TransformStamped of ``child`` in ``parent`` from a pose 7-vector (x y z qx qy qz qw)."""
    message = TransformStamped(child_frame_id=child)
    message.header.frame_id = parent
    message.header.stamp = stamp
    translation, rotation = message.transform.translation, message.transform.rotation
    translation.x, translation.y, translation.z, rotation.x, rotation.y, rotation.z, rotation.w = (
        float(v) for v in pose
    )
    return message


class TfPublisher:
    """The tf and description publishers of ``node`` for ``robot`` (built from ``robot_xml``) and a target."""

    def __init__(self, node, robot: FreeFloatingRobot, robot_xml: str, target_xml: str, world_frame: str):
        self.robot = robot
        self.world_frame = world_frame
        self.chaser = LinkTree(robot.model)
        self.target = LinkTree(build_models(target_xml)[0])
        self.tf_pub = node.create_publisher(TFMessage, TF_TOPIC, TF_QOS)
        self.static_pub = node.create_publisher(TFMessage, TF_STATIC_TOPIC, LATCHED_QOS)
        node.create_publisher(String, ROBOT_DESCRIPTION_TOPIC, LATCHED_QOS).publish(String(data=robot_xml))
        node.create_publisher(String, TARGET_DESCRIPTION_TOPIC, LATCHED_QOS).publish(String(data=target_xml))
        stamp = node.get_clock().now().to_msg()
        static = [
            transform(edge.parent, edge.child, pose, stamp)
            for tree in (self.chaser, self.target)
            for edge, pose in tree.static_transforms()
        ]
        self.static_pub.publish(TFMessage(transforms=static))

    def publish_state(self, q: np.ndarray, base_pose: np.ndarray, stamp) -> None:
        """``world → root`` and every movable joint's transform at ``(q, base_pose)``, stamped ``stamp``."""
        edges = self.chaser.moving_transforms(self.robot.full_configuration(q, base_pose))
        self.tf_pub.publish(
            TFMessage(
                transforms=[
                    transform(
                        self.world_frame if edge.parent == WORLD_FRAME else edge.parent,
                        edge.child,
                        pose,
                        stamp,
                    )
                    for edge, pose in edges
                ]
            )
        )

    def publish_target(self, target_pose: np.ndarray, stamp) -> None:
        """``world → <target root>`` at ``target_pose`` (validated), stamped ``stamp``."""
        self.tf_pub.publish(
            TFMessage(transforms=[transform(self.world_frame, self.target.root, target_pose, stamp)])
        )
