"""Stabilise mode in the nodes (issue 19): ff_sim with the MuJoCo plant and ff_teleop, one pair per chaser
(tecsas and tecsas_rw, each in its own namespace, run side by side). The tool is put on the fixture
(``~/reset``), ``~/grasp`` closes it, ff_sim says captured; the operator jogs the grasped target, then
``~/set_mode`` stabilise (refused, with the reason, before the capture).

Checked against momentum conservation computed here from ff_sim's states just after the latch, not from
the law: the chaser's momentum by ff_kinematics (Pinocchio) plus the target's rigid-body momentum from its
pose and twist, summed about the system's centre of mass; the common rate is I_sys^-1 h with I_sys the grasped
system's (ff_kinematics.attach_target on the final poses). tecsas (no attitude control, the issue's
4 deg/s tumble) settles there, base and target alike, the arm at rest; tecsas_rw (0.2 deg/s, so that the
wheels' 0.2 N m hold it in 1.5 s) brings the bus to rest, the wheels within their limits, the angular
momentum conserved, and the status's wheel_speed_ratio is the wheels' measured speed over their limit.
"""

import math
import time

import numpy as np
import pinocchio as pin
import pytest
import rclpy
from geometry_msgs.msg import PoseStamped, TwistStamped
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from ff_bringup.teleop_demo import IDENTITY_POSE, NAIVE_START, start_state
from ff_kinematics import FreeFloatingRobot, TargetSatellite, attach_target
from ff_kinematics.conventions import se3_to_pose
from ff_msgs.msg import CaptureStatus, TeleopStatus
from ff_msgs.srv import ResetSimulation, SetTeleopMode
from ff_msgs_py.convert import array_to_twist, pose_to_array, twist_to_array
from ros_helpers import NodeProcess, spin_until, wait_for_subscribers

SATELLITE = TargetSatellite.reference()
# rad/s: the tumble; with the wheels a slow one, so that their 0.2 N m hold it within 1.5 s of
# plant time (the plant runs at a tenth of real time at load 19 on 2 cores: measured)
SPIN = {"tecsas": math.radians(4.0), "tecsas_rw": math.radians(0.2)}
# m/s, world x: the operator jogs the grasped target, gently: the step to 1 cm/s pulls the held target with
# 744-1080 N (measured), above the tool's 500 N, and the latch opens
JOG = np.array([0.001, 0.0, 0.0, 0.0, 0.0, 0.0])
MOVING = 5e-4  # rad/s: the jog has set the arm moving (the relative motion stabilise brings to rest)
ARM_AT_REST = 1e-5  # rad/s, the largest measured arm joint rate once stabilised
RATE_TOLERANCE = math.radians(0.01)  # rad/s: the common rate (tecsas: 0.65 deg/s) against I_sys^-1 h
# rad/s: the bus at rest, a hundredth of ff_bringup.capture.BUS_AT_REST (measured 1e-7 deg/s at rest; at
# 1e-3 deg/s the wheels were 3 % short of the speed that holds the bus: still slewing)
BUS_AT_REST = math.radians(1e-4)
WAIT = 90.0  # s, at most for each phase: the plant's time runs at a tenth of real time at load 19
# N m s: the angular momentum's drift from just after the latch to the rest (physics.md: MuJoCo's step
# drifts 1e-4 of tecsas' 6.8 N m s in 20 s; measured here 3.5e-5 on tecsas, 3e-6-1.4e-5 on tecsas_rw's 0.34)
ANGULAR_DRIFT = 5e-4
LINEAR_DRIFT = 1e-3  # N s (the chaser and the target start at rest: some 0 N s)
# s of plant time: the momentum is counted from this long after the latch. At the latch the fingers are
# still closing, then ring on the post; their mass is in the last link at the open position in the chaser
# model, so that motion is not counted: the count swung by up to 2.1e-3 N m s and 1e-3 N s in the first
# 0.15 s, then drifted 4e-5 N m s over 6 s (measured on tecsas)
LATCH_SETTLED = 0.5
TOPICS = ("joint_states", "base_pose", "base_twist", "target_pose", "target_twist")
TWISTS = ("base_twist", "target_twist")


def stamp_ns(message) -> int:
    return message.header.stamp.sec * 10**9 + message.header.stamp.nanosec


