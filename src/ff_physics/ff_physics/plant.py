"""A MuJoCo plant of the free-floating chaser and the tumbling target, with the kinematic plant's interface.

The model is generated at run time (:func:`build_model`, through ``mujoco.MjSpec``) from the Pinocchio
models the suite builds from its URDFs, so both see exactly the same bodies: one MuJoCo body per Pinocchio
joint, placed by ``model.jointPlacements`` and carrying ``model.inertias`` (links joined by fixed joints are
already merged there); a free joint for the chaser's base and one for the target; no gravity; no geoms
but the capture tool's and the target's (:mod:`ff_physics.capture`): the tool's palm and fingers collide with the
target's shapes (its body and the grapple fixture), nothing else collides.

The arm (and any reaction wheel) is velocity-controlled as :class:`ff_kinematics.simulation.Simulation`
drives it: the same command hold and timeout, the same saturation and position stops
(:func:`ff_kinematics.simulation.plant_joint_rates`), then a dead-beat velocity servo per joint (a motor
torque of ``armature / h`` times the rate error, on a drive armature :data:`DRIVE_ARMATURE`) makes the joint
follow the rate. The torques are internal
forces (equal and opposite on the two bodies of a joint), so the base and the target respond only through
the dynamics and the total momentum is conserved by the physics, not imposed: prescribing the joints'
``qvel`` each step would instead overwrite the state and change the momentum at every step unless the
base velocity were solved for too, which is the kinematic plant again. With the armature much larger than
a joint's own inertia M, the rate after a step is its command to ``M / (M + armature)`` relative (1e-2 at
most before a capture), and the servo is stable whatever M (the error shrinks by that factor each step).

Step and integrator chosen from measurements (docs/physics.md): MuJoCo's step is first order, so the
errors halve with the step; at :data:`TIMESTEP` = 0.002 s with the ``implicit`` integrator (which keeps the
Coriolis terms' derivatives: three times less momentum drift than ``implicitfast``), a 20 s approach of the
reference tecsas_rw agrees with the kinematic plant to 3e-6 m and 2e-5 rad in base pose and 2e-7 rad in the
joints, the total momentum of chaser + target drifts by 1e-4 of itself, and the plant runs at some 40x
real time on one core (0.01 s: 90x, but five times the errors); 22-26x on a slower VM (docs/physics.md).
"""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np
import pinocchio as pin

from ff_kinematics.conventions import as_pose, as_scalar, as_vector
from ff_kinematics.robot import FreeFloatingRobot
from ff_kinematics.simulation import (
    ChaserState,
    HeldCommand,
    PlantConfig,
    plant_joint_rates,
    saturated_joint_rates,
)
from ff_kinematics.target import TargetSatellite, TumblingTarget
from ff_physics.capture import (
    CaptureState,
    CaptureStatus,
    CaptureTolerance,
    CaptureTool,
    ContactRecord,
    add_fixture,
    add_tool,
    fingers_on_fixture,
    relative_motion,
    tool_model,
    tool_wrench,
    weld_relative_pose,
)

TIMESTEP = 0.002
"""s: the largest MuJoCo step; :meth:`MujocoSimulation.step` splits a longer ``dt`` into equal sub-steps."""
DRIVE_ARMATURE = 1e4
"""kg m^2: the arm's (and wheels') drives' reflected inertia (MuJoCo's joint armature), what makes the
servo below dead-beat and MuJoCo's constraint solver see the arm as the servos make it (heavy), not as a
wrist of 0.03 kg m^2 free to move. It changes no momentum (the free joints' rows of the inertia, the
system's momentum, have none of it)."""
FINGER_RETURN_GAIN = 20.0
"""1/s: the open fingers' hold, a rate command of -20 q (settling in 0.05 s, a few of the fingers' steps)."""
TARGET_BODY = "target"
BASE_BODY = "base"


def _quaternion_wxyz(rotation: np.ndarray) -> np.ndarray:
    x, y, z, w = pin.Quaternion(rotation).coeffs()
    return np.array([w, x, y, z])


