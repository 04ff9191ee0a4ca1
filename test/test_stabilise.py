"""ff_teleop.stabilise on the MuJoCo plant after a capture, checked against MuJoCo's own state: the tool
put on the fixture, the grasp commanded at once, latched, then the law for a few seconds. tecsas: the
settled common rate equals I^-1 h, h and I summed body by body from MuJoCo's bodies here (not the law's
Pinocchio model, not the plant's subtree sums); tecsas_rw: the bus at rest after the reported time, the
wheels within their limits, the total momentum conserved."""

import math

import mujoco
import numpy as np
import pytest
from mujoco_truth import body_momentum, rigid_rate

from ff_bringup import capture
from ff_bringup.teleop_demo import IDENTITY_POSE, NAIVE_START, start_state
from ff_kinematics import FreeFloatingRobot, TargetSatellite, TumblingTarget
from ff_kinematics.grasp import grasped_at
from ff_physics import CaptureState, MujocoSimulation
from ff_teleop.stabilise import stabilise

SPIN = {"tecsas": math.radians(4.0), "tecsas_rw": math.radians(0.5)}  # rad/s: the tumble; with
# the wheels a slow one, so that their 0.2 N m hold it in seconds
AFTER = 8.0  # s of the law after the latch
RATE_TOLERANCE = math.radians(1e-3)  # rad/s: the common rate (some 0.5 deg/s) against I^-1 h
MOMENTUM_TOLERANCE = 1e-3  # relative (physics.md: MuJoCo's step drifts 1e-4 of the momentum in 20 s)


def captured_and_stabilised(name):
    robot, satellite = FreeFloatingRobot.reference(name), TargetSatellite.reference()
    q0 = np.concatenate((NAIVE_START, np.zeros(robot.n - len(NAIVE_START))))
    target_pose, spin = start_state(robot, satellite, q0, IDENTITY_POSE, 0.0, SPIN[name])
    plant = MujocoSimulation(robot, TumblingTarget(satellite, target_pose, spin), q0, IDENTITY_POSE)
    before = plant.total_momentum()
    plant.command_grasp()
    series, grasped, law, end = capture.Series(robot.joint_names), None, None, None
    while end is None or plant.time < end:
        if plant.capture_status().state is CaptureState.CAPTURED:
            state = plant.state
            if grasped is None:
                grasped = grasped_at(robot, satellite, state.q, state.base_pose, plant.target.pose())
                end = plant.time + AFTER
            law = stabilise(
                grasped, state.q, state.base_pose, state.joint_rates, state.base_twist, capture.DT
            )
            plant.command(law.joint_rates)
        assert plant.time < 3.0 or grasped is not None, plant.capture_status().reason
        for _ in range(5):
            plant.step(capture.DT / 5)
            series.add(plant)
    return plant, series, law, before


@pytest.fixture(scope="module")
def tecsas():
    return captured_and_stabilised("tecsas")


@pytest.fixture(scope="module")
def tecsas_rw():
    return captured_and_stabilised("tecsas_rw")


def test_tecsas_settles_to_the_momentums_common_rate(tecsas):
    plant, series, law, _ = tecsas
    model, data = plant.model, plant.data
    mujoco.mj_forward(model, data)
    expected = rigid_rate(model, data)
    base = data.xmat[model.body("base").id].reshape(3, 3) @ data.qvel[3:6]
    assert np.linalg.norm(expected) > math.radians(0.1)  # it turns: the target's momentum is the system's
    assert np.linalg.norm(base - expected) < RATE_TOLERANCE
    assert np.linalg.norm(plant.target.angular_velocity - expected) < RATE_TOLERANCE
    assert np.abs(plant.state.joint_rates).max() < 1e-6  # the arm at rest
    after = capture.settled(plant, series, law)
    assert abs(after["rigid_rate_deg_s"] - math.degrees(np.linalg.norm(expected))) < 1e-3


def test_tecsas_rw_brings_the_bus_to_rest_within_the_wheels_limits(tecsas_rw):
    plant, series, law, before = tecsas_rw
    after = capture.settled(plant, series, law)
    rest = after["bus_rest_time_s"]
    assert rest is not None and rest < AFTER - 1.0
    time, rate = np.asarray(series.time), np.asarray(series.base_rate)
    late = time >= plant.latch_time + rest
    assert rate[late].max() < math.radians(capture.BUS_AT_REST)
    assert rate[time <= plant.latch_time].max() > 10 * math.radians(capture.BUS_AT_REST)  # it did turn
    wheels = np.asarray(series.dq)[:, -3:]
    assert np.all(np.abs(wheels) <= plant.robot.velocity_limits[-3:])
    assert np.abs(wheels[-1]).max() > 1.0  # rad/s: the wheels hold the momentum
    assert after["wheel_speed_ratio"] < 1.0
    mujoco.mj_forward(plant.model, plant.data)
    linear, angular = body_momentum(plant.model, plant.data)
    scale = np.linalg.norm(before[1])
    assert np.linalg.norm(angular - before[1]) < MOMENTUM_TOLERANCE * scale
    assert np.linalg.norm(linear - before[0]) < MOMENTUM_TOLERANCE * plant.model.body_subtreemass[0] * 0.01
