"""The predicted present (ff_teleop.prediction) against an independent propagation of the same session.

The truth: the on-board loop (ff_teleop's Controller, expected_link_delay 0.6 s) receiving the operator's
twists 0.6 s after they were sent, integrated every 5 ms (the prediction: 10 ms), and a target tumbling
as a symmetric top in closed form (precession about its angular momentum plus spin about its axis: no
Euler-equation solver). The prediction starts from the truth's telemetry of t = 0.9 s, as the ground
receives it 0.6 s later, and must land on the truth at 1.5 s (the present) and 2.1 s (when a command sent
now arrives): measured 1e-6 m jogging, 3e-5 m tracking, where the delayed telemetry is 1 to 2 cm off."""

import dataclasses
import doctest
import math

import numpy as np
import pinocchio as pin
import pytest

from ff_kinematics import FreeFloatingRobot, TargetSatellite
from ff_kinematics.integrator import integrate
from ff_teleop import Controller, ControllerConfig, Mode, Resolver, prediction
from ff_teleop.prediction import Predictor, SentCommand, Telemetry

ROBOT = FreeFloatingRobot.reference("tecsas")
SATELLITE = TargetSatellite.reference()
Q = np.array([0.392, -0.475, -0.45, 1.43, -1.133, 0.497, -1.728])
BASE = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
DELAY, PERIOD, TRUTH_STEP = 0.6, 0.02, 0.005
SEEN, NOW = 0.9, 1.5  # the telemetry's stamp, and when the ground has it
TOOL_IN_TARGET = SATELLITE.docking_placement * pin.SE3(pin.exp3(np.array([math.pi, 0.0, 0.0])), np.zeros(3))
START = pin.XYZQUATToSE3(ROBOT.ee_pose(Q, BASE)) * TOOL_IN_TARGET.inverse()  # docking frame on the tool
OMEGA_BODY = np.array([0.015, -0.01, math.radians(4.0)])  # tumbling: off the symmetry axis


def test_docstring_examples():
    assert doctest.testmod(prediction).failed == 0


def symmetric_top(t: float) -> tuple[np.ndarray, np.ndarray]:
    """Pose and twist of the target at ``t``: its inertia is axisymmetric (I1 = I2) and its CoM is its
    origin, at rest; R(t) = exp(t L/I1) R0 exp(-t Ω e3) with Ω = ω3 (I3 - I1) / I1 (torque-free top)."""
    inertia = SATELLITE.inertia
    i1, i3 = inertia[0, 0], inertia[2, 2]
    assert inertia[1, 1] == i1 and np.allclose(SATELLITE.com, 0.0)
    momentum = START.rotation @ inertia @ OMEGA_BODY
    spin = OMEGA_BODY[2] * (i3 - i1) / i1
    rotation = pin.exp3(momentum / i1 * t) @ START.rotation @ pin.exp3(np.array([0.0, 0.0, -spin * t]))
    omega = momentum / i1 - spin * rotation[:, 2]
    return pin.SE3ToXYZQUAT(pin.SE3(rotation, START.translation)), np.concatenate((np.zeros(3), omega))


def operator_twists(mode: Mode) -> list[SentCommand]:
    """50 Hz for 3 s: in jog mode 2 cm/s turning in the x-y plane, in tracking a slow correction."""
    commands = []
    for k in range(int(3.0 / PERIOD)):
        s = k * PERIOD
        if mode is Mode.JOG:
            twist = [0.02 * math.cos(0.8 * s), 0.02 * math.sin(0.8 * s), 0.004, 0.0, 0.01, -0.01]
        else:
            twist = [0.004, -0.003 * math.sin(s), 0.0, 0.0, 0.0, 0.005]
        commands.append(SentCommand(s, twist))
    return commands


