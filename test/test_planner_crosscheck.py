"""The planner's prediction against the node suite's computation: the arc the cost predicts from a start
(at the planner's coarse step) is the arc ff_sim + ff_teleop in tracking mode achieve from it.

In-process: ff_sim's plant (ff_kinematics.simulation.Simulation, 100 Hz) driven by ff_teleop's own
Controller (the code teleop_node runs: its reference resynced on the end-effector when tracking starts,
the planner's resolver settings), the stop detected per cycle from the resolver's result and the
commanded step, the arc read off the target's attitude. A cross-process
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
from ff_planner.problem import PlanningProblem
from ff_teleop import Controller, ControllerConfig, Resolver

NODE_SUITE_DT = 0.01  # ff_sim's publish_rate and ff_teleop's publish_rate, 100 Hz
TOLERANCE_DEG = 1.0

# Inputs: starts (from a Sobol screening) that stop early, each by a different constraint.
STARTS = {
    StopReason.JOINT_RATE: (1.6717, -1.7119, -1.0112, 1.0933, 2.7623, -0.4261, 1.8256),
    StopReason.JOINT_LIMIT: (-2.2218, -1.3277, 0.164, -0.9777, 0.0619, 2.0026, -2.6962),
}
# The suite's defaults, but for a joint-limit stop ff_teleop's joint margin off: by default it holds a
# joint 5 deg short of its limit (this start then stops at the rate limit instead).
CHANGES = {StopReason.JOINT_LIMIT: {"joint_margin": 0.0}}


def node_suite_arc(problem: PlanningProblem, q0) -> tuple[float, StopReason]:
    """Arc (deg) and stop reason of ff_sim + ff_teleop (tracking mode, zero operator twist) from q0: the
    plant and ff_teleop's own Controller, fed each 100 Hz cycle as teleop_node feeds it."""
    robot = problem.chaser
    satellite = problem.satellite
    target = TumblingTarget.uniform_spin(
        satellite, problem.target_pose(), problem.spin_rate, problem.spin_axis
    )
    sim = Simulation(robot, target, np.asarray(q0, dtype=float), problem.base_pose(q0))
    controller = Controller(
        Resolver(robot, problem.resolver_config(), satellite),
        ControllerConfig(tracking_gain=(problem.tracking_gain,) * 6, initial_mode="track"),
    )
    initial_attitude = target.pose()[3:]
    for cycle in range(int(problem.duration / NODE_SUITE_DT) + 1):
        now, state = cycle * NODE_SUITE_DT, sim.state
        target_pose = sim.target.pose()
        controller.update_joint_positions(state.q, now)
        controller.update_base_pose(state.base_pose, now)
        controller.update_target(target_pose, sim.target.twist())
        controller.update_command(np.zeros(6), "world", now)
        result = controller.step(now)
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
    problem = PlanningProblem(dt=0.5, integration_method="midpoint", **CHANGES.get(reason, {}))  # the node's
    q0 = STARTS[reason]
    predicted = TrackingCost(problem).evaluate(q0)
    tracked, why = node_suite_arc(problem, q0)
    assert predicted.stop_reason is reason
    assert why is reason
    assert tracked > 10.0
    assert predicted.arc_deg == pytest.approx(tracked, abs=TOLERANCE_DEG)


