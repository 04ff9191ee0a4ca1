"""The secondary objectives of the paper's section 2 (eq. (4)) and their gradients in q.

Each ``*_gradient`` function returns ``(value, gradient)`` with the gradient an (n,) array over
``robot.joint_names``; all gradients are analytic (the tests compare them with finite differences).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import coal
import numpy as np
import pinocchio as pin

from ff_kinematics.conventions import pose_to_se3
from ff_kinematics.fast_linalg import cholesky_solve, gram_cholesky, sqrt_gram_determinant, svd
from ff_kinematics.robot import FreeFloatingRobot, RobotData

if TYPE_CHECKING:
    from ff_kinematics.target import TargetSatellite


def manipulability(jacobian) -> float:
    """Manipulability measure m = sqrt(det(J J^T)), paper eq. (5).

    Invariant under a rotation of the world and under moving the point along the last link (eq. (7)
    multiplies J by a matrix of determinant 1). Zero when J has more rows than columns.

    >>> manipulability(np.array([[2.0, 0.0, 0.0], [0.0, 3.0, 0.0]]))
    6.0
    """
    jacobian = np.asarray(jacobian, dtype=float)
    if jacobian.ndim != 2:
        raise ValueError(f"jacobian must be a 2-D array, got shape {jacobian.shape}")
    return sqrt_gram_determinant(jacobian)


def manipulability_gradient(
    robot: FreeFloatingRobot, q, base_pose, *, data: RobotData | None = None
) -> tuple[float, np.ndarray]:
    """Manipulability (5) of J* and its analytic gradient dm/dq, (value, (n,)).

    dm/dq_k = <dm/dJ*, dJ*/dq_k>: :func:`manipulability_weight` contracted with J*'s derivative by
    :meth:`FreeFloatingRobot.generalized_jacobian_gradient`, without forming dJ*/dq (n, 6, n).
    """
    data = robot.thread_data() if data is None else data
    jacobian = robot.generalized_jacobian(q, base_pose, data=data)
    value, weight = manipulability_weight(jacobian)
    return value, robot.generalized_jacobian_gradient(data, weight)


def manipulability_gradient_from_derivative(
    jacobian: np.ndarray, derivative: np.ndarray
) -> tuple[float, np.ndarray]:
    """Manipulability (5) and its gradient from J (6, n) and its partial derivatives dJ/dq_k (n, 6, n)
    (e.g. :meth:`FreeFloatingRobot.generalized_jacobian_derivative`'s): dm/dq_k = <dm/dJ, dJ/dq_k>."""
    value, weight = manipulability_weight(jacobian)
    return value, derivative.reshape(jacobian.shape[1], -1) @ weight.ravel()


def manipulability_weight(
    jacobian: np.ndarray, factor: np.ndarray | None = None, value: float | None = None
) -> tuple[float, np.ndarray]:
    """Manipulability (5) and its derivative with respect to the Jacobian's entries, dm/dJ (6, n).

    Jacobi's formula: dm/dJ = m (J J^T)^-1 J, from the Cholesky factor of J J^T (``factor`` and
    ``value`` as :func:`~ff_kinematics.fast_linalg.gram_cholesky` returns them, if the caller has them).
    Near a singularity the factor loses accuracy, and at one there is none: there, from the SVD
    J = U diag(s) V^T, dm/dJ = sum_i (prod_{j != i} s_j) u_i v_i^T, finite where m = 0 (a kink: any
    subgradient).

    >>> jacobian = np.array([[2.0, 0.0, 0.0], [0.0, 3.0, 0.0]])
    >>> value, weight = manipulability_weight(jacobian)
    >>> value, weight.round(12).tolist()  # m = 2 * 3; dm/dJ11 = 3, dm/dJ22 = 2 (to rounding: BLAS kernels differ)
    (6.0, [[3.0, 0.0, 0.0], [0.0, 2.0, 0.0]])
    """
    n = jacobian.shape[1]
    if jacobian.shape[0] > n:
        return 0.0, np.zeros(jacobian.shape)
    if value is None:
        factor, value = gram_cholesky(jacobian)
    if factor is not None:  # gram_cholesky gives none near rank loss, where it loses accuracy
        return value, cholesky_solve(factor, jacobian) * value
    left, values, right = svd(jacobian)
    values = values.tolist()
    return math.prod(values), (left * _products_of_others(values)) @ right


def _products_of_others(values: list[float]) -> np.ndarray:
    """[prod_{j != i} values_j for each i], without dividing (values may be 0)."""
    prefix = [1.0]
    for value in values[:-1]:
        prefix.append(prefix[-1] * value)
    result = prefix[:]
    suffix = 1.0
    for i in range(len(values) - 1, -1, -1):
        result[i] *= suffix
        suffix *= values[i]
    return np.array(result)


def _scaled_joint_offsets(q, lower, upper) -> tuple[np.ndarray, np.ndarray]:
    """(q_i - q̄_i) / (q_iM - q_im) and the ranges; 0 and inf for joints without two finite limits."""
    q = np.asarray(q, dtype=float)
    lower = np.asarray(lower, dtype=float)
    upper = np.asarray(upper, dtype=float)
    if q.ndim != 1 or lower.shape != q.shape or upper.shape != q.shape:
        raise ValueError(
            f"q, lower and upper must be vectors of one length, got {q.shape}, {lower.shape}, {upper.shape}"
        )
    if not math.isfinite(sum(q.tolist())):
        raise ValueError(f"q must be finite, got {q.tolist()}")
    span = upper - lower
    if not (span > 0.0).all():  # also catches NaN limits
        raise ValueError("joint limits must satisfy lower < upper (infinite for continuous joints)")
    bounded = np.isfinite(span)
    if bounded.all():
        return (q - 0.5 * (lower + upper)) / span, span
    scaled = np.zeros(q.size)
    scaled[bounded] = (q[bounded] - 0.5 * (lower[bounded] + upper[bounded])) / span[bounded]
    return scaled, np.where(bounded, span, np.inf)


def joint_limit_objective(q, lower, upper) -> float:
    """Distance from the mechanical joint limits, paper eq. (6).

    l(q) = -1/(2n) sum_i ((q_i - q̄_i) / (q_iM - q_im))^2, q̄_i the middle of the range; joints without
    finite limits (continuous) contribute nothing. Maximal (0) with every joint mid-range.

    >>> joint_limit_objective([1.0, 0.0], [-1.0, -1.0], [1.0, 1.0])
    -0.0625
    """
    scaled, _ = _scaled_joint_offsets(q, lower, upper)
    return float(-(scaled @ scaled) / (2 * scaled.size))


def joint_limit_gradient(q, lower, upper) -> tuple[float, np.ndarray]:
    """Eq. (6) and its gradient dl/dq_i = -(q_i - q̄_i) / (n (q_iM - q_im)^2), (value, (n,))."""
    scaled, span = _scaled_joint_offsets(q, lower, upper)
    return float(-(scaled @ scaled) / (2 * scaled.size)), -scaled / (span * scaled.size)


@dataclass(slots=True)
class ClosestPoints:
    """Witness points of the chaser-target distance (world coordinates)."""

    distance: float
    """Signed distance (negative: penetration depth)."""
    chaser_point: np.ndarray
    target_point: np.ndarray
    normal: np.ndarray
    """Unit vector from the chaser towards the target."""
    chaser_body: str
    """Name of the chaser joint whose body carries ``chaser_point`` (``root_joint`` for the base)."""
    chaser_joint_id: int
    """Its Pinocchio joint id."""


def _request(tolerance: float | None) -> coal.DistanceRequest:
    request = coal.DistanceRequest()
    if tolerance is not None:
        request.gjk_tolerance = tolerance
    return request


# GJK at 1e-10 gets the distance right; at 1e-14 (or 1e-12) it returned, on 13 of 4000 random box-cylinder
# poses, distances off by up to 0.3 m with witness points consistent with them, and on some others
# -1.8e308 with NaN witnesses. But the witness points on curved shapes converge much more slowly than the
# distance: at 1e-10 they are ~1e-5 m off, a 1e-5 relative error in the gradient's normal. So the distance
# comes from a 1e-10 solve, and the witnesses from a 1e-14 refinement when it agrees with that distance.
_DISTANCE_REQUEST = _request(1e-10)
_WITNESS_REQUEST = _request(1e-14)
_FALLBACK_DISTANCE_REQUEST = _request(None)
_REFINEMENT_AGREEMENT = 1e-7  # m


def _pair_distance(
    solve: coal.ComputeDistance, shape_a, transform_a, shape_b, transform_b, result: coal.DistanceResult
) -> tuple[float, coal.DistanceResult]:
    """Signed distance between two coal shapes (the 1e-10 solve by the pair's ``solve``, coal's default if
    that fails) and its result, carrying witness points and normal, in ``result`` (cleared first: coal
    keeps a smaller one)."""
    result.clear()
    distance = solve(transform_a, transform_b, _DISTANCE_REQUEST, result)
    if not (math.isfinite(distance) and _finite_point(result.getNearestPoint1())):
        result = coal.DistanceResult()
        distance = coal.distance(
            shape_a, transform_a, shape_b, transform_b, _FALLBACK_DISTANCE_REQUEST, result
        )
    return distance, result


def _refined_witnesses(
    solve: coal.ComputeDistance, transform_a, transform_b, distance: float, refined: coal.DistanceResult
) -> coal.DistanceResult | None:
    """The 1e-14 refinement of a pair's witness points and normal (into ``refined``), None unless it
    agrees with ``distance``."""
    refined.clear()
    refined_distance = solve(transform_a, transform_b, _WITNESS_REQUEST, refined)
    if (
        _finite_point(refined.getNearestPoint1())
        and abs(refined_distance - distance) <= _REFINEMENT_AGREEMENT
    ):
        return refined
    return None


def _finite_point(point: np.ndarray) -> bool:
    return math.isfinite(sum(point.tolist()))


def satellite_closest_points(
    robot: FreeFloatingRobot,
    q,
    base_pose,
    target: TargetSatellite,
    target_pose,
    include_arm: bool = False,
    witnesses: bool = True,
    *,
    data: RobotData | None = None,
) -> ClosestPoints:
    """Closest points between the chaser and the target satellite (coal), section 2 objective 3.

    The chaser is the base's collision geometry and, if ``include_arm``, the arm links' too. By default the
    arm is left out: the objective of the paper is the distance between the two satellites, and the tool
    necessarily reaches the target's docking fixture. ``witnesses=False`` skips refining the witness points
    (needed by the gradient, not by the distance); only the closest pair's are refined. Leaves ``data``
    (default the thread's) evaluated at ``(q, base_pose)``.
    """
    data = robot.evaluate(q, base_pose, data)
    return closest_points_at(
        robot, data, target, pose_to_se3(target_pose, "target_pose"), include_arm, witnesses
    )


def closest_points_at(
    robot: FreeFloatingRobot,
    data: RobotData,
    target: TargetSatellite,
    target_placement: pin.SE3,
    include_arm: bool = False,
    witnesses: bool = True,
) -> ClosestPoints:
    """:func:`satellite_closest_points` at the state ``data`` was last evaluated at (by any of the robot's
    algorithms at ``(q, base_pose)``), the target at ``target_placement``: for a caller that evaluated
    the robot already this cycle (the resolver)."""
    distance, result, joint = _closest_pair(robot, data, target, target_placement, include_arm, witnesses)
    return ClosestPoints(
        distance=distance,
        chaser_point=result.getNearestPoint1().copy(),
        target_point=result.getNearestPoint2().copy(),
        normal=result.normal.copy(),
        chaser_body=robot.model.names[joint],
        chaser_joint_id=joint,
    )


def _closest_pair(
    robot: FreeFloatingRobot,
    data: RobotData,
    target: TargetSatellite,
    target_placement: pin.SE3,
    include_arm: bool,
    witnesses: bool,
) -> tuple[float, coal.DistanceResult, int]:
    """:func:`closest_points_at`'s solve: (distance, coal's result, the chaser body's joint id), the
    result one of ``data``'s reusable ones (valid until the next distance on ``data``)."""
    if not target.collision_geometries:
        raise ValueError(f"target {target.name!r} has no collision geometry")
    bodies = robot.chaser_geometry(data, include_arm)
    shapes = target.collision_geometries
    transforms, results = _distance_scratch(data, len(bodies) + len(shapes), len(bodies) * len(shapes) + 1)
    target_transforms = transforms[len(bodies) :]
    for transform, (_, placement) in zip(target_transforms, shapes, strict=False):
        world = target_placement * placement
        transform.setTransform(world.rotation, world.translation)
    closest, pair_index = None, 0
    for chaser_transform, (shape, placement, joint) in zip(transforms, bodies, strict=False):
        chaser_transform.setTransform(placement.rotation, placement.translation)
        for target_transform, (target_shape, _) in zip(target_transforms, shapes, strict=False):
            solve = _distance_solver(data, shape, target_shape)
            distance, result = _pair_distance(
                solve, shape, chaser_transform, target_shape, target_transform, results[pair_index]
            )
            pair_index += 1
            if closest is None or distance < closest[0]:
                closest = (distance, result, joint, (solve, chaser_transform, target_transform))
    distance, result, joint, pair = closest
    if witnesses:
        # The distance stays the robust solve's, whatever the refinement returns.
        result = _refined_witnesses(*pair, distance, results[-1]) or result
    return float(distance), result, joint


def _distance_solver(data: RobotData, shape_a, shape_b) -> coal.ComputeDistance:
    """coal's distance functor of a pair of shapes, made once per pair and kept in ``data``
    (:attr:`RobotData.distance_solvers`): ``coal.distance`` makes one at each call, and a call of the kept
    one costs about 40 % of that on the reference box-cylinder pairs. The same numbers (GJK starts from
    its default guess either way; bit for bit on 16,000 random poses of those pairs)."""
    key = (id(shape_a), id(shape_b))
    entry = data.distance_solvers.get(key)
    if entry is None or entry[0] is not shape_a or entry[1] is not shape_b:
        # The entry holds the shapes: their ids cannot be reused while it exists.
        entry = data.distance_solvers[key] = (shape_a, shape_b, coal.ComputeDistance(shape_a, shape_b))
    return entry[2]


def _distance_scratch(data: RobotData, transforms: int, results: int):
    """The reusable coal transforms and results of ``data`` (:attr:`RobotData.distance_transforms`,
    :attr:`~RobotData.distance_results`), at least as many as asked for."""
    if len(data.distance_transforms) < transforms:
        data.distance_transforms = [coal.Transform3s() for _ in range(transforms)]
    if len(data.distance_results) < results:
        data.distance_results = [coal.DistanceResult() for _ in range(results)]
    return data.distance_transforms, data.distance_results


def satellite_distance(
    robot: FreeFloatingRobot,
    q,
    base_pose,
    target: TargetSatellite,
    target_pose,
    include_arm: bool = False,
    *,
    data: RobotData | None = None,
) -> float:
    """Minimum distance (m) between chaser and target satellite; see :func:`satellite_closest_points`."""
    return satellite_closest_points(
        robot, q, base_pose, target, target_pose, include_arm, witnesses=False, data=data
    ).distance


def satellite_distance_gradient(
    robot: FreeFloatingRobot,
    q,
    base_pose,
    target: TargetSatellite,
    target_pose,
    include_arm: bool = False,
    *,
    data: RobotData | None = None,
) -> tuple[float, np.ndarray]:
    """Distance and its rate per unit joint rate, (value, (n,)), with the target held still.

    The chaser moves through the base reaction (momentum conservation), so dd/dt = -n · v_c with v_c the
    velocity of the chaser's witness point, v_c = J*_c qdot. As the paper stresses, this is not the
    gradient of a function of q: the distance also depends on the base attitude, i.e. on the path taken.
    """
    data = robot.evaluate(q, base_pose, data)
    return distance_gradient_at(robot, data, target, pose_to_se3(target_pose, "target_pose"), include_arm)


def distance_gradient_at(
    robot: FreeFloatingRobot,
    data: RobotData,
    target: TargetSatellite,
    target_placement: pin.SE3,
    include_arm: bool = False,
) -> tuple[float, np.ndarray]:
    """:func:`satellite_distance_gradient` at the state ``data`` was last evaluated at (see
    :func:`closest_points_at`)."""
    # The witness point and normal are read straight from coal's result (no ClosestPoints copies).
    distance, result, joint = _closest_pair(robot, data, target, target_placement, include_arm, True)
    rate = robot.point_velocity_along(data, joint, result.getNearestPoint1(), result.normal)
    return distance, -rate
