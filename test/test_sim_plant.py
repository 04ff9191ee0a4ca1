"""ff_sim's ``plant`` parameter: the node on the MuJoCo plant against the node on the kinematic plant (a bad
plant exits 2 with the reason: test_hostile_files.py's NODE_CASES).

Two ff_sim processes (namespaces /kinematic and /mujoco) get the same joint-rate commands for a few
seconds. Their clocks step each plant by the wall time elapsed, so the two never take the same steps; the
command therefore keeps one direction ``DIRECTION`` in joint space and changes only its speed: the joints
then stay on one straight line, and with zero momentum the base pose is a function of the point on that
line alone (the momentum equation does not depend on the speed along a path). The comparison is at equal
path parameter ``s`` (``q = q0 + s DIRECTION``), the kinematic plant's base pose interpolated to the
MuJoCo plant's ``s``: independent of the timing of either process.
"""

import numpy as np
import pinocchio as pin
import pytest
import rclpy
from geometry_msgs.msg import PoseStamped, WrenchStamped
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from ff_kinematics import FreeFloatingRobot, TargetSatellite
from ff_msgs.msg import CaptureStatus, ToolCommand
from ff_msgs_py.convert import float64_multi_array, pose_to_array, wrench_to_array
from ff_physics import CaptureTolerance
from ros_helpers import NodeProcess, spin_until, wait_for_publishers, wait_for_subscribers

ROBOT = FreeFloatingRobot.reference("tecsas")
Q0 = np.array([0.3, -0.6, 0.2, 1.4, -0.3, 0.8, 0.1])
DIRECTION = np.array([0.06, -0.05, 0.06, 0.04, -0.06, 0.05, 0.06])  # rad/s at speed 1: below 5 deg/s
SPEEDS = (1.0, 0.4, 0.8)  # the command sequence: speed along DIRECTION, SEGMENT seconds each
SEGMENT = 0.6  # s
PLANTS = ("kinematic", "mujoco")
# Tolerances at equal path parameter. Measured, this sequence: base position 5.7e-6 m and angle 6.7e-5 rad
# in process (both plants stepped at 0.01 s); through the nodes 8.4e-6 m and 9.8e-5 rad (load average 20),
# over a base motion of 5.1 mm and 0.026 rad. (Before the capture tool's bodies and drives' armature were
# added to the MuJoCo model, 1.8e-6 m and 6.5e-6 rad.) The base must move thirty times the tolerance.
POSITION_TOLERANCE = 5e-5  # m
ANGLE_TOLERANCE = 5e-4  # rad
OFF_PATH_TOLERANCE = 1e-5  # rad; measured 2e-11 to 2e-7 (MuJoCo's velocity actuators lag a command slightly)


def path_parameter(q) -> tuple[float, float]:
    """(s, distance of q from the line q0 + s DIRECTION)."""
    offset = np.asarray(q) - Q0
    s = float(offset @ DIRECTION / (DIRECTION @ DIRECTION))
    return s, float(np.linalg.norm(offset - s * DIRECTION))


def stamp(message) -> int:
    return message.header.stamp.sec * 10**9 + message.header.stamp.nanosec


