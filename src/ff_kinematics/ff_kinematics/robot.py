"""The free-floating robot: a spacecraft base (free-flyer root) with an arm and optionally reaction wheels.

Everything kinematic is Pinocchio's (URDF parsing, the free-flyer root, frames, Jacobians, the centroidal
momentum matrix A_g and its derivative); what is ours is the momentum constraint of the paper's eq. (8),
its use in the generalized Jacobian J* and the conventions of :mod:`ff_kinematics.conventions`.

Notation used throughout: Pinocchio's base velocity ``nu`` is the twist of ``base_link`` in its own axes;
``A_g = [A_b | A_q]`` maps ``[nu; qdot]`` to the momentum ``h`` (linear, and angular about the system centre
of mass, world axes). Conservation ``A_b nu + A_q qdot = h`` gives ``nu = A_b^-1 (h - A_q qdot)``.

Constant model, scratch data, as Pinocchio's ``Model`` and ``Data``: a :class:`FreeFloatingRobot` never
changes after construction, so one instance may be shared by any number of threads (and pickles, for
process pools); everything a computation writes lives in a :class:`RobotData`. Each call takes an optional
``data``: without it, the calling thread's own (:meth:`FreeFloatingRobot.thread_data`) is used, so sharing
a robot between threads is simply correct; with it (``data = robot.create_data()``), a caller that owns
its scratch state skips the per-thread lookup and may read Pinocchio's results from it.

Composing calls (as the objectives do) follows Pinocchio's pattern too: an algorithm fills the data
(:meth:`~FreeFloatingRobot.evaluate`), then getters read it at the state it was last evaluated at
(:meth:`~FreeFloatingRobot.base_velocity`, :meth:`~FreeFloatingRobot.point_jacobian`,
:meth:`~FreeFloatingRobot.chaser_geometry`); the integrator's stages are Pinocchio configurations
(:meth:`~FreeFloatingRobot.base_velocity_at`, :attr:`~FreeFloatingRobot.velocity_columns`).
"""

from __future__ import annotations

import math
import threading
from importlib import resources

import numpy as np
import pinocchio as pin

from ff_kinematics.conventions import QUATERNION_TOLERANCE, as_pose, as_vector, se3_to_pose, skew
from ff_kinematics.description import build_models, read_description
from ff_kinematics.fast_linalg import factor_and_solve, solve, solve_factored

LOCAL_WORLD_ALIGNED = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
REFERENCE_ROBOTS = ("tecsas", "tecsas_rw")
_LEVI_CIVITA = np.zeros((3, 3, 3))
_LEVI_CIVITA[0, 1, 2] = _LEVI_CIVITA[1, 2, 0] = _LEVI_CIVITA[2, 0, 1] = 1.0
_LEVI_CIVITA[0, 2, 1] = _LEVI_CIVITA[2, 1, 0] = _LEVI_CIVITA[1, 0, 2] = -1.0


def reference_urdf(name: str) -> str:
    """XML text of a packaged reference URDF: ``"tecsas"``, ``"tecsas_rw"`` or ``"target"``."""
    if name not in (*REFERENCE_ROBOTS, "target"):
        raise ValueError(f"unknown reference URDF {name!r}; choose from {[*REFERENCE_ROBOTS, 'target']}")
    return resources.files("ff_kinematics").joinpath("urdf", f"{name}.urdf").read_text()


class RobotData:
    """Scratch state of one :class:`FreeFloatingRobot`, as Pinocchio's ``Data`` is for its ``Model``.

    Made by :meth:`FreeFloatingRobot.create_data`; one thread at a time may use it. After a call it holds
    that call's results: ``pinocchio`` (``pin.Data``: placements ``oMi``/``oMf``, Jacobians, ``Ag``, ...)
    and ``geometry`` (``pin.GeometryData``, collision placements, or None without a collision model).
    """

    __slots__ = (
        "base_factor",
        "base_reaction",
        "configuration",
        "distance_results",
        "distance_solvers",
        "distance_transforms",
        "geometry",
        "model",
        "pinocchio",
        "velocity",
    )

    def __init__(self, model: pin.Model, collision_model: pin.GeometryModel | None):
        self.model = model
        """The model this data belongs to (a robot refuses another's data)."""
        self.pinocchio = model.createData()
        self.geometry = None if collision_model is None else collision_model.createData()
        self.configuration = pin.neutral(model)
        """Buffer of the checked calls' Pinocchio configuration vector (the last ``(q, base_pose)``)."""
        self.velocity = np.zeros(model.nv)  # stays zero between uses (a unit rate set and reset)
        self.base_reaction: np.ndarray | None = None
        """A_b^-1 A_q (6, n) at :attr:`configuration` once a call computed it (None: not yet, or stale)."""
        self.base_factor: tuple[np.ndarray, np.ndarray] | None = None
        """LU factor of A_b that came with :attr:`base_reaction`, for further momentum solves."""
        self.distance_transforms: list = []
        """Reusable ``coal.Transform3s`` of the chaser-target distance (ff_kinematics.objectives): creating
        one costs more than a box-cylinder distance, setting one a fifth of that."""
        self.distance_results: list = []
        """Reusable ``coal.DistanceResult`` of the same, one per body pair and one for the refinement."""
        self.distance_solvers: dict = {}
        """coal's distance functors of the same, one per pair of shapes (made once: making one costs more
        than the solve)."""


