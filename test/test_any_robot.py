"""A robot the suite does not ship, through the library, every node and the planner (issue 10).

The robots are made here from the reference arm (test/robot_variants.py): root and tool links renamed and
the file reordered, a 6-joint arm (no redundancy) and an 8-joint one. Each is checked against a
computation that does not share the code under test: J* against momentum summed body by body; the nodes
against the library across processes (the tool-axis twist named by the tool frame's own name); the
planner's answer against the library's constraint functions and its arc against ff_sim + ff_teleop's
Controller tracking from it.
"""

import itertools
import json

import numpy as np
import pinocchio as pin
import pytest
import rclpy
from geometry_msgs.msg import PoseStamped, TwistStamped
from robot_variants import VARIANTS, variant
from sensor_msgs.msg import JointState
from test_planner_crosscheck import TOLERANCE_DEG, node_suite_arc
from visualization_msgs.msg import MarkerArray

from ff_kinematics import FreeFloatingRobot, TargetSatellite, manipulability, satellite_distance
from ff_kinematics.nodes.common import REGIONS_QOS, REGIONS_TOPIC
from ff_kinematics.singular_regions import cached_singular_regions
from ff_msgs.msg import Jacobian, TeleopStatus
from ff_msgs.srv import OptimizeInitialConfiguration
from ff_msgs_py.convert import array_to_twist, joint_state_to_arrays, msg_to_jacobian, pose_to_array
from ff_planner.cost import TrackingCost
from ff_planner.optimize import FIGURE_4_SKIPPED, OptimizerSettings, optimize
from ff_planner.problem import PlanningProblem
from ff_teleop import Resolver
from ros_helpers import NodeProcess, spin_until, wait_for_publishers, wait_for_subscribers
from tf2_msgs.msg import TFMessage

Q7 = [0.392, -0.475, -0.45, 1.43, -1.133, 0.497, -1.728]
START = {"renamed": Q7, "six_joint": Q7[:6], "eight_joint": [*Q7, 0.3]}
BASE = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])


def robot_of(name: str) -> FreeFloatingRobot:
    made = variant(name)
    return FreeFloatingRobot.from_urdf_string(made.urdf, made.ee_frame)


def momentum_by_bodies(model: pin.Model, q_full: np.ndarray, velocity: np.ndarray) -> np.ndarray:
    """Linear and angular momentum (about the system CoM, world axes), summed body by body."""
    data = model.createData()
    pin.forwardKinematics(model, data, q_full, velocity)
    masses, centres, velocities, momenta = [], [], [], []
    for joint in range(1, model.njoints):
        body, placement, spatial = model.inertias[joint], data.oMi[joint], data.v[joint]
        omega = placement.rotation @ spatial.angular
        centre_velocity = placement.rotation @ (spatial.linear + np.cross(spatial.angular, body.lever))
        masses.append(body.mass)
        centres.append(placement.act(body.lever))
        velocities.append(centre_velocity)
        momenta.append(placement.rotation @ body.inertia @ placement.rotation.T @ omega)
    masses, centres = np.array(masses), np.array(centres)
    com = masses @ centres / masses.sum()
    linear = sum(m * v for m, v in zip(masses, velocities, strict=True))
    angular = sum(
        h + m * np.cross(c - com, v) for m, c, v, h in zip(masses, centres, velocities, momenta, strict=True)
    )
    return np.concatenate((linear, angular))


@pytest.mark.parametrize("name", VARIANTS)
def test_generalized_jacobian_is_the_tool_twist_that_conserves_momentum(name):
    """Column k of J*: joint k at unit rate, the base velocity that leaves the body-by-body momentum zero
    (solved here), and the tool frame's velocity Pinocchio propagates from both — joints found by name."""
    robot = robot_of(name)
    model = robot.model
    rng = np.random.default_rng(3)
    q = rng.uniform(0.6 * robot.lower, 0.6 * robot.upper)
    base_pose = pin.SE3ToXYZQUAT(pin.exp6(rng.normal(size=6)))
    q_full = robot.full_configuration(q, base_pose)
    unit = np.eye(model.nv)
    momentum = np.array([momentum_by_bodies(model, q_full, unit[i]) for i in range(model.nv)]).T
    jacobian = robot.generalized_jacobian(q, base_pose)
    assert jacobian.shape == (6, robot.n)
    data = model.createData()
    for k, joint_name in enumerate(robot.joint_names):
        column = model.idx_vs[model.getJointId(joint_name)]
        velocity = np.zeros(model.nv)
        velocity[column] = 1.0
        velocity[:6] = -np.linalg.solve(momentum[:, :6], momentum[:, column])
        pin.forwardKinematics(model, data, q_full, velocity)
        pin.updateFramePlacements(model, data)
        twist = pin.getFrameVelocity(model, data, robot.ee_frame_id, pin.LOCAL_WORLD_ALIGNED).vector
        np.testing.assert_allclose(jacobian[:, k], twist, atol=1e-12 * max(1.0, np.abs(twist).max()))


