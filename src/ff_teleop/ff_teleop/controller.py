"""The teleop controller: what ff_teleop does with its inputs each time a command is due, without ROS.

A stamped command takes effect when it is due (:func:`ff_teleop.command_age.due_at`): on arrival, or over
a link with an ``expected_link_delay`` at its stamp plus that delay — until then it waits, in stamp order,
and the command in effect goes on; so each command drives the arm for the interval it was sent for, on the
sender's clock, and one that arrives late drives it for less, never longer.

It keeps the latest inputs (joint positions, base pose, target pose and twist, the operator's command,
each with the time it arrived on the caller's clock, in seconds) and turns them into joint rates and a
status by one safety precedence, most severe first:

1. paused → zero rates (``PAUSED``);
2. joint positions or base pose missing, invalid or older than ``state_timeout`` → zero rates: the arm's
   state is unknown (``COMMAND_STALE``, the detail says which);
3. the last command invalid (NaN/Inf, unknown frame) → zero rates; it never reaches a joint
   (``INVALID_COMMAND``);
4. no command, or the last one older than ``incoming_command_timeout`` by its arrival (when it took
   effect) or older than ``expected_link_delay + incoming_command_timeout`` by the time it was sent (its
   stamp on the sender's clock plus ``command_clock_offset``: a twist resent by DDS after a partition, or
   queued while a process was frozen, arrives now but is old; :mod:`ff_teleop.command_age`)
   → in jog mode the last rates ramp linearly to zero over ``stop_time``, from when it went stale
   (``COMMAND_STALE``); in tracking mode the command is dropped and the operator's correction is zero: the
   on-board loop goes on holding the docking point while the states are fresh (a silent link holds the
   docking point, it does not halt; the status is no warning, its text says there is no correction);
5. otherwise the resolver's rates: jog mode resolves the operator's twist (world or end-effector axes);
   tracking mode runs :meth:`Controller.tracking_step`, the closed loop (13) on a frame fixed to the
   target (the end-effector's pose relative to the target when tracking began, moved by the operator).
   A halt (2. or 3.) keeps that frame: the arm returns to it when the halt ends;
6. stabilise mode (only with the target grasped, :meth:`Controller.hold_target`) needs no operator (4. does
   not apply; the twist is not used): each cycle runs :func:`ff_teleop.stabilise.stabilise` on the grasped
   system with the measured joint rates and base twist (missing or older than ``state_timeout`` → zero
   rates, ``COMMAND_STALE``, saying which), its rates within the resolver's limits; the law's outcome is
   :attr:`Controller.stabilisation`.

:meth:`Controller.tracking_step` is also ff_planner's cost step (with the operator's twist at zero), so
the planner predicts what the node does by construction. A :class:`Controller` is stateful (the
reference, the stop ramp): one per node or per simulation.

Worked example (jog at 1 cm/s along world x; the state is 0.2 s old at the last step, so it halts)::

    >>> import numpy as np
    >>> from ff_kinematics import FreeFloatingRobot
    >>> from ff_teleop.resolver import Resolver
    >>> controller = Controller(Resolver(FreeFloatingRobot.reference("tecsas")))
    >>> controller.update_joint_positions([0.392, -0.475, -0.45, 1.43, -1.133, 0.497, -1.728], now=0.0)
    >>> controller.update_base_pose([0, 0, 0, 0, 0, 0, 1], now=0.0)
    >>> controller.update_command([0.01, 0, 0, 0, 0, 0], "world", now=0.0)
    >>> controller.step(0.01).status.name
    'NO_WARNING'
    >>> result = controller.step(0.2)
    >>> result.status.name, result.detail, float(np.abs(result.joint_rates).max())
    ('COMMAND_STALE', 'joint_states stale (0.200 s)', 0.0)
"""

from __future__ import annotations

import bisect
import dataclasses
import enum
import math
from typing import NamedTuple

import numpy as np

from ff_kinematics.conventions import as_pose, as_vector, brief, pose_to_se3
from ff_kinematics.objectives import manipulability
from ff_kinematics.parameters import check_fields, parameter
from ff_kinematics.robot import FreeFloatingRobot
from ff_teleop.command_age import CommandAge, due_at, staleness, went_stale_at
from ff_teleop.resolver import Resolution, Resolver, Status
from ff_teleop.stabilise import Stabilisation, stabilise
from ff_teleop.tracking import (
    ZERO_TWIST,
    RelativeReference,
    pose_after,
    rotate_twist,
    tracking_gain,
    twist_in_frame_axes,
)


