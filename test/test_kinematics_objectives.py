"""Section 2: pseudo-inverse (2), null-space projector (3), the objectives (5), (6), the distance, and
every gradient against central finite differences (the library's gradients are analytic)."""

import numpy as np
import pinocchio as pin
import pytest

from ff_kinematics import (
    FreeFloatingRobot,
    TargetSatellite,
    integrate,
    joint_limit_gradient,
    joint_limit_objective,
    manipulability,
    manipulability_gradient,
    manipulability_weight,
    null_space_projector,
    pseudo_inverse,
    satellite_closest_points,
    satellite_distance,
    satellite_distance_gradient,
    smallest_singular_value_gradient,
)
from ff_kinematics.conventions import se3_to_pose
from ff_kinematics.fast_linalg import gram_cholesky
from ff_kinematics.inverse_kinematics import null_space_basis

ROBOTS = ("tecsas", "tecsas_rw")


@pytest.fixture(scope="module", params=ROBOTS)
def robot(request):
    return FreeFloatingRobot.reference(request.param)


def random_state(robot, rng):
    arm = rng.uniform(0.7 * robot.lower[:7], 0.7 * robot.upper[:7])
    return np.concatenate([arm, rng.uniform(-3, 3, robot.n - 7)]), se3_to_pose(pin.exp6(rng.normal(size=6)))


def central_difference(function, q, step=1e-6):
    return np.array([(function(q + e) - function(q - e)) / (2 * step) for e in np.eye(q.size) * step])


# --------------------------------------------------------------------------- (2), (3) and (5)
def test_pseudo_inverse_and_projector_of_eqs_2_and_3(robot):
    rng = np.random.default_rng(30)
    jacobian = robot.generalized_jacobian(*random_state(robot, rng))
    inverse = pseudo_inverse(jacobian)
    np.testing.assert_allclose(inverse, np.linalg.pinv(jacobian), atol=1e-10)  # full row rank: same thing
    np.testing.assert_allclose(jacobian @ inverse, np.eye(6), atol=1e-12)
    projector = null_space_projector(jacobian)
    np.testing.assert_allclose(jacobian @ projector, 0.0, atol=1e-12)
    np.testing.assert_allclose(projector @ projector, projector, atol=1e-12)
    np.testing.assert_allclose(projector, projector.T, atol=1e-12)
    assert np.linalg.matrix_rank(projector, tol=1e-9) == robot.n - 6
    with pytest.raises(ValueError, match="singular"):
        pseudo_inverse(np.vstack([jacobian[:5], jacobian[4]]))
    with pytest.raises(ValueError, match="no more rows"):
        pseudo_inverse(jacobian.T)


def test_manipulability_is_eq_5_and_invariant_to_world_rotation_and_point(robot):
    rng = np.random.default_rng(31)
    q, base_pose = random_state(robot, rng)
    jacobian = robot.generalized_jacobian(q, base_pose)
    value = manipulability(jacobian)
    assert value == pytest.approx(np.prod(np.linalg.svd(jacobian, compute_uv=False)), rel=1e-10)
    assert value == pytest.approx(np.sqrt(np.linalg.det(jacobian @ jacobian.T)), rel=1e-10)
    turned = se3_to_pose(pin.exp6(rng.normal(size=6)) * pin.XYZQUATToSE3(base_pose))
    assert manipulability(robot.generalized_jacobian(q, turned)) == pytest.approx(value, rel=1e-10)
    shifted = robot.generalized_jacobian(q, base_pose, [0.3, -0.4, 0.2])
    assert not np.allclose(shifted, jacobian)
    assert manipulability(shifted) == pytest.approx(value, rel=1e-10)  # eq. (7) has determinant 1
    assert manipulability(np.zeros((6, 7))) == 0.0
    with pytest.raises(ValueError, match="finite"):
        manipulability(np.full((6, 7), np.nan))


# ------------------------------------------------------------------------------------ gradients
def test_manipulability_gradient_matches_finite_differences(robot):
    rng = np.random.default_rng(32)
    for _ in range(3):
        q, base_pose = random_state(robot, rng)
        value, gradient = manipulability_gradient(robot, q, base_pose)
        assert value == pytest.approx(manipulability(robot.generalized_jacobian(q, base_pose)), rel=1e-10)

        def measure(x, pose=base_pose):
            return manipulability(robot.generalized_jacobian(x, pose))

        numeric = central_difference(measure, q)
        np.testing.assert_allclose(gradient, numeric, atol=1e-7 * np.abs(numeric).max())
        assert np.abs(gradient[:7]).max() > 1e-3 * value


