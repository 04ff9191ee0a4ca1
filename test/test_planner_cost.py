"""The cost of Figure 3 (ff_planner.cost) and the problem it simulates (ff_planner.problem).

Stop times are checked against an independent computation: a run with the constraint out of the way
records the constrained quantity, and the constrained run must stop exactly where that record crosses
the threshold; the state at the reported stop time, recomputed with ff_kinematics alone, sits on it.
The cases solve the paper's pure scheme (``PlanningProblem.paper_scheme``: pseudo-inverse (2), none of
ff_teleop's guards), so that each constraint of Figure 3 can be reached and eq. (3) recomputed without the
resolver; test_planner_crosscheck.py checks the suite's defaults against ff_teleop's Controller.
"""

import math

import numpy as np
import pinocchio as pin
import pytest

from ff_kinematics import manipulability, pseudo_inverse, satellite_distance
from ff_kinematics.conventions import pose_to_se3
from ff_planner.cost import StopReason, TrackingCost
from ff_planner.problem import FIGURE_4_SETS, PlanningProblem
from ff_teleop import docking_frame, pose_error

# Inputs (found by the optimiser and a Sobol screening): starts whose runs have the features each case needs.
LONG_ARC = np.array([0.73966948, -1.47346347, -1.08545492, 1.67901817, 1.132811, 2.60860607, -0.16862161])
FALLING_MANIPULABILITY = np.array([-0.981, -0.9079, 0.3157, 1.1792, -1.0513, -0.3418, -0.8585])
RISING_RATE = np.array([2.1215, 1.9388, 0.1346, 1.9028, -2.2417, -0.9312, -1.7842])


def crossing(time: np.ndarray, values: np.ndarray, threshold: float) -> float:
    """First time a piecewise-linear record reaches ``threshold`` from its initial side."""
    above = values[0] > threshold
    k = int(np.argmax(values <= threshold if above else values >= threshold))
    assert k > 0, "the record never crosses the threshold"
    fraction = (values[k - 1] - threshold) / (values[k - 1] - values[k])
    return float(time[k - 1] + fraction * (time[k] - time[k - 1]))


