"""Closed-loop correction (13) and the references it tracks: checked against closed forms, scipy's
rotations, Pinocchio-free finite differences and ff_kinematics' own tumbling target."""

import math

import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial.transform import Rotation

from ff_kinematics import FreeFloatingRobot, TargetSatellite, TumblingTarget, integrate
from ff_teleop import (
    IDENTITY_POSE,
    RelativeReference,
    Resolver,
    ResolverConfig,
    Status,
    closed_loop_twist,
    compose_motion,
    docking_frame,
    orientation_error_angle,
    pose_error,
    quaternion_error,
    rotate_twist,
    tracking_gain,
)

RNG = np.random.default_rng(20240613)
SET1 = np.array([1.119, -1.421, -0.873, 2.307, 0.511, 2.714, -0.466])  # Figure 4, set 1
BASE = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])


@pytest.fixture(scope="module")
def robot():
    return FreeFloatingRobot.reference("tecsas")


def random_quaternions(count):
    return Rotation.random(count, random_state=RNG.integers(1 << 31)).as_quat()  # (x, y, z, w)


def measured_twist(pose_before, pose_after, dt):
    """Twist (world axes) from two poses by central differences: Δp/dt and log(R₁ R₀ᵀ)/dt."""
    linear = (pose_after[:3] - pose_before[:3]) / dt
    rotation = Rotation.from_quat(pose_after[3:]) * Rotation.from_quat(pose_before[3:]).inv()
    return np.concatenate((linear, rotation.as_rotvec() / dt))


# ------------------------------------------------------------------------------- orientation error
def test_quaternion_error_matches_rotation_vector_of_error_rotation():
    for desired, actual in zip(random_quaternions(200), random_quaternions(200), strict=True):
        # Independent: the error rotation R_d R_aᵀ (world axes) as a rotation vector θ a.
        rotvec = (Rotation.from_quat(desired) * Rotation.from_quat(actual).inv()).as_rotvec()
        angle = np.linalg.norm(rotvec)
        expected = 2.0 * math.sin(angle / 2.0) * rotvec / angle
        np.testing.assert_allclose(quaternion_error(desired, actual), expected, atol=1e-12)
        assert orientation_error_angle(quaternion_error(desired, actual)) == pytest.approx(angle, abs=1e-7)


def test_quaternion_error_is_the_same_for_q_and_minus_q():
    for desired, actual in zip(random_quaternions(100), random_quaternions(100), strict=True):
        reference = quaternion_error(desired, actual)
        for sign_d, sign_a in ((-1, 1), (1, -1), (-1, -1)):
            np.testing.assert_allclose(
                quaternion_error(sign_d * desired, sign_a * actual), reference, atol=1e-12
            )


def test_quaternion_error_vanishes_only_at_the_same_rotation():
    q = random_quaternions(1)[0]
    assert np.allclose(quaternion_error(q, q), 0.0) and np.allclose(quaternion_error(q, -q), 0.0)
    nudged = (Rotation.from_rotvec([0.0, 1e-4, 0.0]) * Rotation.from_quat(q)).as_quat()
    np.testing.assert_allclose(quaternion_error(nudged, q), [0.0, 1e-4, 0.0], atol=1e-11)


def test_pose_error_stacks_position_difference_and_orientation_error():
    desired = np.concatenate(([1.0, 2.0, 3.0], random_quaternions(1)[0]))
    actual = np.concatenate(([0.5, 2.5, 2.0], random_quaternions(1)[0]))
    error = pose_error(desired, actual)
    np.testing.assert_allclose(error[:3], [0.5, -0.5, 1.0])
    np.testing.assert_allclose(error[3:], quaternion_error(desired[3:], actual[3:]))


# ------------------------------------------------------------------------------------- the gain
def test_tracking_gain_accepts_positive_definite_forms():
    assert tracking_gain(2.0).tolist() == [2.0] * 6
    assert tracking_gain([1, 2, 3, 4, 5, 6]).shape == (6,)
    skewed = np.eye(6) + 0.5 * (np.eye(6, k=1) - np.eye(6, k=-1))  # not symmetric, symmetric part E
    np.testing.assert_array_equal(tracking_gain(skewed), skewed)
    error = RNG.normal(size=6)
    np.testing.assert_allclose(
        closed_loop_twist(np.ones(6), error, tracking_gain(skewed)), 1.0 + skewed @ error
    )