def test_jacobian_gradient_is_the_derivative_contracted(robot):
    """<W, dJ*/dq_k> by Pinocchio's passes contracted as they come, against the derivative tensor
    (itself checked by finite differences below), for every joint and along given directions."""
    rng = np.random.default_rng(35)
    data = robot.create_data()
    for _ in range(3):
        q, base_pose = random_state(robot, rng)
        weight = rng.normal(size=(6, robot.n))
        _, derivative = robot.generalized_jacobian_derivative(q, base_pose)
        expected = np.einsum("kij,ij->k", derivative, weight)
        robot.generalized_jacobian(q, base_pose, data=data)
        np.testing.assert_allclose(robot.generalized_jacobian_gradient(data, weight), expected, atol=1e-12)
        directions = rng.normal(size=(robot.n, 2))
        along = robot.generalized_jacobian_gradient(data, weight, directions)
        np.testing.assert_allclose(along, expected @ directions, atol=1e-12)
        assert not data.velocity.any()  # the scratch rate is left at zero


def test_manipulability_weight_is_dm_dj_and_stays_finite_at_a_singularity():
    rng = np.random.default_rng(36)
    jacobian = rng.normal(size=(6, 7))
    value, weight = manipulability_weight(jacobian)
    numeric = np.zeros_like(jacobian)
    for index in np.ndindex(*jacobian.shape):
        step = np.zeros_like(jacobian)
        step[index] = 1e-6
        numeric[index] = (manipulability(jacobian + step) - manipulability(jacobian - step)) / 2e-6
    np.testing.assert_allclose(weight, numeric, atol=1e-8)
    assert value == pytest.approx(manipulability(jacobian), rel=1e-12)
    # Rank 5: no Cholesky factor; the SVD's weight (finite, nonzero: the way out of the singularity).
    singular = jacobian.copy()
    singular[5] = singular[4]
    value, weight = manipulability_weight(singular)
    assert value == pytest.approx(0.0, abs=1e-12) and np.isfinite(weight).all() and np.abs(weight).max() > 0.1
    # Across the switch from the factor to the SVD (J's extreme singular values 1e4 apart) the weight
    # is continuous: both are dm/dJ.
    left, _, right = np.linalg.svd(jacobian, full_matrices=False)
    for smallest in (1.01e-4, 0.99e-4):
        values = np.array([1.0, 0.9, 0.8, 0.7, 0.6, smallest])
        _, weight = manipulability_weight((left * values) @ right)
        np.testing.assert_allclose(weight, (left * (np.prod(values) / values)) @ right, rtol=1e-7, atol=1e-12)


def test_null_space_basis_is_orthonormal_and_spans_the_null_space():
    rng = np.random.default_rng(37)
    for columns in (6, 7, 8, 10):
        jacobian = rng.normal(size=(6, columns))
        for factor in (None, gram_cholesky(jacobian)[0]):
            basis = null_space_basis(jacobian, factor)
            assert basis.shape == (columns, columns - 6)
            np.testing.assert_allclose(jacobian @ basis, 0.0, atol=1e-12)
            np.testing.assert_allclose(basis.T @ basis, np.eye(columns - 6), atol=1e-12)
            np.testing.assert_allclose(basis @ basis.T, null_space_projector(jacobian), atol=1e-12)


def test_point_velocity_along_is_the_point_jacobian_projected(robot):
    rng = np.random.default_rng(38)
    for joint in (1, robot.last_joint_id):
        q, base_pose = random_state(robot, rng)
        data = robot.evaluate(q, base_pose, robot.create_data())
        point, direction = rng.normal(size=3), rng.normal(size=3)
        expected = direction @ robot.point_jacobian(data, joint, point)[:3]
        np.testing.assert_allclose(
            robot.point_velocity_along(data, joint, point, direction), expected, atol=1e-12
        )


def test_jacobian_derivative_matches_finite_differences(robot):
    rng = np.random.default_rng(33)
    q, base_pose = random_state(robot, rng)
    point = np.array([0.2, -0.1, 0.3])
    jacobian, derivative = robot.generalized_jacobian_derivative(q, base_pose, point)
    np.testing.assert_allclose(jacobian, robot.generalized_jacobian(q, base_pose, point), atol=1e-12)
    numeric = central_difference(lambda x: robot.generalized_jacobian(x, base_pose, point), q)
    np.testing.assert_allclose(derivative, numeric, atol=1e-8 * np.abs(numeric).max())


def test_smallest_singular_value_gradient_matches_finite_differences(robot):
    rng = np.random.default_rng(34)
    q, base_pose = random_state(robot, rng)
    point = robot.last_joint_point

    def smallest(x):
        return np.linalg.svd(robot.generalized_jacobian(x, base_pose, point), compute_uv=False)[-1]

    value, gradient = smallest_singular_value_gradient(robot, q, base_pose, point)
    assert value == pytest.approx(smallest(q), rel=1e-12)
    np.testing.assert_allclose(gradient, central_difference(smallest, q), atol=1e-7)


