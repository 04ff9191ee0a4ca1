"""The resolver: an end-effector twist becomes joint rates on the free-floating arm, paper eq. (3).

Per cycle, in this order:

1. The generalized Jacobian J* (base reaction included) and the secondary objectives of section 2:
   φ = Σ k_i ∇ω_i over manipulability (5), joint-limit distance (6) and the chaser-target distance.
2. Joint rates q̇ = J†v_E + (E − J†J)φ, eq. (3). By default J† is the damped least-squares inverse
   with manipulability-based damping (:func:`damping_factor`), so q̇ stays bounded and continuous
   through singular configurations; ``inverse="pseudo_inverse"`` keeps the paper's pure (2).
3. Barriers (control-barrier style, first order): below ``damping_threshold`` the manipulability may
   fall at most at rate ``barrier_rate·(m − singularity_barrier)``, and the chaser-target distance at
   ``barrier_rate·(d − min_target_distance)``. Only the offending component of q̇ is removed (a
   projection onto the allowed half-space, never longer than q̇): commands that lead out of a
   singularity, or away from the target, always pass. MoveIt Servo instead scales the whole command
   to zero past its hard-stop condition number, whichever way it points — the arm cannot be jogged out
   (moveit/moveit2 #3411, moveit/moveit #1616).
4. Joint position margins: a joint inside its margin whose rate points further in is locked and the
   task re-solved with the remaining joints (an active set, as in Saturation in the Null Space), so
   the end-effector twist is kept exactly while redundancy lasts and in the least-squares sense after.
   MoveIt halts such joints without re-solving, which bends the end-effector path.
5. Joint rate limit: if any |q̇_i| exceeds its limit the whole q̇ is scaled by one factor, which keeps
   the end-effector direction and every sign constraint above.

Nothing here imports ROS; a node only translates messages into these calls.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from ff_kinematics import (
    FreeFloatingRobot,
    TargetSatellite,
    joint_limit_gradient,
    manipulability_weight,
)
from ff_kinematics.conventions import QUATERNION_TOLERANCE, normalized_pose
from ff_kinematics.fast_linalg import (
    cholesky,
    cholesky_solve,
    gram_cholesky,
    least_squares_min_norm,
    rank_deficient,
)
from ff_kinematics.inverse_kinematics import null_space_basis
from ff_kinematics.objectives import distance_gradient_at
from ff_kinematics.parameters import check_fields, parameter
from ff_teleop.tracking import closed_loop_twist, orientation_error_angle, pose_error


class Status(enum.IntEnum):
    """What limited the motion in a cycle. The node sets the last three; the resolver the others."""

    NO_WARNING = 0
    DECELERATE_FOR_SINGULARITY = 1
    HALT_FOR_SINGULARITY = 2
    JOINT_RATE_SCALED = 3
    JOINT_BOUND = 4
    TOO_CLOSE_TO_TARGET = 5
    COMMAND_STALE = 6
    INVALID_COMMAND = 7
    PAUSED = 8

    @property
    def description(self) -> str:
        return _DESCRIPTIONS[self]


_DESCRIPTIONS = {
    Status.NO_WARNING: "no warning",
    Status.DECELERATE_FOR_SINGULARITY: "decelerating near a singularity",
    Status.HALT_FOR_SINGULARITY: "approach to a singularity halted",
    Status.JOINT_RATE_SCALED: "joint rates scaled to their limit",
    Status.JOINT_BOUND: "joint held at its position margin",
    Status.TOO_CLOSE_TO_TARGET: "too close to the target",
    Status.COMMAND_STALE: "command stale",
    Status.INVALID_COMMAND: "invalid command",
    Status.PAUSED: "paused",
}

SEVERITY = (
    Status.INVALID_COMMAND,
    Status.PAUSED,
    Status.COMMAND_STALE,
    Status.HALT_FOR_SINGULARITY,
    Status.TOO_CLOSE_TO_TARGET,
    Status.JOINT_BOUND,
    Status.JOINT_RATE_SCALED,
    Status.DECELERATE_FOR_SINGULARITY,
)
"""Most severe first: a cycle's :attr:`Resolution.status` is the first of these that applied."""

INVERSES = ("damped", "pseudo_inverse")


