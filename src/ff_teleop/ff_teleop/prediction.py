"""The predicted present of a robot flown over a delayed link (issue 20's predictive display), without ROS.

Telemetry reaches the ground a downlink delay after it was measured, and a command reaches the robot an
uplink delay after it was sent. The operator should see the robot *now*, not as it was: the last
telemetry (the delayed truth) is propagated to the present with what is known of the motion since —

- the target by its known motion: the torque-free rigid body of Euler's equations,
  :class:`ff_kinematics.target.TumblingTarget`, from the telemetry's pose and twist;
- the chaser by the on-board loop itself, a twin of ff_teleop's :class:`~ff_teleop.controller.Controller`
  (same resolver, same configuration: the safety precedence, the tracking step (13), the timeouts), fed
  the commands already sent but not yet seen in telemetry at the times they reach the robot (sent +
  uplink delay), and the joint rates it answers integrated by the momentum-conserving integrator,
  :func:`ff_kinematics.integrator.integrate` (eq. (8): the base moves as the arm does).

:meth:`Predictor.predict` to ``now`` is the predicted present; to ``now + uplink delay`` it is where the
arm will be when the command being sent now arrives. Times are on the robot's clock (the operator's plus
``command_clock_offset``), in s.

    >>> import numpy as np
    >>> from ff_kinematics import FreeFloatingRobot, TargetSatellite
    >>> from ff_teleop.resolver import Resolver
    >>> satellite = TargetSatellite.reference()
    >>> predictor = Predictor(Resolver(FreeFloatingRobot.reference("tecsas"), target=satellite), satellite)
    >>> q = np.array([0.392, -0.475, -0.45, 1.43, -1.133, 0.497, -1.728])
    >>> seen = Telemetry(10.0, q, [0, 0, 0, 0, 0, 0, 1], [3.5, 0.8, 0, 0, 0, 0, 1], [0, 0, 0, 0, 0, 0.07])
    >>> sent = [SentCommand(9.9, [0.01, 0, 0, 0, 0, 0])]  # 1 cm/s along x, sent 0.1 s before the telemetry
    >>> now = predictor.predict(seen, sent, until=10.5)  # 0.5 s of downlink
    >>> round(float(now.target_pose[5]), 4)  # the target turned 0.035 rad about z: sin(0.0175)
    0.0175
    >>> bool(0.0 < now.ee_pose[0] - predictor.robot.ee_pose(q, seen.base_pose)[0] < 0.0051)   # < 1 cm/s
    True
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin

from ff_kinematics.conventions import as_pose, as_scalar, as_vector
from ff_kinematics.integrator import integrate
from ff_kinematics.target import TargetSatellite, TumblingTarget
from ff_teleop.controller import Controller, ControllerConfig, Mode
from ff_teleop.resolver import Resolver
from ff_teleop.tracking import orientation_error_angle, quaternion_error

MAX_HORIZON = 30.0
"""s: the longest a prediction reaches past its telemetry (ETS-VII's 7 s round trip with the 10 s
bounds of ``expected_link_delay`` and its timeout to spare); past it nothing known is left to propagate."""


MAX_TARGET_SKEW = 1.0
"""s: the largest gap between a target sample's stamp and the joint state's over which the target is moved
to the joint state's stamp."""


@dataclasses.dataclass(frozen=True)
class Telemetry:
    """The robot's state as measured at ``time`` (s, robot clock: its stamp)."""

    time: float
    q: np.ndarray  # rad, robot.joint_names order
    base_pose: np.ndarray  # world, (x, y, z, qx, qy, qz, qw)
    target_pose: np.ndarray  # world
    target_twist: np.ndarray  # the target frame origin's velocity and the angular velocity, world axes

    def __post_init__(self):
        object.__setattr__(self, "time", as_scalar("time", self.time))
        object.__setattr__(self, "q", as_vector("q", self.q, np.size(self.q)))
        for name in ("base_pose", "target_pose"):
            object.__setattr__(self, name, as_pose(name, getattr(self, name)))
        object.__setattr__(self, "target_twist", as_vector("target_twist", self.target_twist, 6))


@dataclasses.dataclass(frozen=True)
class SentCommand:
    """A twist the operator sent at ``sent`` (s, its stamp on the robot's clock), in ``frame`` axes."""

    sent: float
    twist: np.ndarray
    frame: str = "world"

    def __post_init__(self):
        object.__setattr__(self, "sent", as_scalar("sent", self.sent))
        object.__setattr__(self, "twist", as_vector("twist", self.twist, 6))


@dataclasses.dataclass(frozen=True)
class Prediction:
    """The state propagated to ``time`` (s, robot clock) from telemetry of ``telemetry_time``."""

    time: float
    telemetry_time: float
    q: np.ndarray
    base_pose: np.ndarray
    target_pose: np.ndarray
    target_twist: np.ndarray
    ee_pose: np.ndarray
    joint_rates: np.ndarray  # the on-board loop's last answer, rad/s
    status: str  # its status name (e.g. NO_WARNING, COMMAND_STALE)


