"""The cost of the paper's Figure 3: how far the chaser tracks the docking point from a start q0.

From q0 (and the base pose it implies) the tracking loop runs what ff_sim + ff_teleop run in
tracking mode, step by step:

1. ff_teleop's tracking step (:meth:`ff_teleop.Controller.tracking_step`, the same code teleop_node
   runs in tracking mode, the operator's twist at zero): the desired end-effector pose and twist on the
   target's moving grasp frame, the target a torque-free spinning body (ff_kinematics); v_E = v_d + K e,
   eq. (13), with the quaternion orientation error, and the joint rates of eq. (3) with the null-space
   objectives, the resolver configured by :meth:`PlanningProblem.resolver_config`;
3. the plant: joint rates saturated and stopped on the limits as ff_sim does
   (:func:`ff_kinematics.simulation.plant_joint_rates`), then the momentum-conserving update of q and
   of the base pose (:func:`ff_kinematics.integrate`).

Tracking stops when the first constraint is exceeded: joint limits, joint rate, chaser-target distance,
manipulability. Each is a margin g(state) >= 0; the crossing g = 0 is interpolated linearly between
the last step inside and the first outside (for the joint limits, along the step's commanded motion,
which is linear in time), so the arc is a continuous function of q0 and finite differences see a slope.
Without it the arc is a staircase of dt-sized steps, flat almost everywhere.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from collections.abc import Callable

import numpy as np
import pinocchio as pin

from ff_kinematics import TumblingTarget, integrate
from ff_kinematics.simulation import plant_joint_rates
from ff_planner.problem import PlanningProblem
from ff_teleop import ZERO_TWIST, Controller, ControllerConfig, Resolver, Status


class StopReason(enum.Enum):
    """Why tracking ended (the constraint that was exceeded first, or the arc cap)."""

    JOINT_LIMIT = "joint_limit"
    JOINT_RATE = "joint_rate"
    DISTANCE = "distance"
    MANIPULABILITY = "manipulability"
    ARC_CAP = "arc_cap"
    RESOLVER = "resolver"
    """The resolver refused the state (e.g. the pure pseudo-inverse (2) does not exist there)."""


class Cancelled(Exception):
    """Raised inside a tracking simulation (or an optimisation's objective) once its caller cancelled it."""


CANCEL_CHECK_STEPS = 128
"""A tracking simulation looks at :attr:`TrackingCost.should_stop` every this many steps (0.1 to 0.3 s)."""


CONSTRAINTS = (StopReason.JOINT_LIMIT, StopReason.JOINT_RATE, StopReason.DISTANCE, StopReason.MANIPULABILITY)
"""Order of the entries of a margin vector."""


@dataclasses.dataclass(frozen=True)
class TrackingResult:
    """The cost of one start: arc tracked, why and when it stopped."""

    arc_deg: float
    """Arc (deg) tracked until the stop, capped at max_arc_deg: of the docking point's circle, i.e. the
    angle the target turned through meanwhile (for a tumble too; a target at rest: see
    :meth:`TargetMotion.arc_deg`)."""
    stop_reason: StopReason
    stop_time: float
    """Simulated time (s) of the stop (interpolated between steps)."""
    initial_margins: np.ndarray
    """Margins (4,) at t = 0 in :data:`CONSTRAINTS` order: rad, 1 - rate/limit, m, manipulability."""
    steps: int
    """Tracking steps simulated (resolver calls)."""
    detail: str = ""


@dataclasses.dataclass(frozen=True)
class TrackingTrajectory:
    """A tracking simulation sampled at every step up to the stop, for plots and checks."""

    result: TrackingResult
    time: np.ndarray
    """(K,) s."""
    q: np.ndarray
    """(K, n) rad."""
    base_pose: np.ndarray
    """(K, 7) world."""
    joint_rates: np.ndarray
    """(K, n) rad/s the resolver commanded at each step (before the plant's saturation)."""
    rate_ratio: np.ndarray
    """(K,) max_i |q̇_i| / limit_i."""
    manipulability: np.ndarray
    distance: np.ndarray
    """(K,) m, chaser-target."""
    position_error: np.ndarray
    """(K,) m, |p_desired - p_ee|."""
    orientation_error: np.ndarray
    """(K,) rad."""

    @property
    def base_attitude_change(self) -> np.ndarray:
        """(K,) rad: rotation angle of the base attitude relative to its initial attitude."""
        return attitude_change(self.base_pose)


def attitude_change(poses: np.ndarray) -> np.ndarray:
    """Rotation angle (rad) of each pose's attitude relative to the first: 2 acos |<q_0, q_k>|."""
    quaternions = np.asarray(poses)[:, 3:]
    cosine = np.clip(np.abs(quaternions @ quaternions[0]), 0.0, 1.0)
    return 2.0 * np.arccos(cosine)


TUMBLE_SUBSTEP = 0.02
"""Longest RKMK4 sub-step (s) of a tumbling target's motion (a uniform spin needs none: one step per
tracking step is exact). At the sweep's fastest tumbles (10 deg/s) the poses agree with a 1 ms
integration to 1e-9 m (test_planner_envelope.py)."""


@dataclasses.dataclass(frozen=True)
class TargetMotion:
    """The target's motion sampled at the tracking steps (it does not depend on the chaser), and the
    arc: the angle it has turned through, the integral of |w| dt (for a uniform spin rate * t)."""

    time: np.ndarray
    """(N + 1,) s."""
    pose: np.ndarray
    """(N + 1, 7) target frame in world."""
    twist: np.ndarray
    """(N + 1, 6) its origin's velocity and angular velocity, world axes."""
    turned: np.ndarray
    """(N + 1,) rad, the angle turned through by each step."""
    duration: float
    """Simulated time (s) to the arc cap (a target at rest: the problem's rest_duration)."""
    max_arc_deg: float
    uniform_rate: float | None
    """The spin rate (rad/s) of a uniform spin or rest (the arc is then rate * t exactly), None: a tumble."""

    @classmethod
    def of(cls, problem: PlanningProblem) -> TargetMotion:
        """Steps 0..N with N dt >= the time to the arc cap. A uniform spin about a principal axis keeps
        the body rate constant, so one RKMK step per tracking step is exact; a tumble's attitude is
        integrated (Euler's equations, sub-steps of at most :data:`TUMBLE_SUBSTEP`) until it has turned
        through max_arc_deg."""
        dt, cap = problem.dt, math.radians(problem.max_arc_deg)
        pose = problem.target_pose()
        if problem.tumbling:
            rotation = pin.Quaternion(pose[3:]).toRotationMatrix()
            target = TumblingTarget(
                problem.satellite,
                pose,
                rotation @ problem.initial_body_rate,
                max_step=min(dt, TUMBLE_SUBSTEP),
            )
            # |w| of a torque-free body stays above |L| / I_max: the turned angle reaches the cap.
            slowest = float(np.linalg.norm(target.angular_momentum())) / float(
                np.linalg.eigvalsh(problem.satellite.inertia)[-1]
            )
            steps, uniform_rate = math.ceil(cap / slowest / dt) + 1, None
        else:
            target = TumblingTarget.uniform_spin(
                problem.satellite, pose, problem.spin_rate, problem.spin_axis, max_step=dt
            )
            steps, uniform_rate = math.ceil(problem.duration / dt - 1e-9), problem.spin_rate
        poses, twists, turned = [], [], []
        for k in range(steps + 1):
            poses.append(target.pose())
            twists.append(target.twist())
            turned.append(target.turned)
            if uniform_rate is None and target.turned >= cap:
                break
            if k < steps:
                target.step(dt)
        turned = np.array(turned)
        time = dt * np.arange(turned.size)
        if uniform_rate is None:  # where the turned angle, linear between steps, reaches the cap
            duration = float(np.interp(cap, turned, time))
        else:
            duration = problem.duration
        return cls(
            time, np.array(poses), np.array(twists), turned, duration, problem.max_arc_deg, uniform_rate
        )

    def arc_deg(self, time: float) -> float:
        """The arc (deg) at ``time`` (s): rate * t for a uniform spin, the turned angle (linear between
        steps) for a tumble; for a target at rest, max_arc_deg times the fraction of the horizon."""
        if self.uniform_rate is None:
            return math.degrees(float(np.interp(time, self.time, self.turned)))
        if self.uniform_rate == 0.0:
            return self.max_arc_deg * time / self.duration
        return math.degrees(self.uniform_rate * time)


class TrackingCost:
    """Figure 3's cost function for one problem. Not re-entrant: one instance per thread or process.

    >>> from ff_planner.problem import FIGURE_4_SETS, PlanningProblem
    >>> cost = TrackingCost(PlanningProblem(max_arc_deg=10.0))
    >>> cost.evaluate(FIGURE_4_SETS[0]).stop_reason.value  # the paper's set 1 puts our base inside the target
    'distance'
    """

    def __init__(self, problem: PlanningProblem):
        self.problem = problem
        self.robot = robot = problem.chaser
        self.resolver = Resolver(robot, problem.resolver_config(), problem.satellite)
        # ff_teleop's tracking step, the operator idle, its reference held on the problem's grasp pose:
        # the tool on the docking point (where the chaser starts by construction).
        self.controller = Controller(self.resolver, ControllerConfig(tracking_gain=(problem.step_gain,) * 6))
        self._grasp = problem.grasp_pose_in_target()
        self.motion = TargetMotion.of(problem)
        self.lower, self.upper = problem.lower, problem.upper
        self._limits = tuple(zip(self.lower.tolist(), self.upper.tolist(), strict=True))
        self.evaluations = 0
        """Tracking simulations run (calls of :meth:`evaluate`)."""
        self.should_stop: Callable[[], bool] | None = None
        """When set, a running simulation raises :class:`Cancelled` once it returns True."""

    # --------------------------------------------------------------------------------- margins
    def _joint_margin(self, q: np.ndarray) -> float:
        """Distance (rad) of the nearest joint to its nearest limit; negative outside."""
        # On Python floats: 1.8 µs, where two numpy reductions on 7 values take 2.9 (twice per step).
        return min(
            min(value - lower, upper - value)
            for value, (lower, upper) in zip(q.tolist(), self._limits, strict=True)
        )

    def _margins(self, q: np.ndarray, resolution, previous: list[float] | None) -> list[float]:
        """Margins of the four constraints at one step, :data:`CONSTRAINTS` order.

        When the library could not compute the distance this cycle (the resolver then leaves the
        objective out and reports ``inf``), the last known margin stands in for it.
        """
        problem = self.problem
        distance = resolution.min_distance - problem.min_distance
        if not math.isfinite(distance):
            distance = math.inf if previous is None else previous[2]
        return [
            self._joint_margin(q),
            1.0 - resolution.rate_ratio,
            distance,
            resolution.manipulability - problem.min_manipulability,
        ]

    def _resolve(self, k: int, q: np.ndarray, base_pose: np.ndarray):
        """ff_teleop's tracking step at step k with the operator idle. Its inputs are valid by
        construction (q0 checked, then the integrator's states; the target's motion), so it skips the
        input checks."""
        motion = self.motion
        return self.controller.tracking_step(
            q, base_pose, motion.pose[k], motion.twist[k], ZERO_TWIST, self.problem.dt, checked=False
        )

    def initial_margins(self, q0) -> np.ndarray:
        """The constraint margins (4,) at t = 0 (one resolver call): the inequalities given to SQP."""
        q0 = np.asarray(q0, dtype=float)
        resolution = self._resolve(0, q0, self.problem.base_pose(q0))
        return np.array(self._margins(q0, resolution, None))

    # ------------------------------------------------------------------------------ simulation
    def evaluate(self, q0) -> TrackingResult:
        """Track from q0 until a constraint is exceeded (or the cap); the cost of Figure 3."""
        return self._track(q0, None)

    def trajectory(self, q0) -> TrackingTrajectory:
        """As :meth:`evaluate`, also returning every step's state and constraint values."""
        samples: dict[str, list] = {name: [] for name in _SAMPLED}
        result = self._track(q0, samples)
        arrays = {name: np.array(values) for name, values in samples.items()}
        return TrackingTrajectory(result=result, **arrays)

    def _track(self, q0, samples: dict | None) -> TrackingResult:
        problem, robot = self.problem, self.robot
        self.evaluations += 1
        self.controller.hold_reference(self._grasp)
        q = np.asarray(q0, dtype=float)
        if q.shape != (robot.n,) or not np.isfinite(q).all():
            raise ValueError(f"q0 must be {robot.n} finite joint values, got {q.tolist()}")
        base_pose = problem.base_pose(q)
        dt, cap = problem.dt, self.motion.duration
        initial = previous = None
        should_stop = self.should_stop
        for k, t in enumerate(self.motion.time.tolist()):
            if should_stop is not None and k % CANCEL_CHECK_STEPS == CANCEL_CHECK_STEPS - 1 and should_stop():
                raise Cancelled
            resolution = self._resolve(k, q, base_pose)
            margins = self._margins(q, resolution, previous)
            if samples is not None:
                _sample(samples, t, q, base_pose, resolution)
            if initial is None:
                initial = np.array(margins)
            refused = resolution.status in (Status.INVALID_COMMAND, Status.HALT_FOR_SINGULARITY)
            if refused:
                return self._result(t, StopReason.RESOLVER, initial, k + 1, resolution.text)
            violated = [i for i, margin in enumerate(margins) if margin < 0.0]
            if violated:
                if previous is None:  # already outside at t = 0
                    i = min(violated, key=lambda i: margins[i])
                    stop = 0.0
                else:
                    stop, i = min(
                        (t - dt + dt * _zero_fraction(previous[i], margins[i]), i) for i in violated
                    )
                return self._result(stop, CONSTRAINTS[i], initial, k + 1, self._which(i, q, resolution))
            if t >= cap:
                return self._result(cap, StopReason.ARC_CAP, initial, k + 1)
            # A joint reaching its limit within this step, along the commanded (linear) motion.
            commanded = resolution.joint_rates
            ahead = q + dt * commanded
            ahead_margin = self._joint_margin(ahead)
            if ahead_margin < 0.0:
                stop = t + dt * _zero_fraction(margins[0], ahead_margin)
                return self._result(
                    stop, StopReason.JOINT_LIMIT, initial, k + 1, self._which(0, ahead, resolution)
                )
            rates = plant_joint_rates(q, commanded, robot.lower, robot.upper, robot.velocity_limits, dt)
            q, base_pose = integrate(
                robot, q, base_pose, rates, dt, method=problem.integration_method, checked=False
            )
            previous = margins
        raise AssertionError("the reference covers the arc cap, so the loop returns before its end")

    def _which(self, constraint: int, q: np.ndarray, resolution) -> str:
        """The joint behind a joint-limit or joint-rate stop, e.g. "joint7 upper limit"."""
        names = self.robot.joint_names
        if CONSTRAINTS[constraint] is StopReason.JOINT_LIMIT:
            below, above = self.lower - q, q - self.upper
            j = int(np.argmax(np.maximum(below, above)))
            return f"{names[j]} {'lower' if below[j] > above[j] else 'upper'} limit"
        if CONSTRAINTS[constraint] is StopReason.JOINT_RATE:
            j = int(np.argmax(np.abs(resolution.joint_rates) / self.resolver.rate_limits))
            return f"{names[j]} rate"
        return ""

    def _result(
        self, stop_time: float, reason: StopReason, initial: np.ndarray, steps: int, detail: str = ""
    ) -> TrackingResult:
        cap = self.motion.duration
        if stop_time > cap:
            stop_time, reason = cap, StopReason.ARC_CAP
        return TrackingResult(
            arc_deg=self.motion.arc_deg(stop_time),
            stop_reason=reason,
            stop_time=stop_time,
            initial_margins=initial,
            steps=steps,
            detail=detail,
        )


_SAMPLED = (
    "time",
    "q",
    "base_pose",
    "joint_rates",
    "rate_ratio",
    "manipulability",
    "distance",
    "position_error",
    "orientation_error",
)


def _sample(samples: dict, t: float, q: np.ndarray, base_pose: np.ndarray, resolution) -> None:
    for name, value in zip(
        _SAMPLED,
        (
            t,
            q.copy(),
            base_pose.copy(),
            resolution.joint_rates.copy(),
            resolution.rate_ratio,
            resolution.manipulability,
            resolution.min_distance,
            resolution.position_error,
            resolution.orientation_error,
        ),
        strict=True,
    ):
        samples[name].append(value)


def _zero_fraction(before: float, after: float) -> float:
    """Where in [0, 1] a margin going linearly from ``before`` >= 0 to ``after`` < 0 crosses zero.

    An unknown ``before`` (inf: never measured) puts the crossing at the end of the step."""
    return before / (before - after) if math.isfinite(before) else 1.0