def threshold_past_new_extreme(values: np.ndarray, lowest: bool) -> float:
    """A threshold the record first crosses well after t = 0: halfway between a new extreme and the
    previous one, at the first new extreme after a fifth of the run."""
    signed = values if lowest else -values
    running = np.minimum.accumulate(signed)
    for k in range(max(1, len(values) // 5), len(values)):
        if signed[k] < running[k - 1] - 1e-6:
            value = 0.5 * (signed[k] + running[k - 1])
            return float(value if lowest else -value)
    raise AssertionError("no new extreme in the record: the case cannot be constructed")


def state_at(trajectory, t: float):
    """(q, base pose) at time t between two samples: joints linear (rates held), base by SE(3) geodesic."""
    k = int(np.searchsorted(trajectory.time, t)) - 1
    s = (t - trajectory.time[k]) / (trajectory.time[k + 1] - trajectory.time[k])
    q = trajectory.q[k] + s * (trajectory.q[k + 1] - trajectory.q[k])
    start, end = pose_to_se3(trajectory.base_pose[k]), pose_to_se3(trajectory.base_pose[k + 1])
    base = start * pin.exp6(s * pin.log6(start.actInv(end)))
    return q, pin.SE3ToXYZQUAT(base)


def target_pose_at(problem: PlanningProblem, t: float) -> np.ndarray:
    """Closed form of the uniform spin: the target rotates about its axis through its centre of mass."""
    target = pose_to_se3(problem.target_pose())
    axis = target.rotation @ np.array(problem.spin_axis)
    turn = pin.SE3(pin.exp3(axis * problem.spin_rate * t), np.zeros(3))
    com = target.act(problem.satellite.com)
    about_com = pin.SE3(np.eye(3), com) * turn * pin.SE3(np.eye(3), -com)
    return pin.SE3ToXYZQUAT(about_com * target)


def test_joint_limit_stop_time_and_reason():
    problem = PlanningProblem.paper_scheme(dt=0.1, max_arc_deg=60.0)
    free = TrackingCost(problem).trajectory(LONG_ARC)
    joint = int(np.argmax(np.abs(free.q[-1] - free.q[0])))
    rising = free.q[-1, joint] > free.q[0, joint]
    limit = threshold_past_new_extreme(free.q[:, joint], lowest=not rising)
    bound = "joint_upper" if rising else "joint_lower"
    limits = list(getattr(problem, bound))
    limits[joint] = limit
    result = TrackingCost(problem.replace(**{bound: limits})).evaluate(LONG_ARC)
    assert result.stop_reason is StopReason.JOINT_LIMIT
    assert result.detail == f"joint{joint + 1} {'upper' if rising else 'lower'} limit"
    assert result.stop_time == pytest.approx(crossing(free.time, free.q[:, joint], limit), abs=1e-9)
    assert result.arc_deg == pytest.approx(math.degrees(problem.spin_rate * result.stop_time), rel=1e-12)
    q, _ = state_at(free, result.stop_time)
    assert q[joint] == pytest.approx(limit, abs=1e-12)  # the joint moves linearly within a step


def test_distance_stop_time_and_reason():
    problem = PlanningProblem.paper_scheme(dt=0.1, max_arc_deg=60.0)
    free = TrackingCost(problem).trajectory(LONG_ARC)
    minimum = threshold_past_new_extreme(free.distance, lowest=True)
    result = TrackingCost(problem.replace(min_distance=minimum)).evaluate(LONG_ARC)
    assert result.stop_reason is StopReason.DISTANCE
    assert result.stop_time == pytest.approx(crossing(free.time, free.distance, minimum), abs=1e-9)
    q, base = state_at(free, result.stop_time)
    robot = problem.chaser
    distance = satellite_distance(
        robot, q, base, problem.satellite, target_pose_at(problem, result.stop_time)
    )
    # Linear interpolation of a smooth distance over one 0.1 s step: second-order error only.
    assert distance == pytest.approx(minimum, abs=2e-5)


def test_manipulability_stop_time_and_reason():
    problem = PlanningProblem.paper_scheme(dt=0.1, max_arc_deg=60.0)
    free = TrackingCost(problem).trajectory(FALLING_MANIPULABILITY)
    minimum = threshold_past_new_extreme(free.manipulability, lowest=True)
    result = TrackingCost(problem.replace(min_manipulability=minimum)).evaluate(FALLING_MANIPULABILITY)
    assert result.stop_reason is StopReason.MANIPULABILITY
    assert result.stop_time == pytest.approx(crossing(free.time, free.manipulability, minimum), abs=1e-9)
    q, base = state_at(free, result.stop_time)
    value = manipulability(problem.chaser.generalized_jacobian(q, base))
    assert value == pytest.approx(minimum, rel=1e-3)


def test_joint_rate_stop_time_and_reason():
    # Without null-space objectives the motion does not depend on the rate limit (no cap on their
    # share), so a lower limit only moves the stop.
    problem = PlanningProblem.paper_scheme(dt=0.1, max_arc_deg=60.0, manipulability_gain=0.0, joint_limit_gain=0.0,
                              distance_gain=0.0)  # fmt: skip
    free = TrackingCost(problem).trajectory(RISING_RATE)
    ratio = threshold_past_new_extreme(free.rate_ratio, lowest=False)
    limit = problem.max_joint_rate * ratio
    result = TrackingCost(problem.replace(max_joint_rate=limit)).evaluate(RISING_RATE)
    assert result.stop_reason is StopReason.JOINT_RATE
    assert result.stop_time == pytest.approx(crossing(free.time, free.rate_ratio, ratio), abs=1e-9)
    assert result.detail.endswith(" rate")
    # The rates of eq. (3) at the stop, without the resolver: J*† (v_d + K e).
    q, base = state_at(free, result.stop_time)
    robot = problem.chaser
    target = target_pose_at(problem, result.stop_time)
    assert np.allclose(problem.satellite.com, 0.0)  # the target's origin is its centre of mass: it stays put
    target_twist = np.concatenate((np.zeros(3), problem.target_angular_velocity()))
    desired, desired_twist = docking_frame(target, target_twist, problem.docking_point_in_target(),
                                           np.array(problem.relative_orientation))  # fmt: skip
    ee_twist = desired_twist + problem.step_gain * pose_error(desired, robot.ee_pose(q, base))
    rates = pseudo_inverse(robot.generalized_jacobian(q, base)) @ ee_twist
    assert np.abs(rates).max() == pytest.approx(limit, rel=2e-3)


def test_infeasible_start_stops_at_zero_with_the_violated_constraint():
    """The paper's Figure-4 set 1 puts our chaser's base inside the target: arc 0, distance."""
    problem = PlanningProblem.paper_scheme()
    q0 = np.array(FIGURE_4_SETS[0])
    result = TrackingCost(problem).evaluate(q0)
    assert (result.arc_deg, result.stop_time, result.stop_reason) == (0.0, 0.0, StopReason.DISTANCE)
    robot = problem.chaser
    distance = satellite_distance(robot, q0, problem.base_pose(q0), problem.satellite, problem.target_pose())
    assert result.initial_margins[2] == pytest.approx(distance - problem.min_distance, abs=1e-9)


def test_arc_cap():
    result = TrackingCost(PlanningProblem.paper_scheme(max_arc_deg=12.0)).evaluate(LONG_ARC)
    assert result.stop_reason is StopReason.ARC_CAP
    assert result.arc_deg == pytest.approx(12.0, abs=1e-9)


def test_arc_has_a_slope_in_q0():
    """Interpolated crossings make the arc continuous: differences scale with the step (no staircase)."""
    cost = TrackingCost(PlanningProblem.paper_scheme())
    arc = cost.evaluate(LONG_ARC).arc_deg
    steps = (1e-4, 2e-4, 4e-4)
    changes = [cost.evaluate(LONG_ARC + h * np.eye(7)[0]).arc_deg - arc for h in steps]
    assert abs(changes[0]) > 1e-4
    assert changes[1] / changes[0] == pytest.approx(2.0, rel=0.05)
    assert changes[2] / changes[0] == pytest.approx(4.0, rel=0.05)


def test_base_pose_puts_the_end_effector_on_the_docking_point():
    problem = PlanningProblem.paper_scheme()
    robot = problem.chaser
    for q0 in (LONG_ARC, np.array(FIGURE_4_SETS[3])):
        ee = pose_to_se3(robot.ee_pose(q0, problem.base_pose(q0)))
        assert np.allclose(ee.translation, problem.docking_position, atol=1e-12)
        in_target = pose_to_se3(problem.target_pose()).actInv(ee)
        expected = pin.Quaternion(np.array(problem.relative_orientation)).toRotationMatrix()
        assert np.allclose(in_target.rotation, expected, atol=1e-12)


def test_docking_point_circles_the_spin_axis():
    problem = PlanningProblem.paper_scheme(radius=0.3, max_arc_deg=90.0, dt=0.5)
    assert np.allclose(problem.docking_point_in_target(), [0.3, 0.0, 0.65])
    cost = TrackingCost(problem)
    motion = cost.motion
    for k in (0, 7, 20, -1):
        t = motion.time[k]
        turn = pin.exp3(np.array([0.0, 0.0, problem.spin_rate * t]))  # about world z through the CoM
        centre = problem.target_pose()[:3]
        offset = turn @ (np.array(problem.docking_position) - centre)
        cost.controller.hold_reference(problem.grasp_pose_in_target())
        desired = cost.controller.desired(motion.pose[k], motion.twist[k])[0]
        assert np.allclose(desired[:3], centre + offset, atol=1e-9)
        assert math.hypot(*(desired[:2] - centre[:2])) == pytest.approx(0.3, abs=1e-9)


def test_world_frame_is_a_free_choice():
    """No gravity, zero momentum: moving and turning the world leaves the arc and the stop as they are."""
    problem = PlanningProblem.paper_scheme(max_arc_deg=90.0)
    turn = pin.SE3(pin.rpy.rpyToMatrix(0.3, -0.5, 1.1), np.array([-2.0, 1.5, 0.7]))
    moved = problem.replace(
        docking_position=tuple(turn.act(np.array(problem.docking_position))),
        target_orientation=tuple(pin.Quaternion(turn.rotation).coeffs()),
    )
    original, other = TrackingCost(problem).evaluate(LONG_ARC), TrackingCost(moved).evaluate(LONG_ARC)
    assert other.stop_reason is original.stop_reason
    assert other.arc_deg == pytest.approx(original.arc_deg, abs=1e-6)
    base, moved_base = pose_to_se3(problem.base_pose(LONG_ARC)), pose_to_se3(moved.base_pose(LONG_ARC))
    assert np.allclose((turn * base).homogeneous, moved_base.homogeneous, atol=1e-9)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"radius": -0.1}, "radius"),
        ({"spin_rate": float("nan")}, "spin_rate"),
        ({"docking_position": (1.0, 2.0)}, "docking_position"),
        ({"relative_orientation": (0.0, 0.0, 0.0, 2.0)}, "relative_orientation"),
        ({"joint_lower": (0.5,) * 7, "joint_upper": (0.4,) * 7}, "out of order"),
        ({"joint_upper": (4.0,) * 7}, "within the robot"),
        ({"spin_axis": (1.0, 0.0, 1.0)}, "principal axis"),
        ({"max_joint_rate": math.radians(10.0)}, "velocity limit"),
        ({"integration_method": "leapfrog"}, "integration_method"),
        ({"min_distance": -1.0}, "min_distance"),
    ],
)
def test_malformed_problem_is_refused_with_the_reason(changes, message):
    with pytest.raises(ValueError, match=message):
        PlanningProblem.paper_scheme(**changes)