class Rig:
    """One chaser's ff_sim + ff_teleop in namespace ``/<robot>``, and this test's view of them."""

    def __init__(self, node, name: str):
        self.node, self.name, self.robot = node, name, FreeFloatingRobot.reference(name)
        common = ("-r", f"__ns:=/{name}", "-p", f"robot:={name}")
        self.processes = [
            NodeProcess.ros_node("ff_kinematics", "sim_node", *common, "-p", "plant:=mujoco"),
            # states late by up to 1 s on a loaded machine do not halt the law (a halt stops the wheels)
            NodeProcess.ros_node("ff_teleop", "teleop_node", *common, "-p", "singular_regions:=false",
                                 "-p", "state_timeout:=1.0"),
        ]  # fmt: skip
        self.samples: dict[int, dict] = {}  # ff_sim's states by stamp (ns): topic -> message
        self.statuses: list[TeleopStatus] = []
        self.capture: CaptureStatus | None = None
        self.latch: dict | None = None  # the first complete state LATCH_SETTLED after the captured status
        self.counted_from: int | None = None  # ns: plant time, the captured status's stamp plus LATCH_SETTLED
        kinds = (JointState, PoseStamped, TwistStamped, PoseStamped, TwistStamped)
        for topic, kind in zip(TOPICS, kinds, strict=True):
            node.create_subscription(kind, f"/{name}/{topic}", self.keeper(topic), 50)
        node.create_subscription(CaptureStatus, f"/{name}/ff_sim/capture_status", self.on_capture, 50)
        node.create_subscription(TeleopStatus, f"/{name}/ff_teleop/status", self.statuses.append, 50)
        self.twist_pub = node.create_publisher(TwistStamped, f"/{name}/ff_teleop/twist_cmds", 10)
        self.reset = node.create_client(ResetSimulation, f"/{name}/ff_sim/reset")
        self.grasp = node.create_client(Trigger, f"/{name}/ff_teleop/grasp")
        self.set_mode = node.create_client(SetTeleopMode, f"/{name}/ff_teleop/set_mode")

    def keeper(self, topic: str):
        def keep(message) -> None:
            self.samples.setdefault(stamp_ns(message), {})[topic] = message
            while len(self.samples) > 50:
                del self.samples[min(self.samples)]
            if self.latch is None and self.counted_from is not None:
                complete = [s for s, m in self.samples.items() if s >= self.counted_from and len(m) == 5]
                if complete:
                    self.latch = self.samples[min(complete)]

        return keep

    def on_capture(self, message: CaptureStatus) -> None:
        self.capture = message
        if message.state == CaptureStatus.CAPTURED and self.counted_from is None:
            self.counted_from = stamp_ns(message) + round(LATCH_SETTLED * 1e9)

    def state(self) -> dict | None:
        """The newest complete state."""
        complete = [stamp for stamp, messages in self.samples.items() if len(messages) == 5]
        return self.samples[max(complete)] if complete else None

    def jog(self, twist=JOG) -> None:
        message = TwistStamped(twist=array_to_twist(twist))
        message.header.stamp, message.header.frame_id = self.node.get_clock().now().to_msg(), "world"
        self.twist_pub.publish(message)

    def stop(self) -> None:
        for process in self.processes:
            assert process.stop() == 0, "".join(process.lines)


def call_all(node, rigs, make_call, what: str, during=lambda rig: None) -> list:
    """One call per rig, all at once, spinning (and ``during(rig)`` meanwhile) until every answer is in."""
    futures = [make_call(rig) for rig in rigs]
    spin_until(
        node,
        lambda: [during(rig) for rig in rigs] and all(future.done() for future in futures),
        timeout=30,
        what=what,
    )
    return [future.result() for future in futures]


def momentum_about_com(robot, state: dict):
    """(linear, angular about the system CoM, CoM) of chaser + target in ``state``, world axes: the chaser by
    ff_kinematics (Pinocchio), the target as a rigid body from its pose and twist (its origin's velocity)."""
    joints = state["joint_states"]
    q, rates = np.asarray(joints.position), np.asarray(joints.velocity)
    base, base_twist = pose_to_array(state["base_pose"]), twist_to_array(state["base_twist"])
    chaser = robot.momentum(q, base, rates, base_twist)
    chaser_com, chaser_mass = robot.center_of_mass(q, base), robot.total_mass
    target = pin.XYZQUATToSE3(pose_to_array(state["target_pose"]))
    twist = twist_to_array(state["target_twist"])
    arm = target.rotation @ SATELLITE.com
    target_com = target.translation + arm
    target_linear = SATELLITE.mass * (twist[:3] + np.cross(twist[3:], arm))
    target_angular = target.rotation @ SATELLITE.inertia @ target.rotation.T @ twist[3:]
    mass = chaser_mass + SATELLITE.mass
    com = (chaser_mass * chaser_com + SATELLITE.mass * target_com) / mass
    angular = (
        chaser[3:]
        + np.cross(chaser_com - com, chaser[:3])
        + target_angular
        + np.cross(target_com - com, target_linear)
    )
    return chaser[:3] + target_linear, angular, com


