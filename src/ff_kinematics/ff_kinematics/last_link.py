"""Section 3 of the paper as a check anyone can run: the singularities of J* do not depend on the last
link's inertial parameters nor on the last joint coordinate.

The Jacobian is evaluated at a point of the last joint axis (``robot.last_joint_point``): by eq. (7) its
rank is that of J* at any point of the last link, and that point does not move when q_n changes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ff_kinematics.grasp import last_link_inertia, replace_last_link_inertia
from ff_kinematics.robot import FreeFloatingRobot

RANK_RTOL = 1e-8
"""Singular values below RANK_RTOL times the largest count as zero."""


def jacobian_rank(jacobian, rtol: float = RANK_RTOL) -> int:
    """Numerical rank: the number of singular values above ``rtol`` times the largest."""
    return _rank(np.linalg.svd(np.asarray(jacobian, dtype=float), compute_uv=False), rtol)


def _rank(singular_values: np.ndarray, rtol: float) -> int:
    if not singular_values.size or singular_values[0] <= 0.0:
        return 0
    return int(np.count_nonzero(singular_values > rtol * singular_values[0]))


def smallest_singular_value_gradient(
    robot: FreeFloatingRobot, q, base_pose, point=None
) -> tuple[float, np.ndarray]:
    """Smallest singular value of J* (at ``point``, ee coordinates) and its gradient u^T (dJ*/dq_k) v.

    Well defined where that singular value is simple; it is what a root-finder for singular
    configurations drives to zero.
    """
    jacobian, derivative = robot.generalized_jacobian_derivative(q, base_pose, point)
    left, values, right = np.linalg.svd(jacobian, full_matrices=False)
    smallest = min(jacobian.shape) - 1
    return float(values[smallest]), derivative.reshape(robot.n, -1) @ np.outer(
        left[:, smallest], right[smallest]
    ).ravel()


@dataclass(frozen=True)
class RankInvarianceReport:
    """Ranks and singular values of J* at a point of the last joint axis over varied last links."""

    point: np.ndarray
    """The point (ee coordinates) on the last joint axis."""
    rtol: float
    nominal_rank: int
    nominal_singular_values: np.ndarray
    variations: tuple[str, ...]
    """Per trial: "inertia" (mass, CoM and inertia of the last link), "last_joint" (q_n) or "both"."""
    ranks: np.ndarray
    singular_values: np.ndarray
    """(trials, 6) singular values, largest first."""

    @property
    def invariant(self) -> bool:
        """The verdict: no variation changed the rank."""
        return bool(np.all(self.ranks == self.nominal_rank))

    @property
    def singular_value_change(self) -> float:
        """Largest relative change of a singular value over the trials (the values do change)."""
        scale = self.nominal_singular_values[0]
        return float(np.abs(self.singular_values - self.nominal_singular_values).max() / scale)


def _random_inertia(rng: np.random.Generator, mass: float) -> np.ndarray:
    """A physically valid inertia: a uniform box of random size (0.05-1 m sides) in a random orientation."""
    a, b, c = rng.uniform(0.05, 1.0, 3) ** 2
    moments = mass / 12.0 * np.array((b + c, a + c, a + b))
    rotation = pin.exp3(rng.normal(size=3))
    return rotation @ np.diag(moments) @ rotation.T


def last_link_rank_invariance(
    robot: FreeFloatingRobot, q, base_pose, trials: int = 12, rng=None, rtol: float = RANK_RTOL
) -> RankInvarianceReport:
    """Check section 3 at ``(q, base_pose)``: vary the last link and see whether rank J* changes.

    Trials cycle through three variations: the last link's mass (x0.2 to x5), CoM (±0.3 m per axis) and
    inertia (a random valid one) replaced; the last joint coordinate drawn within its limits; both.
    """
    rng = np.random.default_rng(rng)
    q = np.array(q, dtype=float)
    point = robot.last_joint_point
    last_column = robot.joint_names.index(robot.arm_joint_names[-1])
    low, high = robot.lower[last_column], robot.upper[last_column]
    if not (np.isfinite(low) and np.isfinite(high)):
        low, high = -np.pi, np.pi
    nominal_body = last_link_inertia(robot)
    nominal = np.linalg.svd(robot.generalized_jacobian(q, base_pose, point), compute_uv=False)
    kinds = ("inertia", "last_joint", "both")
    variations, ranks, values = [], [], []
    for trial in range(trials):
        kind = kinds[trial % 3]
        varied, q_trial = robot, q.copy()
        if kind in ("inertia", "both"):
            mass = nominal_body.mass * np.exp(rng.uniform(np.log(0.2), np.log(5.0)))
            com = nominal_body.lever + rng.uniform(-0.3, 0.3, 3)
            varied = replace_last_link_inertia(robot, mass, com, _random_inertia(rng, mass))
        if kind in ("last_joint", "both"):
            q_trial[last_column] = rng.uniform(low, high)
        singular = np.linalg.svd(varied.generalized_jacobian(q_trial, base_pose, point), compute_uv=False)
        variations.append(kind)
        ranks.append(_rank(singular, rtol))
        values.append(singular)
    return RankInvarianceReport(
        point=point.copy(),
        rtol=rtol,
        nominal_rank=_rank(nominal, rtol),
        nominal_singular_values=nominal,
        variations=tuple(variations),
        ranks=np.array(ranks),
        singular_values=np.array(values),
    )
