"""Measurements that test the paper's reading of Figure 2 (section 4.3) on a robot's singular regions.

The paper reads its Figure 2 as: the regions are "only a small arc", "in the vicinity of the workspace
border", so "it would be enough to keep the manipulator in the middle of the workspace", and at joint rates
"rarely higher than 5 deg./sec. such regions would never be reached". Each function below measures one of
these on a robot, with the definitions stated in its docstring, so that the reading can be checked
whichever way it falls. ``ff regions --report`` prints them all.
"""

from __future__ import annotations

import math

import numpy as np

from ff_kinematics.conventions import IDENTITY_POSE
from ff_kinematics.robot import FreeFloatingRobot
from ff_kinematics.singular_regions.chain import SINGULARITY_TOLERANCE
from ff_kinematics.singular_regions.columns import axis_point, singularity_ratio
from ff_kinematics.singular_regions.data import SingularRegions
from ff_kinematics.singular_regions.distance import distance_to_singular_regions

PAPER_JOINT_RATE_LIMIT = math.radians(5.0)
"""The paper's joint-rate limit, 5 deg/s (section 5.2), rad/s."""
PAPER_TWIST = (0.4 * math.radians(4.0), math.radians(4.0))
"""(linear m/s, angular rad/s) of the paper's task: a point 0.4 m from a target spinning at 4 deg/s."""
BORDER_FRACTION = 0.95
"""A traced point counts as near the workspace border beyond this fraction of the maximum reach."""


def _pieces(regions: SingularRegions) -> dict[tuple, list]:
    grouped: dict[tuple, list] = {}
    for curve in regions.curves:
        grouped.setdefault(tuple((name, round(value, 6)) for name, value in curve.pinned), []).append(curve)
    return grouped


def _piece_points(regions: SingularRegions) -> dict[tuple, np.ndarray]:
    return {pinned: np.concatenate([c.points for c in curves]) for pinned, curves in _pieces(regions).items()}


def _piece_label(pinned: tuple) -> str:
    return ", ".join(f"{name}={value + 0.0:+.3f}" for name, value in pinned) or "none"


def pieces(regions: SingularRegions) -> list[dict]:
    """Per piece of the singular set (curves sharing ``pinned`` joints): curves, points, dimensions,
    Cartesian length of its curves and the bounding box of its points (base_link)."""
    rows = []
    for pinned, curves in _pieces(regions).items():
        points = np.concatenate([curve.points for curve in curves])
        rows.append(
            {
                "pinned": _piece_label(pinned),
                "curves": len(curves),
                "points": len(points),
                "dimensions": sorted({curve.dimension for curve in curves}),
                "length_m": float(
                    sum(np.linalg.norm(np.diff(c.points, axis=0), axis=1).sum() for c in curves)
                ),
                "low_m": points.min(axis=0).round(3).tolist(),
                "high_m": points.max(axis=0).round(3).tolist(),
            }
        )
    return rows


def random_configurations(robot: FreeFloatingRobot, count: int, rng: np.random.Generator) -> np.ndarray:
    """``count`` configurations (robot.n) uniform within the joint limits (wheels at 0)."""
    n_arm = len(robot.arm_joint_names)
    lower = np.maximum(robot.lower[:n_arm], -math.pi)
    upper = np.minimum(robot.upper[:n_arm], math.pi)
    q = np.zeros((count, robot.n))
    q[:, :n_arm] = rng.uniform(lower, upper, (count, n_arm))
    return q


def reach(robot: FreeFloatingRobot, regions: SingularRegions, samples: int, rng: np.random.Generator) -> dict:
    """Where the regions lie relative to the workspace border.

    The reach of a traced point is its distance from the shoulder (the origin of the second arm joint,
    the centre of the S-R-S shoulder) over the largest such distance of ``samples`` random configurations
    within the limits. Reported: the shares of region points and of random configurations beyond
    ``BORDER_FRACTION`` of the maximum reach, and the quartiles of the region points' reach, overall and
    per piece (as in :func:`pieces`).
    """
    shoulder_joint = robot.arm_joint_names[1]
    shoulder = robot.frame_pose(shoulder_joint, np.zeros(robot.n), IDENTITY_POSE)[:3]
    random_points = np.array([axis_point(robot, q) for q in random_configurations(robot, samples, rng)])
    random_reach = np.linalg.norm(random_points - shoulder, axis=1)
    region_reach = np.linalg.norm(regions.points - shoulder, axis=1)
    top = max(random_reach.max(), region_reach.max())
    return {
        "shoulder_m": shoulder.round(3).tolist(),
        "max_reach_m": float(top),
        "region_points_near_border": float(np.mean(region_reach >= BORDER_FRACTION * top)),
        "random_points_near_border": float(np.mean(random_reach >= BORDER_FRACTION * top)),
        "region_reach_quartiles": (np.percentile(region_reach, [25, 50, 75]) / top).round(3).tolist(),
        "piece_reach_quartiles": {
            _piece_label(pinned): (
                np.percentile(np.linalg.norm(points - shoulder, axis=1), [0, 25, 50, 75, 100]) / top
            )
            .round(3)
            .tolist()
            for pinned, points in _piece_points(regions).items()
        },
    }