def _axis(joint) -> tuple[int, np.ndarray]:
    """(MuJoCo joint type, axis) of a 1-DOF Pinocchio joint: revolute (bounded or not) or prismatic."""
    name = joint.shortname()
    if "Unaligned" in name:
        return (
            mujoco.mjtJoint.mjJNT_SLIDE if "Prismatic" in name else mujoco.mjtJoint.mjJNT_HINGE
        ), joint.axis
    kind = mujoco.mjtJoint.mjJNT_SLIDE if name.startswith("JointModelP") else mujoco.mjtJoint.mjJNT_HINGE
    return kind, np.eye(3)["XYZ".index(name[-1])]


def _set_inertia(body, inertia: pin.Inertia) -> None:
    tensor = inertia.inertia
    body.explicitinertial = True
    body.mass = max(inertia.mass, 1e-9)  # a massless arm link is legal in URDF; MuJoCo needs mass on a DOF
    body.ipos = inertia.lever
    body.fullinertia = [tensor[0, 0], tensor[1, 1], tensor[2, 2], tensor[0, 1], tensor[0, 2], tensor[1, 2]]


def build_model(
    robot: FreeFloatingRobot,
    satellite: TargetSatellite,
    tool: CaptureTool | None = None,
    armature: float | None = None,
) -> mujoco.MjModel:
    """MjModel of the chaser (bodies from ``robot.model``) with the capture tool on its last link, and the
    target with its collision shapes (the fixture among them), a velocity actuator per joint and finger.

    >>> model = build_model(FreeFloatingRobot.reference("tecsas"), TargetSatellite.reference())
    >>> model.nbody, model.nu, model.nq   # world, base, 7 links, 3 fingers, target; 7 + 3 + 2 free joints
    (13, 10, 24)
    """
    pinocchio = robot.model
    tool = tool or CaptureTool()
    armature = DRIVE_ARMATURE if armature is None else armature
    spec = mujoco.MjSpec()
    spec.compiler.degree = False  # joint ranges in radians
    spec.option.gravity = [0.0, 0.0, 0.0]
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICIT
    spec.option.timestep = TIMESTEP
    bodies = {0: spec.worldbody}
    for joint_id in range(1, pinocchio.njoints):
        placement = pinocchio.jointPlacements[joint_id]
        body = bodies[pinocchio.parents[joint_id]].add_body(
            name=BASE_BODY if joint_id == 1 else pinocchio.names[joint_id],
            pos=placement.translation,
            quat=_quaternion_wxyz(placement.rotation),
        )
        inertia = pinocchio.inertias[joint_id]
        if joint_id == robot.last_joint_id:
            inertia = add_tool(spec, body, robot.ee_in_last_joint, inertia, tool)
        _set_inertia(body, inertia)
        if joint_id == 1:
            body.add_freejoint(name=pinocchio.names[joint_id])
        else:
            kind, axis = _axis(pinocchio.joints[joint_id])
            body.add_joint(name=pinocchio.names[joint_id], type=kind, axis=axis, armature=armature)
        bodies[joint_id] = body
    target = spec.worldbody.add_body(name=TARGET_BODY)
    _set_inertia(target, pin.Inertia(satellite.mass, satellite.com, satellite.inertia))
    target.add_freejoint(name=TARGET_BODY)
    add_fixture(spec, target, satellite, pinocchio.names[robot.last_joint_id])
    for name in robot.joint_names:
        actuator = spec.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        actuator.set_to_motor()  # the servo torque, computed by MujocoSimulation.step
    return spec.compile()


STOP_CLEARANCE = 4.0
"""A joint this many times its velocity limit's travel in a ``step`` call from its stops cannot reach one
in that call (its servo holds it within the limit; a contact would have to drive it at four times it)."""

