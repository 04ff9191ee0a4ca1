"""Motion: J* against the integrator's finite differences, conservation over a long run, the tumbling target.

Momentum is recomputed with Pinocchio's centroidal momentum from velocities obtained by differencing the
integrated states, not from the constraint solve the integrator uses.
"""

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp

from ff_kinematics import FreeFloatingRobot, TargetSatellite, TumblingTarget, integrate
from ff_kinematics.conventions import se3_to_pose

ROBOTS = ("tecsas", "tecsas_rw")
DEG = np.pi / 180.0


@pytest.fixture(scope="module", params=ROBOTS)
def robot(request):
    return FreeFloatingRobot.reference(request.param)


def random_state(robot, rng):
    q = np.concatenate(
        [rng.uniform(0.7 * robot.lower[:7], 0.7 * robot.upper[:7]), rng.uniform(-3, 3, robot.n - 7)]
    )
    return q, se3_to_pose(pin.exp6(rng.normal(size=6)))


def point_motion(robot, q, base_pose, qdot, dt, point, momentum=None):
    """Central difference of the world position of ``point`` (ee coordinates) and of the ee attitude."""
    after = pin.XYZQUATToSE3(robot.ee_pose(*integrate(robot, q, base_pose, qdot, dt, momentum)))
    before = pin.XYZQUATToSE3(robot.ee_pose(*integrate(robot, q, base_pose, qdot, -dt, momentum)))
    linear = (after.act(point) - before.act(point)) / (2 * dt)
    angular = pin.log3(after.rotation @ before.rotation.T) / (2 * dt)
    return np.concatenate([linear, angular])


def test_generalized_jacobian_predicts_the_integrated_motion(robot):
    rng = np.random.default_rng(20)
    for point in (np.zeros(3), np.array([0.1, -0.2, 0.3])):
        q, base_pose = random_state(robot, rng)
        qdot = rng.uniform(-1, 1, robot.n) * robot.velocity_limits
        predicted = robot.generalized_jacobian(q, base_pose, point) @ qdot
        measured = point_motion(robot, q, base_pose, qdot, 1e-3, point)
        np.testing.assert_allclose(measured, predicted, atol=1e-9 * np.abs(predicted).max())
        # The base is not held: the same rates with the base fixed move the tool differently.
        data = robot.model.createData()
        fixed = pin.computeFrameJacobian(
            robot.model, data, robot.full_configuration(q, base_pose), robot.model.getFrameId("ee"),
            pin.ReferenceFrame.LOCAL_WORLD_ALIGNED,
        )[3:, 6:]  # fmt: skip
        assert np.abs(fixed @ qdot - predicted[3:]).max() > 1e-3 * np.abs(predicted[3:]).max()


def test_drift_twist_adds_the_motion_due_to_momentum(robot):
    rng = np.random.default_rng(21)
    q, base_pose = random_state(robot, rng)
    qdot = rng.uniform(-1, 1, robot.n) * robot.velocity_limits
    momentum = rng.normal(size=6) * 5.0
    point = np.array([0.0, 0.05, 0.1])
    drift = robot.drift_twist(q, base_pose, momentum, point)
    predicted = robot.generalized_jacobian(q, base_pose, point) @ qdot + drift
    measured = point_motion(robot, q, base_pose, qdot, 1e-3, point, momentum)
    np.testing.assert_allclose(measured, predicted, atol=1e-8 * np.abs(predicted).max())
    assert np.abs(drift).max() > 1e-3
    base_twist = robot.base_twist(q, base_pose, qdot, momentum)
    np.testing.assert_allclose(robot.momentum(q, base_pose, qdot, base_twist), momentum, atol=1e-11)


def test_sixty_seconds_of_random_motion_keep_the_centre_of_mass_and_zero_momentum(robot):
    rng = np.random.default_rng(22)
    q, base_pose = random_state(robot, rng)
    dt, steps = 0.01, 6000
    amplitude = np.where(np.arange(robot.n) < 7, 5.0 * DEG, 2.0)  # arm 5 deg/s, wheels 2 rad/s
    periods, phases = rng.uniform(8.0, 30.0, robot.n), rng.uniform(0, 2 * np.pi, robot.n)
    model, data = robot.model, robot.model.createData()
    start_com = pin.centerOfMass(model, data, robot.full_configuration(q, base_pose)).copy()
    largest_drift = largest_momentum = momentum_scale = 0.0
    start_attitude = pin.XYZQUATToSE3(base_pose).rotation
    for step in range(steps):
        qdot = amplitude * np.sin(2 * np.pi * step * dt / periods + phases)
        if step % 10 == 0:
            # Velocity by a central difference of the integrated motion over ±1e-4 s, momentum by Pinocchio.
            plus = robot.full_configuration(*integrate(robot, q, base_pose, qdot, 1e-4))
            minus = robot.full_configuration(*integrate(robot, q, base_pose, qdot, -1e-4))
            velocity = pin.difference(model, minus, plus) / 2e-4
            now = robot.full_configuration(q, base_pose)
            momentum = pin.computeCentroidalMomentum(model, data, now, velocity).vector
            pin.computeCentroidalMap(model, data, now)
            momentum_scale = max(momentum_scale, np.abs(data.Ag[:, 6:] @ velocity[6:]).max())
            largest_momentum = max(largest_momentum, np.abs(momentum).max())
            com = pin.centerOfMass(model, data, now)
            largest_drift = max(largest_drift, np.linalg.norm(com - start_com))
        q, base_pose = integrate(robot, q, base_pose, qdot, dt)
    assert largest_drift < 1e-9, f"CoM drifted {largest_drift:.3g} m"
    assert largest_momentum < 1e-9 * momentum_scale, (
        f"momentum {largest_momentum:.3g} of {momentum_scale:.3g}"
    )
    # The motion was not trivial: the base turned by more than a degree.
    turned = np.linalg.norm(pin.log3(start_attitude.T @ pin.XYZQUATToSE3(base_pose).rotation))
    assert turned > 1.0 * DEG