def grasped_inertia(robot, state: dict) -> np.ndarray:
    """I_sys (world axes, about the CoM) of chaser + target held by the last link, in ``state``."""
    q, base = np.asarray(state["joint_states"].position), pose_to_array(state["base_pose"])
    target = pin.XYZQUATToSE3(pose_to_array(state["target_pose"]))
    held = pin.XYZQUATToSE3(robot.ee_pose(q, base)).inverse() * target
    return attach_target(robot, SATELLITE, se3_to_pose(held)).system_inertia(q, base)


@pytest.fixture(scope="module")
def stabilised():
    rclpy.init()
    node = rclpy.create_node("stabilise_nodes_test")
    rigs = [Rig(node, name) for name in SPIN]
    try:
        for rig in rigs:
            rig.processes[0].wait_for_line("simulating", timeout=90)
            rig.processes[1].wait_for_line("teleop ready", timeout=90)
            wait_for_subscribers(node, rig.twist_pub)
            spin_until(node, lambda rig=rig: rig.capture is not None and rig.state(), 30, "ff_sim's states")
            for client in (rig.reset, rig.grasp, rig.set_mode):
                spin_until(node, client.service_is_ready, 30, client.srv_name)
            # until ff_teleop has heard ff_sim's capture status (a grasp is refused for another reason then:
            # ff_sim's default target is metres away)
            deadline = time.monotonic() + WAIT
            while "no capture status" in (answer := call_all(node, [rig], lambda rig: rig.grasp.call_async(
                    Trigger.Request()), "a grasp")[0]).message:  # fmt: skip
                assert time.monotonic() < deadline, answer.message
            assert not answer.success, answer.message
        refusals = call_all(node, rigs, lambda rig: rig.set_mode.call_async(SetTeleopMode.Request(
            mode=SetTeleopMode.Request.MODE_STABILISE)), "the refusals")  # fmt: skip

        def on_the_fixture(rig):
            q0 = np.concatenate((NAIVE_START, np.zeros(rig.robot.n - len(NAIVE_START))))
            pose, spin = start_state(rig.robot, SATELLITE, q0, IDENTITY_POSE, 0.0, SPIN[rig.name])
            request = ResetSimulation.Request(joint_positions=q0.tolist(), base_pose=list(IDENTITY_POSE),
                                              target_pose=pose.tolist(), target_angular_velocity=spin.tolist())  # fmt: skip
            return rig.reset.call_async(request)

        deadline, waiting = time.monotonic() + WAIT, rigs
        while waiting:  # a grasp refused (a state late by more than state_timeout under load): again
            for answer in call_all(node, waiting, on_the_fixture, "the resets"):
                assert answer.success, answer.message
            answers = call_all(node, waiting, lambda rig: rig.grasp.call_async(Trigger.Request()), "grasps")
            waiting = [rig for rig, answer in zip(waiting, answers, strict=True) if not answer.success]
            assert time.monotonic() < deadline or not waiting, [answer.message for answer in answers]
        spin_until(node, lambda: all(rig.latch for rig in rigs), WAIT, "captured, and the state at the latch")
        for rig in rigs:
            rig.processes[1].wait_for_line("target captured", timeout=WAIT)
        # the operator jogs the grasped target until the arm moves, then asks for stabilise (still jogging)
        spin_until(node, lambda: [rig.jog() for rig in rigs] and all(
            np.abs(rig.state()["joint_states"].velocity[:7]).max() > MOVING for rig in rigs), WAIT, "the jog")  # fmt: skip
        moving = [np.abs(rig.state()["joint_states"].velocity[:7]).max() for rig in rigs]
        answers = call_all(node, rigs, lambda rig: rig.set_mode.call_async(SetTeleopMode.Request(
            mode=SetTeleopMode.Request.MODE_STABILISE)), "stabilise", during=Rig.jog)  # fmt: skip
        switched = [len(rig.statuses) for rig in rigs]

        def settled(rig) -> bool:
            rates = np.asarray(rig.state()["joint_states"].velocity)
            # with the wheels, the bus and the target it holds at rest: the latch is stiff, not rigid, and
            # the bus passed through rest while the target still turned (the wheels 3 % short of holding it)
            bus, target = (np.linalg.norm(twist_to_array(rig.state()[twist])[3:]) for twist in TWISTS)
            return np.abs(rates[:7]).max() < ARM_AT_REST and (
                rig.name == "tecsas" or max(bus, target) < BUS_AT_REST
            )

        try:
            spin_until(node, lambda: all(settled(rig) for rig in rigs), WAIT, "the grasped systems at rest")
        except AssertionError as error:
            raise AssertionError(
                f"{error}: "
                + "; ".join(
                    f"{rig.name}: joint rates {np.round(rig.state()['joint_states'].velocity, 5).tolist()}, base "
                    f"rate {np.degrees(twist_to_array(rig.state()['base_twist'])[3:]).round(4).tolist()} deg/s, "
                    f"status {rig.statuses[-1].mode} {rig.statuses[-1].text!r}, ff_teleop said "
                    f"{''.join(rig.processes[1].lines[-8:])}"
                    for rig in rigs
                )
            ) from None
        yield {
            rig.name: (rig, refusal, answer, moving_rate, rig.statuses[count:])
            for rig, refusal, answer, moving_rate, count in zip(
                rigs, refusals, answers, moving, switched, strict=True
            )
        }
    finally:
        node.destroy_node()
        rclpy.shutdown()
        for rig in rigs:
            rig.stop()