@pytest.fixture(scope="module")
def plants():
    """Both ff_sim processes, and a node hearing their states (by stamp) and able to command them."""
    processes = {
        plant: NodeProcess.ros_node(
            "ff_kinematics",
            "sim_node",
            "-r",
            f"__ns:=/{plant}",
            "-p",
            f"plant:={plant}",
            "-p",
            f"initial_joint_positions:={Q0.tolist()}",
            "-p",
            "target_angular_velocity:=[0.0, 0.0, 0.0]",
        )
        for plant in PLANTS
    }
    rclpy.init()
    node = rclpy.create_node("sim_plant_test")
    try:
        for plant, process in processes.items():
            process.wait_for_line(f"{plant} plant", timeout=60)
        heard = {"states": {plant: [] for plant in PLANTS}, "capture": [], "wrench": []}
        heard.update({topic: {plant: {} for plant in PLANTS} for topic in ("base_pose", "target_pose")})
        commands, tools = {}, {}
        for plant in PLANTS:
            node.create_subscription(
                JointState, f"/{plant}/joint_states", heard["states"][plant].append, 1000
            )
            for topic in ("base_pose", "target_pose"):
                node.create_subscription(
                    PoseStamped,
                    f"/{plant}/{topic}",
                    lambda m, by_stamp=heard[topic][plant]: by_stamp.__setitem__(stamp(m), pose_to_array(m)),
                    1000,
                )
            commands[plant] = node.create_publisher(
                Float64MultiArray, f"/{plant}/joint_velocity_commands", 10
            )
            tools[plant] = node.create_publisher(ToolCommand, f"/{plant}/tool_command", 10)
            wait_for_subscribers(node, commands[plant])
            wait_for_subscribers(node, tools[plant])
            wait_for_publishers(node, f"/{plant}/joint_states")
        node.create_subscription(
            CaptureStatus, "/mujoco/ff_sim/capture_status", heard["capture"].append, 1000
        )
        node.create_subscription(WrenchStamped, "/mujoco/ff_sim/contact_wrench", heard["wrench"].append, 1000)
        wait_for_publishers(node, "/mujoco/ff_sim/capture_status")
        yield node, processes, heard, commands, tools
    finally:
        node.destroy_node()
        rclpy.shutdown()
        for process in processes.values():
            assert process.stop() == 0, "".join(process.lines)


def test_mujoco_plant_follows_the_kinematic_plant_on_the_same_commands(plants):
    node, _, heard, commands, _ = plants
    states, poses = heard["states"], heard["base_pose"]
    clock = node.get_clock()
    began = clock.now().nanoseconds * 1e-9

    def command_and_check():
        elapsed = clock.now().nanoseconds * 1e-9 - began
        if elapsed < len(SPEEDS) * SEGMENT:
            command = float64_multi_array(DIRECTION * SPEEDS[int(elapsed / SEGMENT)])
            for publisher in commands.values():
                publisher.publish(command)
            return False
        return True  # then the commands stop, and each plant halts after its command_timeout

    spin_until(node, command_and_check, timeout=30, what="the command sequence")
    # Both at rest again: a joint state with zero rates after motion.
    spin_until(
        node,
        lambda: all(
            s and np.allclose(s[-1].velocity, 0.0) and path_parameter(s[-1].position)[0] > SEGMENT
            for s in states.values()
        ),
        timeout=30,
        what="both plants at rest after the sequence",
    )
    paths, off_paths = {}, []
    for plant in PLANTS:
        rows = []
        for message in states[plant]:
            pose = poses[plant].get(stamp(message))
            if pose is None:
                continue
            s, off_path = path_parameter(message.position)
            off_paths.append(off_path)
            assert off_path < OFF_PATH_TOLERANCE, f"{plant}: joints {off_path:.2e} rad off the commanded line"
            rows.append((s, pose))
        rows.sort(key=lambda row: row[0])
        paths[plant] = (np.array([s for s, _ in rows]), np.array([pose for _, pose in rows]))
    s_kinematic, pose_kinematic = paths["kinematic"]
    s_mujoco, pose_mujoco = paths["mujoco"]
    # Where both covered the path (moving: distinct s), the kinematic pose interpolated at MuJoCo's s.
    keep = (s_mujoco > s_kinematic[0]) & (s_mujoco < s_kinematic[-1])
    assert keep.sum() > 20, f"only {keep.sum()} comparable states"  # 170 at 100 Hz unloaded
    worst_position = worst_angle = 0.0
    for s, pose in zip(s_mujoco[keep], pose_mujoco[keep], strict=True):
        i = int(np.searchsorted(s_kinematic, s))
        a, b = s_kinematic[i - 1], s_kinematic[i]
        fraction = 0.0 if b == a else (s - a) / (b - a)
        here, there = pin.XYZQUATToSE3(pose_kinematic[i - 1]), pin.XYZQUATToSE3(pose_kinematic[i])
        reference = here * pin.exp6(fraction * pin.log6(here.inverse() * there))
        difference = reference.inverse() * pin.XYZQUATToSE3(pose)
        worst_position = max(worst_position, float(np.linalg.norm(pose[:3] - reference.translation)))
        worst_angle = max(worst_angle, float(np.linalg.norm(pin.log3(difference.rotation))))
    start, end = pin.XYZQUATToSE3(pose_kinematic[0]), pin.XYZQUATToSE3(pose_kinematic[-1])
    turned = float(np.linalg.norm(pin.log3(start.rotation.T @ end.rotation)))
    moved = float(np.linalg.norm(end.translation - start.translation))
    print(
        f"base moved {moved:.2e} m, turned {turned:.2e} rad; plants differ by {worst_position:.2e} m, "
        f"{worst_angle:.2e} rad, joints {max(off_paths):.1e} rad off the line; over s in [{s_mujoco[keep][0]:.3f}, {s_mujoco[keep][-1]:.3f}]"
    )
    assert turned > 30 * ANGLE_TOLERANCE and moved > 30 * POSITION_TOLERANCE, "the base barely moved"
    assert worst_position < POSITION_TOLERANCE
    assert worst_angle < ANGLE_TOLERANCE