_DIVERGENCE = np.array(
    [
        int(mujoco.mjtWarning.mjWARN_BADQPOS),
        int(mujoco.mjtWarning.mjWARN_BADQVEL),
        int(mujoco.mjtWarning.mjWARN_BADQACC),
    ]
)
"""MuJoCo's warnings of a diverging state (each resets the state to the model's rest)."""
_GRASPING = (CaptureState.CLOSING, CaptureState.CAPTURED)
"""The capture states in which the fingers close (and the latch holds)."""
_NO_WRENCH = np.zeros(6)
_NO_WRENCH.flags.writeable = False  # shared by every step without contact: read only


def _index(indices: np.ndarray) -> slice | np.ndarray:
    """``indices`` as a slice where they are consecutive (a view, faster than fancy indexing), else as is.

    >>> _index(np.array([3, 4, 5])), _index(np.array([6, 7, 16]))
    (slice(3, 6, None), array([ 6,  7, 16]))
    """
    if len(indices) and np.array_equal(indices, np.arange(indices[0], indices[0] + len(indices))):
        return slice(int(indices[0]), int(indices[0]) + len(indices))
    return indices


class MujocoTarget:
    """The target as the MuJoCo plant moves it: :class:`ff_kinematics.target.TumblingTarget`'s read-outs."""

    def __init__(self, satellite: TargetSatellite, data: mujoco.MjData, qpos: int, qvel: int):
        self.satellite = satellite
        self._data, self._qpos, self._qvel = data, qpos, qvel

    def _placement(self) -> pin.SE3:
        w, x, y, z = self._data.qpos[self._qpos + 3 : self._qpos + 7]
        return pin.SE3(
            pin.Quaternion(w, x, y, z).normalized().toRotationMatrix(),
            self._data.qpos[self._qpos : self._qpos + 3].copy(),
        )

    def pose(self) -> np.ndarray:
        """Pose 7-vector of the target frame in ``world``."""
        return pin.SE3ToXYZQUAT(self._placement())

    @property
    def angular_velocity(self) -> np.ndarray:
        """Angular velocity, world axes (MuJoCo's free joint holds it in body axes)."""
        return self._placement().rotation @ self._data.qvel[self._qvel + 3 : self._qvel + 6]

    def twist(self) -> np.ndarray:
        """Twist of the target frame: its origin's velocity and the angular velocity, world axes."""
        return np.concatenate((self._data.qvel[self._qvel : self._qvel + 3], self.angular_velocity))

    def center_of_mass(self) -> np.ndarray:
        """Centre of mass in ``world``."""
        return self._placement().act(self.satellite.com)

    @property
    def linear_velocity(self) -> np.ndarray:
        """Velocity of the centre of mass, world axes."""
        offset = self._placement().rotation @ self.satellite.com
        return self._data.qvel[self._qvel : self._qvel + 3] + np.cross(self.angular_velocity, offset)

    def angular_momentum(self) -> np.ndarray:
        """Angular momentum about the centre of mass, world axes."""
        rotation = self._placement().rotation
        return rotation @ self.satellite.inertia @ self._data.qvel[self._qvel + 3 : self._qvel + 6]


