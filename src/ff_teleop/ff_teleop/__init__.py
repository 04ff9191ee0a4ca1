"""Tele-operation of a free-floating manipulator: Twist commands to joint rates (ROS-free core).

:mod:`ff_teleop.controller` owns the safety precedence and the tracking step (shared with ff_planner);
:mod:`ff_teleop.resolver` turns an end-effector twist into joint rates by the paper's eq. (3) with
null-space objectives, damping, barriers and limits; :mod:`ff_teleop.tracking` holds the closed-loop
correction (13) and the references it tracks; :mod:`ff_teleop.stabilise` the law that brings the grasped
system to rest after a capture (the arm, and the bus with reaction wheels). The nodes in
:mod:`ff_teleop.nodes` only translate messages.
"""

from ff_teleop.controller import COMMAND_FRAMES, MODES, Controller, ControllerConfig, Mode
from ff_teleop.resolver import (
    INVERSES,
    SEVERITY,
    Resolution,
    Resolver,
    ResolverConfig,
    Status,
    damped_least_squares,
    damping_factor,
    project_onto_half_spaces,
    redundant_joint_rates,
)
from ff_teleop.tracking import (
    IDENTITY_POSE,
    ZERO_TWIST,
    RelativeReference,
    closed_loop_twist,
    compose_motion,
    docking_frame,
    orientation_error_angle,
    pose_error,
    quaternion_error,
    rotate_twist,
    tracking_gain,
    transfer_twist,
    twist_in_frame_axes,
)

__all__ = [
    "COMMAND_FRAMES",
    "IDENTITY_POSE",
    "INVERSES",
    "MODES",
    "SEVERITY",
    "ZERO_TWIST",
    "Controller",
    "ControllerConfig",
    "Mode",
    "RelativeReference",
    "Resolution",
    "Resolver",
    "ResolverConfig",
    "Status",
    "closed_loop_twist",
    "compose_motion",
    "damped_least_squares",
    "damping_factor",
    "docking_frame",
    "orientation_error_angle",
    "pose_error",
    "project_onto_half_spaces",
    "quaternion_error",
    "redundant_joint_rates",
    "rotate_twist",
    "tracking_gain",
    "transfer_twist",
    "twist_in_frame_axes",
]