def test_joint_limit_objective_of_eq_6(robot):
    lower, upper = robot.lower, robot.upper
    bounded = np.isfinite(lower)
    middle = np.zeros(robot.n)
    middle[bounded] = (lower[bounded] + upper[bounded]) / 2
    assert joint_limit_objective(middle, lower, upper) == 0.0
    at_upper = np.where(np.isfinite(upper), upper, 1.0)
    # Each bounded joint at its limit contributes (1/2)^2; continuous joints contribute nothing.
    assert joint_limit_objective(at_upper, lower, upper) == pytest.approx(
        -(7 * 0.25) / (2 * robot.n), rel=1e-12
    )
    rng = np.random.default_rng(35)
    q, _ = random_state(robot, rng)
    value, gradient = joint_limit_gradient(q, lower, upper)
    assert value == joint_limit_objective(q, lower, upper)
    np.testing.assert_allclose(
        gradient, central_difference(lambda x: joint_limit_objective(x, lower, upper), q), atol=1e-9
    )
    np.testing.assert_array_equal(gradient[7:], 0.0)
    with pytest.raises(ValueError, match="lower < upper"):
        joint_limit_objective(q, upper, lower)
    with pytest.raises(ValueError, match="one length"):
        joint_limit_objective(q[:3], lower, upper)


# ------------------------------------------------------------------------------------- distance
def test_satellite_distance_has_the_closed_form_of_a_face_to_cylinder_gap(robot):
    satellite = TargetSatellite.reference()
    rng = np.random.default_rng(36)
    base = pin.exp6(rng.normal(size=6))
    half_x = 0.9  # the bus is 1.8 m deep along base x; the target's radius is 0.7 m
    for gap in (0.5, 1.3):
        target = base * pin.SE3(np.eye(3), np.array([half_x + 0.7 + gap, 0.0, 0.0]))
        q = np.zeros(robot.n)
        distance = satellite_distance(robot, q, se3_to_pose(base), satellite, se3_to_pose(target))
        assert distance == pytest.approx(gap, abs=1e-7)
        closest = satellite_closest_points(robot, q, se3_to_pose(base), satellite, se3_to_pose(target))
        assert closest.chaser_body == "root_joint"
        np.testing.assert_allclose(closest.normal, base.rotation[:, 0], atol=1e-6)
        # The stretched arm reaches 2.6 m out of the face and runs through the target.
        with_arm = satellite_closest_points(robot, q, se3_to_pose(base), satellite, se3_to_pose(target), True)
        assert with_arm.distance < 0 and with_arm.chaser_body.startswith("joint")


def test_satellite_distance_gradient_is_the_rate_under_the_base_reaction(robot):
    satellite = TargetSatellite.reference()
    rng = np.random.default_rng(37)
    base_pose = se3_to_pose(pin.exp6(rng.normal(size=6)))
    target_pose = se3_to_pose(
        pin.XYZQUATToSE3(base_pose) * pin.exp6(np.array([2.2, 1.7, 1.3, 0.4, -0.7, 0.3]))
    )
    q, _ = random_state(robot, rng)
    value, gradient = satellite_distance_gradient(robot, q, base_pose, satellite, target_pose)
    assert value == pytest.approx(satellite_distance(robot, q, base_pose, satellite, target_pose), abs=1e-12)
    assert 0.3 < value < 3.0
    step = 1e-3
    numeric = []
    for rate in np.eye(robot.n):  # unit joint rate k for ±step seconds, the base reacting, the target still
        ahead = satellite_distance(robot, *integrate(robot, q, base_pose, rate, step), satellite, target_pose)
        behind = satellite_distance(
            robot, *integrate(robot, q, base_pose, rate, -step), satellite, target_pose
        )
        numeric.append((ahead - behind) / (2 * step))
    np.testing.assert_allclose(gradient, numeric, atol=1e-7)
    assert np.abs(gradient[:7]).max() > 1e-3


def test_distance_is_robust_over_random_poses():
    """GJK at a very tight tolerance returned wrong distances (off by up to 0.3 m) on ~0.3 % of random
    box-cylinder poses; the library's distance must agree with coal's default request on all of them."""
    import coal
    import pinocchio as pin

    from ff_kinematics import satellite_closest_points

    robot, target = FreeFloatingRobot.reference("tecsas"), TargetSatellite.reference()
    rng = np.random.default_rng(1)
    (box, _, _), *_ = robot.chaser_geometry(robot.evaluate(np.zeros(robot.n), [0, 0, 0, 0, 0, 0, 1]))
    default = coal.DistanceRequest()
    for _ in range(1500):
        q = rng.uniform(robot.lower, robot.upper)
        rotation = pin.exp3(rng.normal(size=3))
        target_pose = np.concatenate(
            [rng.normal(size=3) * 1.5 + [2.5, 0.0, 0.0], pin.Quaternion(rotation).coeffs()]
        )
        closest = satellite_closest_points(robot, q, [0, 0, 0, 0, 0, 0, 1.0], target, target_pose)
        target_placement = pin.XYZQUATToSE3(target_pose)
        expected = min(
            coal.distance(box, coal.Transform3s(np.eye(3), np.zeros(3)), shape,
                          coal.Transform3s((target_placement * placement).rotation, (target_placement * placement).translation),
                          default, coal.DistanceResult())
            for shape, placement in target.collision_geometries
        )  # fmt: skip
        assert closest.distance == pytest.approx(expected, abs=1e-5)
        assert np.isfinite(closest.chaser_point).all() and np.isfinite(closest.normal).all()