def damping_factor(manipulability_value: float, threshold: float, max_damping: float) -> float:
    """Damping λ of the damped least-squares inverse from the manipulability m of eq. (5).

    λ = λ_max (1 − m/m₀) for m < m₀, else 0 (Nakamura & Hanafusa 1986: λ² = λ_max² (1 − m/m₀)²).
    λ² has zero slope at m₀, so the joint rates enter the damped zone smoothly: just above m₀ the
    undamped solution is already large (~|v|/σ_min) and very sensitive to λ², and the alternative
    λ² = λ_max² (1 − (m/m₀)²) (slope −2λ_max²/m₀ there) made the rates turn sharply at m₀ — about
    six times the largest step along the same path in test_teleop_resolver.py. At m = 0 the damping
    is λ_max and each singular direction gives at most |v|/(2 λ_max).

    >>> damping_factor(0.5, 1.0, 0.1)
    0.05
    """
    if manipulability_value >= threshold:
        return 0.0
    return max_damping * (1.0 - manipulability_value / threshold)


def damped_least_squares(
    jacobian: np.ndarray, rhs: np.ndarray, damping: float, gram_factor: np.ndarray | None = None
) -> np.ndarray:
    """J^T (J J^T + λ² E)^-1 r, the damped form of the pseudo-inverse (2) applied to r; λ = 0 is (2).

    The minimiser of |J x − r|² + λ² |x|², bounded by |r|/(2λ) where J loses rank. ``rhs`` may hold
    several right-hand sides as columns (one factorisation for all). Solved by Cholesky where J J^T + λ²E
    is well conditioned (at λ = 0 the caller may pass the factor of J J^T it has,
    :func:`~ff_kinematics.fast_linalg.gram_cholesky`), otherwise by the SVD, which always exists: at λ = 0
    and a singularity, where (2) does not, the minimum-norm least-squares solution (J's Moore-Penrose
    pseudo-inverse, singular values below ``RANK_TOLERANCE`` σ_max counted as zero). Never raises for a
    finite J.

    >>> damped_least_squares(np.array([[1.0, 0.0], [1.0, 0.0]]), np.array([1.0, 1.0]), 0.0).round(12).tolist()
    [1.0, 0.0]
    """
    factor = gram_factor
    if factor is None or damping != 0.0:
        normal = jacobian @ jacobian.T
        if damping != 0.0:
            normal.flat[:: normal.shape[0] + 1] += damping * damping
        factor = cholesky(normal)
    if factor is None:
        return least_squares_min_norm(jacobian, rhs, damping)
    return jacobian.T @ cholesky_solve(factor, rhs)