def test_nonzero_momentum_moves_the_centre_of_mass_uniformly():
    robot = FreeFloatingRobot.reference("tecsas")
    rng = np.random.default_rng(23)
    q, base_pose = random_state(robot, rng)
    momentum = np.array([8.0, -4.0, 2.0, 3.0, -1.0, 5.0])
    start = robot.center_of_mass(q, base_pose)
    for step in range(500):
        qdot = 5 * DEG * np.sin(0.05 * step + np.arange(robot.n))
        q, base_pose = integrate(robot, q, base_pose, qdot, 0.02, momentum)
    expected = start + momentum[:3] / robot.total_mass * 10.0
    np.testing.assert_allclose(robot.center_of_mass(q, base_pose), expected, atol=1e-9)


@pytest.mark.parametrize(("method", "order"), [("rk4", 4), ("midpoint", 2), ("euler", 1)])
def test_integrators_converge_at_their_order(method, order):
    robot = FreeFloatingRobot.reference("tecsas")
    rng = np.random.default_rng(24)
    q, base_pose = random_state(robot, rng)
    qdot = rng.uniform(-1, 1, robot.n) * 0.5  # fast, so that the error is far above rounding

    def final_pose(steps, scheme):
        joints, pose = q, base_pose
        for _ in range(steps):
            joints, pose = integrate(robot, joints, pose, qdot, 1.0 / steps, method=scheme)
        return pin.XYZQUATToSE3(pose)

    reference = final_pose(512, "rk4")
    errors = [
        np.linalg.norm(pin.log6(final_pose(steps, method).actInv(reference)).vector) for steps in (16, 32)
    ]
    # RK4 on the group needs both dexp^-1 brackets: with one it is third order here, with none second.
    assert errors[0] / errors[1] == pytest.approx(2**order, rel=0.15)


@pytest.mark.parametrize("method", ["rk4", "midpoint", "euler"])
def test_a_step_from_data_evaluated_at_its_start_is_the_step_from_fresh_data(robot, method):
    """integrate's first stage reuses the centroidal map a resolver cycle left in the data at the start
    (ff_planner's tracking step): the step is the one from fresh scratch data, to rounding; data last
    evaluated at another state is not reused (its A_b and A_q would move the base otherwise)."""
    rng = np.random.default_rng(31)
    q, base_pose = random_state(robot, rng)
    qdot = rng.uniform(-0.1, 0.1, robot.n)
    fresh = integrate(robot, q, base_pose, qdot, 0.2, method=method, data=robot.create_data())
    at_start, elsewhere = robot.create_data(), robot.create_data()
    robot.generalized_jacobian(q, base_pose, data=at_start)  # J*: A_g and A_b's factor at the start
    robot.generalized_jacobian(*random_state(robot, rng), data=elsewhere)
    for data in (at_start, elsewhere):
        q_next, pose_next = integrate(robot, q, base_pose, qdot, 0.2, method=method, data=data)
        np.testing.assert_array_equal(q_next, fresh[0])
        np.testing.assert_allclose(pose_next, fresh[1], rtol=0.0, atol=1e-14)


# ------------------------------------------------------------------------------------------- target
def general_target(rng):
    moments = np.array([60.0, 85.0, 110.0])
    rotation = pin.exp3(rng.normal(size=3))
    return TargetSatellite(
        mass=300.0, com=[0.05, -0.02, 0.1], inertia=rotation @ np.diag(moments) @ rotation.T
    )


