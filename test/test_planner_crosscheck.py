"""The planner's prediction against the node suite's computation: the arc the cost predicts from a start
(at the planner's coarse step) is the arc ff_sim + ff_teleop in tracking mode achieve from it.

In-process: ff_sim's plant (ff_kinematics.simulation.Simulation, 100 Hz) driven by what ff_teleop's
tracking mode runs each 100 Hz cycle (RelativeReference resynced on the docking frame when tracking
starts, Resolver.track with the planner's resolver settings), the stop detected per cycle from the
resolver's result and the commanded step, the arc read off the target's attitude. A cross-process
version (ff_sim and ff_teleop as processes, ff_sim/reset to the planner's answer) is the lead's.

Tolerance: 1 deg at the planner's default dt = 0.5 s (docs/planner.md: over 16 random feasible starts
the dt = 0.5 s arcs differ from dt = 0.01 s by at most 1.05 deg, median 0.65 deg; the 100 Hz cycle
itself adds up to 0.04 deg of stop-detection granularity).
"""

import math

import numpy as np
import pytest

from ff_kinematics import TumblingTarget
from ff_kinematics.simulation import Simulation
from ff_planner.cost import StopReason, TrackingCost
from ff_planner.problem import PlanningProblem, reference_robot
from ff_teleop import RelativeReference, Resolver, docking_frame, tracking_gain

NODE_SUITE_DT = 0.01  # ff_sim's publish_rate and ff_teleop's publish_rate, 100 Hz
TOLERANCE_DEG = 1.0

# Inputs: starts (from a Sobol screening) that stop early, each by a different constraint.
STARTS = {
    StopReason.JOINT_RATE: (1.6717, -1.7119, -1.0112, 1.0933, 2.7623, -0.4261, 1.8256),
    StopReason.JOINT_LIMIT: (-2.2218, -1.3277, 0.164, -0.9777, 0.0619, 2.0026, -2.6962),
}


def node_suite_arc(problem: PlanningProblem, q0) -> tuple[float, StopReason]:
    """Arc (deg) and stop reason of ff_sim + ff_teleop (tracking mode, zero operator twist) from q0."""
    robot = reference_robot(problem.robot)
    satellite = problem.satellite
    target = TumblingTarget.uniform_spin(
        satellite, problem.target_pose(), problem.spin_rate, problem.spin_axis
    )
    sim = Simulation(robot, target, np.asarray(q0, dtype=float), problem.base_pose(q0))
    resolver = Resolver(robot, problem.resolver_config(), satellite)
    gain = tracking_gain(problem.tracking_gain)
    docking = satellite.docking_offset  # what ff_teleop tracks: the target's docking frame
    initial_attitude = target.pose()[3:]
    reference = RelativeReference()
    for cycle in range(int(problem.duration / NODE_SUITE_DT) + 1):
        state = sim.state
        target_pose = sim.target.pose()
        frame_pose, frame_twist = docking_frame(target_pose, sim.target.twist(), docking[:3], docking[3:])
        if cycle == 0:  # entering tracking mode
            reference.resync(robot.ee_pose(state.q, state.base_pose), frame_pose)
        desired_pose, desired_twist = reference.desired(frame_pose, frame_twist, np.zeros(6))
        result = resolver.track(state.q, state.base_pose, desired_pose, desired_twist, gain, target_pose)
        commanded = state.q + NODE_SUITE_DT * result.joint_rates
        reasons = [
            (result.rate_ratio > 1.0, StopReason.JOINT_RATE),
            (result.min_distance < problem.min_distance, StopReason.DISTANCE),
            (result.manipulability < problem.min_manipulability, StopReason.MANIPULABILITY),
            (bool(((commanded < problem.lower) | (commanded > problem.upper)).any()), StopReason.JOINT_LIMIT),
        ]
        stopped = [reason for hit, reason in reasons if hit]
        turned = 2.0 * math.degrees(math.acos(min(1.0, abs(float(target_pose[3:] @ initial_attitude)))))
        if stopped:
            return turned, stopped[0]
        sim.command(result.joint_rates)
        sim.step(NODE_SUITE_DT)
    return problem.max_arc_deg, StopReason.ARC_CAP


@pytest.mark.parametrize("reason", list(STARTS), ids=lambda r: r.value)
def test_predicted_arc_is_the_arc_the_node_suite_tracks(reason):
    problem = PlanningProblem(dt=0.5, integration_method="midpoint")  # the node's defaults
    q0 = STARTS[reason]
    predicted = TrackingCost(problem).evaluate(q0)
    tracked, why = node_suite_arc(problem, q0)
    assert predicted.stop_reason is reason
    assert why is reason
    assert tracked > 10.0
    assert predicted.arc_deg == pytest.approx(tracked, abs=TOLERANCE_DEG)