def redundant_joint_rates(
    jacobian: np.ndarray,
    ee_twist: np.ndarray,
    phi: np.ndarray,
    damping: float = 0.0,
    gram_factor: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The two terms of paper eq. (3), q̇ = J†v_E + (E − J†J)φ: ``(task, null_space)``.

    The second is evaluated as φ − J†(Jφ), without forming the n×n projector, in the same solve as
    the first. With λ > 0 (J† the damped inverse of :func:`damped_least_squares`) their sum is the
    minimiser of |J q̇ − v_E|² + λ²|q̇ − φ|²: near a singularity φ may then move the arm along the
    lost directions — how the manipulability objective pulls it out — at a twist error that vanishes
    with λ.
    """
    rhs = np.empty((jacobian.shape[0], 2))
    rhs[:, 0] = ee_twist
    rhs[:, 1] = jacobian @ phi
    solution = damped_least_squares(jacobian, rhs, damping, gram_factor)
    return solution[:, 0], phi - solution[:, 1]


def project_onto_half_spaces(rates: np.ndarray, normals: Sequence[np.ndarray], bounds: Sequence[float]):
    """Closest point to ``rates`` with ``normal · x >= bound`` for each of up to two constraints.

    Returns ``(x, binding)`` with ``binding`` a tuple of booleans, one per constraint. With bounds
    <= 0 the origin is feasible, so the result is never longer than ``rates``.
    """
    count = len(normals)
    if count > 2:
        raise ValueError(f"at most two half-spaces are supported, got {count}")
    shortfall = [bound - float(normal @ rates) for normal, bound in zip(normals, bounds, strict=True)]
    violated = [i for i in range(count) if shortfall[i] > 0.0]
    if not violated:
        return rates, (False,) * count

    def onto(i: int) -> np.ndarray:
        return rates + (shortfall[i] / float(normals[i] @ normals[i])) * normals[i]

    for i in violated:
        candidate = onto(i)
        if all(float(normals[j] @ candidate) >= bounds[j] - 1e-12 for j in range(count) if j != i):
            return candidate, tuple(j == i for j in range(count))
    # Both planes active (KKT: neither projection alone is feasible, so both multipliers are >= 0).
    gram = np.array([[float(a @ b) for b in normals] for a in normals])
    if abs(np.linalg.det(gram)) <= 1e-12 * gram[0, 0] * gram[1, 1]:
        # Parallel normals: the tighter constraint alone is the intersection.
        i = max(violated, key=lambda k: shortfall[k] / math.sqrt(gram[k, k]))
        return onto(i), tuple(j == i for j in range(count))
    multipliers = np.linalg.solve(gram, np.array(shortfall))
    return rates + multipliers[0] * normals[0] + multipliers[1] * normals[1], (True, True)


def _per_joint(name: str, value, n: int, *, positive: bool) -> np.ndarray:
    array = np.array(value, dtype=float)
    if array.ndim == 0:
        array = np.full(n, float(array))
    if array.shape != (n,):
        raise ValueError(f"{name} must be a scalar or {n} values, got shape {array.shape}")
    if not np.isfinite(array).all() or (array < 0).any() or (positive and (array == 0).any()):
        raise ValueError(
            f"{name} must be {'positive' if positive else 'non-negative'} and finite, got {array}"
        )
    return array


@dataclasses.dataclass(frozen=True)
class ResolverConfig:
    """Parameters of :class:`Resolver` (SI units, radians). Validated on construction.

    Defaults suit the reference ``tecsas`` arm (its manipulability ranges over about 0.002-1, median
    0.25); the rate limit and the barrier values are the paper's constraints.
    """

    inverse: str = parameter(
        "damped",
        "damped least squares, or the paper's pure pseudo-inverse (2) to reproduce it",
        choices=INVERSES,
    )
    manipulability_gain: float = parameter(
        0.5, "k of the manipulability objective (5) in phi of eq. (4)", minimum=0.0
    )
    joint_limit_gain: float = parameter(5.0, "k of the joint-limit objective (6)", minimum=0.0)
    distance_gain: float = parameter(
        2.0, "k of the chaser-target distance objective (needs a target and its pose)", minimum=0.0
    )
    null_space_share: float = parameter(
        0.5,
        "largest fraction of each joint's rate limit the null-space term may use (inf: no cap)",
        minimum=0.0,
        maximum=math.inf,
        exclusive_minimum=True,
    )
    """The objectives' gradients are not normalised, and the null space of a 7-DOF arm is a single
    direction, so gains that move the arm usefully somewhere saturate the rates elsewhere; capped,
    they never slow the operator's command by more than this share. Scaling φ keeps it eq. (3)."""
    max_joint_rate: float | tuple[float, ...] = parameter(
        math.radians(5.0),
        "joint rate limit: one value for every arm joint (reaction wheels keep the robot's own limit) or one "
        "per joint, at most the robot's (URDF) velocity limits: a value above them is refused. The paper's "
        "5 deg/s",
        unit="rad/s",
        minimum=0.0,
        exclusive_minimum=True,
    )
    """Refused rather than clamped above the URDF's limit: such a value limits nothing, and it is most
    often a unit slip (5 meant as deg/s) or a typo, which a clamp would run with a warning nobody reads;
    ff_planner refuses it too, so what the planner predicts and what ff_teleop runs keep the same limits."""
    joint_margin: float | tuple[float, ...] = parameter(
        math.radians(5.0),
        "band inside each position limit where a joint may only move out",
        unit="rad",
        minimum=0.0,
    )
    damping_threshold: float = parameter(
        0.02,
        "manipulability m0 below which damped least squares damps (and the singularity barrier is evaluated)",
        minimum=0.0,
        exclusive_minimum=True,
    )
    max_damping: float = parameter(
        0.05, "damping lambda_max at zero manipulability", minimum=0.0, exclusive_minimum=True
    )
    singularity_barrier: float = parameter(
        1e-3,
        "manipulability below which it may not decrease further (0: off); the paper's value",
        minimum=0.0,
    )
    min_target_distance: float = parameter(
        0.5,
        "chaser-target distance below which it may not decrease further (0: off); the paper's value",
        unit="m",
        minimum=0.0,
    )
    barrier_rate: float = parameter(
        10.0,
        "alpha: above a barrier the quantity may fall at most at alpha times its distance to the barrier",
        unit="1/s",
        minimum=0.0,
        exclusive_minimum=True,
    )

    def __post_init__(self):
        check_fields(self)
        if self.singularity_barrier >= self.damping_threshold:
            raise ValueError(
                f"singularity_barrier ({self.singularity_barrier}) must be below damping_threshold "
                f"({self.damping_threshold}): the barrier is evaluated inside the damping zone"
            )

    @classmethod
    def from_mapping(cls, values: dict) -> ResolverConfig:
        """From a parameter dictionary (e.g. a node's); unknown keys are a ValueError."""
        known = {field.name for field in dataclasses.fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(f"unknown resolver parameters {unknown}; known: {sorted(known)}")
        return cls(**values)


@dataclasses.dataclass(slots=True)
class Resolution:
    """One cycle's joint rates and why they are what they are."""

    joint_rates: np.ndarray
    """(n,) rad/s, ``robot.joint_names`` order; always finite."""
    status: Status
    """The most severe condition that applied (:data:`SEVERITY`)."""
    flags: int
    """Bit ``1 << code`` set for every condition that applied."""
    manipulability: float
    """m of eq. (5) at this configuration (0 when not evaluated: invalid input)."""
    min_distance: float
    """Chaser-target distance (m); ``inf`` without a target or when it could not be computed."""
    scale: float
    """Uniform factor applied for the joint rate limit (1: none)."""
    rate_ratio: float
    """max_i |q̇_i| / limit_i before that scaling (> 1: the limit was exceeded; continuous in the input)."""
    damping: float
    """λ used by the damped inverse (0: none)."""
    locked_joints: tuple[str, ...] = ()
    """Joints held at their position margin this cycle."""
    position_error: float = 0.0
    """Tracking position error |p_d − p| (m), when tracking."""
    orientation_error: float = 0.0
    """Tracking orientation error angle (rad), when tracking."""
    detail: str = ""
    """Why the input was rejected (INVALID_COMMAND), or which objective was unavailable this cycle."""

    def has(self, status: Status) -> bool:
        """Whether ``status`` applied this cycle (several may, :attr:`status` is the most severe)."""
        return bool(self.flags & (1 << status))

    def add(self, status: Status, detail: str = "") -> Resolution:
        """Record one more condition (e.g. a node's COMMAND_STALE while it ramps down); returns self."""
        self.flags |= 1 << status
        self.status = _worst(self.flags)
        if detail:
            self.detail = f"{self.detail}; {detail}" if self.detail else detail
        return self

    @property
    def text(self) -> str:
        """Human-readable summary, built on demand (not on the hot path)."""
        parts = [s.description for s in SEVERITY if self.has(s)]
        if self.detail:
            parts.append(self.detail)
        if self.has(Status.JOINT_RATE_SCALED):
            parts.append(f"scale {self.scale:.3g} (peak at {self.rate_ratio:.3g}x the limit)")
        if self.locked_joints:
            parts.append("locked: " + ", ".join(self.locked_joints))
        if self.damping:
            parts.append(f"damping {self.damping:.3g} at manipulability {self.manipulability:.3g}")
        return "; ".join(parts) if parts else Status.NO_WARNING.description


_BITS = {status: 1 << int(status) for status in Status}  # IntEnum arithmetic is slow on the hot path
_SEVERITY_BITS = tuple((_BITS[status], status) for status in SEVERITY)


def _flag(*statuses: Status) -> int:
    bits = 0
    for status in statuses:
        bits |= _BITS[status]
    return bits


def _worst(flags: int) -> Status:
    for bit, status in _SEVERITY_BITS:
        if flags & bit:
            return status
    return Status.NO_WARNING


def _finite(vector: np.ndarray) -> bool:
    # One dot product: NaN and Inf propagate into it (and so do entries above ~1e154, rejected too).
    return math.isfinite(float(vector @ vector))


class Resolver:
    """Twist → joint rates for one robot, paper eq. (3) with limits, damping and barriers.

    Re-entrant: it keeps no state between calls, and the robot gives each thread its own scratch data.

    >>> import numpy as np
    >>> from ff_kinematics import FreeFloatingRobot
    >>> resolver = Resolver(FreeFloatingRobot.reference("tecsas"))
    >>> q = np.array([1.119, -1.421, -0.873, 2.307, 0.511, 2.714, -0.466])
    >>> result = resolver.resolve(q, [0, 0, 0, 0, 0, 0, 1], [0.01, 0, 0, 0, 0, 0])
    >>> result.status.name, bool(np.all(np.abs(result.joint_rates) <= np.radians(5) + 1e-12))
    ('NO_WARNING', True)
    """

    def __init__(
        self,
        robot: FreeFloatingRobot,
        config: ResolverConfig | None = None,
        target: TargetSatellite | None = None,
    ):
        """``target`` (its geometry) enables the distance objective and barrier when a pose is given."""
        self.robot = robot
        self.config = config = config or ResolverConfig()
        self.target = target
        n = robot.n
        robot_limit = np.where(
            np.isfinite(robot.velocity_limits) & (robot.velocity_limits > 0), robot.velocity_limits, np.inf
        )
        own_limit = _per_joint("max_joint_rate", config.max_joint_rate, n, positive=True)
        if np.ndim(config.max_joint_rate) == 0:  # a single value is the arm's limit; wheels keep their own
            own_limit[len(robot.arm_joint_names) :] = np.inf
        above = np.isfinite(own_limit) & (own_limit > robot_limit * (1.0 + 1e-12))
        if above.any():
            names = [robot.joint_names[i] for i in np.flatnonzero(above)]
            raise ValueError(
                f"max_joint_rate {np.round(own_limit[above], 6).tolist()} rad/s is above the robot's velocity "
                f"limits {np.round(robot_limit[above], 6).tolist()} rad/s of {names} (URDF): give at most those"
            )
        self.rate_limits = np.minimum(own_limit, robot_limit)
        self._inverse_rate_limits = 1.0 / self.rate_limits
        margin = _per_joint("joint_margin", config.joint_margin, n, positive=False)
        bounded = np.isfinite(robot.lower) & np.isfinite(robot.upper)
        if (2.0 * margin[bounded] >= (robot.upper - robot.lower)[bounded]).any():
            raise ValueError(f"joint_margin {margin.tolist()} leaves no free range inside the joint limits")
        self.margin_upper = np.where(bounded, robot.upper - margin, np.inf)
        self.margin_lower = np.where(bounded, robot.lower + margin, -np.inf)
        # (6) is quadratic, so its gradient is affine in q: sample ff_kinematics' gradient once and apply
        # the affine map per cycle (its argument checks cost ~15 µs a call, the map ~1 µs).
        _, self._limit_gradient_at_zero = joint_limit_gradient(np.zeros(n), robot.lower, robot.upper)
        _, at_one = joint_limit_gradient(np.ones(n), robot.lower, robot.upper)
        self._limit_gradient_slope = at_one - self._limit_gradient_at_zero
        self._damped = config.inverse == "damped"
        self._zero_rates = np.zeros(n)
        self._zero_rates.setflags(write=False)

    # ---------------------------------------------------------------------------------------- cycle
    def resolve(self, q, base_pose, ee_twist, target_pose=None) -> Resolution:
        """Joint rates for the end-effector twist ``ee_twist`` ([v; ω], world axes, at the ee origin).

        ``target_pose`` (7-vector) enables the distance objective and barrier when the resolver has a
        target. A NaN or Inf anywhere, or a non-unit base quaternion, gives zero rates and
        INVALID_COMMAND; wrong shapes are a ValueError.
        """
        q, base_pose, ee_twist = self._checked(q, base_pose, ee_twist, target_pose)
        problem = self._invalid_reason(q, base_pose, ee_twist, target_pose)
        if problem:
            return self.invalid(problem)
        return self._resolve(*self._evaluate(q, base_pose), q, ee_twist, target_pose)

    def track(
        self, q, base_pose, desired_pose, desired_twist, gain: np.ndarray, target_pose=None
    ) -> Resolution:
        """Closed-loop tracking: resolve v_E = v_d + K e, paper eq. (13), e measured at this state.

        ``gain`` from :func:`ff_teleop.tracking.tracking_gain`. The result carries the tracking errors.
        """
        q, base_pose, desired_twist = self._checked(q, base_pose, desired_twist, target_pose)
        desired_pose = np.asarray(desired_pose, dtype=float)
        if desired_pose.shape != (7,):
            raise ValueError(f"desired_pose must have shape (7,), got {desired_pose.shape}")
        problem = self._invalid_reason(q, base_pose, desired_twist, target_pose)
        if not problem and not _finite(desired_pose):
            problem = f"desired_pose has a NaN, Inf or out-of-range entry: {desired_pose.tolist()}"
        problem = problem or self._quaternion_problem("desired_pose", desired_pose)
        if problem:
            return self.invalid(problem)
        return self.track_unchecked(q, base_pose, desired_pose, desired_twist, gain, target_pose)

    def track_unchecked(
        self, q, base_pose, desired_pose, desired_twist, gain: np.ndarray, target_pose=None
    ) -> Resolution:
        """:meth:`track` without its input checks, for a caller whose inputs are valid by construction
        (float arrays of the right shapes, finite, unit quaternions), e.g. a simulation of its own state
        (ff_planner's cost). Invalid input here is not reported as INVALID_COMMAND.
        """
        evaluated = self._evaluate(q, base_pose)
        error = pose_error(desired_pose, self.robot.tool_pose_at(evaluated[0]))
        twist = closed_loop_twist(desired_twist, error, gain)
        result = self._resolve(*evaluated, q, twist, target_pose)
        result.position_error = math.sqrt(float(error[:3] @ error[:3]))
        result.orientation_error = orientation_error_angle(error[3:])
        return result

    def invalid(self, detail: str) -> Resolution:
        """Zero rates with INVALID_COMMAND and the reason (also for a node's own input checks)."""
        return self.at_rest(Status.INVALID_COMMAND, detail)

    def at_rest(self, status: Status, detail: str = "") -> Resolution:
        """Zero rates with ``status`` — what a node publishes when paused, or for a rejected command."""
        return Resolution(
            joint_rates=self._zero_rates.copy(),
            status=status,
            flags=_flag(status),
            manipulability=0.0,
            min_distance=math.inf,
            scale=0.0,
            rate_ratio=0.0,
            damping=0.0,
            detail=detail,
        )

    # ------------------------------------------------------------------------------------- inputs
    def _checked(self, q, base_pose, twist, target_pose):
        q = np.asarray(q, dtype=float)
        base_pose = np.asarray(base_pose, dtype=float)
        twist = np.asarray(twist, dtype=float)
        if q.shape != (self.robot.n,):
            raise ValueError(f"q must have shape ({self.robot.n},), got {q.shape}")
        if base_pose.shape != (7,):
            raise ValueError(f"base_pose must have shape (7,), got {base_pose.shape}")
        if twist.shape != (6,):
            raise ValueError(f"twist must have shape (6,), got {twist.shape}")
        if target_pose is not None and np.shape(target_pose) != (7,):
            raise ValueError(f"target_pose must have shape (7,), got {np.shape(target_pose)}")
        return q, base_pose, twist

    def _invalid_reason(self, q, base_pose, twist, target_pose) -> str:
        """Empty if every input is finite and every quaternion unit, else the reason."""
        poses = [("base_pose", base_pose)]
        if target_pose is not None:
            poses.append(("target_pose", np.asarray(target_pose, dtype=float)))
        vectors = [("q", q), ("twist", twist), *poses]
        # Fast path first: one sum of dot products is finite only if every entry is.
        if not math.isfinite(sum(float(vector @ vector) for _, vector in vectors)):
            for name, vector in vectors:
                if not _finite(vector):
                    return f"{name} has a NaN, Inf or out-of-range entry: {vector.tolist()}"
        for name, pose in poses:
            problem = self._quaternion_problem(name, pose)
            if problem:
                return problem
        return ""

    @staticmethod
    def _quaternion_problem(name: str, pose: np.ndarray) -> str:
        norm = math.sqrt(float(pose[3:] @ pose[3:]))
        if abs(norm - 1.0) > QUATERNION_TOLERANCE:
            return f"{name} quaternion has norm {norm:.9g}, not 1"
        return ""

    # ------------------------------------------------------------------------------------- solving
    def _evaluate(self, q, base_pose):
        """The robot evaluated at this state once for the whole cycle: (data, J*)."""
        data = self.robot.thread_data()
        return data, self.robot.generalized_jacobian(q, base_pose, data=data)

    def _resolve(self, data, jacobian, q, ee_twist, target_pose) -> Resolution:
        # Manipulability (5) from the Cholesky factor of J J^T, which the gradient and (2) reuse.
        factor, m = gram_cholesky(jacobian)
        phi, complete_phi, m_gradient, distance, d_gradient, unavailable = self._objectives(
            data, q, target_pose, jacobian, factor, m
        )
        barriers, flags = self._barriers(m, m_gradient, distance, d_gradient)
        rates, damping, free, solve_flags = self._solve(
            jacobian, factor, m, ee_twist, phi, complete_phi, barriers, q
        )
        flags |= solve_flags
        locked: tuple[str, ...] = ()
        if free is not None:
            flags |= _flag(Status.JOINT_BOUND)
            locked = tuple(name for name, f in zip(self.robot.joint_names, free, strict=True) if f == 0.0)
        ratio = max(map(abs, (rates * self._inverse_rate_limits).tolist()))
        scale = 1.0
        if ratio > 1.0:
            scale = 1.0 / ratio
            rates = rates * scale
            flags |= _flag(Status.JOINT_RATE_SCALED)
        if not _finite(rates):
            return self.invalid(f"joint rates not finite at q={q.tolist()}")
        return Resolution(
            joint_rates=rates,
            status=_worst(flags),
            flags=flags,
            manipulability=m,
            min_distance=distance,
            scale=scale,
            rate_ratio=ratio,
            damping=damping,
            locked_joints=locked,
            detail=f"{' and '.join(unavailable)} not available (not finite) this cycle"
            if unavailable
            else "",
        )

    def _objectives(self, data, q, target_pose, jacobian, factor, m: float):
        """φ of eq. (4) and the gradients the barriers need: ``(φ, complete φ, ∇m, d, ∇d, unavailable)``.

        Where (3) is solved with the pure pseudo-inverse and no singularity barrier applies (the planner,
        and teleop away from singularities), only the null-space part of ∇m moves the arm:
        (E − J†J)∇m = N Nᵀ∇m with N a basis of J's null space, so φ holds k_m N (Nᵀ∇m), the n − 6
        derivatives of m along N (one Pinocchio pass each, where ∇m costs n), and the joint rates are
        the same. Also with joints locked: the part left out is J's row space, Jᵀa, whose free part
        (J F)ᵀa lies in the locked task's row space, which (3) projects away too. Not where the inverse
        is damped (its null-space term keeps some of φ's row-space part): ``complete φ`` is then a
        function giving φ with the whole k_m ∇m for a pass that damps (locking can lower the task's
        manipulability into the damping zone), else None. A library result that is not finite leaves
        that objective and its barrier out of this cycle (named in ``unavailable``) rather than
        poisoning the rates.
        """
        robot, config = self.robot, self.config
        phi = self._zero_rates
        if config.joint_limit_gain > 0.0:
            phi = config.joint_limit_gain * (self._limit_gradient_slope * q + self._limit_gradient_at_zero)
        unavailable = []
        m_gradient = None
        complete_phi = None
        barrier_needs_it = config.singularity_barrier > 0.0 and m < config.damping_threshold
        damped = self._damped and m < config.damping_threshold  # λ > 0: J† is not the projector's
        if config.manipulability_gain > 0.0 or barrier_needs_it:
            _, weight = manipulability_weight(jacobian, factor, m)
            if barrier_needs_it or damped or factor is None:
                m_gradient = robot.generalized_jacobian_gradient(data, weight)
                gradient_part = m_gradient
            else:
                basis = null_space_basis(jacobian, factor)
                gradient_part = basis @ robot.generalized_jacobian_gradient(data, weight, basis)
            if not _finite(gradient_part):
                m_gradient = None
                unavailable.append("manipulability gradient")
            elif config.manipulability_gain > 0.0:
                if m_gradient is None:
                    rest = phi

                    def complete_phi(rest=rest, gain=config.manipulability_gain):
                        return rest + gain * robot.generalized_jacobian_gradient(data, weight)

                phi = phi + config.manipulability_gain * gradient_part
        distance, d_gradient = math.inf, None
        wanted = config.distance_gain > 0.0 or config.min_target_distance > 0.0
        if target_pose is not None and self.target is not None and wanted:
            placement = pin.XYZQUATToSE3(normalized_pose(target_pose))  # checked by the callers
            distance, d_gradient = distance_gradient_at(robot, data, self.target, placement)
            if not (math.isfinite(distance) and _finite(d_gradient)):
                distance, d_gradient = math.inf, None
                unavailable.append("chaser-target distance")
            elif config.distance_gain > 0.0:
                phi = phi + config.distance_gain * d_gradient
                if complete_phi is not None:
                    manipulability_phi, d_term = complete_phi, config.distance_gain * d_gradient

                    def complete_phi():
                        return manipulability_phi() + d_term

        return phi, complete_phi, m_gradient, distance, d_gradient, unavailable

    def _barriers(self, m, m_gradient, distance, d_gradient):
        """Half-spaces ``∇h · q̇ >= −α max(0, h − h_min)`` as (gradient, bound, status), and flags."""
        config = self.config
        barriers, flags = [], 0
        if m_gradient is not None and config.singularity_barrier > 0.0 and m < config.damping_threshold:
            halted = m <= config.singularity_barrier
            bound = -config.barrier_rate * max(0.0, m - config.singularity_barrier)
            barriers.append(
                (
                    m_gradient,
                    bound,
                    Status.HALT_FOR_SINGULARITY if halted else Status.DECELERATE_FOR_SINGULARITY,
                )
            )
        if d_gradient is not None and config.min_target_distance > 0.0:
            bound = -config.barrier_rate * max(0.0, distance - config.min_target_distance)
            barriers.append((d_gradient, bound, Status.TOO_CLOSE_TO_TARGET))
            if distance <= config.min_target_distance:
                flags |= _flag(Status.TOO_CLOSE_TO_TARGET)
        return barriers, flags

    def _solve(self, jacobian, factor, m, ee_twist, phi, complete_phi, barriers, q):
        """(3) with the null-space cap and the barriers, re-solved with each joint that would go
        further into its margin locked (zero column), until none does. ``(rates, λ, free, flags)``;
        ``free`` is None when no joint was locked, else 1 for free joints and 0 for locked ones.
        ``complete_phi``: see :meth:`_objectives` (called before a pass that damps).
        """
        config, flags = self.config, 0
        above, below = q > self.margin_upper, q < self.margin_lower
        in_margin = True in (above | below).tolist()
        free, rates, damping = None, self._zero_rates, 0.0
        for _ in range(self.robot.n + 1):  # each pass locks at least one more joint, or ends
            task = jacobian if free is None else jacobian * free
            if self._damped:
                task_m = m if free is None else gram_cholesky(task)[1]
                damping = damping_factor(task_m, config.damping_threshold, config.max_damping)
                if damping > 0.0 and complete_phi is not None:
                    phi, complete_phi = complete_phi(), None
            bias = phi if free is None else phi * free
            # J J^T's factor serves (2) while no joint is locked; damped or locked: a new one.
            reuse = factor if free is None and damping == 0.0 else None
            if damping == 0.0 and reuse is None and rank_deficient(task):
                # The pure pseudo-inverse (2) does not exist at this singularity (judged at RANK_TOLERANCE,
                # so on every machine alike): halt rather than drop the lost direction of the command.
                return self._zero_rates.copy(), 0.0, free, flags | _flag(Status.HALT_FOR_SINGULARITY)
            rates, null_rates = redundant_joint_rates(task, ee_twist, bias, damping, reuse)
            share = max(map(abs, (null_rates * self._inverse_rate_limits).tolist()))
            if share > config.null_space_share:
                null_rates = null_rates * (config.null_space_share / share)
            rates = rates + null_rates
            normals = [g if free is None else g * free for g, _, _ in barriers]
            usable = [i for i, g in enumerate(normals) if float(g @ g) > 1e-24]
            if usable:
                rates, binding = project_onto_half_spaces(
                    rates, [normals[i] for i in usable], [barriers[i][1] for i in usable]
                )
                for i, bound in zip(usable, binding, strict=True):
                    if bound:
                        flags |= _flag(barriers[i][2])
            pushing = (above & (rates > 0.0)) | (below & (rates < 0.0)) if in_margin else None
            if pushing is None or not pushing.any():
                break
            free = (~pushing).astype(float) if free is None else np.where(pushing, 0.0, free)
        if damping > 0.0:
            flags |= _flag(Status.DECELERATE_FOR_SINGULARITY)
        return rates, damping, free, flags