@pytest.mark.parametrize("name", VARIANTS)
def test_the_resolver_follows_the_twist_with_and_without_redundancy(name):
    """Eq. (3) on 6, 7 and 8 joints: J* q̇ is the commanded twist (the 6-joint arm has no null space, so
    the objectives cannot bend it; MoveIt Servo's arms below 6 joints hit an out-of-bounds bug)."""
    robot = robot_of(name)
    resolver = Resolver(robot, target=TargetSatellite.reference())
    twist = np.array([0.004, -0.002, 0.003, 0.0, 0.004, -0.002])
    result = resolver.resolve(np.array(START[name]), BASE, twist)
    assert result.status.name == "NO_WARNING", result.text
    np.testing.assert_allclose(
        robot.generalized_jacobian(np.array(START[name]), BASE) @ result.joint_rates, twist, atol=1e-9
    )


def feasible_start(problem: PlanningProblem, seed: int = 0) -> np.ndarray:
    """A configuration whose t = 0 margins are all positive, by a plain search (not the planner's)."""
    cost = TrackingCost(problem)
    rng = np.random.default_rng(seed)
    for _ in range(4000):
        q = rng.uniform(problem.lower, problem.upper)
        if (cost.initial_margins(q) > 0.05).all():
            return q
    raise AssertionError("no feasible start found")


def feasible_at_start(problem: PlanningProblem, q: np.ndarray) -> None:
    """The paper's constraints at t = 0, by ff_kinematics' own functions (not the planner's margins)."""
    robot, base_pose = problem.chaser, problem.base_pose(q)
    assert (q >= problem.lower).all() and (q <= problem.upper).all()
    assert manipulability(robot.generalized_jacobian(q, base_pose)) >= problem.min_manipulability
    distance = satellite_distance(robot, q, base_pose, problem.satellite, problem.target_pose())
    assert distance >= problem.min_distance


@pytest.mark.parametrize("name", ["six_joint", "eight_joint"])
def test_the_planner_plans_for_the_robot_it_is_given(name):
    """In-process: the problem is this robot's (its limits), the Figure-4 starts skipped with a note,
    the best start feasible at t = 0, and its predicted arc tracked by ff_sim + ff_teleop's Controller."""
    robot = robot_of(name)
    problem = PlanningProblem(robot=robot, max_arc_deg=30.0)
    assert problem.robot == robot.name and problem.chaser.n == robot.n
    assert problem.joint_lower == tuple(robot.lower.tolist())
    guess = tuple(feasible_start(problem).tolist())
    answer = optimize(
        problem, OptimizerSettings(initial_guesses=(guess,), sample_starts=0, max_iterations=1), workers=1
    )
    assert answer.notes == (FIGURE_4_SKIPPED.format(n=robot.n),)
    assert [s.origin for s in answer.starts] == ["user1"]
    best = answer.best
    feasible_at_start(problem, best.q)
    tracked, _ = node_suite_arc(problem, best.q)
    assert best.arc_deg == pytest.approx(tracked, abs=TOLERANCE_DEG)


