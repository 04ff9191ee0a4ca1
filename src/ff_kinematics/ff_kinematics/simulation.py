"""The plant: a free-floating chaser driven by joint-rate commands, and a tumbling target.

What `ff_sim` runs, without ROS. A joint-rate command is what a ros2_control velocity controller
receives; the plant holds it (``command_timeout`` after which it stops the joints, as a safety
against a dead commander), saturates it at the joints' velocity limits and stops each joint at its
position limits (a joint arrives on its stop, never past it), then advances the chaser with the momentum-conserving integrator and the target
with Euler's equations.

The plants ``ff_sim`` can run are found by name (:func:`plant_class`) among the entry points of group
:data:`PLANT_ENTRY_POINTS`: ``kinematic`` is this module's :class:`Simulation`; a package above registers
another (ff_physics registers ``mujoco``, its MuJoCo plant) in its own setup.py, so this layer never
imports it (docs/architecture.md).
"""

import dataclasses
import importlib.metadata

import numpy as np

from ff_kinematics.conventions import as_pose, as_vector
from ff_kinematics.integrator import integrate
from ff_kinematics.parameters import check_fields, parameter
from ff_kinematics.robot import FreeFloatingRobot
from ff_kinematics.target import TumblingTarget


def saturated_joint_rates(command: np.ndarray, velocity_limits: np.ndarray) -> np.ndarray:
    """The commanded joint rates, each within its velocity limit (what the arm executes away from its stops).

    >>> saturated_joint_rates(np.array([0.5, -2.0, 0.1]), np.array([1.0, 1.0, 0.05])).tolist()
    [0.5, -1.0, 0.05]
    """
    # np.minimum/np.maximum are np.clip's arithmetic (none: comparisons) at half its call overhead.
    return np.minimum(np.maximum(command, -velocity_limits), velocity_limits)


def plant_joint_rates(
    q: np.ndarray,
    command: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    velocity_limits: np.ndarray,
    dt: float,
) -> np.ndarray:
    """Joint rates a real arm executes over ``dt``: saturated per joint, and stopping on the position limits."""
    rates = saturated_joint_rates(command, velocity_limits)
    return np.minimum(np.maximum(rates, (lower - q) / dt), (upper - q) / dt)


@dataclasses.dataclass(frozen=True)
class PlantConfig:
    """How the plant treats its commands."""

    command_timeout: float = parameter(
        0.5,
        "time without a command after which the joints are stopped (a safety against a dead commander) (at most 10 s)",
        unit="s",
        minimum=0.0,
        maximum=10.0,
    )

    def __post_init__(self):
        check_fields(self)


@dataclasses.dataclass
class ChaserState:
    q: np.ndarray
    base_pose: np.ndarray
    joint_rates: np.ndarray
    base_twist: np.ndarray


class HeldCommand:
    """The joint-rate command a plant holds, shared by the plants: validated when set (rad/s, in
    robot.joint_names order; NaN or Inf refused), zero once older than ``config.command_timeout`` on the
    plant's own ``time``."""

    def command(self, joint_rates: np.ndarray) -> None:
        """Set the joint-rate command (rad/s, robot.joint_names order) from now on."""
        joint_rates = np.asarray(joint_rates, dtype=float)
        if joint_rates.shape != (self.robot.n,):
            raise ValueError(f"expected {self.robot.n} joint rates, got {joint_rates.size}")
        if not np.all(np.isfinite(joint_rates)):
            raise ValueError(f"joint rate command contains NaN or Inf: {joint_rates.tolist()}")
        self._command = joint_rates.copy()
        self._command_time = self.time

    def held_command(self) -> np.ndarray:
        """The command in force now: the last one, or zero once it is older than the command timeout."""
        if self.time - self._command_time <= self.config.command_timeout:
            return self._command
        return np.zeros(self.robot.n)


PLANT_ENTRY_POINTS = "ff_kinematics.plants"
"""Entry-point group of the plants: name -> a class with :class:`Simulation`'s constructor and interface."""
PLANTS = {"kinematic": "ff_kinematics", "mujoco": "ff_physics"}
"""The plants ``ff_sim`` offers (its ``plant`` parameter's choices) -> the package that registers each."""


def plant_class(name: str) -> type:
    """The plant class registered as ``name``; ValueError naming the package to build when none is.

    >>> plant_class("kinematic") is Simulation
    True
    >>> plant_class("analytic")
    Traceback (most recent call last):
    ...
    ValueError: plant 'analytic' unknown: give kinematic or mujoco
    """
    if name not in PLANTS:
        raise ValueError(f"plant {name!r} unknown: give {' or '.join(PLANTS)}")
    found = importlib.metadata.entry_points(group=PLANT_ENTRY_POINTS, name=name)
    if not found:
        raise ValueError(
            f"plant {name!r} is not installed: no package registers it (build and source {PLANTS[name]})"
        )
    return next(iter(found)).load()


class Simulation(HeldCommand):
    """Chaser + target advanced in fixed steps; time is ``steps * dt`` whatever the wall clock does."""

    def __init__(
        self,
        robot: FreeFloatingRobot,
        target: TumblingTarget,
        q0: np.ndarray,
        base_pose0: np.ndarray,
        momentum: np.ndarray | None = None,
        config: PlantConfig | None = None,
    ):
        self.robot = robot
        self.target = target
        self.momentum = None if momentum is None else np.asarray(momentum, dtype=float)
        self.config = config or PlantConfig()
        self.time = 0.0
        self._command_time = -np.inf
        self.reset(q0, base_pose0)

    def reset(self, q: np.ndarray, base_pose: np.ndarray, target: TumblingTarget | None = None) -> None:
        """Set the chaser at rest in (q, base_pose), and the target if given; all checked before anything changes."""
        q = as_vector("joint positions", q, self.robot.n)
        if np.any(q < self.robot.lower) or np.any(q > self.robot.upper):
            raise ValueError(f"joint positions {q.tolist()} outside the joint limits")
        base_pose = as_pose("base pose", base_pose)
        zero = np.zeros(self.robot.n)
        self.state = ChaserState(q, base_pose, zero, self.robot.base_twist(q, base_pose, zero, self.momentum))
        self._command = zero
        if target is not None:
            self.target = target

    def step(self, dt: float) -> None:
        command = self.held_command()
        robot, state = self.robot, self.state
        rates = plant_joint_rates(state.q, command, robot.lower, robot.upper, robot.velocity_limits, dt)
        q, base_pose = integrate(robot, state.q, state.base_pose, rates, dt, self.momentum)
        self.state = ChaserState(q, base_pose, rates, robot.base_twist(q, base_pose, rates, self.momentum))
        self.target.step(dt)
        self.time += dt


def sinusoidal_joint_rates(
    t: float, amplitudes: np.ndarray, periods: np.ndarray, phases: np.ndarray
) -> np.ndarray:
    """A scripted joint motion: q̇_i(t) = a_i sin(2π t / T_i + φ_i), rad/s; each joint's rate stays within a_i."""
    return amplitudes * np.sin(2.0 * np.pi * t / periods + phases)