@pytest.mark.parametrize(
    "gain",
    [
        0.0,
        -1.0,
        [1, 1, 1, 1, 1, 0],
        [1, 1, 1, 1, 1, np.nan],
        np.diag([1, 1, 1, 1, 1, -0.1]),
        np.ones((6, 6)),
        np.eye(3),
    ],
)
def test_tracking_gain_rejects_what_is_not_positive_definite(gain):
    with pytest.raises(ValueError, match="tracking gain"):
        tracking_gain(gain)


# ---------------------------------------------------------------------- (13) decays the error
def test_closed_loop_decays_like_the_closed_form_for_a_static_reference():
    """Integrate ṗ = v, Ṙ = [ω]R with v_E from (13): |e_p| = e^{-kt}|e_p(0)| and, for the quaternion
    error 2 sin(θ/2) a, θ̇ = −2k sin(θ/2), i.e. tan(θ/4) = tan(θ₀/4) e^{-kt}."""
    k, dt, steps = 1.5, 1e-3, 2000
    gain = tracking_gain(k)
    desired = np.concatenate(([0.3, -0.2, 0.1], Rotation.from_rotvec([0.0, 0.0, 2.5]).as_quat()))
    pose = IDENTITY_POSE.copy()
    e0 = pose_error(desired, pose)
    theta0 = orientation_error_angle(e0[3:])
    for step in range(1, steps + 1):
        twist = closed_loop_twist(np.zeros(6), pose_error(desired, pose), gain)
        # Exact step for constant twist over dt (midpoint for the error decay would be no better).
        pose[:3] += twist[:3] * dt
        pose[3:] = (Rotation.from_rotvec(twist[3:] * dt) * Rotation.from_quat(pose[3:])).as_quat()
        if step % 500 == 0:
            t = step * dt
            error = pose_error(desired, pose)
            # Explicit Euler of ė = −k e: (1 − k dt)^n instead of e^{-kt}; 1e-3 relative at these steps.
            assert np.linalg.norm(error[:3]) == pytest.approx(
                np.linalg.norm(e0[:3]) * math.exp(-k * t), rel=3e-3
            )
            theta = 4.0 * math.atan(math.tan(theta0 / 4.0) * math.exp(-k * t))
            assert orientation_error_angle(error[3:]) == pytest.approx(theta, rel=3e-3)
            # The error keeps its direction (straight-line decay, rotation about a fixed axis).
            np.testing.assert_allclose(
                error[:3] / np.linalg.norm(error[:3]), e0[:3] / np.linalg.norm(e0[:3]), atol=1e-9
            )


def test_resolver_tracking_on_the_robot_decays_at_rate_k(robot):
    """The same through the robot: (13) → resolver (3) → momentum-conserving integrator.

    Joint rates are held over each step (the velocity-controller convention), so the loop is the
    sampled one: e_{n+1} = (1 − k dt) e_n for position, θ_{n+1} = θ_n − 2k dt sin(θ_n/2).
    """
    k, dt = 1.0, 0.01
    resolver = Resolver(robot, ResolverConfig())
    start = robot.ee_pose(SET1, BASE)
    desired = start.copy()
    desired[:3] += [0.02, -0.01, 0.015]
    desired[3:] = (Rotation.from_rotvec([0.03, 0.02, -0.04]) * Rotation.from_quat(start[3:])).as_quat()
    e0 = pose_error(desired, start)
    theta = orientation_error_angle(e0[3:])
    q, base = SET1.copy(), BASE.copy()
    for step in range(1, 301):
        result = resolver.track(q, base, desired, np.zeros(6), tracking_gain(k))
        assert result.status == Status.NO_WARNING, result.text
        q, base = integrate(robot, q, base, result.joint_rates, dt)
        theta -= 2.0 * k * dt * math.sin(theta / 2.0)
        if step % 100 == 0:
            error = pose_error(desired, robot.ee_pose(q, base))
            assert np.linalg.norm(error[:3]) == pytest.approx(
                np.linalg.norm(e0[:3]) * (1 - k * dt) ** step, rel=2e-3
            )
            assert orientation_error_angle(error[3:]) == pytest.approx(theta, rel=2e-3)
            # ... and close to the continuous-time rate: exp(−k t) within the (k dt)² n discretisation.
            assert np.linalg.norm(error[:3]) / np.linalg.norm(e0[:3]) == pytest.approx(
                math.exp(-k * step * dt), rel=0.02
            )
    assert result.position_error == pytest.approx(np.linalg.norm(e0[:3]) * (1 - k * dt) ** 299, rel=0.01)