# ----------------------------------------------------------------------------------- across processes
@pytest.fixture(scope="module", params=VARIANTS)
def suite(request, tmp_path_factory):
    """sim_node, kinematics_node, teleop_node and planner_node on one robot of a user's, from its file."""
    made = variant(request.param)
    path = made.write(tmp_path_factory.mktemp(made.name))
    robot = FreeFloatingRobot.from_urdf_string(made.urdf, made.ee_frame)
    same_robot = ["-p", f"urdf_path:={path}", "-p", f"ee_frame:={made.ee_frame}"]
    # Regions for the renamed arm only (their markers' frame is checked), at a coarse resolution. Computed
    # here first, at the test's priority, into this run's cache: kinematics_node's niced computation then
    # reads them instead of starving behind the four nodes (96 s measured at load 4).
    coarse = {"max_step": 0.2, "wire_spacing": 0.4}
    if made.name == "renamed":
        cached_singular_regions(robot, **coarse)
        regions = [
            arg for name, value in coarse.items() for arg in ("-p", f"singular_regions_{name}:={value}")
        ]
    else:
        regions = ["-p", "singular_regions:=false"]
    processes = [
        NodeProcess.ros_node(
            "ff_kinematics",
            "sim_node",
            *same_robot,
            "-p",
            f"initial_joint_positions:={START[made.name]}",
            "-p",
            "target_angular_velocity:=[0.0, 0.0, 0.0]",
        ),
        NodeProcess.ros_node("ff_kinematics", "kinematics_node", *same_robot, *regions),
        NodeProcess.ros_node("ff_teleop", "teleop_node", *same_robot, "-p", "singular_regions:=false"),
        NodeProcess.ros_node("ff_planner", "planner_node", *same_robot, "-p", "workers:=1"),
    ]
    rclpy.init()
    node = rclpy.create_node(f"any_robot_{made.name}")
    try:
        for process, line in zip(
            processes, ("simulating", "serving J", "teleop ready", "ready: planning"), strict=True
        ):
            process.wait_for_line(line, timeout=60.0)
        yield made, robot, node, processes
    finally:
        node.destroy_node()
        rclpy.shutdown()
        codes = [process.stop() for process in processes]
    assert codes == [0, 0, 0, 0], "".join(line for process in processes for line in process.lines)


def test_the_jacobian_node_answers_for_this_robot_in_its_frames(suite):
    made, robot, node, _ = suite
    jacobians, states, poses = [], {}, {}
    node.create_subscription(Jacobian, "/ff_kinematics/generalized_jacobian", jacobians.append, 50)
    node.create_subscription(JointState, "joint_states", lambda m: states.__setitem__(_stamp(m), m), 50)
    node.create_subscription(PoseStamped, "base_pose", lambda m: poses.__setitem__(_stamp(m), m), 50)
    spin_until(
        node, lambda: sum(_stamp(j) in states and _stamp(j) in poses for j in jacobians) >= 5, what="J*"
    )
    checked = 0
    for message in jacobians:
        stamp = _stamp(message)
        if stamp not in states or stamp not in poses:
            continue
        q, _ = joint_state_to_arrays(states[stamp], robot.joint_names)
        expected = robot.generalized_jacobian(q, pose_to_array(poses[stamp]))
        assert message.point_frame == made.ee_frame and list(message.column_names) == list(robot.joint_names)
        np.testing.assert_allclose(msg_to_jacobian(message), expected, atol=1e-12)
        checked += 1
    assert checked >= 5