@pytest.mark.parametrize("name", SPIN)
def test_stabilise_is_refused_before_the_capture_then_accepted(stabilised, name):
    _, refusal, answer, moving, statuses = stabilised[name]
    assert not refusal.success and "no target grasped" in refusal.message, refusal.message
    assert answer.success and answer.message == "mode stabilise", answer.message
    assert moving > MOVING  # the jog had set the arm moving
    modes = [s.mode for s in statuses]  # from the first in stabilise mode on (older ones may come after
    assert TeleopStatus.MODE_STABILISE in modes  # the answer), all are
    assert set(modes[modes.index(TeleopStatus.MODE_STABILISE) :]) == {TeleopStatus.MODE_STABILISE}
    assert statuses[-1].code == TeleopStatus.NO_WARNING and "stabilising" in statuses[-1].text


def test_tecsas_settles_to_the_common_rate_of_momentum_conservation(stabilised):
    rig, *_, statuses = stabilised["tecsas"]
    linear, angular, _ = momentum_about_com(rig.robot, rig.latch)
    final = rig.state()
    expected = np.linalg.solve(grasped_inertia(rig.robot, final), angular)
    assert np.linalg.norm(expected) > math.radians(0.1)  # it turns: the target's momentum is the system's
    base_rate = twist_to_array(final["base_twist"])[3:]
    target_rate = twist_to_array(final["target_twist"])[3:]
    assert np.linalg.norm(base_rate - expected) < RATE_TOLERANCE, (
        np.degrees(base_rate),
        np.degrees(expected),
    )
    assert np.linalg.norm(target_rate - expected) < RATE_TOLERANCE  # no relative motion left
    assert np.abs(np.asarray(final["joint_states"].velocity)).max() < ARM_AT_REST
    # the status reports the common rate the law computes (its own model): the same within the tolerance
    assert np.linalg.norm(np.asarray(statuses[-1].bus_rate_left) - expected) < RATE_TOLERANCE
    assert statuses[-1].wheel_speed_ratio == 0.0  # no wheels
    after_linear, after_angular, _ = momentum_about_com(rig.robot, final)
    assert np.linalg.norm(after_angular - angular) < ANGULAR_DRIFT, (after_angular, angular)
    assert np.linalg.norm(after_linear - linear) < LINEAR_DRIFT, (after_linear, linear)


def test_tecsas_rw_wheels_bring_the_bus_to_rest_within_their_limits(stabilised):
    rig, *_, statuses = stabilised["tecsas_rw"]
    _, angular, _ = momentum_about_com(rig.robot, rig.latch)
    final = rig.state()
    assert np.linalg.norm(twist_to_array(rig.latch["base_twist"])[3:]) > 10 * BUS_AT_REST  # it did turn
    base_rate = twist_to_array(final["base_twist"])[3:]
    assert np.linalg.norm(base_rate) < BUS_AT_REST
    target_rate = twist_to_array(final["target_twist"])[3:]  # held: no relative motion left
    assert np.linalg.norm(target_rate - base_rate) < RATE_TOLERANCE, np.degrees(target_rate)
    rates = np.asarray(final["joint_states"].velocity)
    wheels = len(rig.robot.wheel_joint_names)
    limits = rig.robot.velocity_limits[-wheels:]
    assert np.abs(rates[:-wheels]).max() < ARM_AT_REST
    assert np.abs(rates[-wheels:]).max() > 1.0  # rad/s: the wheels hold the momentum
    assert np.all(np.abs(rates[-wheels:]) <= limits)
    # they hold all of it: the total angular momentum of the latch, now in the wheels
    _, after, _ = momentum_about_com(rig.robot, final)
    assert np.linalg.norm(after - angular) < ANGULAR_DRIFT, (after, angular)
    status = statuses[-1]
    measured = float(np.max(np.abs(rates[-wheels:]) / limits))
    assert status.wheel_speed_ratio == pytest.approx(measured, rel=0.01)
    assert status.wheel_speed_ratio < 1.0 and np.linalg.norm(status.bus_rate_left) < BUS_AT_REST