class Predictor:
    """Propagates telemetry over the delays: the target by Euler's equations, the chaser by a twin of the
    on-board Controller and the momentum-conserving integrator.

    ``config``: the on-board ff_teleop's :class:`~ff_teleop.controller.ControllerConfig` (its
    ``expected_link_delay`` is the uplink delay assumed, unless ``uplink_delay`` is given); ``step``: the
    integration step (s); ``momentum``: the chaser's total momentum (world axes; default zero, as ff_sim's).
    """

    def __init__(
        self,
        resolver: Resolver,
        satellite: TargetSatellite,
        config: ControllerConfig | None = None,
        *,
        uplink_delay: float | None = None,
        step: float = 0.01,
        momentum=None,
    ):
        self.resolver, self.robot, self.satellite = resolver, resolver.robot, satellite
        self.config = config or ControllerConfig()
        delay = self.config.expected_link_delay if uplink_delay is None else uplink_delay
        self.uplink_delay = as_scalar("uplink_delay", delay)
        if self.uplink_delay < 0.0:
            raise ValueError(f"uplink_delay must be >= 0 s, got {self.uplink_delay}")
        self.step = as_scalar("step", step, positive=True)
        self.momentum = None if momentum is None else as_vector("momentum", momentum, 6)

    def target_at(self, telemetry: Telemetry) -> TumblingTarget:
        """The target of ``telemetry`` as a torque-free body (its CoM velocity from the origin's twist)."""
        pose, twist = telemetry.target_pose, telemetry.target_twist
        lever = pin.XYZQUATToSE3(pose).rotation @ self.satellite.com  # origin to CoM, world axes
        return TumblingTarget(self.satellite, pose, twist[3:], twist[:3] + np.cross(twist[3:], lever))

    def telemetry_of(
        self, time: float, q, base_pose, target_time: float, target_pose, target_twist
    ) -> Telemetry:
        """The telemetry of the joint state of ``time``: a target sample of another stamp (within
        :data:`MAX_TARGET_SKEW`) moved to ``time`` by its own torque-free motion, so that chaser and target
        start the propagation at one time; further apart, taken as it is."""
        if target_time != time and abs(time - target_time) <= MAX_TARGET_SKEW:
            tumbling = self.target_at(Telemetry(target_time, q, base_pose, target_pose, target_twist))
            tumbling.step(time - target_time)
            target_pose, target_twist = tumbling.pose(), tumbling.twist()
        return Telemetry(time, q, base_pose, target_pose, target_twist)

    def predict(
        self,
        telemetry: Telemetry,
        commands,
        until: float,
        mode: Mode = Mode.JOG,
        reference=None,
        paused: bool = False,
    ) -> Prediction:
        """The state at ``until`` (at most :data:`MAX_HORIZON` past the telemetry).

        ``commands``: the :class:`SentCommand` the operator sent, in any order: each reaches the robot at
        ``sent + uplink_delay``; include those sent up to ``uplink_delay + expected_link_delay +
        incoming_command_timeout`` before the telemetry (the one in effect when it was measured).
        ``mode``, ``reference`` (tracking: the tool pose held in the target frame, e.g. the robot's
        ``~/desired_pose`` relative to the target pose of the same stamp; None: where the tool is) and
        ``paused``: the on-board loop's state at the telemetry's time.
        """
        return self.predict_at(telemetry, commands, [until], mode, reference, paused)[0]

    def predict_at(
        self,
        telemetry: Telemetry,
        commands,
        times,
        mode: Mode = Mode.JOG,
        reference=None,
        paused: bool = False,
    ) -> list[Prediction]:
        """:meth:`predict` at each of ``times`` (increasing), in one propagation."""
        times = [as_scalar("until", t) for t in times]
        for earlier, later in zip([telemetry.time, *times], times, strict=False):
            if not (later >= earlier and later - telemetry.time <= MAX_HORIZON):
                raise ValueError(
                    f"until must be within 0 and {MAX_HORIZON:g} s after the telemetry, and times increasing; "
                    f"got {later - telemetry.time:.3f} s"
                )
        controller = Controller(self.resolver, self.config)
        target = self.target_at(telemetry)
        q, base_pose = telemetry.q.copy(), telemetry.base_pose.copy()
        controller.update_target(telemetry.target_pose, telemetry.target_twist)
        controller.set_mode(mode)
        controller.set_paused(paused)
        if mode is Mode.TRACK and reference is not None:
            controller.hold_reference(reference)
        arrivals = sorted((c.sent + self.uplink_delay, i, c) for i, c in enumerate(commands))
        pending = iter(arrivals)
        upcoming = next(pending, None)
        t, predictions = telemetry.time, []
        for until in times:
            steps = max(1, int(np.ceil((until - t) / self.step - 1e-9)))
            dt, start = (until - t) / steps, t
            for k in range(steps + 1):
                t = start + k * dt
                while upcoming is not None and upcoming[0] <= t + 1e-12:
                    arrival, _, command = upcoming
                    try:
                        controller.update_command(command.twist, command.frame, arrival, command.sent)
                    except ValueError:
                        pass  # the on-board loop halts on it too (INVALID_COMMAND): so does the twin
                    upcoming = next(pending, None)
                controller.update_joint_positions(q, t)
                controller.update_base_pose(base_pose, t)
                controller.update_target(target.pose(), target.twist())
                result = controller.step(t)
                if k == steps:
                    break
                q, base_pose = integrate(self.robot, q, base_pose, result.joint_rates, dt, self.momentum)
                target.step(dt)
            predictions.append(
                Prediction(
                    time=until,
                    telemetry_time=telemetry.time,
                    q=q,
                    base_pose=base_pose,
                    target_pose=target.pose(),
                    target_twist=target.twist(),
                    ee_pose=self.robot.ee_pose(q, base_pose),
                    joint_rates=result.joint_rates.copy(),
                    status=result.status.name,
                )
            )
        return predictions

    def error(self, prediction: Prediction, telemetry: Telemetry) -> tuple[float, float]:
        """How far ``prediction`` was from the truth once the telemetry of its time arrived: the tool's
        position error (m) and orientation error (rad)."""
        truth = self.robot.ee_pose(telemetry.q, telemetry.base_pose)
        position = float(np.linalg.norm(prediction.ee_pose[:3] - truth[:3]))
        return position, orientation_error_angle(quaternion_error(truth[3:], prediction.ee_pose[3:]))