def test_track_rejects_a_nan_desired_pose_with_zero_rates(robot):
    desired = robot.ee_pose(SET1, BASE)
    desired[4] = np.nan
    result = Resolver(robot).track(SET1, BASE, desired, np.zeros(6), tracking_gain(1.0))
    assert result.status == Status.INVALID_COMMAND and "desired_pose" in result.detail
    assert not result.joint_rates.any()


# -------------------------------------------------------------------------- moving references
def tumbling_target(rate_deg=4.0):
    pose = np.concatenate(([2.0, 0.3, -0.4], Rotation.from_rotvec([0.3, -0.2, 0.5]).as_quat()))
    return TumblingTarget(
        TargetSatellite.reference(), pose, np.radians(rate_deg) * np.array([0.2, -0.3, 0.93])
    )


def test_docking_frame_agrees_with_ff_kinematics_target():
    target = tumbling_target()
    satellite = target.satellite
    offset = satellite.docking_offset
    for _ in range(3):
        pose, twist = docking_frame(target.pose(), target.twist(), offset[:3], offset[3:])
        np.testing.assert_allclose(pose[:3], target.docking_pose()[:3], atol=1e-12)
        assert abs(float(pose[3:] @ target.docking_pose()[3:])) == pytest.approx(1.0, abs=1e-12)
        np.testing.assert_allclose(twist, target.docking_twist(), atol=1e-12)
        target.step(7.0)


def test_docking_frame_twist_is_the_derivative_of_its_pose():
    """Finite differences of the target's own integration, with a desired relative orientation."""
    target = tumbling_target(rate_deg=25.0)
    offset, orientation = np.array([0.4, 0.1, 0.65]), Rotation.from_rotvec([0.0, 2.0, 0.3]).as_quat()
    h = 1e-3
    before, after = target.copy(), target.copy()
    before.step(-h)
    after.step(h)
    _, twist = docking_frame(target.pose(), target.twist(), offset, orientation)
    pose_before, _ = docking_frame(before.pose(), before.twist(), offset, orientation)
    pose_after, _ = docking_frame(after.pose(), after.twist(), offset, orientation)
    np.testing.assert_allclose(measured_twist(pose_before, pose_after, 2 * h), twist, atol=1e-8)
    # The desired orientation relative to the target is what was asked for.
    pose, _ = docking_frame(target.pose(), target.twist(), offset, orientation)
    relative = Rotation.from_quat(target.pose()[3:]).inv() * Rotation.from_quat(pose[3:])
    assert (relative * Rotation.from_quat(orientation).inv()).magnitude() < 1e-12


def test_relative_reference_follows_moving_frame_and_operator_twist():
    """Desired pose/twist of the reference: the returned twist is the derivative of the returned pose."""
    target = tumbling_target(rate_deg=10.0)
    offset = target.satellite.docking_offset
    dt = 1e-3
    operator_twist = np.array([0.01, -0.02, 0.005, 0.02, 0.0, -0.03])  # docking-frame axes
    reference = RelativeReference()
    poses, twists = [], []
    for _ in range(3):
        frame_pose, frame_twist = docking_frame(target.pose(), target.twist(), offset[:3], offset[3:])
        pose, twist = reference.step(frame_pose, frame_twist, operator_twist, dt)
        poses.append(pose)
        twists.append(twist)
        target.step(dt)
    np.testing.assert_allclose(measured_twist(poses[0], poses[2], 2 * dt), twists[1], atol=1e-6)
    # In the docking frame, the reference moved by the operator's twist (its axes), nothing else.
    np.testing.assert_allclose(reference.relative_pose[:3], 3 * dt * operator_twist[:3], atol=1e-12)
    angle = Rotation.from_quat(reference.relative_pose[3:]).as_rotvec()
    np.testing.assert_allclose(angle, 3 * dt * operator_twist[3:], atol=1e-12)


def test_relative_reference_resync_puts_the_reference_on_the_end_effector():
    frame = np.concatenate(([1.0, -2.0, 0.5], random_quaternions(1)[0]))
    ee = np.concatenate(([0.2, 0.4, -0.3], random_quaternions(1)[0]))
    reference = RelativeReference()
    reference.resync(ee, frame)
    pose, twist = reference.step(frame, np.zeros(6), np.zeros(6), 0.01)
    np.testing.assert_allclose(pose[:3], ee[:3], atol=1e-12)
    assert abs(float(pose[3:] @ ee[3:])) == pytest.approx(1.0, abs=1e-12)
    assert not twist.any()


