"""The optimal-initial-configuration problem of the paper's section 5.2, as data.

The optimisation parameters are the seven arm joint coordinates q0. The docking point's initial
position and the end-effector's orientation relative to the target fix the initial end-effector pose;
with the end-effector there, q0 fixes the chaser's initial pose uniquely (:meth:`PlanningProblem.base_pose`).

The world frame is a free choice: with no gravity and zero momentum the problem is invariant under a
rigid motion of ``world`` (test_planner_cost.py checks it). The default puts the target where ff_sim
starts it (``target_initial_pose`` (3.5, 0.8, 0), unrotated, spinning about world z), so the planner's
answer can be applied to ff_sim by resetting only the chaser. Where the chaser then sits relative to the
target is what the optimiser chooses through q0.

Conventions: SI units, radians, quaternions (x, y, z, w), poses ``[x, y, z, qx, qy, qz, qw]`` in world.
Arc lengths are in degrees, as in the paper's Figure 4 (hence the ``_deg`` names).
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np
import pinocchio as pin

from ff_kinematics import REFERENCE_ROBOTS, FreeFloatingRobot, TargetSatellite, TumblingTarget
from ff_kinematics.conventions import MAX_POSITION, QUATERNION_TOLERANCE, pose_to_se3, se3_to_pose
from ff_kinematics.lie import TABLEAUS
from ff_kinematics.parameters import check_fields, default_of, parameter, parameter_fields
from ff_kinematics.target import MAX_ANGULAR_RATE
from ff_teleop import INVERSES, ControllerConfig, ResolverConfig

FIGURE_4_SETS = (
    (1.119, -1.421, -0.873, 2.307, 0.511, 2.714, -0.466),
    (1.036, -1.439, -0.751, 2.353, 0.328, 2.549, -0.342),
    (0.976, -1.479, -0.585, 2.393, 0.895, 2.607, -0.169),
    (0.786, -1.562, -1.032, 2.420, 1.079, 2.626, -0.144),
    (0.904, -1.543, -1.328, 1.899, 1.075, 2.596, -0.100),
)
"""The paper's five optimal sets (rad, Figure 4). On our robot (other zero positions and axis signs)
they are only five diverse initial guesses."""

FIGURE_4_ARCS_DEG = (246.0, 233.0, 90.0, 138.0, 104.0)
"""The arcs the paper reports for them (deg), for comparison tables only."""

(TRACKING_GAIN,) = set(default_of(ControllerConfig, "tracking_gain"))  # ff_teleop's K, equal on its six rows
"""ff_teleop's default K of eq. (13) (1/s), the problem's default: one value, as the problem has one."""

PAPER_SCHEME = {
    "inverse": "pseudo_inverse",
    "tracking_gain": 1.0,
    "joint_margin": 0.0,
    "singularity_barrier": 0.0,
    "min_target_distance": 0.0,
}
"""The paper's pure scheme, for studies that reproduce its Figure 4 and tables
(:meth:`PlanningProblem.paper_scheme`): the pure pseudo-inverse (2), K = 1 on every row, and none of
ff_teleop's guards (joint margin, singularity and distance barriers) acting before Figure 3's
constraints end the tracking. The defaults are the node suite's instead (ff_teleop's dataclasses), so
that by default the planner predicts what the suite does."""

MAX_TRACKING_STEPS = 50_000
"""The most steps one tracking simulation may take (``duration / dt``): 1 to 2.5 ms each on this 2-core
machine, so at most a minute, and its precomputed target motion 5.6 MB. The node's default problem takes
180 (dt 0.5 s), dt 0.01 s over the full turn 9000; a request beyond it (dt 1e-6, spin_rate 1e-9,
max_arc_deg 1e9) is refused before anything is computed."""


@functools.lru_cache(maxsize=8)
def chaser_robot(name: str, urdf: str = "", ee_frame: str = "ee") -> FreeFloatingRobot:
    """The chaser a problem names: a reference robot, or the robot of ``urdf`` (its text); loaded once per
    process (constant and thread-safe, shared)."""
    if not urdf:
        return FreeFloatingRobot.reference(name)
    return FreeFloatingRobot.from_urdf_string(urdf, ee_frame)


@functools.lru_cache(maxsize=8)
def target_satellite(urdf: str = "", inertia: tuple[float, ...] | None = None) -> TargetSatellite:
    """The target a problem names: the reference target, or the target of ``urdf`` (its text), with its
    own inertia or ``inertia`` (9, row-major, kg m², about the centre of mass, target frame); shared."""
    satellite = TargetSatellite.from_urdf_string(urdf) if urdf else TargetSatellite.reference()
    if inertia is None:
        return satellite
    return dataclasses.replace(satellite, inertia=np.reshape(inertia, (3, 3)))


def _tuple(name: str, value, size: int) -> tuple[float, ...]:
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be {size} numbers, got {value!r}") from None
    if array.shape != (size,):
        raise ValueError(f"{name} must have {size} entries, got {array.size}")
    if not np.isfinite(array).all():
        raise ValueError(f"{name} must be finite (no NaN or inf), got {array.tolist()}")
    return tuple(array.tolist())


def _unit(name: str, value, size: int) -> tuple[float, ...]:
    vector = np.asarray(_tuple(name, value, size))
    norm = float(np.linalg.norm(vector))
    if size == 4 and abs(norm - 1.0) > QUATERNION_TOLERANCE:
        raise ValueError(f"{name} quaternion (x, y, z, w) = {vector.tolist()} has norm {norm:.9g}, not 1")
    if norm < 1e-9:
        raise ValueError(f"{name} must not be zero")
    return tuple((vector / norm).tolist())


@dataclasses.dataclass(frozen=True)
class PlanningProblem:
    """Section 5.2's problem with the paper's values as defaults; validated on construction.

    Hashable and picklable (strings and tuples only), so it travels to worker processes and keys their
    caches: a robot given as a FreeFloatingRobot is kept as its URDF text, from which each process loads it
    once (:attr:`chaser`).
    """

    robot: str | FreeFloatingRobot = "tecsas"
    """The chaser: a reference robot's name, or a FreeFloatingRobot loaded from a URDF (then kept as its
    name, ``robot_urdf`` and ``ee_frame``). Arm-only robots (no reaction wheels), any number of joints."""
    robot_urdf: str = ""
    """The chaser's URDF text; empty: the reference robot ``robot``."""
    ee_frame: str = "ee"
    """The chaser's tool frame (with ``robot_urdf``)."""
    target_urdf: str = ""
    """The target satellite's URDF text (geometry, mass, docking frame); empty: the reference target."""

    # ---------------------------------------------------------------- desired trajectory
    docking_position: tuple[float, ...] = parameter(
        (3.9, 0.8, 0.65),
        "initial position of the docking point in world (3); default: ff_sim's default target pose",
        unit="m",
        minimum=-MAX_POSITION,
        maximum=MAX_POSITION,
    )
    target_orientation: tuple[float, ...] = parameter(
        (0.0, 0.0, 0.0, 1.0), "initial attitude of the target frame in world, quaternion (x, y, z, w)"
    )
    spin_axis: tuple[float, ...] = parameter(
        (0.0, 0.0, 1.0),
        "spin axis in the target frame (normalised), the axis of the docking point's circle; a principal "
        "axis of the target unless initial_angular_velocity makes the target tumble",
    )
    spin_rate: float = parameter(
        math.radians(4.0),
        "target spin rate; the docking point moves on its circle at this angular rate (0: the target at "
        "rest; with initial_angular_velocity, its magnitude; at most one turn a second, "
        "ff_kinematics.target.MAX_ANGULAR_RATE)",
        unit="rad/s",
        minimum=0.0,
        maximum=MAX_ANGULAR_RATE,
    )
    initial_angular_velocity: tuple[float, ...] | None = None
    """The target's angular velocity at t = 0 (rad/s, target frame), for a torque-free tumble: its attitude
    then follows Euler's equations with the target's inertia (:class:`ff_kinematics.TumblingTarget`), and
    off a principal axis the docking point moves on a non-circular path. None: a uniform spin at
    ``spin_rate`` about ``spin_axis``. Given, it sets ``spin_rate`` to its magnitude; along a principal
    axis it is that uniform spin."""
    target_inertia: tuple[float, ...] | None = None
    """The target's inertia for its motion (kg m², 9 numbers row-major, about its centre of mass in the
    target frame); None: its URDF's."""
    radius: float = parameter(
        0.4,
        "radius of the docking point's circle, concentric with the target's spin axis",
        unit="m",
        minimum=0.0,
        maximum=100.0,
    )
    docking_height: float = parameter(
        0.65,
        "docking point's offset along the spin axis from the target's centre of mass",
        unit="m",
        minimum=-100.0,
        maximum=100.0,
    )
    relative_orientation: tuple[float, ...] | None = None
    """End-effector orientation in the target frame, quaternion (x, y, z, w); constant along the arc.
    None: the target model's grasp (``TargetSatellite.grasp_pose``; for the reference target a half turn
    about x, so the tool's approach axis z points down the target's face normal onto the grapple post)."""

    # ---------------------------------------------------------------- constraints (Figure 3)
    max_joint_rate: float = parameter(
        default_of(ResolverConfig, "max_joint_rate"),
        "joint rate limit, at most the robot's own velocity limits; default ff_teleop's (the paper's 5 deg/s)",
        unit="rad/s",
        minimum=0.0,
        exclusive_minimum=True,
    )
    min_distance: float = parameter(
        0.5,
        "minimum distance between the two satellites (chaser base and target bodies)",
        unit="m",
        minimum=0.0,
        maximum=100.0,
    )
    min_manipulability: float = parameter(
        1e-3, "minimum manipulability (5) of J* (tecsas: at most about 0.4)", minimum=0.0, maximum=10.0
    )
    joint_lower: tuple[float, ...] | None = None
    """Lower joint limits (rad); None: the robot's. Bounds of the search and a tracking constraint."""
    joint_upper: tuple[float, ...] | None = None
    """Upper joint limits (rad); None: the robot's."""

    # ---------------------------------------------------------------- tracking simulation
    dt: float = parameter(
        0.5,
        "tracking step of the cost's simulation; the node suite runs 0.01 (docs/planner.md: arcs within "
        "about 1 deg of dt = 0.01)",
        unit="s",
        minimum=1e-4,
        maximum=1.0,
    )
    max_arc_deg: float = parameter(
        360.0,
        "cap on the tracked arc (the angle the target turns, integral of |w| dt): the simulation ends there "
        "(at most ten turns, and its steps at most MAX_TRACKING_STEPS)",
        unit="deg",
        minimum=0.0,
        maximum=3600.0,
        exclusive_minimum=True,
    )
    rest_duration: float = parameter(
        90.0,
        "simulated time for a target at rest (the time of 360 deg at the paper's 4 deg/s); its arc is "
        "max_arc_deg times the fraction of it tracked",
        unit="s",
        minimum=0.0,
        exclusive_minimum=True,
    )
    tracking_gain: float = parameter(
        TRACKING_GAIN,
        "K of eq. (13), the same on all six rows; default ff_teleop's",
        unit="1/s",
        minimum=0.0,
        exclusive_minimum=True,
    )
    integration_method: str = parameter(
        "midpoint",
        "momentum-conserving integrator of the chaser (rk4 as ff_sim; midpoint gives the same arcs to 0.01 deg)",
        choices=tuple(sorted(TABLEAUS)),
    )
    # ---------------------------------------------------------------- ff_teleop's resolver (its defaults)
    inverse: str = parameter(
        default_of(ResolverConfig, "inverse"),
        "resolver inverse: damped (ff_teleop's default) or the paper's pure (2)",
        choices=INVERSES,
    )
    manipulability_gain: float = parameter(
        default_of(ResolverConfig, "manipulability_gain"),
        "k of the manipulability objective (5) in phi of (4)",
        minimum=0.0,
    )
    joint_limit_gain: float = parameter(
        default_of(ResolverConfig, "joint_limit_gain"), "k of the joint-limit objective (6)", minimum=0.0
    )
    distance_gain: float = parameter(
        default_of(ResolverConfig, "distance_gain"), "k of the chaser-target distance objective", minimum=0.0
    )
    null_space_share: float = parameter(
        default_of(ResolverConfig, "null_space_share"),
        "largest fraction of each joint's rate limit the null-space term may use",
        minimum=0.0,
        maximum=math.inf,
        exclusive_minimum=True,
    )
    joint_margin: float = parameter(
        default_of(ResolverConfig, "joint_margin"),
        "ff_teleop's band inside each position limit where a joint may only move out (0: off)",
        unit="rad",
        minimum=0.0,
    )
    singularity_barrier: float = parameter(
        default_of(ResolverConfig, "singularity_barrier"),
        "ff_teleop's manipulability below which it may not decrease further (0: off)",
        minimum=0.0,
    )
    min_target_distance: float = parameter(
        default_of(ResolverConfig, "min_target_distance"),
        "ff_teleop's chaser-target distance below which it may not decrease further (0: off)",
        unit="m",
        minimum=0.0,
    )

    def __post_init__(self):
        setattr_ = object.__setattr__
        if isinstance(self.robot, FreeFloatingRobot):
            if not self.robot.urdf:
                raise ValueError(
                    f"robot {self.robot.name!r} was not loaded from a URDF (FreeFloatingRobot.from_urdf): the "
                    "planner's workers load the robot from its URDF text"
                )
            setattr_(self, "robot_urdf", self.robot.urdf)
            setattr_(self, "ee_frame", self.robot.ee_frame)
            setattr_(self, "robot", self.robot.name)
        elif not self.robot_urdf and self.robot not in REFERENCE_ROBOTS:
            raise ValueError(
                f"robot must be one of {REFERENCE_ROBOTS} or a FreeFloatingRobot (or robot_urdf given), "
                f"got {self.robot!r}"
            )
        robot = self.chaser
        if self.robot_urdf:
            setattr_(self, "robot", robot.name)
        arm = len(robot.arm_joint_names)
        if arm != robot.n:
            raise ValueError(f"robot {self.robot!r} has reaction wheels; the planner handles arm-only robots")
        setattr_(self, "docking_position", _tuple("docking_position", self.docking_position, 3))
        setattr_(self, "target_orientation", _unit("target_orientation", self.target_orientation, 4))
        setattr_(self, "spin_axis", _unit("spin_axis", self.spin_axis, 3))
        if self.target_inertia is not None:
            setattr_(self, "target_inertia", _tuple("target_inertia", self.target_inertia, 9))
            try:
                self.satellite  # noqa: B018 (the rigid-body check of TargetSatellite)
            except ValueError as error:
                raise ValueError(f"target_inertia: {error}") from None
        if self.initial_angular_velocity is not None:
            velocity = _tuple("initial_angular_velocity", self.initial_angular_velocity, 3)
            setattr_(self, "initial_angular_velocity", velocity)
            setattr_(self, "spin_rate", math.sqrt(sum(w * w for w in velocity)))
        if self.relative_orientation is None:
            setattr_(self, "relative_orientation", tuple(self.satellite.grasp_pose[3:].tolist()))
        setattr_(self, "relative_orientation", _unit("relative_orientation", self.relative_orientation, 4))
        check_fields(self)
        for field, spec in parameter_fields(self):
            if isinstance(getattr(self, field.name), int | float) and not spec.choices:
                setattr_(self, field.name, float(getattr(self, field.name)))
        if self.max_joint_rate > float(robot.velocity_limits.min()) * (1.0 + 1e-12):
            raise ValueError(
                f"max_joint_rate {self.max_joint_rate:g} rad/s exceeds the robot's velocity limit "
                f"{float(robot.velocity_limits.min()):g} rad/s"
            )
        lower = robot.lower if self.joint_lower is None else _tuple("joint_lower", self.joint_lower, robot.n)
        upper = robot.upper if self.joint_upper is None else _tuple("joint_upper", self.joint_upper, robot.n)
        lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
        if not (lower < upper).all():
            bad = np.flatnonzero(~(lower < upper)).tolist()
            raise ValueError(f"joint limits out of order (lower >= upper) for joints {bad}")
        if (lower < robot.lower - 1e-12).any() or (upper > robot.upper + 1e-12).any():
            raise ValueError(
                f"joint limits must lie within the robot's [{robot.lower.tolist()}, {robot.upper.tolist()}]"
            )
        setattr_(self, "joint_lower", tuple(lower.tolist()))
        setattr_(self, "joint_upper", tuple(upper.tolist()))
        # Before anything integrates the target's motion (a tumble's duration is its integral).
        if not self._longest_duration() / self.dt <= MAX_TRACKING_STEPS:  # also inf: a subnormal spin_rate
            raise ValueError(
                f"a tracking simulation would take up to {self._longest_duration() / self.dt:.3g} steps "
                f"(max_arc_deg {self.max_arc_deg:g} deg at {math.degrees(self.spin_rate):.3g} deg/s, "
                f"dt {self.dt:g} s); at most {MAX_TRACKING_STEPS}: raise dt or spin_rate, or lower max_arc_deg"
            )
        # Last, with everything else valid: a uniform spin needs a principal axis (the library checks).
        if self.initial_angular_velocity is None:
            TumblingTarget.uniform_spin(self.satellite, self.target_pose(), self.spin_rate, self.spin_axis)

    @classmethod
    def paper_scheme(cls, **fields) -> PlanningProblem:
        """The problem with the paper's pure scheme (:data:`PAPER_SCHEME`) and ``fields``: what the studies
        reproducing the paper's Figure 4 and tables solve.

        >>> PlanningProblem.paper_scheme().resolver_config().inverse
        'pseudo_inverse'
        >>> PlanningProblem().resolver_config() == ResolverConfig()  # by default, ff_teleop's resolver
        True
        """
        return cls(**{**PAPER_SCHEME, **fields})

    def replace(self, **changes) -> PlanningProblem:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    # ------------------------------------------------------------------------ derived quantities
    @property
    def chaser(self) -> FreeFloatingRobot:
        """The chaser robot (loaded once per process)."""
        return chaser_robot(self.robot, self.robot_urdf, self.ee_frame)

    @property
    def satellite(self) -> TargetSatellite:
        """The target satellite (loaded once per process)."""
        return target_satellite(self.target_urdf, self.target_inertia)

    @property
    def lower(self) -> np.ndarray:
        return np.array(self.joint_lower)

    @property
    def upper(self) -> np.ndarray:
        return np.array(self.joint_upper)

    @property
    def tumbling(self) -> bool:
        """Whether the target's motion is a torque-free tumble from initial_angular_velocity (at rest or in
        uniform spin otherwise)."""
        return self.initial_angular_velocity is not None and self.spin_rate > 0.0

    @property
    def duration(self) -> float:
        """Simulated time (s) to the arc cap: max_arc / spin_rate; a target at rest: rest_duration; a
        tumble: when the angle it has turned reaches max_arc (``ff_planner.cost.TargetMotion``)."""
        if self.tumbling:
            from ff_planner.cost import TargetMotion  # the tumble's time is its integrated motion's

            return TargetMotion.of(self).duration
        if self.spin_rate == 0.0:
            return self.rest_duration
        return math.radians(self.max_arc_deg) / self.spin_rate

    @property
    def step_gain(self) -> float:
        """The gain (1/s) of (13) for the simulation's step dt: (1 - exp(-K dt)) / dt.

        ff_teleop's 100 Hz loop decays the tracking error as exp(-K t); one step of dt with this gain
        decays it by the same factor, exp(-K dt), and K dt below 1 at any K and dt (with K itself, the
        coarse step would overshoot from K dt = 1 on). It tends to K as dt -> 0.

        >>> problem = PlanningProblem(dt=0.5, tracking_gain=2.0)
        >>> round(problem.step_gain, 4), round(1.0 - problem.step_gain * problem.dt, 4), round(math.exp(-1.0), 4)
        (1.2642, 0.3679, 0.3679)
        """
        return -math.expm1(-self.tracking_gain * self.dt) / self.dt

    @property
    def initial_body_rate(self) -> np.ndarray:
        """The target's angular velocity at t = 0, target frame (rad/s)."""
        if self.initial_angular_velocity is not None:
            return np.array(self.initial_angular_velocity)
        return self.spin_rate * np.array(self.spin_axis)

    def _longest_duration(self) -> float:
        """An upper bound of :attr:`duration` (s) computed without integrating anything: a tumble's |w|
        stays above |L| / I_max, so its turned angle reaches the cap by then (``TargetMotion.of``)."""
        if self.tumbling:
            inertia = self.satellite.inertia
            slowest = float(np.linalg.norm(inertia @ self.initial_body_rate)) / float(
                np.linalg.eigvalsh(inertia)[-1]
            )
            return math.radians(self.max_arc_deg) / slowest if slowest > 0.0 else math.inf
        return self.duration

    @property
    def tracking_steps(self) -> int:
        """The most steps (resolver calls) one tracking simulation takes: to the arc cap, and t = 0 (a
        tumble: the steps ``TargetMotion.of`` integrates at most)."""
        steps = math.ceil(self._longest_duration() / self.dt - 1e-9) + 1
        return steps + 1 if self.tumbling else steps

    def docking_point_in_target(self) -> np.ndarray:
        """Docking point (m, target frame): centre of mass + height along the axis + radius outwards.

        The outward direction is that of the reference satellite's docking point off the axis (target
        x for the reference), so the defaults give the satellite's own docking point (0.4, 0, 0.65).
        """
        satellite = self.satellite
        axis = np.array(self.spin_axis)
        offset = satellite.docking_offset[:3] - satellite.com
        radial = offset - (offset @ axis) * axis
        if np.linalg.norm(radial) < 1e-9:  # docking point on the axis: any perpendicular direction
            radial = np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0])
        radial /= np.linalg.norm(radial)
        return satellite.com + self.docking_height * axis + self.radius * radial

    def target_pose(self) -> np.ndarray:
        """Initial pose of the target frame in world (docking point at ``docking_position``)."""
        rotation = pin.Quaternion(np.array(self.target_orientation)).toRotationMatrix()
        position = np.array(self.docking_position) - rotation @ self.docking_point_in_target()
        return np.concatenate((position, self.target_orientation))

    def target_angular_velocity(self) -> np.ndarray:
        """Target angular velocity (rad/s, world axes) at t = 0."""
        rotation = pin.Quaternion(np.array(self.target_orientation)).toRotationMatrix()
        return rotation @ self.initial_body_rate

    def grasp_pose_in_target(self) -> np.ndarray:
        """The tool's pose at the grasp in the target frame: on the docking point, at the relative
        orientation. Tracking keeps the end-effector on this frame as the target turns."""
        return np.concatenate((self.docking_point_in_target(), self.relative_orientation))

    def initial_ee_pose(self) -> np.ndarray:
        """Desired end-effector pose at t = 0: the grasp frame at the target's initial pose."""
        return se3_to_pose(pose_to_se3(self.target_pose()) * pose_to_se3(self.grasp_pose_in_target()))

    def base_pose(self, q0) -> np.ndarray:
        """Chaser base pose for arm configuration q0 with the end-effector on its initial pose.

        base = ee_desired ∘ (ee in base_link at q0)^-1: computed, not searched (section 5.2).
        """
        robot = self.chaser
        identity = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
        ee_in_base = pose_to_se3(robot.ee_pose(q0, identity))
        return se3_to_pose(pose_to_se3(self.initial_ee_pose()) * ee_in_base.inverse())

    def resolver_config(self) -> ResolverConfig:
        """The resolver settings of the tracking simulation, also what ff_teleop must run to match it
        (by default ff_teleop's own: the problem's defaults are its dataclass's)."""
        return ResolverConfig(
            inverse=self.inverse,
            manipulability_gain=self.manipulability_gain,
            joint_limit_gain=self.joint_limit_gain,
            distance_gain=self.distance_gain,
            null_space_share=self.null_space_share,
            max_joint_rate=self.max_joint_rate,
            joint_margin=self.joint_margin,
            singularity_barrier=self.singularity_barrier,
            min_target_distance=self.min_target_distance,
        )

    def check_configuration(self, name: str, q) -> np.ndarray:
        """``q`` as a finite vector of the robot's joints within the joint limits, or ValueError naming it."""
        q = np.asarray(_tuple(name, q, len(self.joint_lower)))
        outside = np.flatnonzero((q < self.lower) | (q > self.upper)).tolist()
        if outside:
            raise ValueError(f"{name} is outside the joint limits at joints {outside}: {q.tolist()}")
        return q