def proximity(
    robot: FreeFloatingRobot, regions: SingularRegions, samples: int, rng: np.random.Generator
) -> dict:
    """How much of the workspace lies near a region: for ``samples`` random configurations within the
    limits, the share whose traced point is within 5, 10 and 20 cm of a region curve, for all of them and
    for those in the middle of the workspace (reach between 25 % and 75 % of the maximum)."""
    shoulder = robot.frame_pose(robot.arm_joint_names[1], np.zeros(robot.n), IDENTITY_POSE)[:3]
    points = np.array([axis_point(robot, q) for q in random_configurations(robot, samples, rng)])
    distances = np.array([distance_to_singular_regions(regions, point) for point in points])
    radius = np.linalg.norm(points - shoulder, axis=1)
    middle = (radius >= 0.25 * radius.max()) & (radius <= 0.75 * radius.max())
    result = {"samples": samples, "middle_samples": int(middle.sum())}
    for limit in (0.05, 0.1, 0.2):
        result[f"within_{limit:g}_m"] = float(np.mean(distances <= limit))
        result[f"middle_within_{limit:g}_m"] = float(np.mean(distances[middle] <= limit))
    return result


def joint_rates(
    robot: FreeFloatingRobot,
    regions: SingularRegions,
    samples: int,
    rng: np.random.Generator,
    offsets: tuple[float, ...] = (0.003, 0.01, 0.03, 0.1, 0.3),
) -> list[dict]:
    """The minimum-norm joint rates ``J*^+ v`` that the paper's task twist needs near the regions.

    For ``samples`` random region configurations (q_n and free joints random in their ranges), each moved
    by ``offset`` rad in a random joint-space direction (and kept within the limits), and a random twist
    of the paper's magnitudes (0.4 m x 4 deg/s linear, 4 deg/s angular, random directions) at ``ee``:
    the median and 90th percentile of the largest arm joint rate (deg/s), and the share above 5 deg/s.
    The last row is the same for random configurations within the limits (no offset).
    """
    n_arm = len(robot.arm_joint_names)
    lower, upper = robot.lower[:n_arm], robot.upper[:n_arm]
    configurations = regions.configurations
    names = list(regions.joint_names)
    picks = rng.integers(len(configurations), size=samples)
    base = np.zeros((samples, robot.n))
    base[:, : n_arm - 1] = configurations[picks]
    curve_of = np.repeat(np.arange(len(regions.curves)), [len(c.joints) for c in regions.curves])[picks]
    for row, curve_index in enumerate(curve_of):
        for name in regions.curves[curve_index].free_joints:
            k = names.index(name)
            base[row, k] = rng.uniform(max(lower[k], -math.pi), min(upper[k], math.pi))
    base[:, n_arm - 1] = rng.uniform(max(lower[-1], -math.pi), min(upper[-1], math.pi), samples)
    rows = []
    for offset in (*offsets, None):
        if offset is None:
            q = random_configurations(robot, samples, rng)
        else:
            direction = rng.normal(size=(samples, n_arm))
            q = base.copy()
            q[:, :n_arm] += offset * direction / np.linalg.norm(direction, axis=1, keepdims=True)
            q[:, :n_arm] = np.clip(q[:, :n_arm], np.maximum(lower, -math.pi), np.minimum(upper, math.pi))
        peaks = np.array([_peak_rate(robot, row, rng) for row in q])
        rows.append(
            {
                "offset_rad": "random configurations" if offset is None else offset,
                "median_deg_s": float(np.degrees(np.median(peaks))),
                "p90_deg_s": float(np.degrees(np.percentile(peaks, 90))),
                "above_5_deg_s": float(np.mean(peaks > PAPER_JOINT_RATE_LIMIT)),
            }
        )
    return rows


