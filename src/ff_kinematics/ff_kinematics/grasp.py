"""The system after the grasp (paper section 3): the last link carries the target.

With no relative motion between the target and the tool, the grasped system differs from the chaser only
in the mass, centre of mass and inertia of the last link. Each function returns a new robot; the original
is untouched.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import pinocchio as pin

from ff_kinematics.conventions import (
    as_matrix,
    as_scalar,
    as_vector,
    check_rigid_body_inertia,
    pose_to_se3,
    se3_to_pose,
)
from ff_kinematics.robot import FreeFloatingRobot

if TYPE_CHECKING:
    from ff_kinematics.target import TargetSatellite


def _inertia_in_ee(name: str, mass, com, inertia) -> pin.Inertia:
    mass = as_scalar(f"{name} mass", mass, positive=True)
    inertia = as_matrix(f"{name} inertia", inertia, (3, 3))
    check_rigid_body_inertia(name, mass, inertia)
    return pin.Inertia(mass, as_vector(f"{name} com", com, 3), inertia)


def _with_last_body(
    robot: FreeFloatingRobot, body_in_ee: pin.Inertia, add: bool, name: str
) -> FreeFloatingRobot:
    model = robot.model.copy()
    body = robot.ee_in_last_joint.act(body_in_ee)  # ee coordinates -> last joint frame
    joint = robot.last_joint_id
    model.inertias[joint] = model.inertias[joint] + body if add else body
    collision = None if robot.collision_model is None else robot.collision_model.copy()
    return FreeFloatingRobot(model, robot.ee_frame, collision, name)


def last_link_inertia(robot: FreeFloatingRobot) -> pin.Inertia:
    """Inertia of the last link (all bodies rigidly fixed to it) in ``ee`` coordinates."""
    return robot.ee_in_last_joint.actInv(robot.model.inertias[robot.last_joint_id])


def replace_last_link_inertia(robot: FreeFloatingRobot, mass, com, inertia) -> FreeFloatingRobot:
    """A copy of ``robot`` whose last link has the given mass, CoM and inertia (about the CoM), all in ee."""
    body = _inertia_in_ee("last link", mass, com, inertia)
    return _with_last_body(robot, body, add=False, name=f"{robot.name}+modified_last_link")


def attach_payload(robot: FreeFloatingRobot, mass, com, inertia) -> FreeFloatingRobot:
    """The grasped system: a rigid payload added to the last link (Pinocchio inertia addition).

    ``com`` in ``ee`` coordinates, ``inertia`` (3, 3) about the payload's CoM in ``ee`` axes.
    """
    body = _inertia_in_ee("payload", mass, com, inertia)
    return _with_last_body(robot, body, add=True, name=f"{robot.name}+payload")


def attach_target(robot: FreeFloatingRobot, target: TargetSatellite, target_in_ee) -> FreeFloatingRobot:
    """The grasped system with the target satellite, whose frame has pose ``target_in_ee`` in ``ee``.

    With the tool frame held at ``docking_in_ee`` (an SE3) relative to the docking frame, it is
    ``se3_to_pose(docking_in_ee * target.docking_placement.inverse())``.
    """
    placement = pose_to_se3(target_in_ee, "target_in_ee")
    body = placement.act(pin.Inertia(target.mass, target.com, target.inertia))
    return _with_last_body(robot, body, add=True, name=f"{robot.name}+{target.name}")


def grasped_at(
    robot: FreeFloatingRobot, target: TargetSatellite, q, base_pose, target_pose
) -> FreeFloatingRobot:
    """The grasped system as captured in this state: the target held where it is relative to the tool,
    ``target_in_ee`` = (tool pose)^-1 (target pose), both in world. What ff_kinematics and ff_teleop switch
    to when ff_sim reports the target captured.

    >>> import numpy as np
    >>> from ff_kinematics.target import TargetSatellite
    >>> robot, target = FreeFloatingRobot.reference("tecsas"), TargetSatellite.reference()
    >>> q, base = np.zeros(7), [0, 0, 0, 0, 0, 0, 1]
    >>> grasped = grasped_at(robot, target, q, base, robot.ee_pose(q, base))  # target frame on the tool
    >>> round(grasped.total_mass - robot.total_mass, 9) == round(target.mass, 9)
    True
    """
    tool = pose_to_se3(robot.ee_pose(q, base_pose), "tool pose")
    held = tool.actInv(pose_to_se3(target_pose, "target_pose"))
    return attach_target(robot, target, se3_to_pose(held))


SECTION3_TOLERANCE = 1e-9
"""Largest difference of :func:`~ff_kinematics.singular_regions.columns.singularity_ratio` allowed between a
grasped system and its chaser on the chaser's singular configurations: section 3 says the body the last
link holds leaves L (eq. (10), columns 1..n built from the base and links 1..j-1) unchanged, so the two
agree to rounding (measured 1.3e-16 on tecsas; the target on link n-1 instead: 0.05)."""


def singular_set_gap(
    chaser: FreeFloatingRobot, grasped: FreeFloatingRobot, configurations, samples: int = 200
):
    """Section 3 on the grasped system: the largest |singularity_ratio(grasped, q) - singularity_ratio(chaser,
    q)| over up to ``samples`` of ``configurations`` ((K, n - 1): q_1..q_{n-1}, e.g. the chaser's singular
    regions' ``configurations``; q_n, free, and the wheels at 0), and the largest ratio of the grasped system
    there (near 0: they are singular for it too). (nan, nan) without configurations."""
    import numpy as np

    from ff_kinematics.singular_regions.columns import singularity_ratio

    configurations = np.asarray(configurations, dtype=float)
    if configurations.size == 0:
        return float("nan"), float("nan")
    picked = configurations[np.unique(np.linspace(0, len(configurations) - 1, samples).astype(int))]
    gap = worst = 0.0
    for joints in picked:
        q = np.zeros(chaser.n)
        q[: len(joints)] = joints
        after = singularity_ratio(grasped, q)
        gap, worst = max(gap, abs(after - singularity_ratio(chaser, q))), max(worst, after)
    return gap, worst