class Mode(enum.IntEnum):
    """What the operator's twist means (the values of ff_msgs/TeleopStatus MODE_*)."""

    JOG = 0
    """The twist is the end-effector's, in world or end-effector axes."""
    TRACK = 1
    """The twist is relative to the target's docking frame; (13) keeps the end-effector on that frame."""
    STABILISE = 2
    """The target grasped: the stabilise law brings the grasped system's relative motion (and with reaction
    wheels the bus) to rest; the twist is not used."""


MODES = {"jog": Mode.JOG, "track": Mode.TRACK}
"""The modes a controller may start in (stabilise needs a grasped target: none at start)."""
NO_CORRECTION = "no operator correction, the tool held on the target's frame"
"""How a tracking status's detail starts while no fresh command corrects the reference (not a warning)."""
COMMAND_FRAMES = ("world", "ee")
MAX_WAITING = 20_000
"""Most commands waiting to take effect (10 s of a 2 kHz sender); past it the oldest waiting one is
dropped: memory stays bounded whatever a sender does."""


class _Waiting(NamedTuple):
    """A valid command received, not yet in effect."""

    due: float
    arrival: float
    sent: float | None
    twist: np.ndarray
    frame: str
    tag: object


@dataclasses.dataclass(frozen=True)
class ControllerConfig:
    """The controller's timeouts and tracking gain (SI units). Validated on construction."""

    incoming_command_timeout: float = parameter(
        0.1,
        "age after which an operator command is stale, by its arrival and by its stamp (at most 10 s: the "
        "arm must not move on an old command for longer)",
        unit="s",
        minimum=0.0,
        maximum=10.0,
    )
    expected_link_delay: float = parameter(
        0.0,
        "the one-way delay the operator-to-robot link is expected to have: a command is fresh while its "
        "stamp is within expected_link_delay + incoming_command_timeout old, and takes effect at its stamp "
        "plus this delay (0: on arrival, a LAN; at most 10 s: a ground-orbit link's one-way delay is "
        "0.3-3.5 s, and no command older than 20 s may ever move the arm)",
        unit="s",
        minimum=0.0,
        maximum=10.0,
    )
    command_clock_offset: float = parameter(
        0.0,
        "added to a command's stamp to put it on this node's clock: this host's clock minus the operator "
        "host's (0: synchronised clocks, or one host)",
        unit="s",
    )
    state_timeout: float = parameter(
        0.1,
        "age after which joint states or base pose are stale (the arm halts; at most 10 s)",
        unit="s",
        minimum=0.0,
        maximum=10.0,
    )
    stop_time: float = parameter(
        0.2,
        "time over which the joint rates ramp to zero after a command goes stale (at most 10 s)",
        unit="s",
        minimum=0.0,
        maximum=10.0,
    )
    tracking_gain: tuple[float, ...] = parameter(
        (2.0, 2.0, 2.0, 2.0, 2.0, 2.0),
        "diagonal K of eq. (13): linear x3, angular x3",
        unit="1/s",
        minimum=0.0,
        exclusive_minimum=True,
    )
    initial_mode: str = parameter("jog", "mode at start", choices=tuple(MODES))
    max_reference_step: float = parameter(
        0.05,
        "longest time the tracking reference advances in one step (a late step does not jump)",
        unit="s",
        minimum=0.0,
        exclusive_minimum=True,
    )

    def __post_init__(self):
        check_fields(self)
        tracking_gain(self.tracking_gain)  # shape and positive definiteness


@dataclasses.dataclass(frozen=True)
class GraspConfig:
    """When ff_teleop closes the capture tool (issue 19): on ``~/grasp``, or by itself."""

    auto_capture: bool = parameter(
        False,
        "close the tool by itself once ff_sim's capture status is in_tolerance (false: only on ~/grasp)",
    )
    grasp_max_distance: float = parameter(
        0.1,
        "a grasp is refused while the tool origin is farther than this from the docking point: the open "
        "tool cannot reach the fixture (nearer, outside the capture tolerance, it closes and may miss)",
        unit="m",
        minimum=0.0,
        maximum=10.0,
        exclusive_minimum=True,
    )

    def __post_init__(self):
        check_fields(self)