def _peak_rate(robot: FreeFloatingRobot, q: np.ndarray, rng: np.random.Generator) -> float:
    linear, angular = PAPER_TWIST
    twist = np.concatenate([_unit(rng) * linear, _unit(rng) * angular])
    rates = np.linalg.pinv(robot.generalized_jacobian(q, IDENTITY_POSE)) @ twist
    return float(np.abs(rates[: len(robot.arm_joint_names)]).max())


def _unit(rng: np.random.Generator) -> np.ndarray:
    vector = rng.normal(size=3)
    return vector / np.linalg.norm(vector)


def full_singularities(
    robot: FreeFloatingRobot, regions: SingularRegions, starts: int, rng: np.random.Generator
) -> dict:
    """What L's regions cover of J*'s singular set (the point for a robot without wheels).

    From ``starts`` random configurations, least squares on (q, u) for J*(q)^T u = 0 with |u| = 1 (J* at
    the last joint's point, section 3): its zeros are exactly the configurations where J* loses rank.
    Of those reached (sigma_min / sigma_max below ``SINGULARITY_TOLERANCE``), report how many are also
    L-singular (on the regions), how many have a rank-deficient angular part (3 x n rows of J*), and the
    quartiles and maximum of their traced point's distance to the regions.
    """
    n_arm = len(robot.arm_joint_names)
    lower = np.maximum(robot.lower[:n_arm], -math.pi)
    upper = np.minimum(robot.upper[:n_arm], math.pi)
    extra = np.zeros(robot.n - n_arm)
    point = robot.last_joint_point

    def jacobian(arm_q: np.ndarray) -> np.ndarray:
        return robot.generalized_jacobian(np.concatenate([arm_q, extra]), IDENTITY_POSE, point)

    def residual(z: np.ndarray) -> np.ndarray:
        u = z[n_arm:]
        return np.concatenate([jacobian(z[:n_arm]).T @ u, [u @ u - 1.0]])

    # Imported here: scipy.optimize costs ~0.13 s of CPU that every node process would pay at start.
    from scipy.optimize import least_squares

    singular, on_regions, angular, distances = 0, 0, 0, []
    for q in random_configurations(robot, starts, rng):
        left = np.linalg.svd(jacobian(q[:n_arm]))[0][:, -1]
        solution = least_squares(
            residual,
            np.concatenate([q[:n_arm], left]),
            bounds=(np.concatenate([lower, -np.full(6, 2.0)]), np.concatenate([upper, np.full(6, 2.0)])),
            xtol=1e-15,
            ftol=1e-15,
            gtol=1e-15,
            max_nfev=300,
        )
        values = np.linalg.svd(jacobian(solution.x[:n_arm]), compute_uv=False)
        if values[-1] > SINGULARITY_TOLERANCE * values[0]:
            continue
        singular += 1
        angular_values = np.linalg.svd(jacobian(solution.x[:n_arm])[3:], compute_uv=False)
        angular += angular_values[-1] <= SINGULARITY_TOLERANCE * angular_values[0]
        full = np.concatenate([solution.x[:n_arm], extra])
        on_regions += singularity_ratio(robot, full) <= SINGULARITY_TOLERANCE
        distances.append(distance_to_singular_regions(regions, axis_point(robot, full)))
    return {
        "starts": starts,
        "j_star_singular": singular,
        "also_l_singular": int(on_regions),
        "angular_part_singular": int(angular),
        "distance_quartiles_m": np.percentile(distances, [25, 50, 75]).round(3).tolist() if distances else [],
        "distance_max_m": float(max(distances, default=math.nan)),
    }


def report(robot: FreeFloatingRobot, regions: SingularRegions, seed: int = 0, samples: int = 500) -> dict:
    """All the measurements above, reproducibly (``seed``)."""
    rng = np.random.default_rng(seed)
    result = {
        "robot": robot.name,
        "wheels": len(robot.wheel_joint_names),
        "curves": len(regions.curves),
        "points": len(regions.points),
        "cartesian_length_m": regions.cartesian_length(),
        "pieces": pieces(regions),
        "reach": reach(robot, regions, samples, rng),
        "proximity": proximity(robot, regions, samples, rng),
        "joint_rates": joint_rates(robot, regions, samples, rng),
    }
    if not robot.wheel_joint_names:
        result["full_singularities"] = full_singularities(robot, regions, max(10, samples // 10), rng)
    return result