def truth(mode: Mode, commands: list[SentCommand], until: float) -> dict:
    """The session as the robot lives it, every TRUTH_STEP: {step: (t, q, base, target pose, twist,
    tracking reference before the step)}."""
    controller = Controller(Resolver(ROBOT, target=SATELLITE), ControllerConfig(expected_link_delay=DELAY))
    q, base, states, queue = Q.copy(), BASE.copy(), {}, sorted(commands, key=lambda c: c.sent)
    for k in range(round(until / TRUTH_STEP) + 1):
        t = k * TRUTH_STEP
        while queue and queue[0].sent + DELAY <= t + 1e-12:
            command = queue.pop(0)
            controller.update_command(command.twist, command.frame, command.sent + DELAY, command.sent)
        pose, twist = symmetric_top(t)
        controller.update_joint_positions(q, t)
        controller.update_base_pose(base, t)
        controller.update_target(pose, twist)
        if k == 0:
            controller.set_mode(mode)
        reference = controller.reference.relative_pose if controller.reference_valid else None
        states[k] = (t, q, base, pose, twist, reference)
        result = controller.step(t)
        q, base = integrate(ROBOT, q, base, result.joint_rates, TRUTH_STEP)
    return states


@pytest.fixture(scope="module", params=[Mode.JOG, Mode.TRACK], ids=["jog", "track"])
def session(request):
    mode = request.param
    commands = operator_twists(mode)
    return mode, commands, truth(mode, commands, NOW + DELAY)


def state_at(states: dict, t: float):
    return states[round(t / TRUTH_STEP)]


def test_the_predicted_present_lands_on_the_truth_and_the_delayed_telemetry_does_not(session):
    mode, commands, states = session
    _, q, base, pose, twist, reference = state_at(states, SEEN)
    telemetry = Telemetry(SEEN, q, base, pose, twist)
    predictor = Predictor(
        Resolver(ROBOT, target=SATELLITE), SATELLITE, ControllerConfig(expected_link_delay=DELAY)
    )
    sent_by_now = [c for c in commands if c.sent <= NOW]  # the ground knows what it sent, not more
    path = predictor.predict_at(telemetry, sent_by_now, [NOW, NOW + DELAY], mode=mode, reference=reference)
    np.testing.assert_allclose(  # one propagation through both times, or one to the second: the same
        path[1].ee_pose,
        predictor.predict(telemetry, sent_by_now, NOW + DELAY, mode=mode, reference=reference).ee_pose,
        atol=1e-6,
    )
    for until, predicted in zip((NOW, NOW + DELAY), path, strict=True):
        _, q_true, base_true, pose_true, _, _ = state_at(states, until)
        truth_telemetry = Telemetry(until, q_true, base_true, pose_true, twist)
        position, angle = predictor.error(predicted, truth_telemetry)
        stale_position, _ = predictor.error(
            dataclasses.replace(predicted, ee_pose=ROBOT.ee_pose(q, base)), truth_telemetry
        )
        assert position < 5e-4 and angle < 2e-3, (mode, until, position, angle)
        assert stale_position > 8e-3, (mode, until, stale_position)  # what the delayed telemetry shows
        # The target: Euler's equations integrated, against the top's closed form.
        np.testing.assert_allclose(predicted.target_pose[:3], pose_true[:3], atol=1e-9)
        turn = pin.XYZQUATToSE3(predicted.target_pose).rotation.T @ pin.XYZQUATToSE3(pose_true).rotation
        assert np.linalg.norm(pin.log3(turn)) < 1e-7
        # The chaser's momentum is conserved: its centre of mass has not moved (zero momentum).
        np.testing.assert_allclose(
            ROBOT.center_of_mass(predicted.q, predicted.base_pose), ROBOT.center_of_mass(Q, BASE), atol=1e-9
        )


def test_with_no_command_sent_the_prediction_is_the_idle_loop():
    """No command at all: jogging, the twin halts (COMMAND_STALE) and the arm stays; the target still turns."""
    pose, twist = symmetric_top(0.0)
    predictor = Predictor(Resolver(ROBOT, target=SATELLITE), SATELLITE)
    predicted = predictor.predict(Telemetry(0.0, Q, BASE, pose, twist), [], 1.0)
    assert predicted.status == "COMMAND_STALE" and not np.any(predicted.joint_rates)
    np.testing.assert_array_equal(predicted.q, Q)
    assert np.linalg.norm(predicted.target_pose[3:] - pose[3:]) > 0.01
    for times in ([31.0], [1.0, 0.5], [-0.1]):
        with pytest.raises(ValueError, match="until must be within 0 and 30 s"):
            predictor.predict_at(Telemetry(0.0, Q, BASE, pose, twist), [], times)