def test_the_mujoco_plant_publishes_its_capture_status_and_closes_on_a_tool_command(plants):
    """The capture status's position error is the tool's distance to the grasp frame, recomputed here from
    the published states; no contact, no wrench; a GRASP closes the MuJoCo plant's tool (it will miss: the
    target is metres away) and is refused, with the reason, by the kinematic plant, which has no
    capture status topic at all."""
    node, processes, heard, _, tools = plants
    assert node.count_publishers("/kinematic/ff_sim/capture_status") == 0
    assert node.count_publishers("/kinematic/ff_sim/contact_wrench") == 0
    spin_until(node, lambda: len(heard["capture"]) > 10 and heard["wrench"], what="capture statuses")
    by_stamp = {stamp(m): m for m in heard["states"]["mujoco"]}
    status = next(
        m
        for m in reversed(heard["capture"])
        if stamp(m) in by_stamp and stamp(m) in heard["target_pose"]["mujoco"]
    )
    q = np.array(by_stamp[stamp(status)].position)
    base_pose = heard["base_pose"]["mujoco"][stamp(status)]
    target = pin.XYZQUATToSE3(heard["target_pose"]["mujoco"][stamp(status)])
    grasp_point = (target * TargetSatellite.reference().grasp_placement).translation
    distance = float(np.linalg.norm(ROBOT.ee_pose(q, base_pose)[:3] - grasp_point))
    assert status.state == CaptureStatus.APPROACHING and not status.in_tolerance
    assert status.position_error == pytest.approx(distance, abs=1e-9)
    # the tolerance it is judged by, as the plant's defaults (ff_physics.capture.CaptureTolerance) state it
    tolerance = CaptureTolerance()
    assert (status.position_tolerance, status.angle_tolerance, status.speed_tolerance) == (
        tolerance.position_m,
        tolerance.angle_rad,
        tolerance.linear_speed_m_s,
    )
    assert (status.rate_tolerance, status.max_contact_force) == (
        tolerance.angular_rate_rad_s,
        tolerance.max_contact_force_n,
    )
    assert all(not np.any(wrench_to_array(m)) for m in heard["wrench"])
    mark = processes["kinematic"].mark()
    for publisher in tools.values():
        publisher.publish(ToolCommand(command=ToolCommand.GRASP, reason="test"))
    spin_until(node, lambda: heard["capture"][-1].state == CaptureStatus.CLOSING, what="the tool closing")
    processes["kinematic"].wait_for_line(
        "tool_command refused: the kinematic plant has no capture tool", after=mark
    )