def test_a_general_tumble_conserves_angular_momentum_and_energy_and_matches_an_independent_solver():
    rng = np.random.default_rng(25)
    satellite = general_target(rng)
    pose = se3_to_pose(pin.exp6(rng.normal(size=6)))
    omega = np.array([0.05, -0.2, 0.12])
    target = TumblingTarget(satellite, pose, omega, linear_velocity=[0.01, 0.0, -0.02])
    momentum, energy = target.angular_momentum(), target.kinetic_energy()
    target.step(120.0)
    np.testing.assert_allclose(
        target.angular_momentum(), momentum, rtol=0, atol=1e-9 * np.linalg.norm(momentum)
    )
    assert target.kinetic_energy() == pytest.approx(energy, rel=1e-9)
    assert np.linalg.norm(target.angular_velocity - omega) > 1e-2  # a real tumble: omega wanders

    # Independent: the 12-state ODE R' = S(w_world) R, I_world w' = -w x I_world w integrated by scipy.
    start = pin.XYZQUATToSE3(pose)
    inertia_body = satellite.inertia

    def ode(_t, state):
        rotation, w = state[:9].reshape(3, 3), state[9:]
        inertia = rotation @ inertia_body @ rotation.T
        w_dot = np.linalg.solve(inertia, -np.cross(w, inertia @ w))
        return np.concatenate([(pin.skew(w) @ rotation).ravel(), w_dot])

    solution = solve_ivp(
        ode, (0, 120.0), np.concatenate([start.rotation.ravel(), omega]), rtol=1e-12, atol=1e-12
    )
    rotation = solution.y[:9, -1].reshape(3, 3)
    np.testing.assert_allclose(target.angular_velocity, solution.y[9:, -1], atol=1e-8)
    np.testing.assert_allclose(pin.XYZQUATToSE3(target.pose()).rotation, rotation, atol=1e-8)
    expected_com = start.act(satellite.com) + 120.0 * np.array([0.01, 0.0, -0.02])
    np.testing.assert_allclose(target.center_of_mass(), expected_com, atol=1e-12)


def test_uniform_spin_is_the_closed_form_docking_circle():
    satellite = TargetSatellite.reference()
    pose = np.array([3.5, 0.8, 0.2, *pin.Quaternion(pin.exp3(np.array([0.3, -0.2, 0.5]))).coeffs()])
    rate = 4.0 * DEG
    target = TumblingTarget.uniform_spin(satellite, pose, rate)
    start = pin.XYZQUATToSE3(pose)
    axis = start.rotation[:, 2]
    centre = start.act(satellite.com)
    docking_start = pin.XYZQUATToSE3(target.docking_pose()).translation
    radius = np.linalg.norm(np.cross(axis, docking_start - centre))
    assert radius == pytest.approx(0.4, abs=1e-12)  # the paper's 0.4 m circle
    for t in (10.0, 45.0, 90.0):
        target.step(t - target.time)
        turn = pin.exp3(axis * rate * t)
        np.testing.assert_allclose(
            target.docking_pose()[:3], centre + turn @ (docking_start - centre), atol=1e-10
        )
        np.testing.assert_allclose(
            pin.XYZQUATToSE3(target.pose()).rotation, turn @ start.rotation, atol=1e-10
        )
        speed = np.linalg.norm(target.docking_twist()[:3])
        assert speed == pytest.approx(0.4 * rate, rel=1e-10)


def test_docking_twist_is_the_derivative_of_the_docking_pose():
    rng = np.random.default_rng(26)
    satellite = TargetSatellite.reference()
    target = TumblingTarget(
        satellite, se3_to_pose(pin.exp6(rng.normal(size=6))), [0.02, -0.05, 0.07], [0.01, 0, 0]
    )
    target.step(3.0)
    twist, origin_twist = target.docking_twist(), target.twist()
    before, after = target.copy(), target.copy()
    before.step(-1e-4)
    after.step(1e-4)
    p0, p1 = pin.XYZQUATToSE3(before.docking_pose()), pin.XYZQUATToSE3(after.docking_pose())
    np.testing.assert_allclose((p1.translation - p0.translation) / 2e-4, twist[:3], atol=1e-10)
    np.testing.assert_allclose(pin.log3(p1.rotation @ p0.rotation.T) / 2e-4, twist[3:], atol=1e-10)
    o0, o1 = pin.XYZQUATToSE3(before.pose()), pin.XYZQUATToSE3(after.pose())
    np.testing.assert_allclose((o1.translation - o0.translation) / 2e-4, origin_twist[:3], atol=1e-10)


def test_target_inputs_are_checked():
    satellite = TargetSatellite.reference()
    with pytest.raises(ValueError, match="not a principal axis"):
        TumblingTarget.uniform_spin(satellite, [0, 0, 0, 0, 0, 0, 1], 0.1, axis=[1, 0, 1])
    with pytest.raises(ValueError, match="triangle"):
        TargetSatellite(mass=1.0, com=np.zeros(3), inertia=np.diag([1.0, 1.0, 5.0]))
    target = TumblingTarget(satellite, [0, 0, 0, 0, 0, 0, 1], [0, 0, 0.1])
    before = target.pose()
    with pytest.raises(ValueError, match="dt"):
        target.step(float("nan"))
    np.testing.assert_array_equal(target.pose(), before)
    with pytest.raises(ValueError, match="quaternion"):
        TumblingTarget(satellite, [0, 0, 0, 0, 0, 0, 2], [0, 0, 0.1])