def test_compose_motion_rigid_transfer_against_finite_differences():
    """A frame spinning and translating; a child fixed in it moves as v + ω × r, eq. (7)."""
    frame_twist = np.array([0.1, -0.2, 0.3, 0.4, -0.5, 0.6])
    child = np.concatenate(([0.5, 0.2, -0.1], random_quaternions(1)[0]))

    def frame_at(t):
        rotation = Rotation.from_rotvec(frame_twist[3:] * t)
        return np.concatenate((frame_twist[:3] * t, rotation.as_quat()))

    h = 1e-5
    _, twist = compose_motion(frame_at(0.0), frame_twist, child, np.zeros(6))
    before, _ = compose_motion(frame_at(-h), frame_twist, child, np.zeros(6))
    after, _ = compose_motion(frame_at(h), frame_twist, child, np.zeros(6))
    np.testing.assert_allclose(measured_twist(before, after, 2 * h), twist, atol=1e-8)


def test_rotate_twist_expresses_an_ee_frame_command_in_world_axes():
    quaternion = Rotation.from_rotvec([0.0, 0.0, math.pi / 2]).as_quat()
    world = rotate_twist(np.array([1.0, 0.0, 0.0, 0.0, 2.0, 0.0]), quaternion)
    np.testing.assert_allclose(world, [0.0, 1.0, 0.0, -2.0, 0.0, 0.0], atol=1e-12)


def test_tracking_the_docking_point_of_the_spinning_target(robot):
    """Section 5.2's scenario: the target spins at 4 deg/s, the docking point (0.4 m off its axis) moves
    on a circle, the tool keeps a constant orientation relative to the target, the operator is idle.

    The start (found by a coarse random search; the planner's job is to find good ones) has the tool
    on the docking point, pointing into the target. Until a limit first acts the tool stays on the
    docking frame within 1 mm and 1 mrad, measured against Pinocchio's composition of the target's
    own pose, not ff_teleop's; afterwards the resolver says why.
    """
    satellite = TargetSatellite.reference()
    q = np.array([0.392, -0.475, -0.45, 1.43, -1.133, 0.497, -1.728])
    base = BASE.copy()
    tool_in_target = satellite.docking_placement * pin.SE3(
        pin.exp3(np.array([math.pi, 0.0, 0.0])), np.zeros(3)
    )
    start_target = pin.XYZQUATToSE3(robot.ee_pose(q, base)) * tool_in_target.inverse()
    target = TumblingTarget.uniform_spin(satellite, pin.SE3ToXYZQUAT(start_target), math.radians(4.0))
    relative = pin.SE3ToXYZQUAT(tool_in_target)
    resolver, reference, gain, dt = (
        Resolver(robot, ResolverConfig(), satellite),
        RelativeReference(),
        tracking_gain(2.0),
        0.1,
    )
    first_limit = None
    for step in range(400):
        frame_pose, frame_twist = docking_frame(target.pose(), target.twist(), relative[:3], relative[3:])
        desired_pose, desired_twist = reference.step(frame_pose, frame_twist, np.zeros(6), dt)
        result = resolver.track(q, base, desired_pose, desired_twist, gain, target.pose())
        assert np.isfinite(result.joint_rates).all() and result.status != Status.INVALID_COMMAND
        if result.status != Status.NO_WARNING:
            first_limit = (step * dt, result)
            break
        expected = pin.XYZQUATToSE3(target.pose()) * tool_in_target
        actual = pin.XYZQUATToSE3(robot.ee_pose(q, base))
        assert np.linalg.norm(actual.translation - expected.translation) < 1e-3
        assert np.linalg.norm(pin.log3(actual.rotation.T @ expected.rotation)) < 1e-3
        assert result.min_distance > 0.5
        q, base = integrate(robot, q, base, result.joint_rates, dt)
        target.step(dt)
    assert first_limit is not None, "a limit should act within 40 s (about 160 deg of arc)"
    seconds, result = first_limit
    assert seconds >= 10.0, f"tracking stopped after {seconds} s: {result.text}"
    assert result.status in (Status.JOINT_RATE_SCALED, Status.JOINT_BOUND, Status.DECELERATE_FOR_SINGULARITY)