def test_predicted_arc_is_the_arc_the_node_processes_track():
    """The same check across processes: ff_sim and ff_teleop (tracking mode, the planner's resolver
    settings) run as nodes, started from the planner's chaser pose for q0; the target's spin is switched
    on through ff_sim/reset once ff_teleop tracks; the stop is the first status whose joint rates had to
    be scaled, the arc the target's rotation until then. Tolerance 1.5 deg: the prediction's 1 deg, plus
    the unsynchronised 100 Hz cycles of the two processes (0.04 deg each)."""
    import dataclasses

    import rclpy
    from geometry_msgs.msg import PoseStamped, TwistStamped

    from ff_msgs.msg import TeleopStatus
    from ff_msgs.srv import ResetSimulation
    from ff_msgs_py.convert import array_to_twist, pose_to_array
    from ros_helpers import NodeProcess, spin_until, wait_for_publishers, wait_for_subscribers

    problem = PlanningProblem(dt=0.5, integration_method="midpoint")
    q0 = STARTS[StopReason.JOINT_RATE]
    predicted = TrackingCost(problem).evaluate(q0)
    assert predicted.stop_reason is StopReason.JOINT_RATE
    config = dataclasses.asdict(problem.resolver_config())
    teleop_args = [arg for name, value in config.items() for arg in ("-p", f"{name}:={value}")]
    gain = [float(problem.tracking_gain)] * 6
    sim = NodeProcess.ros_node(
        "ff_kinematics", "sim_node",
        "-p", f"initial_joint_positions:={list(q0)}",
        "-p", f"initial_base_pose:={problem.base_pose(q0).tolist()}",
        "-p", f"target_initial_pose:={problem.target_pose().tolist()}",
        "-p", "target_angular_velocity:=[0.0, 0.0, 0.0]",
    )  # fmt: skip
    teleop = NodeProcess.ros_node(
        "ff_teleop", "teleop_node", "-p", "initial_mode:=track", "-p", f"tracking_gain:={gain}", *teleop_args
    )
    rclpy.init()
    node = rclpy.create_node("planner_crosscheck")
    statuses, target_poses = [], []
    node.create_subscription(TeleopStatus, "/ff_teleop/status", statuses.append, 1000)
    node.create_subscription(PoseStamped, "target_pose", target_poses.append, 1000)
    twist_pub = node.create_publisher(TwistStamped, "/ff_teleop/twist_cmds", 10)
    reset = node.create_client(ResetSimulation, "/ff_sim/reset")
    zero = TwistStamped(twist=array_to_twist(np.zeros(6)))
    zero.header.frame_id = "world"

    def operator(condition):
        def step():
            zero.header.stamp = node.get_clock().now().to_msg()  # ff_teleop judges the stamp's age too
            twist_pub.publish(zero)
            return condition()

        return step

    try:
        sim.wait_for_line("simulating")
        teleop.wait_for_line("teleop ready")
        wait_for_subscribers(node, twist_pub)
        wait_for_publishers(node, "/ff_teleop/status")
        spin_until(node, reset.service_is_ready, what="/ff_sim/reset")
        spin_until(
            node, operator(lambda: statuses and statuses[-1].code == TeleopStatus.NO_WARNING), what="tracking"
        )
        future = reset.call_async(
            ResetSimulation.Request(target_angular_velocity=problem.target_angular_velocity().tolist())
        )
        spin_until(node, operator(future.done), what="the reset")
        assert future.result().success, future.result().message
        spun_from = len(target_poses)
        start = node.get_clock().now().to_msg()
        is_after = lambda m: (m.header.stamp.sec, m.header.stamp.nanosec) >= (start.sec, start.nanosec)  # noqa: E731

        def limited():
            return any(is_after(s) and s.flags & (1 << TeleopStatus.JOINT_RATE_SCALED) for s in statuses)

        spin_until(
            node, operator(limited), timeout=predicted.stop_time + 60.0, what="the first rate-limited cycle"
        )
    finally:
        node.destroy_node()
        rclpy.shutdown()
        assert teleop.stop() == 0, "".join(teleop.lines)
        assert sim.stop() == 0, "".join(sim.lines)
    stop = next(s for s in statuses if is_after(s) and s.flags & (1 << TeleopStatus.JOINT_RATE_SCALED))
    stop_ns = stop.header.stamp.sec * 10**9 + stop.header.stamp.nanosec
    before = [
        m for m in target_poses[spun_from:] if m.header.stamp.sec * 10**9 + m.header.stamp.nanosec <= stop_ns
    ]
    first, last = pose_to_array(target_poses[spun_from - 1])[3:], pose_to_array(before[-1])[3:]
    tracked = 2.0 * math.degrees(math.acos(min(1.0, abs(float(first @ last)))))
    assert tracked > 10.0
    assert predicted.arc_deg == pytest.approx(tracked, abs=1.5)
