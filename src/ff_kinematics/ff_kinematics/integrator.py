"""Momentum-conserving integration of the free-floating robot under commanded joint rates.

The joint rates are held constant over the step (the ros2_control velocity-controller convention). The base
twist is not integrated from dynamics: at every stage it is solved from momentum conservation, eq. (8),
and the base pose moves on SE(3) by the exponential map (Pinocchio's ``integrate`` of the free-flyer) in a
Runge-Kutta-Munthe-Kaas scheme (:mod:`ff_kinematics.lie`), RK4 by default.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ff_kinematics.conventions import as_scalar, as_vector
from ff_kinematics.lie import rkmk_step, se3_bracket, tableau
from ff_kinematics.robot import FreeFloatingRobot, RobotData

_NO_VECTOR_STATE = np.zeros(0)


def integrate(
    robot: FreeFloatingRobot,
    q,
    base_pose,
    qdot,
    dt: float,
    momentum=None,
    method: str = "rk4",
    *,
    data: RobotData | None = None,
    checked: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """Advance ``(q, base_pose)`` by ``dt`` seconds with joint rates ``qdot`` held over the step.

    The total momentum (``[linear; angular about the system CoM]``, world axes) stays ``momentum``
    (default zero), so the system centre of mass moves uniformly (stays put at zero momentum). ``dt`` may
    be negative (time reversal). ``method``: "rk4" (default, 4 momentum solves), "midpoint" (2) or
    "euler" (1). On the reference robot at 5 deg/s and dt = 0.01 s, RK4 keeps the centre of mass within
    1e-12 m over 60 s (see test_kinematics_motion.py). ``data``: the robot's scratch state to use
    (default the calling thread's). ``checked=False`` skips the input checks, for a simulation of its own
    states (float arrays of the right shapes, finite, a unit quaternion): same arithmetic, less overhead.
    When ``data`` still holds the centroidal map at ``(q, base_pose)`` (a resolver cycle at this state just
    computed J* in it, as ff_planner's tracking step does), the first stage's base velocity is solved from
    it, with the LU factor of A_b that cycle made, instead of evaluating the state again.

    Returns ``(q_next, base_pose_next)``; joint angles advance exactly by ``qdot * dt``.

    >>> robot = FreeFloatingRobot.reference("tecsas")
    >>> q, pose = np.zeros(7), np.array([0.0, 0, 0, 0, 0, 0, 1])
    >>> q_next, pose_next = integrate(robot, q, pose, np.full(7, 0.1), 0.1)  # 0.1 rad/s for 0.1 s
    >>> q_next.round(6).tolist()
    [0.01, 0.01, 0.01, 0.01, 0.01, 0.01, 0.01]
    >>> moved = robot.center_of_mass(q_next, pose_next) - robot.center_of_mass(q, pose)
    >>> bool(np.linalg.norm(moved) < 1e-11), bool(np.linalg.norm(pose_next[:3]) > 1e-4)  # the base moved
    (True, True)
    """
    if checked:
        qdot = as_vector("qdot", qdot, robot.n)
        dt = as_scalar("dt", dt)
        momentum = None if momentum is None else as_vector("momentum", momentum, 6)
        start = robot.full_configuration(q, base_pose)
    else:
        start = robot.full_configuration(q, base_pose, checked=False)
    scheme = tableau(method)
    data = robot.thread_data() if data is None else data
    model, columns, base_velocity_at = robot.model, robot.velocity_columns, robot.base_velocity_at
    tangent = np.zeros(model.nv)
    # The first stage is the start itself (theta = 0): the data may hold it evaluated already.
    evaluated = data.base_factor is not None and data.configuration.tolist() == start.tolist()

    def stage_configuration(theta: np.ndarray, node: float) -> np.ndarray:
        tangent[:6] = theta
        tangent[columns] = (node * dt) * qdot
        return pin.integrate(model, start, tangent)

    def base_velocity(theta: np.ndarray, _x: np.ndarray, node: float) -> tuple[np.ndarray, np.ndarray]:
        if evaluated and node == 0.0:  # an explicit tableau's first stage: theta = 0, the start
            return robot.base_velocity(data, qdot, momentum), _NO_VECTOR_STATE
        return base_velocity_at(stage_configuration(theta, node), qdot, momentum, data), _NO_VECTOR_STATE

    theta, _ = rkmk_step(base_velocity, se3_bracket, 6, _NO_VECTOR_STATE, dt, scheme)
    end = stage_configuration(theta, 1.0)
    q_next = np.asarray(q, dtype=float) + dt * qdot
    return q_next, end[:7].copy()