class _ThreadData(threading.local):
    """Each thread's default :class:`RobotData` of one robot, made on the thread's first use."""

    def __init__(self, model: pin.Model, collision_model: pin.GeometryModel | None):
        self.data = RobotData(model, collision_model)


class FreeFloatingRobot:
    """A manipulator on a free-floating base, with the generalized Jacobian of the paper's section 2-3.

    ``q`` is the vector of actuated joints in :attr:`joint_names` order (arm joints from the base to the
    tool, then reaction wheels), angles in radians; wheel angles are relative to the base. Constant after
    construction and safe to share between threads (see the module docstring for ``data``).

    >>> robot = FreeFloatingRobot.reference("tecsas")
    >>> robot.joint_names[0], robot.n
    ('joint1', 7)
    >>> J = robot.generalized_jacobian(np.zeros(7), [0, 0, 0, 0, 0, 0, 1])
    >>> J.shape
    (6, 7)
    >>> data = robot.create_data()  # scratch state of one's own: same numbers
    >>> bool((robot.generalized_jacobian(np.zeros(7), [0, 0, 0, 0, 0, 0, 1], data=data) == J).all())
    True
    """

    def __init__(
        self,
        model: pin.Model,
        ee_frame: str = "ee",
        collision_model: pin.GeometryModel | None = None,
        name: str | None = None,
        urdf: str | None = None,
    ):
        """Wrap a Pinocchio model whose joint 1 is the free-flyer of the base; ``urdf``: the text it was
        parsed from, when it was (what ``/robot_description`` carries, and how the planner's workers get it).

        Actuated joints must be 1-DOF. Those on the chain from the base to ``ee_frame`` are the arm; any
        other must be a continuous joint directly on the base (a reaction wheel). The robot keeps
        ``model`` and ``collision_model``: they must not be modified afterwards.
        """
        if model.njoints < 3 or model.joints[1].shortname() != "JointModelFreeFlyer":
            raise ValueError(
                "model must have a free-flyer joint 1 (the base) and at least one actuated joint"
            )
        if not model.existFrame(ee_frame):
            raise ValueError(f"model has no frame {ee_frame!r}; frames: {[f.name for f in model.frames]}")
        self.model = model
        self.collision_model = collision_model
        self.urdf = urdf
        self.name = name or model.name
        self.ee_frame = ee_frame
        self.ee_frame_id = model.getFrameId(ee_frame)
        """Pinocchio frame id of ``ee_frame``."""
        last_joint = model.frames[self.ee_frame_id].parentJoint
        if last_joint < 2:
            raise ValueError(f"frame {ee_frame!r} is attached to the base, not to an arm link")
        for joint_id in range(2, model.njoints):
            joint = model.joints[joint_id]
            if joint.nv != 1 or joint.nq not in (1, 2):
                raise ValueError(
                    f"joint {model.names[joint_id]!r} ({joint.shortname()}) is not a 1-DOF joint; "
                    "only revolute, continuous and prismatic joints are supported"
                )
        arm = [j for j in model.supports[last_joint] if j >= 2]
        wheels = [j for j in range(2, model.njoints) if j not in arm]
        for joint_id in wheels:
            if model.nqs[joint_id] != 2 or model.parents[joint_id] != 1:
                raise ValueError(
                    f"joint {model.names[joint_id]!r} is neither on the chain from the base to {ee_frame!r} "
                    "nor a continuous joint on the base (reaction wheel)"
                )
        order = arm + wheels
        self.joint_names = tuple(model.names[j] for j in order)
        self.arm_joint_names = self.joint_names[: len(arm)]
        self.wheel_joint_names = self.joint_names[len(arm) :]
        self.n = len(order)
        self.last_joint_id = last_joint
        """Pinocchio joint id of the last arm joint (its body is the last link, carrying ``ee``)."""
        self.base_frame = next(f.name for f in model.frames if f.parentJoint == 1 and f.type == pin.BODY)
        """The base's frame: the URDF's root link (``base_link`` in the reference robots)."""
        self.ee_in_last_joint = model.frames[self.ee_frame_id].placement.copy()
        """Placement (SE3) of ``ee`` in the last arm joint's frame."""

        velocity_index = [model.idx_vs[j] for j in order]
        self._velocity_index = tuple(velocity_index)
        self._velocity_index_array = np.array(velocity_index)
        in_order = velocity_index == list(range(6, model.nv))
        self.velocity_columns = slice(6, model.nv) if in_order else np.array(velocity_index)
        """Where J*'s columns (:attr:`joint_names` order) are in Pinocchio's velocity vector: column k is
        entry ``velocity_columns[k]`` (a slice when the orders agree, so indexing makes no copy)."""
        bounded = [k for k, j in enumerate(order) if model.nqs[j] == 1]
        unbounded = [k for k, j in enumerate(order) if model.nqs[j] == 2]
        self._bounded_columns = np.array(bounded, dtype=int)
        self._bounded_q = np.array([model.idx_qs[order[k]] for k in bounded], dtype=int)
        self._cos_q = np.array([model.idx_qs[order[k]] for k in unbounded], dtype=int)
        self._sin_q = self._cos_q + 1
        self._unbounded_columns = np.array(unbounded, dtype=int)
        direct = not unbounded and self._bounded_q.tolist() == list(range(7, model.nq))
        self._q_slice = slice(7, model.nq) if direct else None

        lower = np.full(self.n, -np.inf)
        upper = np.full(self.n, np.inf)
        lower[bounded] = model.lowerPositionLimit[self._bounded_q]
        upper[bounded] = model.upperPositionLimit[self._bounded_q]
        self.lower = _read_only(lower)
        self.upper = _read_only(upper)
        self.velocity_limits = _read_only(model.velocityLimit[velocity_index].copy())
        self.total_mass = float(pin.computeTotalMass(model))
        self.last_joint_point = _read_only(self.ee_in_last_joint.actInv(np.zeros(3)))
        """A point of the last joint axis (its joint-frame origin) in ``ee`` coordinates (section 3)."""

        # (geometry index, coal shape, parent joint id) of the base's and the arm's collision bodies.
        self._base_geometry: tuple[tuple[int, object, int], ...] = ()
        self._arm_geometry: tuple[tuple[int, object, int], ...] = ()
        if collision_model is not None:
            bodies = [(i, g.geometry, g.parentJoint) for i, g in enumerate(collision_model.geometryObjects)]
            self._base_geometry = tuple(body for body in bodies if body[2] == 1)
            self._arm_geometry = tuple(body for body in bodies if body[2] in arm)
        self._thread = _ThreadData(model, collision_model)
        self._hessian_buffer_is_column_major = _hessian_layout(model, self.ee_frame_id)

    # ----------------------------------------------------------------------------------- construction
    @classmethod
    def from_urdf(cls, path, ee_frame: str = "ee") -> FreeFloatingRobot:
        """Load a URDF whose root link is the spacecraft base; a free-flyer root joint is added."""
        return cls.from_urdf_string(read_description("URDF", path), ee_frame)

    @classmethod
    def from_urdf_string(cls, xml: str, ee_frame: str = "ee") -> FreeFloatingRobot:
        """As :meth:`from_urdf`, from the URDF text (checked first: :mod:`ff_kinematics.description`)."""
        model, collision = build_models(xml)
        return cls(model, ee_frame, collision, urdf=xml)

    @classmethod
    def reference(cls, name: str = "tecsas") -> FreeFloatingRobot:
        """A packaged reference robot: ``"tecsas"`` or ``"tecsas_rw"`` (with three reaction wheels)."""
        if name not in REFERENCE_ROBOTS:
            raise ValueError(f"unknown reference robot {name!r}; choose from {list(REFERENCE_ROBOTS)}")
        return cls.from_urdf_string(reference_urdf(name))

    def __reduce__(self):
        return (FreeFloatingRobot, (self.model, self.ee_frame, self.collision_model, self.name, self.urdf))

    def __repr__(self) -> str:
        return (
            f"FreeFloatingRobot({self.name!r}, joints={list(self.joint_names)}, mass={self.total_mass:g} kg)"
        )

    # ------------------------------------------------------------------------------------ scratch data
    def create_data(self) -> RobotData:
        """New scratch state for this robot, for a caller (thread, process) that owns it."""
        return RobotData(self.model, self.collision_model)

    def thread_data(self) -> RobotData:
        """The calling thread's default scratch state (what every call without ``data`` uses)."""
        return self._thread.data

    def _own(self, data: RobotData) -> RobotData:
        if data.model is not self.model:
            raise ValueError(f"data was made by another robot's create_data(), not by {self.name}'s")
        return data

    # --------------------------------------------------------------------------------- configurations
    def _configure_data(self, q, base_pose, data: RobotData) -> np.ndarray:
        """:meth:`_configure` into ``data.configuration``; what data held for the previous state is stale."""
        data.base_reaction = data.base_factor = None
        return self._configure(q, base_pose, data.configuration)

    def _configure(self, q, base_pose, configuration: np.ndarray, checked: bool = True) -> np.ndarray:
        """Validated Pinocchio configuration of ``(q, base_pose)``, written into ``configuration``.

        On the hot path (thousands of calls per second), so written for few numpy calls: everything is
        checked as Python floats, finiteness by one sum (NaN and inf propagate into it). ``checked=False``:
        float arrays of the right shapes, valid by construction (the same numbers, without the checks).
        """
        if checked:
            q = np.asarray(q, dtype=float)
            base_pose = np.asarray(base_pose, dtype=float)
            if q.shape != (self.n,) or base_pose.shape != (7,):
                self._reject(q, base_pose)
        x, y, z, qx, qy, qz, qw = base_pose.tolist()
        norm = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
        if checked and not (
            math.isfinite(x + y + z + norm + sum(q.tolist())) and abs(norm - 1.0) <= QUATERNION_TOLERANCE
        ):
            self._reject(q, base_pose)
        configuration[:7] = (x, y, z, qx / norm, qy / norm, qz / norm, qw / norm)
        if self._q_slice is not None:
            configuration[self._q_slice] = q
        else:
            configuration[self._bounded_q] = q[self._bounded_columns]
            angles = q[self._unbounded_columns]
            configuration[self._cos_q] = np.cos(angles)
            configuration[self._sin_q] = np.sin(angles)
        return configuration

    def _reject(self, q, base_pose):
        as_vector("q", q, self.n)
        as_pose("base_pose", base_pose)
        raise ValueError("q and base_pose entries are too large to be meaningful (their sum overflows)")

    def full_configuration(self, q, base_pose, *, checked: bool = True) -> np.ndarray:
        """Pinocchio configuration vector (nq,) of ``(q, base_pose)`` (continuous joints as cos, sin).

        ``checked=False`` for a state valid by construction (float arrays of the right shapes, finite,
        unit quaternion): the same numbers without the checks."""
        # Every entry is written: the base pose, then each joint's one or two coordinates.
        return self._configure(q, base_pose, np.empty(self.model.nq), checked)

    def split_configuration(self, q_full) -> tuple[np.ndarray, np.ndarray]:
        """Inverse of :meth:`full_configuration`: ``(q, base_pose)``; continuous angles in (-pi, pi]."""
        q_full = as_vector("q_full", q_full, self.model.nq)
        q = np.empty(self.n)
        q[self._bounded_columns] = q_full[self._bounded_q]
        q[self._unbounded_columns] = np.arctan2(q_full[self._sin_q], q_full[self._cos_q])
        return q, as_pose("base pose part of q_full", q_full[:7])

    @staticmethod
    def _base_rotation(data: RobotData) -> np.ndarray:
        return pin.Quaternion(data.configuration[3:7]).toRotationMatrix()

    # ------------------------------------------------------------------- algorithms and their getters
    def evaluate(self, q, base_pose, data: RobotData | None = None) -> RobotData:
        """Kinematics, joint Jacobians and the centroidal map at ``(q, base_pose)``, into ``data``.

        Returns the data (the thread's default without one), for :meth:`base_velocity`,
        :meth:`point_jacobian` and :meth:`chaser_geometry`, which read it at this state.
        """
        data = self._thread.data if data is None else self._own(data)
        pin.computeCentroidalMap(self.model, data.pinocchio, self._configure_data(q, base_pose, data))
        return data

    def base_velocity_at(
        self, q_full: np.ndarray, qdot: np.ndarray, momentum=None, data: RobotData | None = None
    ) -> np.ndarray:
        """:meth:`base_velocity` at a Pinocchio configuration vector (e.g. of ``pin.integrate``), unchecked:
        for integrators, whose stages are configurations rather than ``(q, base_pose)``."""
        if data is None:
            data = self._thread.data
        elif data.model is not self.model:  # _own, inline: this is an integrator's inner loop
            self._own(data)
        data.base_reaction = data.base_factor = None  # data now holds another state than its configuration
        pin.computeCentroidalMap(self.model, data.pinocchio, q_full)
        return self._base_velocity(data, qdot, momentum)

    def base_velocity(self, data: RobotData, qdot: np.ndarray, momentum: np.ndarray | None = None):
        """Base velocity ``nu`` (base_link twist, base axes) at the evaluated state: A_b^-1 (h - A_q qdot).

        ``qdot`` (n,) and ``momentum`` (6, default zero) are taken as given (validated by the caller).
        """
        return self._base_velocity(self._own(data), qdot, momentum)

    def _base_velocity(self, data: RobotData, qdot: np.ndarray, momentum: np.ndarray | None) -> np.ndarray:
        centroidal = data.pinocchio.Ag
        rhs = -(centroidal[:, self.velocity_columns] @ qdot)
        if momentum is not None:
            rhs += momentum
        if data.base_factor is not None:  # A_b's LU factor at this state (the same solution, bit for bit)
            return solve_factored(data.base_factor, rhs)
        return solve(centroidal[:, :6], rhs)

    def point_jacobian(self, data: RobotData, joint_id: int, point_world) -> np.ndarray:
        """Generalized Jacobian (6, n) of a point (world coordinates) of the body of Pinocchio joint
        ``joint_id``, at the evaluated state: its velocity and the body's angular velocity, world axes."""
        model, pinocchio_data = self.model, self._own(data).pinocchio
        body_jacobian = pin.getJointJacobian(model, pinocchio_data, joint_id, LOCAL_WORLD_ALIGNED)
        jacobian = self._momentum_conserving(data, body_jacobian)
        offset = np.asarray(point_world, dtype=float) - pinocchio_data.oMi[joint_id].translation
        jacobian[:3] -= skew(offset) @ jacobian[3:]
        return jacobian

    def point_velocity_along(self, data: RobotData, joint_id: int, point_world, direction) -> np.ndarray:
        """direction · (velocity of a point of joint ``joint_id``'s body) per unit joint rate, (n,), at the
        evaluated state: ``direction @`` :meth:`point_jacobian`'s linear rows, without forming that
        Jacobian. With o the point's offset from the joint origin, d·(v - o × w) = [d; o × d]·[v; w]."""
        pinocchio_data = self._own(data).pinocchio
        body_jacobian = pin.getJointJacobian(self.model, pinocchio_data, joint_id, LOCAL_WORLD_ALIGNED)
        ox, oy, oz = (
            np.asarray(point_world, dtype=float) - pinocchio_data.oMi[joint_id].translation
        ).tolist()
        dx, dy, dz = np.asarray(direction, dtype=float).tolist()
        row = np.array((dx, dy, dz, oy * dz - oz * dy, oz * dx - ox * dz, ox * dy - oy * dx)) @ body_jacobian
        return row[self.velocity_columns] - row[:6] @ self._base_reaction(data)

    def chaser_geometry(
        self, data: RobotData, include_arm: bool = False
    ) -> list[tuple[object, pin.SE3, int]]:
        """(coal shape, world placement, parent joint id) of the chaser's collision bodies at the evaluated
        state: the base's, and the arm links' too if ``include_arm``. ValueError without base geometry."""
        if self.collision_model is None or not self._base_geometry:
            raise ValueError(f"{self.name} has no collision geometry on its base")
        self._own(data)
        pin.updateGeometryPlacements(self.model, data.pinocchio, self.collision_model, data.geometry)
        placements = data.geometry.oMg
        bodies = self._base_geometry + (self._arm_geometry if include_arm else ())
        return [(shape, placements[i], joint) for i, shape, joint in bodies]

    def _momentum_conserving(self, data: RobotData, body_jacobian: np.ndarray) -> np.ndarray:
        """J_q - J_b A_b^-1 A_q of a body Jacobian (6, nv) after computeCentroidalMap."""
        return body_jacobian[:, self.velocity_columns] - body_jacobian[:, :6] @ self._base_reaction(data)

    def _base_reaction(self, data: RobotData) -> np.ndarray:
        """A_b^-1 A_q at the evaluated state, solved once per state (kept in ``data`` with A_b's factor)."""
        if data.base_reaction is None:
            centroidal = data.pinocchio.Ag
            data.base_factor, data.base_reaction = factor_and_solve(
                centroidal[:, :6], centroidal[:, self.velocity_columns]
            )
        return data.base_reaction

    def _shift_to_point(self, pinocchio_data, twist_rows: np.ndarray, point) -> np.ndarray:
        """Eq. (7) in place: velocity rows move from the ee origin to ``point`` (ee coordinates)."""
        point = as_vector("point", point, 3)
        offset = pinocchio_data.oMf[self.ee_frame_id].rotation @ point
        twist_rows[:3] -= skew(offset) @ twist_rows[3:]
        return twist_rows

    def _to_world_axes(self, data: RobotData, local_twist_rows: np.ndarray) -> np.ndarray:
        rotation = self._base_rotation(data)
        world = np.empty_like(local_twist_rows)
        world[:3] = rotation @ local_twist_rows[:3]
        world[3:] = rotation @ local_twist_rows[3:]
        return world

    # ---------------------------------------------------------------------------------- kinematics
    def generalized_jacobian(self, q, base_pose, point=None, *, data: RobotData | None = None) -> np.ndarray:
        """Generalized Jacobian J*, paper eqs. (7)-(9): the (6, n) map from joint rates to the tool twist.

        Rows ``[vx, vy, vz, wx, wy, wz]`` in world axes: the velocity of ``point`` (a point of the last link
        given in ``ee`` coordinates; default the ``ee`` origin) and the last link's angular velocity, with
        the base's reaction included and zero total momentum. Columns follow :attr:`joint_names`.
        """
        model = self.model
        data = self._thread.data if data is None else self._own(data)
        pinocchio_data = data.pinocchio
        pin.computeCentroidalMap(model, pinocchio_data, self._configure_data(q, base_pose, data))
        jacobian = self._momentum_conserving(
            data, pin.getFrameJacobian(model, pinocchio_data, self.ee_frame_id, LOCAL_WORLD_ALIGNED)
        )
        if point is not None:
            self._shift_to_point(pinocchio_data, jacobian, point)
        return jacobian

    def drift_twist(self, q, base_pose, momentum, point=None, *, data: RobotData | None = None) -> np.ndarray:
        """Tool twist due to a nonzero total momentum at zero joint rates: v_E = J* qdot + drift.

        ``momentum`` is ``[linear; angular about the system centre of mass]`` in world axes. With it the
        whole system moves rigidly with the base velocity ``A_b^-1 h`` (eq. (8) with a right-hand side).
        """
        momentum = as_vector("momentum", momentum, 6)
        pinocchio_data = self.evaluate(q, base_pose, data).pinocchio
        base_velocity = solve(pinocchio_data.Ag[:, :6], momentum)
        frame_jacobian = pin.getFrameJacobian(
            self.model, pinocchio_data, self.ee_frame_id, LOCAL_WORLD_ALIGNED
        )
        twist = frame_jacobian[:, :6] @ base_velocity
        if point is not None:
            self._shift_to_point(pinocchio_data, twist, point)
        return twist

    def base_jacobian(self, q, base_pose, *, data: RobotData | None = None) -> np.ndarray:
        """Spacecraft Jacobian -F^-1 G of eqs. (8)-(9): (6, n) map from joint rates to the base twist.

        Rows: velocity of the ``base_link`` origin and base angular velocity, world axes, zero momentum.
        (The paper's v_B is at the base centre of mass; in the reference robots that is the origin.)
        """
        data = self.evaluate(q, base_pose, data)
        return self._to_world_axes(data, -self._base_reaction(data))

    def base_twist(self, q, base_pose, qdot, momentum=None, *, data: RobotData | None = None) -> np.ndarray:
        """Base twist (base_link origin velocity, angular velocity; world axes) from momentum conservation."""
        qdot = as_vector("qdot", qdot, self.n)
        momentum = None if momentum is None else as_vector("momentum", momentum, 6)
        data = self.evaluate(q, base_pose, data)
        return self._to_world_axes(data, self._base_velocity(data, qdot, momentum))

    def momentum_constraint(
        self, q, base_pose, *, data: RobotData | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """The matrices F (6, 6) and G (6, n) of eqs. (8)-(9): F v_B + G qdot = h (h = 0 gives (8)).

        ``v_B`` is the twist of the base centre of mass (its velocity, base angular velocity; world axes),
        ``h`` the momentum (linear; angular about the system centre of mass). Closed form (9):
        F = [[m E, m S(r0)], [0, I_sys]], r0 the base centre of mass relative to the system's. G is
        Pinocchio's centroidal momentum matrix restricted to the joints.
        """
        data = self.evaluate(q, base_pose, data)
        rotation = self._base_rotation(data)
        base_com = rotation @ self.model.inertias[1].lever
        # v_B and omega in world axes -> nu: nu_lin = R^T (v_B + S(R c) omega), nu_ang = R^T omega.
        to_base_velocity = np.zeros((6, 6))
        to_base_velocity[:3, :3] = rotation.T
        to_base_velocity[:3, 3:] = rotation.T @ skew(base_com)
        to_base_velocity[3:, 3:] = rotation.T
        centroidal = data.pinocchio.Ag
        return centroidal[:, :6] @ to_base_velocity, centroidal[:, self.velocity_columns].copy()

    def generalized_jacobian_gradient(
        self, data: RobotData, weight: np.ndarray, directions=None
    ) -> np.ndarray:
        """Gradient in q of <W, J*> for a fixed weight W (6, n), at the state ``data`` was last evaluated at
        by :meth:`generalized_jacobian` (J* at the ``ee`` origin): the (n,) entries <W, dJ*/dq_k>; or, with
        ``directions`` (n, r), the r derivatives along them, <W, sum_k u_k dJ*/dq_k> for each column u.

        With J* = J_q - J_b R, R = A_b^-1 A_q (see :meth:`generalized_jacobian_derivative`),
        <W, dJ*/dq_k> = <Z, dJ/dq_k> - <Y, dA_g/dq_k> with Z = [-W R^T | W] (6, nv) and Y = A_b^-T J_b^T Z,
        so Pinocchio's time variations are contracted as they come instead of assembling the (n, 6, n)
        derivative: dJ/dq_k for every k from the tool's kinematic Hessian, dA_g/dq_k from one dccrba pass
        per joint (or per direction: a redundant arm's null space has n - 6 of them). For scalar functions
        of J*, e.g. the manipulability (W = dm/dJ*, :func:`ff_kinematics.objectives.manipulability_weight`).
        """
        model, pinocchio_data, ee = self.model, self._own(data).pinocchio, self.ee_frame_id
        reaction = self._base_reaction(data)
        body_jacobian = pin.getFrameJacobian(model, pinocchio_data, ee, LOCAL_WORLD_ALIGNED)
        z = np.empty((6, model.nv), order="F")
        z[:, self.velocity_columns] = weight
        z[:, :6] = -(weight @ reaction.T)
        # Pinocchio's matrices are column-major views: contract them in that order, without a copy (z
        # too is column-major, so its flattening is a view).
        y = solve_factored(data.base_factor, body_jacobian[:, :6].T @ z, transposed=True).ravel(order="F")
        z = z.ravel(order="F")
        configuration, velocity, columns = data.configuration, data.velocity, self.velocity_columns
        if directions is not None:
            directions = np.asarray(directions, dtype=float).reshape(self.n, -1)
            along = np.empty(directions.shape[1])
            for i, direction in enumerate(directions.T):
                velocity[columns] = direction
                pin.dccrba(model, pinocchio_data, configuration, velocity)
                jacobian_rate = pin.getFrameJacobianTimeVariation(
                    model, pinocchio_data, ee, LOCAL_WORLD_ALIGNED
                )
                along[i] = z @ jacobian_rate.ravel(order="F") - y @ pinocchio_data.dAg.ravel(order="F")
            velocity[columns] = 0.0
            return along
        pin.computeJointKinematicHessians(model, pinocchio_data, configuration)
        hessian = pin.getFrameKinematicHessian(model, pinocchio_data, ee, LOCAL_WORLD_ALIGNED)
        gradient = self._hessian_slices(hessian)[self._velocity_index_array] @ z
        for k, column in enumerate(self._velocity_index):
            velocity[column] = 1.0
            pin.dccrba(model, pinocchio_data, configuration, velocity)
            velocity[column] = 0.0
            gradient[k] -= y @ pinocchio_data.dAg.ravel(order="F")
        return gradient

    def _hessian_slices(self, hessian: np.ndarray) -> np.ndarray:
        """(nv, 6 nv): row k is dJ/dq_k of a kinematic Hessian (6, nv, nv) from Pinocchio, flattened in
        column-major order. This Pinocchio's binding hands the tensor's column-major buffer over as a
        C-ordered array (so ``hessian[:, :, k]`` is not dJ/dq_k); :func:`_hessian_layout` found which
        of the two layouts it is, once per robot, against getFrameJacobianTimeVariation."""
        if self._hessian_buffer_is_column_major:
            return hessian.reshape(self.model.nv, -1)
        return np.ascontiguousarray(hessian.transpose(2, 1, 0)).reshape(self.model.nv, -1)

    def generalized_jacobian_derivative(
        self, q, base_pose, point=None, *, data: RobotData | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """J* (6, n) and its partial derivatives ``dJ[k] = dJ*/dq_k`` (n, 6, n), analytic.

        J* = J_q - J_b A_b^-1 A_q, so dJ*/dq_k = D_q - D_b A_b^-1 A_q with D = dJ - J_b A_b^-1 dA. With the
        base at rest and a unit rate on joint k, Pinocchio's time variations are exactly dJ/dq_k
        (getFrameJacobianTimeVariation) and dA_g/dq_k (dccrba). computeCentroidalMapTimeVariation's dA_g
        is not that matrix (it only satisfies dA_g v = d(A_g v)/dt); its error is a multiple of A_g's linear
        rows, which vanish on the momentum-conserving directions, so J*'s derivative would come out the
        same, but the matrix derivative is the one to rely on.
        """
        model = self.model
        data = self._thread.data if data is None else self._own(data)
        pinocchio_data = data.pinocchio
        qf = self._configure_data(q, base_pose, data)
        jacobian_rates = np.empty((self.n, 6, model.nv))
        centroidal_rates = np.empty((self.n, 6, model.nv))
        velocity = data.velocity
        ee = self.ee_frame_id
        for k, column in enumerate(self._velocity_index):
            velocity[column] = 1.0
            pin.dccrba(model, pinocchio_data, qf, velocity)
            velocity[column] = 0.0
            centroidal_rates[k] = pinocchio_data.dAg
            jacobian_rates[k] = pin.getFrameJacobianTimeVariation(
                model, pinocchio_data, ee, LOCAL_WORLD_ALIGNED
            )
        body_jacobian = pin.getFrameJacobian(model, pinocchio_data, ee, LOCAL_WORLD_ALIGNED)
        centroidal = pinocchio_data.Ag  # dccrba's A_g is computeCentroidalMap's, bit for bit
        base_reaction = self._base_reaction(data)
        jb_inverse_ab = solve(centroidal[:, :6].T, body_jacobian[:, :6].T).T
        jacobian = body_jacobian[:, self.velocity_columns] - body_jacobian[:, :6] @ base_reaction
        rates = jacobian_rates - jb_inverse_ab @ centroidal_rates
        derivative = rates[:, :, self.velocity_columns] - rates[:, :, :6] @ base_reaction
        if point is not None:
            point = as_vector("point", point, 3)
            offset = pinocchio_data.oMf[ee].rotation @ point
            # d(offset)/dq_k = w_k x offset, w_k the tool's angular velocity per unit rate with the base held.
            offset_rates = np.einsum(
                "ijl,kj,l->ki", _LEVI_CIVITA, body_jacobian[3:, self.velocity_columns].T, offset
            )
            derivative[:, :3] -= skew(offset) @ derivative[:, 3:]
            derivative[:, :3] -= np.einsum("ijl,kj,lm->kim", _LEVI_CIVITA, offset_rates, jacobian[3:])
            jacobian[:3] -= skew(offset) @ jacobian[3:]
        return jacobian, derivative

    # ------------------------------------------------------------------------------ poses and mass
    def ee_pose(self, q, base_pose, *, data: RobotData | None = None) -> np.ndarray:
        """Pose 7-vector of the tool frame ``ee`` in ``world``."""
        return self._frame_pose(self.ee_frame_id, q, base_pose, data)

    def frame_pose(self, frame_name: str, q, base_pose, *, data: RobotData | None = None) -> np.ndarray:
        """Pose 7-vector of any model frame (link or fixed frame) in ``world``."""
        if not self.model.existFrame(frame_name):
            raise ValueError(f"{self.name} has no frame {frame_name!r}")
        return self._frame_pose(self.model.getFrameId(frame_name), q, base_pose, data)

    def tool_pose_at(self, data: RobotData) -> np.ndarray:
        """Pose 7-vector of ``ee`` in ``world`` at the state ``data`` was last evaluated at (any algorithm
        at ``(q, base_pose)``: each computes the joint placements), without another kinematics pass."""
        return se3_to_pose(pin.updateFramePlacement(self.model, self._own(data).pinocchio, self.ee_frame_id))

    def _frame_pose(self, frame_id: int, q, base_pose, data: RobotData | None) -> np.ndarray:
        data = self._thread.data if data is None else self._own(data)
        pin.forwardKinematics(self.model, data.pinocchio, self._configure_data(q, base_pose, data))
        return se3_to_pose(pin.updateFramePlacement(self.model, data.pinocchio, frame_id))

    def joint_placement(self, joint_id: int, q, base_pose, *, data: RobotData | None = None) -> pin.SE3:
        """Placement (SE3, a copy) in ``world`` of the frame of Pinocchio joint ``joint_id``."""
        data = self._thread.data if data is None else self._own(data)
        pin.forwardKinematics(self.model, data.pinocchio, self._configure_data(q, base_pose, data))
        return data.pinocchio.oMi[joint_id].copy()

    def center_of_mass(self, q, base_pose, *, data: RobotData | None = None) -> np.ndarray:
        """System centre of mass in ``world``."""
        data = self._thread.data if data is None else self._own(data)
        configuration = self._configure_data(q, base_pose, data)
        return pin.centerOfMass(self.model, data.pinocchio, configuration).copy()

    def system_inertia(self, q, base_pose, *, data: RobotData | None = None) -> np.ndarray:
        """Whole system's rotational inertia (3, 3) about its centre of mass, world axes (I_sys of (9))."""
        data = self._thread.data if data is None else self._own(data)
        configuration = self._configure_data(q, base_pose, data)
        pin.ccrba(self.model, data.pinocchio, configuration, data.velocity)
        return data.pinocchio.Ig.inertia.copy()

    def momentum(self, q, base_pose, qdot, base_twist, *, data: RobotData | None = None) -> np.ndarray:
        """Total momentum ``[linear; angular about the system CoM]`` (world axes) of a full motion state.

        ``base_twist`` as returned by :meth:`base_twist` (base_link origin velocity, angular velocity).
        """
        data = self._thread.data if data is None else self._own(data)
        velocity = self._full_velocity(q, base_pose, qdot, base_twist, data)
        pin.computeCentroidalMomentum(self.model, data.pinocchio, data.configuration, velocity)
        return data.pinocchio.hg.vector.copy()

    def full_velocity(self, q, base_pose, qdot, base_twist, *, data: RobotData | None = None) -> np.ndarray:
        """Pinocchio velocity vector (nv,): base twist in base axes, then joint rates."""
        data = self._thread.data if data is None else self._own(data)
        return self._full_velocity(q, base_pose, qdot, base_twist, data)

    def _full_velocity(self, q, base_pose, qdot, base_twist, data: RobotData) -> np.ndarray:
        qdot = as_vector("qdot", qdot, self.n)
        base_twist = as_vector("base_twist", base_twist, 6)
        self._configure_data(q, base_pose, data)
        rotation = self._base_rotation(data)
        velocity = np.zeros(self.model.nv)
        velocity[:3] = rotation.T @ base_twist[:3]
        velocity[3:6] = rotation.T @ base_twist[3:]
        velocity[self.velocity_columns] = qdot
        return velocity


def _hessian_layout(model: pin.Model, frame_id: int) -> bool:
    """Whether getFrameKinematicHessian's array holds the tensor's column-major buffer in C order (True:
    Pinocchio 3-4's binding) or is the tensor itself (False), found by comparing its slices with
    getFrameJacobianTimeVariation at a generic configuration. RuntimeError if neither matches."""
    data = model.createData()
    configuration = pin.randomConfiguration(model, -np.ones(model.nq), np.ones(model.nq))
    configuration[:7] = (0.1, -0.2, 0.3, 0.2, -0.3, 0.1, 0.9)
    configuration[3:7] /= np.linalg.norm(configuration[3:7])
    pin.computeJointJacobians(model, data, configuration)
    pin.computeJointKinematicHessians(model, data, configuration)
    hessian = pin.getFrameKinematicHessian(model, data, frame_id, LOCAL_WORLD_ALIGNED)
    candidates = {  # [k] = dJ/dq_k (6, nv) under each reading
        True: hessian.reshape(model.nv, model.nv, 6).transpose(0, 2, 1),
        False: hessian.transpose(2, 0, 1),
    }
    velocity = np.zeros(model.nv)
    matches = dict.fromkeys(candidates, True)
    for k in range(model.nv):
        velocity[:] = 0.0
        velocity[k] = 1.0
        pin.dccrba(model, data, configuration, velocity)
        rate = pin.getFrameJacobianTimeVariation(model, data, frame_id, LOCAL_WORLD_ALIGNED)
        for layout, slices in candidates.items():
            matches[layout] &= bool(np.allclose(slices[k], rate, rtol=0.0, atol=1e-12))
    for layout, matched in matches.items():
        if matched:
            return layout
    raise RuntimeError("this Pinocchio's getFrameKinematicHessian matches neither known array layout")


def _read_only(array: np.ndarray) -> np.ndarray:
    array.flags.writeable = False
    return array
