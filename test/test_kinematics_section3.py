"""Section 3: the singularities of J* do not depend on the last link's inertial parameters nor on q_n.

A singular configuration is found by root-finding (Gauss-Newton on the part of J* that must vanish for a
rank drop), checked by an SVD, and then the last link is changed: the rank stays, the singular values move.
Changing another link breaks the singularity, so the check can fail. The grasped system keeps the set.
"""

import numpy as np
import pinocchio as pin
import pytest

from ff_kinematics import (
    RANK_RTOL,
    FreeFloatingRobot,
    TargetSatellite,
    attach_target,
    jacobian_rank,
    last_link_rank_invariance,
)
from ff_kinematics.conventions import se3_to_pose

ROBOTS = ("tecsas", "tecsas_rw")
BASE_POSE = se3_to_pose(pin.exp6(np.array([0.3, -0.2, 0.1, 0.2, 0.5, -0.4])))


def relative_singular_values(robot, q):
    values = np.linalg.svd(robot.generalized_jacobian(q, BASE_POSE, robot.last_joint_point), compute_uv=False)
    return values / values[0]


def newton_to_rank_drop(robot, q, iterations=100, max_step=0.1):
    """Drive u^T J*(q) [v, N] to zero (u, v: smallest singular pair, N: null space), within the limits.

    That residual vanishes exactly when J* loses a rank; its derivative is u^T (dJ*/dq_k) [v, N] with u, v, N
    held, which makes the Gauss-Newton step quadratically convergent near a rank-deficient configuration.
    """
    point = robot.last_joint_point
    for _ in range(iterations):
        jacobian, derivative = robot.generalized_jacobian_derivative(q, BASE_POSE, point)
        left, values, right = np.linalg.svd(jacobian)
        if values[-1] < 1e-13 * values[0]:
            return q
        near_null = right[5:].T
        residual = left[:, -1] @ jacobian @ near_null
        residual_jacobian = np.einsum("i,kij,jm->mk", left[:, -1], derivative, near_null)
        step = -np.linalg.pinv(residual_jacobian) @ residual
        step *= min(1.0, max_step / np.linalg.norm(step))
        q = np.clip(q + step, robot.lower, robot.upper)
    return None


@pytest.fixture(scope="module", params=ROBOTS)
def robot(request):
    return FreeFloatingRobot.reference(request.param)


@pytest.fixture(scope="module")
def singular_q(robot):
    rng = np.random.default_rng(40)
    for _ in range(60):  # tecsas converges from most starts, tecsas_rw (codimension 5) from a few
        start = np.concatenate(
            [rng.uniform(0.8 * robot.lower[:7], 0.8 * robot.upper[:7]), np.zeros(robot.n - 7)]
        )
        q = newton_to_rank_drop(robot, start)
        if q is not None and np.all(q[:7] > robot.lower[:7]) and np.all(q[:7] < robot.upper[:7]):
            return q
    raise AssertionError(f"no singular configuration of {robot.name} found")


@pytest.fixture(scope="module")
def regular_q(robot):
    q = np.concatenate([[0.3, -0.6, 0.2, 1.4, -0.3, 0.8, 0.1], np.zeros(robot.n - 7)])
    assert relative_singular_values(robot, q)[-1] > 1e-3
    return q


def random_last_link(rng, model, joint):
    """A physically valid random body in place of link 7 (uniform box of random size, pose and mass)."""
    nominal = model.inertias[joint]
    mass = nominal.mass * rng.uniform(0.2, 5.0)
    a, b, c = rng.uniform(0.05, 1.0, 3) ** 2
    rotation = pin.exp3(rng.normal(size=3))
    inertia = rotation @ np.diag(mass / 12 * np.array([b + c, a + c, a + b])) @ rotation.T
    return pin.Inertia(mass, nominal.lever + rng.uniform(-0.3, 0.3, 3), inertia)