class Controller:
    """ff_teleop's safety precedence and tracking step around a :class:`~ff_teleop.resolver.Resolver`.

    Input methods raise ValueError for an invalid value, after forgetting the previous one: the controller then
    halts until a valid value arrives, rather than acting on a state it no longer knows.
    """

    def __init__(self, resolver: Resolver, config: ControllerConfig | None = None):
        self.resolver = resolver
        self.robot = resolver.robot
        self.config = config = config or ControllerConfig()
        self.gain = tracking_gain(config.tracking_gain)
        self.mode = MODES[config.initial_mode]
        self.paused = False
        self.reference = RelativeReference()
        self.reference_valid = False
        """False: the next tracking step resyncs the reference on the end-effector (entering tracking)."""
        self.desired_pose: np.ndarray | None = None
        """The desired end-effector pose (world) of the last tracking step; None when the last step was
        not one (jog mode, a halt)."""
        self.stabilisation: Stabilisation | None = None
        """The stabilise law's outcome in the last step (None when the last step did not run it)."""
        self.last_rates = np.zeros(self.robot.n)
        self._chaser_resolver: Resolver | None = None
        """The chaser's resolver while a target is held (:meth:`hold_target`); None: none is."""
        self._last_step: float | None = None
        self._q = self._base_pose = self._target_pose = self._target_twist = None
        self._q_stamp = self._target_stamp = self._base_twist_stamp = None
        self._q_time = self._base_time = self._base_twist_time = -math.inf
        self._joint_rates = self._base_twist = None  # measured (stabilise mode); None: not received
        self._law: Stabilisation | None = None  # the law's last step, on the state measured at _law_at
        self._law_at = self._law_stamp = None
        self._base_twist_problem = ""
        self._state_problem = {"joint_states": "", "base_pose": ""}
        # Per message: a valid target twist must not clear the problem of an invalid target pose.
        self._target_problems = {"target_pose": "", "target_twist": ""}
        self._twist = None
        self._frame = "world"
        self._command_time: float | None = None  # when the command in effect took effect
        self._command_sent: float | None = None
        self.command_tag = None
        """The ``tag`` given with the command in effect (e.g. its message's stamp; None: none)."""
        self._waiting: list[_Waiting] = []  # received, not due yet; in order of due time
        self.command_problem = ""
        """Why the last command was rejected (empty: it was valid)."""
        self._stale_since: float | None = None
        self._rates_at_stale = self.last_rates
        self._ramp_end: float | None = None  # while the rates ramp down: when they reach zero

    # ------------------------------------------------------------------------------------- inputs
    def update_joint_positions(self, q, now: float, stamp: float | None = None, rates=None) -> None:
        """Joint positions (rad, ``robot.joint_names`` order) received at ``now``; ``stamp``: when the plant
        measured them (its clock, as the target pose's ``stamp``), which tracking aligns the target to;
        ``rates``: the measured joint rates (rad/s, the stabilise law's; None: not measured)."""
        self._q = self._joint_rates = None
        self._q_stamp = stamp
        try:
            self._q = as_vector("joint positions", q, self.robot.n)
            if rates is not None:
                self._joint_rates = as_vector("joint rates", rates, self.robot.n)
            self._state_problem["joint_states"] = ""
        except ValueError as error:
            self._state_problem["joint_states"] = f"joint_states invalid: {error}"
            raise
        self._q_time = now

    def update_base_pose(self, pose, now: float) -> None:
        """Base pose 7-vector (world; quaternion x, y, z, w, unit) measured at ``now``."""
        self._base_pose = None
        try:
            self._base_pose = as_pose("base_pose", pose)
            self._state_problem["base_pose"] = ""
        except ValueError as error:
            self._state_problem["base_pose"] = f"base_pose invalid: {error}"
            raise
        self._base_time = now

    def update_base_twist(self, twist, now: float, stamp: float | None = None) -> None:
        """The base's measured twist (its origin's velocity and angular velocity, world axes, as
        :meth:`FreeFloatingRobot.base_twist`), received at ``now``: the stabilise law's (the momentum);
        ``stamp``: when the plant measured it (its clock, as the joint positions' ``stamp``)."""
        self._base_twist = None
        self._base_twist_stamp = stamp
        try:
            self._base_twist = as_vector("base_twist", twist, 6)
            self._base_twist_problem = ""
        except ValueError as error:
            self._base_twist_problem = f"base_twist invalid: {error}"
            raise
        self._base_twist_time = now

    def update_target(self, pose=None, twist=None, stamp: float | None = None) -> None:
        """Target pose (world) and/or twist (its origin's velocity and angular velocity, world axes);
        ``stamp``: when the pose was measured (the joint positions' clock)."""
        if pose is not None:
            self._target_stamp = stamp
            try:
                self._target_pose = None
                self._target_pose = as_pose("target_pose", pose)
            except ValueError as error:
                self.reject_target(str(error))
                raise
            self._target_problems["target_pose"] = ""
        if twist is not None:
            try:
                self._target_twist = None
                self._target_twist = as_vector("target_twist", twist, 6)
            except ValueError as error:
                self._target_problems["target_twist"] = f"target invalid: {error}"
                raise
            self._target_problems["target_twist"] = ""

    @property
    def _target_problem(self) -> str:
        return "; ".join(problem for problem in self._target_problems.values() if problem)

    def reject_target(self, reason: str) -> None:
        """A target pose that could not be read (e.g. in another frame): the target is unknown until a
        valid one, so tracking and the distance barrier halt (COMMAND_STALE, saying why)."""
        self._target_pose, self._target_problems["target_pose"] = None, f"target invalid: {reason}"

    def update_command(
        self, twist, frame: str, now: float, sent: float | None = None, tag: object = None
    ) -> None:
        """The operator's twist ``[v; ω]`` (m/s, rad/s) in ``frame`` axes ("world" or "ee"), received at
        ``now`` and sent at ``sent`` (s on the sender's clock: its stamp; None: judged by arrival alone).
        It takes effect at once, or over a link with an ``expected_link_delay`` when it is due (its stamp
        plus that delay; :func:`~ff_teleop.command_age.due_at`). ``tag`` comes back as
        :attr:`command_tag` while it is in effect. An invalid one (NaN/Inf, wrong size, unknown frame)
        raises ValueError and makes every step INVALID_COMMAND at once, until a valid command arrives
        (:attr:`command_problem` says why); the commands waiting are dropped. One stamped before the
        command in effect is dropped (it arrived out of order; the operator already replaced it)."""
        try:
            if frame not in COMMAND_FRAMES:
                raise ValueError(f"unknown frame {brief(frame)}: give {' or '.join(COMMAND_FRAMES)}")
            twist = as_vector("twist", twist, 6)
        except ValueError as error:
            self.reject_command(str(error), now, tag)
            raise
        config = self.config
        if self._superseded(sent, now):
            return
        due = due_at(
            now,
            sent,
            config.incoming_command_timeout,
            config.command_clock_offset,
            config.expected_link_delay,
        )
        waiting = _Waiting(due, now, sent, twist, frame, tag)
        if due <= now and not self._waiting:
            self._take_effect(waiting)
            return
        if len(self._waiting) >= MAX_WAITING:
            del self._waiting[0]
        bisect.insort(self._waiting, waiting, key=lambda entry: entry.due)
        self._take_due(now)

    def _superseded(self, sent: float | None, now: float) -> bool:
        """A command stamped before the one in effect, while that one is fresh by its stamp, arrived out
        of order: the operator already replaced it, so it is dropped (a stale one in effect — too old, or
        stamped further ahead than the timeout — is replaced, so that neither a sender whose clock jumped
        back nor one whose clock runs ahead blocks the commands after it; a zero stamp is never dropped:
        it takes effect to be refused with its reason)."""
        if not sent or self._command_sent is None or sent >= self._command_sent:
            return False
        config = self.config
        since = now - (self._command_sent + config.command_clock_offset)
        return (
            -config.incoming_command_timeout
            <= since
            <= config.expected_link_delay + config.incoming_command_timeout
        )

    def _take_due(self, now: float) -> None:
        """The newest-stamped of the commands due by ``now`` takes effect (those it passes over would have
        been in effect for less than a step: they merge into it, as twists faster than a step do)."""
        count = bisect.bisect_right(self._waiting, now, key=lambda entry: entry.due)
        if count:
            due = self._waiting[:count]
            del self._waiting[:count]
            self._take_effect(max(due, key=lambda entry: -math.inf if entry.sent is None else entry.sent))

    def _take_effect(self, command: _Waiting) -> None:
        self._command_time, self._command_sent = command.due, command.sent
        self._twist, self._frame, self.command_tag, self.command_problem = (
            command.twist,
            command.frame,
            command.tag,
            "",
        )

    def reject_command(self, reason: str, now: float, tag: object = None) -> None:
        """A command that could not be read (e.g. NaN in the message): INVALID_COMMAND until a valid one;
        the commands waiting to take effect are dropped (sent before it, they must not end the halt)."""
        self._command_time, self._twist, self.command_problem = now, None, f"command rejected: {reason}"
        self.command_tag = tag
        self._waiting.clear()

    def set_mode(self, mode: Mode) -> None:
        """Switch jog/track/stabilise; tracking needs a target pose and twist, stabilising a grasped target
        (:meth:`hold_target`). The reference restarts on the end-effector at the next tracking step."""
        mode = Mode(mode)
        if mode is Mode.TRACK and (self._target_pose is None or self._target_twist is None):
            raise ValueError("no target_pose / target_twist received: cannot track")
        if mode is Mode.STABILISE and not self.holding_target:
            raise ValueError(
                "no target grasped: stabilise brings the grasped system to rest, it needs ff_sim's capture "
                "status captured"
            )
        self.mode = mode
        self.reference_valid = False
        self._law = None

    def hold_target(self, grasped: FreeFloatingRobot) -> None:
        """After the capture (paper section 3): resolve for the grasped system (``ff_kinematics.grasp``: the
        last link carries the target), without the chaser-target distance barrier (the target is held), in
        jog mode (the target moves with the tool: there is nothing left to track)."""
        if self._chaser_resolver is None:
            self._chaser_resolver = self.resolver
        self.resolver = Resolver(grasped, self._chaser_resolver.config)
        self.robot = grasped
        self.set_mode(Mode.JOG)

    def release_target(self) -> None:
        """The latch opened: back to the chaser alone (no-op when no target is held), stabilise mode to jog
        (there is no grasped system left to bring to rest)."""
        if self._chaser_resolver is not None:
            self.resolver, self._chaser_resolver = self._chaser_resolver, None
            self.robot = self.resolver.robot
            if self.mode is Mode.STABILISE:
                self.set_mode(Mode.JOG)

    @property
    def holding_target(self) -> bool:
        return self._chaser_resolver is not None

    def grasp_problem(self, now: float, max_distance: float) -> str:
        """Why the tool may not be closed now (empty: it may): the arm's state unknown (missing, NaN, stale),
        no valid target pose, or the tool origin farther than ``max_distance`` (m) from the docking point
        (the open tool cannot reach the fixture). Closer, it closes even outside the capture tolerance, as
        a real tool would, and may miss.

        >>> from ff_kinematics import FreeFloatingRobot, TargetSatellite
        >>> controller = Controller(Resolver(FreeFloatingRobot.reference("tecsas"), target=TargetSatellite.reference()))
        >>> controller.grasp_problem(0.0, 0.1)
        'the arm state is unknown: joint_states missing'
        >>> controller.update_joint_positions([0.0] * 7, now=0.0)
        >>> controller.update_base_pose([0, 0, 0, 0, 0, 0, 1], now=0.0)
        >>> controller.grasp_problem(0.0, 0.1)
        'no target pose: target_pose / target_twist missing'
        """
        problem = self._state_problem_at(now)
        if problem:
            return f"the arm state is unknown: {problem}"
        if self._target_pose is None:
            return f"no target pose: {self._target_problem or 'target_pose / target_twist missing'}"
        target = (self._chaser_resolver or self.resolver).target
        if target is None:
            return "no target model: the controller was built without the target satellite"
        docking = pose_to_se3(self._target_pose).act(target.docking_placement.translation)
        distance = float(np.linalg.norm(self.robot.ee_pose(self._q, self._base_pose)[:3] - docking))
        if distance > max_distance:
            return (
                f"the tool is {distance:.3f} m from the docking point, farther than grasp_max_distance "
                f"{max_distance:g} m: the open tool cannot reach the fixture"
            )
        return ""

    def set_paused(self, paused: bool) -> None:
        self.paused = bool(paused)
        self.reference_valid = False

    @property
    def joint_positions(self) -> np.ndarray | None:
        """The latest valid joint positions (None: none)."""
        return self._q

    @property
    def base_pose(self) -> np.ndarray | None:
        """The latest valid base pose (None: none)."""
        return self._base_pose

    @property
    def target_pose(self) -> np.ndarray | None:
        return self._target_pose

    # --------------------------------------------------------------------------------------- step
    def step(self, now: float) -> Resolution:
        """The joint rates and status due at ``now`` (s, the inputs' clock), by the safety precedence."""
        self._ramp_end = None
        self.desired_pose = self.stabilisation = None
        self._take_due(now)
        elapsed = 0.0 if self._last_step is None else now - self._last_step
        result = self._cycle(now, min(max(elapsed, 0.0), self.config.max_reference_step))
        self.last_rates = result.joint_rates
        self._last_step = now
        return result

    def _cycle(self, now: float, dt: float) -> Resolution:
        resolver = self.resolver
        if self.paused:
            return self._halted(resolver.at_rest(Status.PAUSED))
        problem = self._state_problem_at(now)
        if problem:
            return self._halted(resolver.at_rest(Status.COMMAND_STALE, problem))
        if self.command_problem:
            return self._halted(resolver.invalid(self.command_problem))
        if self.mode is Mode.STABILISE:
            return self._stabilising(now, dt)
        config = self.config
        age = staleness(
            now,
            self._command_time,
            self._command_sent,
            config.incoming_command_timeout,
            config.command_clock_offset,
            config.expected_link_delay,
        )
        if age.reason and self.mode is not Mode.TRACK:
            return self._coasting(now, age)
        self._stale_since = None
        q, base_pose, twist = self._q, self._base_pose, self._twist
        if age.reason:  # tracking: a stale command is dropped, never applied; no correction
            twist = ZERO_TWIST
        elif self._frame == "ee":
            twist = rotate_twist(twist, self.robot.ee_pose(q, base_pose)[3:])
        if self.mode is Mode.TRACK:
            if self._target_pose is None or self._target_twist is None:
                reason = self._target_problem or "target_pose / target_twist missing"
                return self._halted(resolver.at_rest(Status.COMMAND_STALE, reason))
            result = self.tracking_step(
                q, base_pose, self.target_at_joint_state(), self._target_twist, twist, dt
            )
            if age.reason:
                result.detail = "; ".join(filter(None, (f"{NO_CORRECTION} ({age.reason})", result.detail)))
            return result
        if self._target_problem:  # the distance barrier needs the target: do not jog without it
            return self._halted(resolver.at_rest(Status.COMMAND_STALE, self._target_problem))
        return resolver.resolve(q, base_pose, twist, self._target_pose)

    def _stabilising(self, now: float, dt: float) -> Resolution:
        """One cycle of the stabilise law on the grasped system, from the measured joint rates and base
        twist; its rates within the resolver's limits (the law's are within the robot's). The law slews
        from the measured rates, so it steps once per measured state, over the interval between their
        stamps (the plant's; at most ``max_reference_step``): stepped again on the same state (a twist,
        the watchdog) over the few ms since the last cycle, it would command the measured rates again and
        barely slew (measured in the nodes: the wheels at a twentieth of their torque's acceleration);
        between states its last command holds. The momentum needs the joint rates and the base twist of
        one instant: with both stamped, a joint state waits for the base twist of its stamp (or a later
        one, from a source that stamps them apart). ff_sim publishes the joint state first, and the base
        twist of 10 ms before, while the wheels slew, put the momentum off by up to 10 % (measured on
        tecsas_rw: wheel_speed_ratio 0.0051-0.0068 around the 0.0060 the wheels settled at)."""
        self._stale_since = None
        resolver, problem = self.resolver, self._motion_problem_at(now)
        if problem:
            self._law = None
            return self._halted(resolver.at_rest(Status.COMMAND_STALE, f"cannot stabilise: {problem}"))
        q, base_pose = self._q, self._base_pose
        # a new measured state, with its base twist: one step of the law
        if self._law is None or (self._law_at != self._q_time and self._base_twist_measured()):
            interval = dt
            if self._q_stamp is not None and self._law is not None and self._law_stamp is not None:
                interval = min(max(self._q_stamp - self._law_stamp, 0.0), self.config.max_reference_step)
            self._law = stabilise(self.robot, q, base_pose, self._joint_rates, self._base_twist, interval)
            self._law_at, self._law_stamp = self._q_time, self._q_stamp
        law = self.stabilisation = self._law
        result = resolver.at_rest(Status.NO_WARNING, stabilisation_text(law, self.robot))
        limits = resolver.rate_limits
        result.joint_rates = np.clip(law.joint_rates, -limits, limits)
        result.manipulability = manipulability(self.robot.generalized_jacobian(q, base_pose))
        result.scale = 1.0
        return result

    def _base_twist_measured(self) -> bool:
        """Whether the base twist was measured with (or after) the joint rates (unstamped: taken as so)."""
        twist, joints = self._base_twist_stamp, self._q_stamp
        return twist is None or joints is None or twist >= joints

    def _motion_problem_at(self, now: float) -> str:
        """Why the measured joint rates or base twist are unusable at ``now`` (empty: they are usable)."""
        if self._joint_rates is None:
            return "joint_states without velocities"
        if self._base_twist_problem:
            return self._base_twist_problem
        if self._base_twist is None:
            return "base_twist missing"
        if now - self._base_twist_time > self.config.state_timeout:
            return f"base_twist stale ({now - self._base_twist_time:.3f} s)"
        return ""

    def target_at_joint_state(self) -> np.ndarray:
        """The target pose when the joint positions were measured: the newest pose carried over the gap
        between their stamps by the target's twist (:func:`~ff_teleop.tracking.pose_after`). The plant
        publishes both each step, but they arrive in either order: paired as received, a step computed
        between the two arrivals, or on a backlog after a stall, would put the docking point one or
        several steps off the arm. Unstamped, or further apart than ``state_timeout``: the pose as is."""
        gap = (
            None
            if self._q_stamp is None or self._target_stamp is None
            else self._q_stamp - self._target_stamp
        )
        if gap is None or gap == 0.0 or abs(gap) > self.config.state_timeout:
            return self._target_pose
        return pose_after(self._target_pose, self._target_twist, gap)

    def next_deadline(self, now: float) -> float | None:
        """The earliest time after ``now`` at which a step's outcome changes with time alone — the state or
        the command going stale, a stop ramp ending — so that a caller stepping on a clock steps then and
        each timeout acts when it expires, not up to a cycle later, and each command waiting for its due
        time takes effect then. None: nothing is pending."""
        config, deadlines = self.config, []
        if self._q is not None and self._base_pose is not None:
            deadlines.append(min(self._q_time, self._base_time) + config.state_timeout)
        if self.mode is Mode.STABILISE and self._base_twist is not None:
            deadlines.append(self._base_twist_time + config.state_timeout)
        if self._twist is not None:
            deadlines.append(self._command_time + config.incoming_command_timeout)
            if self._command_sent is not None:
                deadlines.append(
                    self._command_sent
                    + config.command_clock_offset
                    + config.expected_link_delay
                    + config.incoming_command_timeout
                )
        if self._waiting:
            deadlines.append(self._waiting[0].due)
        if self._ramp_end is not None:
            deadlines.append(self._ramp_end)
        pending = [deadline for deadline in deadlines if deadline > now]
        return min(pending) if pending else None

    def _state_problem_at(self, now: float) -> str:
        """Why the arm's state is unusable at ``now`` (empty: it is usable)."""
        for name, value in (("joint_states", self._q), ("base_pose", self._base_pose)):
            if self._state_problem[name]:
                return self._state_problem[name]
            if value is None:
                return f"{name} missing"
        state_age, base_age = now - self._q_time, now - self._base_time
        if max(state_age, base_age) > self.config.state_timeout:
            what = "joint_states" if state_age >= base_age else "base_pose"
            return f"{what} stale ({max(state_age, base_age):.3f} s)"
        return ""

    def _coasting(self, now: float, age: CommandAge) -> Resolution:
        """Stale command: the last rates ramp linearly to zero over stop_time, from when it went stale (not
        from the step that noticed: the stop ends within timeout + stop_time + one cycle of the arrival)."""
        if self._stale_since is None:
            timeout = self.config.incoming_command_timeout
            self._stale_since = went_stale_at(now, self._last_step, age.age, timeout)
            self._rates_at_stale = self.last_rates
        fraction = max(0.0, 1.0 - (now - self._stale_since) / max(self.config.stop_time, 1e-9))
        if fraction > 0.0:
            self._ramp_end = self._stale_since + self.config.stop_time
        result = self.resolver.at_rest(Status.COMMAND_STALE, age.reason)
        result.joint_rates = self._rates_at_stale * fraction
        self.reference_valid = False
        return result

    def _halted(self, result: Resolution) -> Resolution:
        """A halt keeps the tracking reference: once the state is fresh again the arm goes back to the
        docking point it held (a stalled process does not move the operator's goal); pausing, or
        switching mode, starts tracking afresh from the end-effector."""
        self._stale_since = None
        self._rates_at_stale = np.zeros(self.robot.n)
        return result

    # ----------------------------------------------------------------------------------- tracking
    def hold_reference(self, relative_pose) -> None:
        """Set the tracking reference: the desired end-effector pose in the target frame (as if tracking
        had started with the end-effector there, e.g. ``TargetSatellite.grasp_pose``), instead of
        resyncing on the end-effector at the next step."""
        self.reference = RelativeReference(as_pose("relative_pose", relative_pose))
        self.reference_valid = True

    def desired(self, target_pose, target_twist) -> tuple[np.ndarray, np.ndarray]:
        """The desired end-effector pose and twist (world) of the current reference, operator idle."""
        return self.reference.desired(target_pose, target_twist, ZERO_TWIST)

    def tracking_step(
        self, q, base_pose, target_pose, target_twist, operator_twist, dt: float, *, checked: bool = True
    ) -> Resolution:
        """One step of tracking mode: the desired end-effector motion held fixed to the tumbling target
        (on the docking point once the operator brought the tool there), moved by the operator's twist
        (world axes, relative to the target), and the joint rates of (13) + (3).

        The reference advances only as far as the arm could follow the operator this step (anti-windup:
        by the resolver's rate-limit scale), over ``dt`` seconds. ``checked=False`` skips the resolver's
        input checks, for a caller whose inputs are valid by construction (ff_planner's simulation).
        """
        if not self.reference_valid:
            self.reference.resync(self.robot.ee_pose(q, base_pose), target_pose)
            self.reference_valid = True
        # The planner's idle operator (ZERO_TWIST itself): skip two rotations of zero.
        moving = operator_twist is not ZERO_TWIST and bool(np.any(operator_twist))
        in_target_axes = twist_in_frame_axes(operator_twist, target_pose[3:]) if moving else operator_twist
        desired_pose, desired_twist = self.reference.desired(target_pose, target_twist, in_target_axes)
        self.desired_pose = desired_pose
        track = self.resolver.track if checked else self.resolver.track_unchecked
        result = track(q, base_pose, desired_pose, desired_twist, self.gain, target_pose)
        if moving:
            self.reference.advance(in_target_axes * result.scale, dt)
        return result