class MujocoSimulation(HeldCommand):
    """Chaser + target in MuJoCo, with :class:`ff_kinematics.simulation.Simulation`'s interface.

    >>> robot, satellite = FreeFloatingRobot.reference("tecsas"), TargetSatellite.reference()
    >>> target = TumblingTarget.uniform_spin(satellite, [2.0, 0, 0, 0, 0, 0, 1], np.radians(4))
    >>> sim = MujocoSimulation(robot, target, np.zeros(7), [0, 0, 0, 0, 0, 0, 1])
    >>> for _ in range(100):  # a commander at 100 Hz (a command held longer than 0.5 s times out)
    ...     sim.command(np.full(7, 0.05))
    ...     sim.step(0.01)
    >>> sim.state.q.round(4).tolist()  # 1 s at 0.05 rad/s
    [0.05, 0.05, 0.05, 0.05, 0.05, 0.05, 0.05]
    >>> bool(np.degrees(np.linalg.norm(sim.target.angular_velocity)).round(6) == 4.0)
    True
    """

    def __init__(
        self,
        robot: FreeFloatingRobot,
        target: TumblingTarget,
        q0: np.ndarray,
        base_pose0: np.ndarray,
        momentum: np.ndarray | None = None,
        config: PlantConfig | None = None,
        timestep: float = TIMESTEP,
        tolerance: CaptureTolerance | None = None,
        tool: CaptureTool | None = None,
    ):
        self.robot = robot
        self.momentum = None if momentum is None else as_vector("momentum", momentum, 6)
        self.config = config or PlantConfig()
        self.timestep = float(timestep)
        self.tolerance = tolerance or CaptureTolerance()
        self.tool = tool or CaptureTool()
        self.model = build_model(robot, target.satellite, tool=self.tool)
        self.data = mujoco.MjData(self.model)
        self._scratch = mujoco.MjData(self.model)
        self._arm_actuators = np.array([self.model.actuator(name).id for name in robot.joint_names])
        self._tool = tool_model(
            self.model, target.satellite, robot.model.names[robot.last_joint_id], TARGET_BODY
        )
        joints = [self.model.joint(name) for name in robot.joint_names]
        self._qpos = np.array([int(j.qposadr[0]) for j in joints])
        self._qvel = np.array([int(j.dofadr[0]) for j in joints])
        self._drive_armature = self.model.dof_armature[self._qvel].copy()
        # The step loop's indices, as views where they are consecutive (every call pays for them 5 times).
        self._arm_indices = _index(self._qpos), _index(self._qvel), _index(self._arm_actuators)
        self._finger_indices = _index(self._tool.finger_qpos), _index(self._tool.finger_actuators)
        self._closing = np.full(3, self.tool.closing_rate)
        self._stop_travel = STOP_CLEARANCE * robot.velocity_limits
        # Views of the data's arrays, each fetched once (every attribute read of MjData makes a new one).
        self._qpos_qvel_ctrl = self.data.qpos, self.data.qvel, self.data.ctrl
        self._warnings = self.data.warning.number
        base = self.model.joint(robot.model.names[1])
        self._base_qpos, self._base_qvel = int(base.qposadr[0]), int(base.dofadr[0])
        free = self.model.joint(TARGET_BODY)
        self.target = MujocoTarget(target.satellite, self.data, int(free.qposadr[0]), int(free.dofadr[0]))
        self.time = 0.0
        self._command_time = -np.inf
        self.reset(q0, base_pose0, target)

    def reset(self, q: np.ndarray, base_pose: np.ndarray, target: TumblingTarget | None = None) -> None:
        """Set the chaser at rest in (q, base_pose) (its base moving with ``momentum``), and the target if
        given; all checked before anything changes."""
        q = as_vector("joint positions", q, self.robot.n)
        if np.any(q < self.robot.lower) or np.any(q > self.robot.upper):
            raise ValueError(f"joint positions {q.tolist()} outside the joint limits")
        base_pose = as_pose("base pose", base_pose)
        zero = np.zeros(self.robot.n)
        twist = self.robot.base_twist(q, base_pose, zero, self.momentum)
        data, base, velocity = self.data, self._base_qpos, self._base_qvel
        data.qpos[self._qpos], data.qvel[self._qvel] = q, 0.0
        data.qpos[base : base + 3], data.qpos[base + 3 : base + 7] = base_pose[:3], np.roll(base_pose[3:], 1)
        rotation = pin.Quaternion(base_pose[6], *base_pose[3:6]).toRotationMatrix()
        data.qvel[velocity : velocity + 3], data.qvel[velocity + 3 : velocity + 6] = (
            twist[:3],
            rotation.T @ twist[3:],
        )
        if target is not None:
            pose, at = target.pose(), self.target._qpos
            data.qpos[at : at + 3], data.qpos[at + 3 : at + 7] = pose[:3], np.roll(pose[3:], 1)
            rotation = pin.Quaternion(pose[6], *pose[3:6]).toRotationMatrix()
            at = self.target._qvel
            data.qvel[at : at + 3] = target.twist()[:3]
            data.qvel[at + 3 : at + 6] = rotation.T @ target.angular_velocity
        data.qpos[self._tool.finger_qpos], data.qvel[self._tool.finger_qvel] = 0.0, 0.0
        data.ctrl[:] = 0.0
        data.eq_active[self._tool.weld] = 0
        mujoco.mj_forward(self.model, data)
        self.state = ChaserState(q, base_pose, zero, twist)
        self._command = zero
        self._capture = CaptureState.APPROACHING  # the sequence's phase (approaching: not grasping)
        self._reason = self._commanded = ""
        self._closing_since = 0.0
        self.latch_time: float | None = None
        """s: when the latch closed (None: not latched)."""
        self.contact_record = ContactRecord()
        self._wrench = _NO_WRENCH  # the tool's wrench during the last MuJoCo step

    def step(self, dt: float) -> None:
        """Advance by ``dt`` seconds in equal MuJoCo steps of at most :attr:`timestep`; each step saturates
        the held command and stops the joints on their limits as the kinematic plant does.

        Should MuJoCo find the state diverging (it would reset it to the model's rest, silently but for a
        warning), the state before the call is restored and RuntimeError raised.
        """
        dt = as_scalar("dt", dt, positive=True)
        command = self.held_command()
        count = max(1, math.ceil(dt / self.timestep - 1e-9))
        h = dt / count
        model, data, robot, parts = self.model, self.data, self.robot, self._tool
        if model.opt.timestep != h:
            model.opt.timestep = h
        # MuJoCo counts a diverging state in a warning and resets the state (and the counts, before it adds
        # that one): counted from zero here, any count after the steps is a divergence in them.
        self._warnings[_DIVERGENCE] = 0
        before = data.qpos.copy(), data.qvel.copy()
        servo = self._drive_armature / h  # N m s/rad: the armature to the rate in a step
        capture = self._capture, self._reason, self._closing_since, data.eq_active[parts.weld]
        record, wrench = None, self._wrench  # the contact record copied before its first change only
        lower, upper, limits = robot.lower, robot.upper, robot.velocity_limits
        (arm_qpos, arm_qvel, arm_ctrl), (finger_qpos, finger_ctrl) = self._arm_indices, self._finger_indices
        qpos, qvel, ctrl = self._qpos_qvel_ctrl
        closing, grasping = self._closing, self._capture in _GRASPING
        q = qpos[arm_qpos]
        # Farther from every stop than STOP_CLEARANCE times what the velocity limit covers in this call, the
        # stops bind in none of its steps: their rates are the saturated command (plant_joint_rates' own
        # result there), without its per-step cost (with the state read-out below: 16-17x to 17.5-21x real
        # time on a quiet 2-core VM, bench/bench_physics.py).
        clearance = self._stop_travel * dt
        saturated = None
        if (np.minimum(q - lower, upper - q) > clearance).all():
            saturated = saturated_joint_rates(command, limits)
        for k in range(count):
            rates = saturated
            if rates is None:
                rates = plant_joint_rates(qpos[arm_qpos], command, lower, upper, limits, h)
            # A dead-beat velocity servo, explicit: MuJoCo's implicit integrator would treat a velocity
            # actuator's damping implicitly, but its constraint solver (contacts, the latch) computes the
            # forces as if there were none, and pulls the target by meganewtons when a latched arm stops.
            ctrl[arm_ctrl] = servo * (rates - qvel[arm_qvel])
            # The fingers close while grasping or latched; else they go back to open and are held there (a
            # rate proportional to the angle, at most the closing rate: no slam on the open stop).
            if grasping:
                ctrl[finger_ctrl] = closing
            else:
                ctrl[finger_ctrl] = -np.minimum(qpos[finger_qpos] * FINGER_RETURN_GAIN, closing)
            mujoco.mj_step(model, data)
            if data.ncon or grasping:
                if record is None:
                    record = dataclasses.replace(self.contact_record)
                self._capture_step(self.time + (k + 1) * h, h)
                grasping = self._capture in _GRASPING
            else:
                self._wrench = _NO_WRENCH
        if any(self._warnings[_DIVERGENCE].tolist()):
            data.qpos[:], data.qvel[:] = before
            self._capture, self._reason, self._closing_since, data.eq_active[parts.weld] = capture
            self.contact_record = self.contact_record if record is None else record
            self._wrench = wrench
            mujoco.mj_forward(model, data)
            raise RuntimeError(f"the MuJoCo plant diverged within a step of {dt} s; state left as it was")
        self.time += dt
        self.state = self._chaser_state()

    # ----------------------------------------------------------------------------------- capture
    def _capture_step(self, time: float, h: float) -> None:
        """After a MuJoCo step with a contact or while grasping: the contact record, the force limit, the
        latch, a miss."""
        data, parts, state = self.data, self._tool, self._capture
        force, self._wrench = 0.0, _NO_WRENCH
        if data.ncon or state is CaptureState.CAPTURED:
            self._wrench = tool_wrench(self.model, data, parts)
            force = float(np.linalg.norm(self._wrench[:3]))
            self.contact_record.add(time, force, h, lambda: relative_motion(self.model, data, parts))
        if state not in _GRASPING:
            return
        limit = self.tolerance.max_contact_force_n
        if force > limit:
            data.eq_active[parts.weld] = 0
            self._capture = CaptureState.RELEASED
            was = "latched" if state is CaptureState.CAPTURED else "closing"
            self._reason = (
                f"contact force {force:.0f} N above the tool's limit {limit:.0f} N while {was} at t = "
                f"{time:.2f} s: the tool opened"
            )
            return
        if state is CaptureState.CAPTURED:
            return
        touching = fingers_on_fixture(data, parts)
        if len(touching) == 3:
            self.model.eq_data[parts.weld, :11] = weld_relative_pose(data, parts)
            data.eq_active[parts.weld] = 1
            self._capture, self.latch_time = CaptureState.CAPTURED, time
            self._reason = (
                f"latched at t = {time:.2f} s, {time - self._closing_since:.2f} s after the grasp command"
            )
        elif np.all(data.qpos[parts.finger_qpos] >= self.tool.travel - 1e-3):
            self._miss(f"the fingers closed on their stops with {len(touching)} of 3 on the fixture")
        elif time - self._closing_since > self.tool.closing_timeout:
            self._miss(
                f"still closing {self.tool.closing_timeout:.1f} s after the command, {len(touching)} of 3 "
                "fingers on the fixture (blocked)"
            )

    def _miss(self, why: str) -> None:
        self._capture = CaptureState.MISSED
        self._reason = f"missed: {why} (at the command: {self._commanded})"

    def _current(self, fixture: bool = True) -> mujoco.MjData:
        """The scratch data evaluated (kinematics, velocities, contacts) at the current state, after checks:
        ValueError with a non-finite state, or (``fixture``) a target without a grapple fixture."""
        if fixture and self._tool.fixture_geom < 0:
            raise ValueError(
                f"target {self.target.satellite.name!r} has no grapple fixture (no collision geometry): "
                "nothing to grasp"
            )
        if not (np.all(np.isfinite(self.data.qpos)) and np.all(np.isfinite(self.data.qvel))):
            raise ValueError("the plant's state is not finite (NaN or Inf): no capture status, no grasp")
        scratch = self._scratch
        scratch.qpos[:], scratch.qvel[:] = self.data.qpos, self.data.qvel
        scratch.eq_active[:] = self.data.eq_active
        mujoco.mj_forward(self.model, scratch)
        return scratch

    def command_grasp(self) -> None:
        """The operator's grasp command: the tool closes whatever the tolerance (outside it the fingers may
        miss the fixture or knock the target away: the physics decides). No change while closing or
        latched. ValueError (nothing changed) with a non-finite state or a target without a fixture."""
        motion = relative_motion(self.model, self._current(), self._tool)
        if self._capture in (CaptureState.CLOSING, CaptureState.CAPTURED):
            return
        self._commanded = (
            f"{motion.position * 1e3:.1f} mm, {math.degrees(motion.angle):.2f} deg, "
            f"{motion.speed * 1e3:.1f} mm/s, {math.degrees(motion.rate):.2f} deg/s off the grasp frame"
            + ("" if motion.within(self.tolerance) else ", outside the tolerance")
        )
        self._capture, self._closing_since = CaptureState.CLOSING, self.time
        self._reason = f"closing, commanded {self._commanded}"

    def capture_status(self) -> CaptureStatus:
        """The capture state, why, and the tool's errors relative to the target's grasp frame now.
        ValueError with a non-finite state or a target without a fixture."""
        motion = relative_motion(self.model, self._current(), self._tool)
        inside = motion.within(self.tolerance)
        state, reason = self._capture, self._reason
        if state is CaptureState.APPROACHING and inside:
            state, reason = CaptureState.IN_TOLERANCE, "within the capture tolerance"
        elif state is CaptureState.APPROACHING:
            reason = "outside the capture tolerance"
        return CaptureStatus(state, reason, motion.position, motion.angle, motion.speed, motion.rate, inside)

    def contact_wrench(self) -> np.ndarray:
        """Total contact wrench on the tool (fingers' and palm's contacts, and the latch's load once latched),
        (fx, fy, fz, tx, ty, tz), world axes, the torque about the ee origin; N and N m: the one of the last
        MuJoCo step, the forces the solver applied with the drives' torques of that step (a state
        re-evaluated without them would give other forces: the servos push the tool onto the fixture)."""
        self._current()  # the checks
        return self._wrench.copy()

    def total_momentum(self) -> tuple[np.ndarray, np.ndarray]:
        """(linear, angular) momentum of chaser + target (every body, fingers included), world axes, the
        angular about the world origin, from MuJoCo's subtree sums (``mj_subtreeVel``)."""
        data = self._current(fixture=False)
        mujoco.mj_subtreeVel(self.model, data)
        linear = data.subtree_linvel[0] * self.model.body_subtreemass[0]
        return linear, data.subtree_angmom[0] + np.cross(data.subtree_com[0], linear)

    def rigid_rate(self) -> np.ndarray:
        """rad/s, world axes: I^-1 h, the rate at which chaser + target (every body) would turn as one rigid
        body with their angular momentum h about their centre of mass (MuJoCo's subtree sums) and their
        composite inertia I about it (the bodies' inertias moved there): after a capture with the joints
        at rest (and no wheel spinning), the common rate of the grasped system."""
        data, model = self._current(fixture=False), self.model
        mujoco.mj_subtreeVel(model, data)
        inertia = np.zeros((3, 3))
        for body in range(1, model.nbody):
            rotation, r = data.ximat[body].reshape(3, 3), data.xipos[body] - data.subtree_com[0]
            inertia += rotation @ np.diag(model.body_inertia[body]) @ rotation.T
            inertia += model.body_mass[body] * (r @ r * np.eye(3) - np.outer(r, r))
        return np.linalg.solve(inertia, data.subtree_angmom[0])

    def _chaser_state(self) -> ChaserState:
        data, base, velocity = self.data, self._base_qpos, self._base_qvel
        w, x, y, z = data.qpos[base + 3 : base + 7].tolist()  # MuJoCo's order
        norm = math.sqrt(w * w + x * x + y * y + z * z)
        quaternion = np.array((w / norm, x / norm, y / norm, z / norm))
        pose = np.empty(7)  # (x, y, z, qx, qy, qz, qw)
        pose[:3], pose[3:6], pose[6] = data.qpos[base : base + 3], quaternion[1:], quaternion[0]
        twist = np.empty(6)  # the free joint's angular velocity is in the base frame: to world axes
        twist[:3] = data.qvel[velocity : velocity + 3]
        mujoco.mju_rotVecQuat(twist[3:], data.qvel[velocity + 3 : velocity + 6], quaternion)
        # Indexed by arrays, the joints' positions and rates are copies already.
        return ChaserState(data.qpos[self._qpos], pose, data.qvel[self._qvel], twist)