def with_body(robot, joint_name, body):
    model = robot.model.copy()
    model.inertias[model.getJointId(joint_name)] = body
    return FreeFloatingRobot(model, robot.ee_frame)


def test_root_finding_gives_a_rank_drop_of_one(robot, singular_q):
    values = relative_singular_values(robot, singular_q)
    assert values[-1] < 1e-12 and values[-2] > 1e-3
    assert jacobian_rank(robot.generalized_jacobian(singular_q, BASE_POSE, robot.last_joint_point)) == 5


def test_a_singular_configuration_stays_singular_whatever_the_last_link(robot, singular_q):
    report = last_link_rank_invariance(robot, singular_q, BASE_POSE, trials=12, rng=41)
    assert report.nominal_rank == 5 and report.invariant
    assert set(report.variations) == {"inertia", "last_joint", "both"}
    assert report.singular_value_change > 1e-3  # the values move; only the rank is invariant
    # Independently of the report: replace link 7's body in the Pinocchio model and turn q7.
    rng = np.random.default_rng(42)
    last = robot.model.getJointId("joint7")
    for _ in range(6):
        varied = with_body(robot, "joint7", random_last_link(rng, robot.model, last))
        q = singular_q.copy()
        q[6] = rng.uniform(robot.lower[6], robot.upper[6])
        values = relative_singular_values(varied, q)
        assert values[-1] < 1e-10 and values[-2] > 1e-4


def test_a_regular_configuration_stays_regular_whatever_the_last_link(robot, regular_q):
    report = last_link_rank_invariance(robot, regular_q, BASE_POSE, trials=12, rng=43)
    assert report.nominal_rank == 6 and report.invariant
    assert report.singular_value_change > 1e-3
    assert (report.singular_values[:, -1] > RANK_RTOL * report.singular_values[:, 0]).all()


@pytest.mark.parametrize("other_link", ["joint6", "joint4", "root_joint"])
def test_changing_another_body_breaks_the_singularity(robot, singular_q, other_link):
    """The control: the singularity is a free-floating one, so it moves with any other body's inertia."""
    rng = np.random.default_rng(44)
    joint = robot.model.getJointId(other_link)
    varied = with_body(robot, other_link, random_last_link(rng, robot.model, joint))
    assert relative_singular_values(varied, singular_q)[-1] > 1e-7


def test_the_grasped_system_has_the_same_singular_set(robot, singular_q, regular_q):
    target = TargetSatellite.reference()
    # Tool frame on the docking frame, its z axis against the face normal (approach from outside).
    docking_in_ee = pin.SE3(pin.exp3(np.array([np.pi, 0.0, 0.0])), np.zeros(3))
    target_in_ee = docking_in_ee * target.docking_placement.inverse()
    grasped = attach_target(robot, target, se3_to_pose(target_in_ee))
    assert grasped.total_mass == pytest.approx(robot.total_mass + target.mass, rel=1e-12)
    ee = pin.XYZQUATToSE3(robot.ee_pose(regular_q, BASE_POSE))
    target_com = (ee * target_in_ee).act(target.com)
    expected_com = (
        robot.total_mass * robot.center_of_mass(regular_q, BASE_POSE) + target.mass * target_com
    ) / (robot.total_mass + target.mass)
    np.testing.assert_allclose(grasped.center_of_mass(regular_q, BASE_POSE), expected_com, atol=1e-12)

    point = robot.last_joint_point
    for q, rank in ((singular_q, 5), (regular_q, 6)):
        before = robot.generalized_jacobian(q, BASE_POSE, point)
        after = grasped.generalized_jacobian(q, BASE_POSE, point)
        assert np.abs(after - before).max() > 1e-2 * np.abs(before).max()  # the values change a lot
        assert jacobian_rank(after) == jacobian_rank(before) == rank
    assert relative_singular_values(grasped, singular_q)[-1] < 1e-10