def stabilisation_text(law: Stabilisation, robot: FreeFloatingRobot) -> str:
    """The status detail of a stabilise cycle: the arm's largest rate, and with wheels how much of their
    speed limit holding the bus at rest takes and the bus rate they leave.

    >>> law = Stabilisation(np.array([0.01, 0.0, 2.0]), np.array([2.0]), 1.25, np.array([0.0, 0.0, 0.001]))
    >>> robot = type("Robot", (), {"joint_names": ("a", "b", "w"), "wheel_joint_names": ("w",)})
    >>> stabilisation_text(law, robot)
    'stabilising: arm at most 0.01 rad/s; wheels at 125% of their speed limit to hold the bus at rest: they cannot, 0.0573 deg/s left'
    """
    arm = len(robot.joint_names) - len(robot.wheel_joint_names)
    text = f"stabilising: arm at most {float(np.abs(law.joint_rates[:arm]).max(initial=0.0)):.3g} rad/s"
    left = math.degrees(float(np.linalg.norm(law.bus_rate_left)))
    if not robot.wheel_joint_names:
        return f"{text}; no attitude control: the grasped system settles to {left:.3g} deg/s"
    text = f"{text}; wheels at {law.wheel_speed_ratio:.0%} of their speed limit to hold the bus at rest"
    return f"{text}: they cannot, {left:.3g} deg/s left" if law.wheel_speed_ratio > 1.0 else text