def test_a_tool_axis_twist_named_by_the_tool_frame_moves_the_tool_so(suite):
    made, robot, node, _ = suite
    statuses, states, poses = [], [], {}
    node.create_subscription(TeleopStatus, "/ff_teleop/status", statuses.append, 100)
    node.create_subscription(JointState, "joint_states", states.append, 200)
    node.create_subscription(PoseStamped, "base_pose", lambda m: poses.__setitem__(_stamp(m), m), 200)
    twist_pub = node.create_publisher(TwistStamped, "/ff_teleop/twist_cmds", 10)
    wait_for_subscribers(node, twist_pub)
    wait_for_publishers(node, "/ff_teleop/status")
    command = np.array([0.004, -0.002, 0.0015, 0.0, 0.004, -0.003])

    def sending(twist):
        message = TwistStamped(twist=array_to_twist(twist))
        message.header.stamp = node.get_clock().now().to_msg()
        message.header.frame_id = made.ee_frame  # the tool frame's own name, not "ee"
        twist_pub.publish(message)
        return True

    # Ready with the arm at rest: a zero twist answered without warning (a moving wait would carry the arm
    # as far as this machine's load makes the wait long, towards its limits and singularities).
    spin_until(node, lambda: sending(np.zeros(6)) and statuses and statuses[-1].code == TeleopStatus.NO_WARNING,
               timeout=40, what="ff_teleop ready")  # fmt: skip
    for _ in range(3):  # a window in which no process of this loaded machine stalled (stale warnings)
        states.clear()
        statuses.clear()
        spin_until(
            node, lambda: sending(command) and len(states) >= 150, timeout=40, what="1.5 s of commanding"
        )
        steps = [
            (s, joint_state_to_arrays(s, robot.joint_names)[0]) for s in states[-80:] if _stamp(s) in poses
        ]
        assert len(steps) > 40, f"{len(steps)} of the last 80 joint states have their base pose"
        window = [s for s in statuses if _stamp(s) >= _stamp(steps[0][0]) - 100_000_000]
        warned = {s.text for s in window if s.code != TeleopStatus.NO_WARNING}
        assert all("stale" in text for text in warned), warned  # only a stall's safety reaction is retried
        if not warned:
            break
    else:
        raise AssertionError(f"three windows of commanding, each with a stale warning: {warned}")
    measured = []
    for (a, q_a), (b, q_b) in itertools.pairwise(steps):
        dt = (_stamp(b) - _stamp(a)) * 1e-9
        start = pin.XYZQUATToSE3(robot.ee_pose(q_a, pose_to_array(poses[_stamp(a)])))
        end = pin.XYZQUATToSE3(robot.ee_pose(q_b, pose_to_array(poses[_stamp(b)])))
        velocity = start.rotation.T @ (end.translation - start.translation) / dt  # in the tool's axes
        angular = pin.log3(start.rotation.T @ end.rotation) / dt
        measured.append(np.concatenate((velocity, angular)))
    error = np.linalg.norm(np.array(measured) - command, axis=1) / np.linalg.norm(command)
    assert len(measured) > 40 and np.median(error) < 0.01, f"median relative error {np.median(error):.4f}"


def test_the_planner_node_answers_for_this_robot(suite):
    """Its limits in the problem it solved, its joints' count in the answer, the Figure-4 starts only for
    a 7-joint arm, and the best start feasible at t = 0 by the library's constraint functions."""
    made, robot, node, _ = suite
    service = node.create_client(OptimizeInitialConfiguration, "/ff_planner/optimize_initial_configuration")
    spin_until(node, service.service_is_ready, what="the planner's service")
    request = OptimizeInitialConfiguration.Request(skip_figure4_sets=made.joints == 7, max_arc_deg=[20.0])
    request.sample_starts, request.max_iterations = [2], 1
    future = service.call_async(request)
    spin_until(node, future.done, timeout=180, what="the planner's answer")
    response = future.result()
    assert response.success, response.message
    solved = json.loads(response.problem)["problem"]
    assert solved["robot"] == robot.name
    assert solved["joint_lower"] == robot.lower.tolist() and solved["joint_upper"] == robot.upper.tolist()
    assert list(response.joint_names) == list(robot.joint_names) and len(response.joint_positions) == robot.n
    if made.joints != 7:
        assert FIGURE_4_SKIPPED.format(n=robot.n) in response.message
    feasible_at_start(PlanningProblem(**solved), np.array(response.joint_positions))


def test_tf_and_the_region_markers_name_the_robots_own_base(suite):
    """/tf places the URDF's root link (not "base_link") in world; the renamed arm's singular-region
    markers (computed for it alone here, coarse) are in that frame too."""
    made, _, node, _ = suite
    transforms, markers = [], []
    node.create_subscription(TFMessage, "/tf", lambda m: transforms.extend(m.transforms), 100)
    node.create_subscription(MarkerArray, REGIONS_TOPIC, markers.append, REGIONS_QOS)
    spin_until(
        node, lambda: any(t.child_frame_id == made.base_frame for t in transforms), what="/tf of the base"
    )
    placed = next(t for t in transforms if t.child_frame_id == made.base_frame)
    assert placed.header.frame_id == "world"
    if made.name == "renamed":
        spin_until(node, lambda: markers, timeout=120, what="the singular regions")
        assert {m.header.frame_id for m in markers[0].markers} == {"base"}


def _stamp(message) -> int:
    return message.header.stamp.sec * 10**9 + message.header.stamp.nanosec


def test_undeclared_parameters_are_named_in_a_warning():
    process = NodeProcess.ros_node("ff_teleop", "teleop_node", "-p", "stop_tme:=0.3", "-p", "robto:=tecsas")
    try:
        line = process.wait_for_line("ignoring parameters this node does not declare", timeout=30)
    finally:
        process.stop()
    assert "robto" in line and "stop_tme" in line
