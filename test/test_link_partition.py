"""A partition on the delayed link (issue 20) still stops a jogging arm within its bound and leaves a
tracking arm on the docking point.

ROS-free: ff_teleop's on-board :class:`~ff_teleop.controller.Controller` at its 100 Hz cycle and the
suite's plant (:class:`ff_kinematics.simulation.Simulation`), commanded through a
:class:`ff_teleop.link.DelayLine` uplink (0.6 s, 10 % jitter) that a partition cuts: every message the line
would deliver during the cut is dropped, as ``ff link`` would drop it. Not through the ``ff link`` process:
it has no way to cut the link at a chosen instant, and a node-process version would bound the machine's
scheduling rather than the rule; this one runs on simulated time (no sleeping, no waiting) in seconds.

- Jog: the joint commands reach zero, and stay there until the link heals, no later than the last
  delivered command's stamp + ``expected_link_delay`` + ``incoming_command_timeout`` + ``stop_time`` + one
  cycle, and not before the command went stale (stamp + delay + timeout): the arm jogs on until then.
- Track: through a 2 s cut the tool stays within 1 cm and 3 deg of its grasp pose on the docking frame
  of the spinning target — measured from the plant's own poses (the target's pose composed with the
  grasp placement, by pinocchio), not from the controller — and it follows that frame (moves with it)
  rather than halting.
"""

import numpy as np
import pinocchio as pin

from ff_kinematics import FreeFloatingRobot, TargetSatellite
from ff_kinematics.simulation import Simulation
from ff_kinematics.target import TumblingTarget
from ff_teleop.controller import Controller, ControllerConfig, Mode
from ff_teleop.link import DelayLine
from ff_teleop.resolver import Resolver, Status

CYCLE = 0.01  # s: ff_teleop's 100 Hz
SEND_PERIOD = 0.05  # s: the operator's 20 Hz
UPLINK, JITTER = 0.6, 0.1
CONFIG = ControllerConfig(expected_link_delay=UPLINK * (1.0 + JITTER))  # the uplink's largest delay
CUT = (1.5, 3.5)  # s: the partition, on the robot's clock (what the line would deliver then is dropped)
END = 4.5
START_Q = np.array([0.392, -0.475, -0.45, 1.43, -1.133, 0.497, -1.728])
BASE_POSE = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
SPIN_RATE = np.radians(4.0)

ROBOT = FreeFloatingRobot.reference("tecsas")
SATELLITE = TargetSatellite.reference()
RESOLVER = Resolver(ROBOT, target=SATELLITE)


def fly(mode: Mode, twist, frame: str):
    """The run: the tool starting on its grasp pose of a target spinning about its major axis; the
    operator sends ``twist`` every SEND_PERIOD; returns per cycle (time, controller result, plant tool
    pose, plant grasp pose) and the stamp of the last command delivered before the cut."""
    tool = pin.XYZQUATToSE3(ROBOT.ee_pose(START_Q, BASE_POSE))
    target_pose = tool * SATELLITE.grasp_placement.inverse()
    spin = target_pose.rotation @ np.array([0.0, 0.0, SPIN_RATE])
    plant = Simulation(
        ROBOT, TumblingTarget(SATELLITE, pin.SE3ToXYZQUAT(target_pose), spin), START_Q, BASE_POSE
    )
    controller = Controller(RESOLVER, CONFIG)
    uplink = DelayLine(UPLINK, JITTER, 0.0, seed=3)
    last_delivered, next_send, samples = None, 0.0, []
    for k in range(round(END / CYCLE) + 1):
        t = k * CYCLE
        for sent in uplink.due(t):
            if CUT[0] <= t < CUT[1]:
                continue  # the partition drops it
            controller.update_command(twist, frame, t, sent)
            if t < CUT[0]:
                last_delivered = sent if last_delivered is None else max(last_delivered, sent)
        if t >= next_send - 1e-9:
            uplink.push(t, t)  # the message is its stamp: the twist is the same every time
            next_send += SEND_PERIOD
        state, target = plant.state, plant.target
        controller.update_joint_positions(state.q, t)
        controller.update_base_pose(state.base_pose, t)
        controller.update_target(target.pose(), target.twist())
        if k == 0:
            controller.set_mode(mode)  # tracking needs the target first
        result = controller.step(t)
        grasp = pin.XYZQUATToSE3(target.pose()) * SATELLITE.grasp_placement
        samples.append((t, result, pin.XYZQUATToSE3(ROBOT.ee_pose(state.q, state.base_pose)), grasp))
        plant.command(result.joint_rates)
        plant.step(CYCLE)
    return samples, last_delivered


