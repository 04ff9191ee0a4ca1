"""Stabilise: after the capture, bring the grasped system's relative motion to rest (issue 19, section 3).

With the target held by the last link (``ff_kinematics.grasp``), the relative motion between the base and
the target is the arm's joint rates: the law slews them to zero, each at most ``arm_acceleration``. With
no attitude control (tecsas) that is all it can do: the total angular momentum h stays, and the grasped
system, now rigid, turns at the common rate I_sys^-1 h (eq. (9)'s I_sys of the grasped system). With
reaction wheels (tecsas_rw) the law also slews the wheels to the rates at which the bus is at rest with
the arm at rest, the angular rows of eq. (8)-(9): I_sys omega + G_arm qdot_arm + G_w qdot_w = h with
omega = 0 and qdot_arm = 0, i.e. G_w qdot_w = h (h about the system's centre of mass), each wheel at most
at its torque limit over its axial inertia (the effort limit over its column of G_w), and within its
velocity limit; what the wheels cannot take (beyond their speed limit) stays as a bus rate.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ff_kinematics.robot import FreeFloatingRobot

ARM_ACCELERATION = 0.05
"""rad/s^2: the law's slew of the arm's joint rates to rest (the joints' 5 deg/s limit stopped in 1.7 s)."""


@dataclasses.dataclass(frozen=True)
class Stabilisation:
    """One cycle of the stabilise law."""

    joint_rates: np.ndarray
    """rad/s (n,): the command, arm then wheels, within the velocity limits."""
    wheel_rates_at_rest: np.ndarray
    """rad/s (wheels,): the wheel rates that hold the bus at rest with the arm at rest (unclipped)."""
    wheel_speed_ratio: float
    """max |wheel_rates_at_rest| / velocity limit: above 1 the wheels cannot hold the bus at rest (0: none)."""
    bus_rate_left: np.ndarray
    """rad/s, world axes: the bus rate once the arm is at rest and the wheels at their (clipped) rates at
    rest, I_sys^-1 (h - G_w qdot_w): zero if the wheels can hold it; with no wheels, the common rate."""


def stabilise(
    robot: FreeFloatingRobot,
    q,
    base_pose,
    joint_rates,
    base_twist,
    dt: float,
    arm_acceleration: float = ARM_ACCELERATION,
) -> Stabilisation:
    """The stabilise law's command for the next ``dt`` s, from the grasped system ``robot`` (the target on
    its last link: ``ff_kinematics.grasp.grasped_at``) in its state (joint positions and rates, base pose
    and twist, world axes as :meth:`FreeFloatingRobot.base_twist` gives it).

    >>> from ff_kinematics import FreeFloatingRobot
    >>> robot = FreeFloatingRobot.reference("tecsas_rw")
    >>> q, pose, rates = np.zeros(10), [0, 0, 0, 0, 0, 0, 1], np.r_[np.zeros(7), 1.0, 0, 0]
    >>> twist = robot.base_twist(q, pose, rates)  # zero momentum: the bus counter-rotates the wheel
    >>> law = stabilise(robot, q, pose, rates, twist, 0.01)
    >>> bool(np.abs(law.wheel_rates_at_rest).max() < 1e-12)  # zero momentum: wheels at rest, bus at rest
    True
    >>> round(float(law.joint_rates[7]), 6) == round(1.0 - 0.2 / 0.0768 * 0.01, 6)  # 0.2 N m on 0.0768 kg m^2
    True
    """
    joint_rates = np.asarray(joint_rates, dtype=float)
    momentum = robot.momentum(q, base_pose, joint_rates, base_twist)
    inertia_and_base, columns = robot.momentum_constraint(q, base_pose)
    arm = len(robot.joint_names) - len(robot.wheel_joint_names)
    wheels = columns[3:, arm:]
    rest = np.zeros(robot.n)
    step = np.full(robot.n, arm_acceleration * dt)
    ratio, at_rest = 0.0, np.zeros(0)
    if wheels.shape[1]:
        at_rest = np.linalg.lstsq(wheels, momentum[3:], rcond=None)[0]
        limits = robot.velocity_limits[arm:]
        ratio = float(np.max(np.abs(at_rest) / limits))
        rest[arm:] = np.clip(at_rest, -limits, limits)
        effort = robot.model.effortLimit[robot.velocity_columns][arm:]
        step[arm:] = effort / np.linalg.norm(wheels, axis=0) * dt
    command = joint_rates + np.clip(rest - joint_rates, -step, step)
    command = np.clip(command, -robot.velocity_limits, robot.velocity_limits)
    left = np.linalg.solve(inertia_and_base[3:, 3:], momentum[3:] - wheels @ rest[arm:])
    return Stabilisation(command, at_rest, ratio, left)