def prediction_error(predicted_ee, time: float, before: tuple[float, pin.SE3], after: tuple[float, pin.SE3]):
    """(m, rad): a predicted tool pose for ``time`` against the tool's telemetry of the two stamps around
    it, ``before`` and ``after`` ((stamp, placement)), interpolated on SE(3)'s geodesic.

    >>> truth = (0.0, pin.SE3.Identity()), (1.0, pin.SE3(np.eye(3), np.array([0.1, 0.0, 0.0])))
    >>> [round(e, 12) for e in prediction_error(np.array([0.05, 0, 0.01, 0, 0, 0, 1.0]), 0.5, *truth)]
    [0.01, 0.0]
    """
    (start, first), (end, last) = before, after
    fraction = (time - start) / (end - start)
    between = pin.SE3ToXYZQUAT(first * pin.exp6(fraction * pin.log6(first.actInv(last))))
    predicted_ee = np.asarray(predicted_ee, dtype=float)
    return (
        float(np.linalg.norm(predicted_ee[:3] - between[:3])),
        orientation_error_angle(quaternion_error(between[3:], predicted_ee[3:])),
    )


def model_error_drift(
    satellite: TargetSatellite,
    pose,
    angular_velocity,
    horizons,
    *,
    inertia_scale=(1.0, 1.0, 1.0),
    spin_scale: float = 1.0,
    linear_velocity=(0.0, 0.0, 0.0),
) -> list[tuple[float, float]]:
    """How far the predictor's target drifts from the truth when its model is wrong: at each of
    ``horizons`` (s after the telemetry, increasing) the docking point's position error (m) and the
    target's orientation error (rad), both propagated by Euler's equations from the same telemetry.

    The truth is ``satellite`` from ``pose`` with ``angular_velocity`` (world axes) and CoM
    ``linear_velocity``; the predictor's model has its inertia ``D I D`` with ``D = diag(sqrt(
    inertia_scale))`` (for a diagonal inertia, each principal moment times its factor) and the spin it
    was told ``spin_scale`` times the true one, the CoM motion right (what :meth:`Predictor.target_at`
    builds from a telemetry twist with that spin). Euler's equations are homogeneous in the inertia, so a
    uniform scale changes nothing; a spin about a principal axis stays uniform whatever the moments.

    >>> satellite = TargetSatellite.reference()  # docking point 0.4 m off the spin axis z
    >>> [(p, a)] = model_error_drift(satellite, [0, 0, 0, 0, 0, 0, 1], [0, 0, 0.1], [1.0], spin_scale=1.05)
    >>> round(p, 6), round(a, 6)  # 2 * 0.4 * sin(0.005 / 2), 0.005 rad
    (0.002, 0.005)
    """
    factors = as_vector("inertia_scale", inertia_scale, 3)
    if np.any(factors <= 0.0):
        raise ValueError(f"inertia_scale must be positive, got {factors.tolist()}")
    root = np.diag(np.sqrt(factors))
    model = dataclasses.replace(satellite, inertia=root @ satellite.inertia @ root)
    omega = as_vector("angular_velocity", angular_velocity, 3)
    truth = TumblingTarget(satellite, pose, omega, linear_velocity)
    predicted = TumblingTarget(model, pose, as_scalar("spin_scale", spin_scale) * omega, linear_velocity)
    errors, elapsed = [], 0.0
    for horizon in horizons:
        horizon = as_scalar("horizon", horizon)
        if horizon < elapsed:
            raise ValueError(f"horizons must be increasing, got {horizon} after {elapsed}")
        if horizon > elapsed:
            truth.step(horizon - elapsed)
            predicted.step(horizon - elapsed)
        elapsed = horizon
        real, guess = truth.docking_pose(), predicted.docking_pose()
        errors.append(
            (
                float(np.linalg.norm(guess[:3] - real[:3])),
                orientation_error_angle(quaternion_error(real[3:], guess[3:])),
            )
        )
    return errors