def test_a_partition_stops_a_jogging_arm_within_its_bound():
    samples, stamp = fly(Mode.JOG, [0.0, 0.0, -0.005, 0.0, 0.0, 0.0], "ee")  # backing off, 5 mm/s
    assert stamp is not None and CUT[0] - UPLINK * (1 + JITTER) - SEND_PERIOD <= stamp < CUT[0]
    stale = stamp + CONFIG.expected_link_delay + CONFIG.incoming_command_timeout
    bound = stale + CONFIG.stop_time + CYCLE
    assert bound < CUT[1]  # the bound is reached within the cut
    moving = [
        t for t, r, _, _ in samples if CUT[0] - 0.5 <= t < stale - 1e-9 and np.abs(r.joint_rates).max() > 1e-6
    ]
    assert len(moving) == len([t for t, _, _, _ in samples if CUT[0] - 0.5 <= t < stale - 1e-9])  # jogs on
    halted = [(t, r) for t, r, _, _ in samples if bound - 1e-9 <= t < CUT[1]]
    assert halted and all(np.all(r.joint_rates == 0.0) for _, r in halted)
    assert all(r.status is Status.COMMAND_STALE for _, r in halted)
    first_zero = min(t for t, r, _, _ in samples if t >= stale - 1e-9 and np.all(r.joint_rates == 0.0))
    assert stale <= first_zero <= bound + 1e-9
    # The plant obeys: its tool no longer moves once stopped (and moved before the cut).
    tools = {round(t / CYCLE): pose for t, _, pose, _ in samples}
    still = pin.log6(tools[round((bound + CYCLE) / CYCLE)].inverse() * tools[round((CUT[1] - CYCLE) / CYCLE)])
    assert np.linalg.norm(still.vector) < 1e-9
    moved = tools[round(CUT[0] / CYCLE)].translation - tools[round(1.0 / CYCLE)].translation
    assert np.linalg.norm(moved) > 0.5 * 0.005 * (CUT[0] - 1.0)


def test_a_partition_leaves_a_tracking_arm_on_the_docking_point():
    samples, _ = fly(Mode.TRACK, [0.0] * 6, "world")  # the console in TRACK with no correction
    worst_position = worst_angle = 0.0
    for t, result, tool, grasp in samples:
        error = grasp.inverse() * tool
        worst_position = max(worst_position, float(np.linalg.norm(tool.translation - grasp.translation)))
        worst_angle = max(worst_angle, float(np.linalg.norm(pin.log3(error.rotation))))
        assert result.status not in (Status.COMMAND_STALE, Status.INVALID_COMMAND, Status.PAUSED), (t, result)
    assert worst_position < 0.01 and worst_angle < np.radians(3.0), (worst_position, np.degrees(worst_angle))
    # It followed the docking point through the cut, as the target turned (0.4 m x 4 deg/s x 2 s = 56 mm).
    during = [(tool, grasp) for t, _, tool, grasp in samples if CUT[0] <= t < CUT[1]]
    grasp_moved = np.linalg.norm(during[-1][1].translation - during[0][1].translation)
    tool_moved = np.linalg.norm(during[-1][0].translation - during[0][0].translation)
    assert grasp_moved > 0.04 and abs(tool_moved - grasp_moved) < 0.01, (tool_moved, grasp_moved)
