"""The free-floating robot: a spacecraft base (free-flyer root) with an arm and optionally reaction wheels.

Everything kinematic is Pinocchio's (URDF parsing, the free-flyer root, frames, Jacobians, the centroidal
momentum matrix A_g and its derivative); what is ours is the momentum constraint of the paper's eq. (8),
its use in the generalized Jacobian J* and the conventions of :mod:`ff_kinematics.conventions`.

Notation used throughout: Pinocchio's base velocity ``nu`` is the twist of ``base_link`` in its own axes;
``A_g = [A_b | A_q]`` maps ``[nu; qdot]`` to the momentum ``h`` (linear, and angular about the system centre
of mass, world axes). Conservation ``A_b nu + A_q qdot = h`` gives ``nu = A_b^-1 (h - A_q qdot)``.

A robot instance owns scratch Pinocchio data, so it is not re-entrant: give each thread its own
:meth:`FreeFloatingRobot.copy`. Instances pickle (for process pools).
"""

from __future__ import annotations

import math
from importlib import resources

import numpy as np
import pinocchio as pin

from ff_kinematics.conventions import QUATERNION_TOLERANCE, as_pose, as_vector, se3_to_pose, skew
from ff_kinematics.fast_linalg import solve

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


class FreeFloatingRobot:
    """A manipulator on a free-floating base, with the generalized Jacobian of the paper's section 2-3.

    ``q`` is the vector of actuated joints in :attr:`joint_names` order (arm joints from the base to the
    tool, then reaction wheels), angles in radians; wheel angles are relative to the base.

    >>> robot = FreeFloatingRobot.reference("tecsas")
    >>> robot.joint_names[0], robot.n
    ('joint1', 7)
    >>> J = robot.generalized_jacobian(np.zeros(7), [0, 0, 0, 0, 0, 0, 1])
    >>> J.shape
    (6, 7)
    """

    def __init__(
        self,
        model: pin.Model,
        ee_frame: str = "ee",
        collision_model: pin.GeometryModel | None = None,
        name: str | None = None,
    ):
        """Wrap a Pinocchio model whose joint 1 is the free-flyer of the base.

        Actuated joints must be 1-DOF. Those on the chain from the base to ``ee_frame`` are the arm; any
        other must be a continuous joint directly on the base (a reaction wheel).
        """
        if model.njoints < 3 or model.joints[1].shortname() != "JointModelFreeFlyer":
            raise ValueError(
                "model must have a free-flyer joint 1 (the base) and at least one actuated joint"
            )
        if not model.existFrame(ee_frame):
            raise ValueError(f"model has no frame {ee_frame!r}; frames: {[f.name for f in model.frames]}")
        self.model = model
        self.collision_model = collision_model
        self.name = name or model.name
        self.ee_frame = ee_frame
        self._ee_id = model.getFrameId(ee_frame)
        last_joint = model.frames[self._ee_id].parentJoint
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

        # Column k of J* is Pinocchio velocity index _columns[k]; a slice when the orders agree (no copy).
        velocity_index = [model.idx_vs[j] for j in order]
        self._velocity_index = tuple(velocity_index)
        in_order = velocity_index == list(range(6, model.nv))
        self._columns = slice(6, model.nv) if in_order else np.array(velocity_index)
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
        self.last_joint_point = _read_only(model.frames[self._ee_id].placement.actInv(np.zeros(3)))
        """A point of the last joint axis (its joint-frame origin) in ``ee`` coordinates (section 3)."""

        self._data = model.createData()
        self._qf = pin.neutral(model)
        self._velocity = np.zeros(model.nv)
        # (geometry index, coal shape, parent joint id) of the base's and the arm's collision bodies.
        self._base_geometry: tuple[tuple[int, object, int], ...] = ()
        self._arm_geometry: tuple[tuple[int, object, int], ...] = ()
        if collision_model is not None:
            self._geometry_data = collision_model.createData()
            bodies = [(i, g.geometry, g.parentJoint) for i, g in enumerate(collision_model.geometryObjects)]
            self._base_geometry = tuple(body for body in bodies if body[2] == 1)
            self._arm_geometry = tuple(body for body in bodies if body[2] in arm)

    # ----------------------------------------------------------------------------------- construction
    @classmethod
    def from_urdf(cls, path, ee_frame: str = "ee") -> FreeFloatingRobot:
        """Load a URDF whose root link is the spacecraft base; a free-flyer root joint is added."""
        with open(path) as stream:
            return cls.from_urdf_string(stream.read(), ee_frame)

    @classmethod
    def from_urdf_string(cls, xml: str, ee_frame: str = "ee") -> FreeFloatingRobot:
        """As :meth:`from_urdf`, from the URDF text."""
        try:
            model = pin.buildModelFromXML(xml, pin.JointModelFreeFlyer())
            collision = pin.buildGeomFromUrdfString(model, xml, pin.GeometryType.COLLISION)
        except (RuntimeError, ValueError) as error:
            raise ValueError(f"cannot parse URDF: {error}") from None
        return cls(model, ee_frame, collision)

    @classmethod
    def reference(cls, name: str = "tecsas") -> FreeFloatingRobot:
        """A packaged reference robot: ``"tecsas"`` or ``"tecsas_rw"`` (with three reaction wheels)."""
        if name not in REFERENCE_ROBOTS:
            raise ValueError(f"unknown reference robot {name!r}; choose from {list(REFERENCE_ROBOTS)}")
        return cls.from_urdf_string(reference_urdf(name))

    def copy(self) -> FreeFloatingRobot:
        """An independent instance (own model copy, own scratch data) for another thread."""
        collision = None if self.collision_model is None else self.collision_model.copy()
        return FreeFloatingRobot(self.model.copy(), self.ee_frame, collision, self.name)

    def __reduce__(self):
        return (FreeFloatingRobot, (self.model, self.ee_frame, self.collision_model, self.name))

    def __repr__(self) -> str:
        return (
            f"FreeFloatingRobot({self.name!r}, joints={list(self.joint_names)}, mass={self.total_mass:g} kg)"
        )

    # --------------------------------------------------------------------------------- configurations
    def _configuration(self, q, base_pose) -> np.ndarray:
        """Validated Pinocchio configuration in the scratch buffer.

        On the hot path (thousands of calls per second), so written for few numpy calls: everything is
        checked as Python floats, finiteness by one sum (NaN and inf propagate into it).
        """
        q = np.asarray(q, dtype=float)
        base_pose = np.asarray(base_pose, dtype=float)
        if q.shape != (self.n,) or base_pose.shape != (7,):
            self._reject(q, base_pose)
        x, y, z, qx, qy, qz, qw = base_pose.tolist()
        norm = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
        if not (
            math.isfinite(x + y + z + norm + sum(q.tolist())) and abs(norm - 1.0) <= QUATERNION_TOLERANCE
        ):
            self._reject(q, base_pose)
        qf = self._qf
        qf[:7] = (x, y, z, qx / norm, qy / norm, qz / norm, qw / norm)
        if self._q_slice is not None:
            qf[self._q_slice] = q
        else:
            qf[self._bounded_q] = q[self._bounded_columns]
            angles = q[self._unbounded_columns]
            qf[self._cos_q] = np.cos(angles)
            qf[self._sin_q] = np.sin(angles)
        return qf

    def _reject(self, q, base_pose):
        as_vector("q", q, self.n)
        as_pose("base_pose", base_pose)
        raise ValueError("q and base_pose entries are too large to be meaningful (their sum overflows)")

    def full_configuration(self, q, base_pose) -> np.ndarray:
        """Pinocchio configuration vector (nq,) of ``(q, base_pose)`` (continuous joints as cos, sin)."""
        return self._configuration(q, base_pose).copy()

    def split_configuration(self, q_full) -> tuple[np.ndarray, np.ndarray]:
        """Inverse of :meth:`full_configuration`: ``(q, base_pose)``; continuous angles in (-pi, pi]."""
        q_full = as_vector("q_full", q_full, self.model.nq)
        q = np.empty(self.n)
        q[self._bounded_columns] = q_full[self._bounded_q]
        q[self._unbounded_columns] = np.arctan2(q_full[self._sin_q], q_full[self._cos_q])
        return q, as_pose("base pose part of q_full", q_full[:7])

    def _base_rotation(self) -> np.ndarray:
        return pin.Quaternion(self._qf[3:7]).toRotationMatrix()

    # ---------------------------------------------------------------------------------- kinematics
    def generalized_jacobian(self, q, base_pose, point=None) -> np.ndarray:
        """Generalized Jacobian J*, paper eqs. (7)-(9): the (6, n) map from joint rates to the tool twist.

        Rows ``[vx, vy, vz, wx, wy, wz]`` in world axes: the velocity of ``point`` (a point of the last link
        given in ``ee`` coordinates; default the ``ee`` origin) and the last link's angular velocity, with
        the base's reaction included and zero total momentum. Columns follow :attr:`joint_names`.
        """
        model, data = self.model, self._data
        qf = self._configuration(q, base_pose)
        pin.computeCentroidalMap(model, data, qf)
        jacobian = self._momentum_conserving(
            pin.getFrameJacobian(model, data, self._ee_id, LOCAL_WORLD_ALIGNED)
        )
        if point is not None:
            self._shift_to_point(jacobian, point)
        return jacobian

    def _momentum_conserving(self, body_jacobian: np.ndarray) -> np.ndarray:
        """J_q - J_b A_b^-1 A_q of a body Jacobian (6, nv) after computeCentroidalMap."""
        centroidal = self._data.Ag
        base_reaction = solve(centroidal[:, :6], centroidal[:, self._columns])
        return body_jacobian[:, self._columns] - body_jacobian[:, :6] @ base_reaction

    def _shift_to_point(self, twist_rows: np.ndarray, point) -> np.ndarray:
        """Eq. (7) in place: velocity rows move from the ee origin to ``point`` (ee coordinates)."""
        point = as_vector("point", point, 3)
        offset = self._data.oMf[self._ee_id].rotation @ point
        twist_rows[:3] -= skew(offset) @ twist_rows[3:]
        return twist_rows

    def drift_twist(self, q, base_pose, momentum, point=None) -> np.ndarray:
        """Tool twist due to a nonzero total momentum at zero joint rates: v_E = J* qdot + drift.

        ``momentum`` is ``[linear; angular about the system centre of mass]`` in world axes. With it the
        whole system moves rigidly with the base velocity ``A_b^-1 h`` (eq. (8) with a right-hand side).
        """
        momentum = as_vector("momentum", momentum, 6)
        model, data = self.model, self._data
        qf = self._configuration(q, base_pose)
        pin.computeCentroidalMap(model, data, qf)
        base_velocity = solve(data.Ag[:, :6], momentum)
        twist = pin.getFrameJacobian(model, data, self._ee_id, LOCAL_WORLD_ALIGNED)[:, :6] @ base_velocity
        if point is not None:
            self._shift_to_point(twist, point)
        return twist

    def base_jacobian(self, q, base_pose) -> np.ndarray:
        """Spacecraft Jacobian -F^-1 G of eqs. (8)-(9): (6, n) map from joint rates to the base twist.

        Rows: velocity of the ``base_link`` origin and base angular velocity, world axes, zero momentum.
        (The paper's v_B is at the base centre of mass; in the reference robots that is the origin.)
        """
        model, data = self.model, self._data
        qf = self._configuration(q, base_pose)
        pin.computeCentroidalMap(model, data, qf)
        centroidal = data.Ag
        local = -solve(centroidal[:, :6], centroidal[:, self._columns])
        return self._to_world_axes(local)

    def _to_world_axes(self, local_twist_rows: np.ndarray) -> np.ndarray:
        rotation = self._base_rotation()
        world = np.empty_like(local_twist_rows)
        world[:3] = rotation @ local_twist_rows[:3]
        world[3:] = rotation @ local_twist_rows[3:]
        return world

    def base_twist(self, q, base_pose, qdot, momentum=None) -> np.ndarray:
        """Base twist (base_link origin velocity, angular velocity; world axes) from momentum conservation."""
        qdot = as_vector("qdot", qdot, self.n)
        momentum = np.zeros(6) if momentum is None else as_vector("momentum", momentum, 6)
        model, data = self.model, self._data
        qf = self._configuration(q, base_pose)
        pin.computeCentroidalMap(model, data, qf)
        return self._to_world_axes(self._base_velocity(qdot, momentum))

    def _base_velocity(self, qdot: np.ndarray, momentum: np.ndarray | None) -> np.ndarray:
        """Base velocity ``nu`` (base axes) after computeCentroidalMap: A_b^-1 (h - A_q qdot)."""
        centroidal = self._data.Ag
        rhs = -(centroidal[:, self._columns] @ qdot)
        if momentum is not None:
            rhs += momentum
        return solve(centroidal[:, :6], rhs)

    def momentum_constraint(self, q, base_pose) -> tuple[np.ndarray, np.ndarray]:
        """The matrices F (6, 6) and G (6, n) of eqs. (8)-(9): F v_B + G qdot = h (h = 0 gives (8)).

        ``v_B`` is the twist of the base centre of mass (its velocity, base angular velocity; world axes),
        ``h`` the momentum (linear; angular about the system centre of mass). Closed form (9):
        F = [[m E, m S(r0)], [0, I_sys]], r0 the base centre of mass relative to the system's. G is
        Pinocchio's centroidal momentum matrix restricted to the joints.
        """
        model, data = self.model, self._data
        qf = self._configuration(q, base_pose)
        pin.computeCentroidalMap(model, data, qf)
        rotation = self._base_rotation()
        base_com = rotation @ model.inertias[1].lever
        # v_B and omega in world axes -> nu: nu_lin = R^T (v_B + S(R c) omega), nu_ang = R^T omega.
        to_base_velocity = np.zeros((6, 6))
        to_base_velocity[:3, :3] = rotation.T
        to_base_velocity[:3, 3:] = rotation.T @ skew(base_com)
        to_base_velocity[3:, 3:] = rotation.T
        centroidal = data.Ag
        return centroidal[:, :6] @ to_base_velocity, centroidal[:, self._columns].copy()

    def generalized_jacobian_derivative(self, q, base_pose, point=None) -> tuple[np.ndarray, np.ndarray]:
        """J* (6, n) and its partial derivatives ``dJ[k] = dJ*/dq_k`` (n, 6, n), analytic.

        J* = J_q - J_b A_b^-1 A_q, so dJ*/dq_k = D_q - D_b A_b^-1 A_q with D = dJ - J_b A_b^-1 dA. With the
        base at rest and a unit rate on joint k, Pinocchio's time variations are exactly dJ/dq_k
        (getFrameJacobianTimeVariation) and dA_g/dq_k (dccrba). computeCentroidalMapTimeVariation's dA_g
        is not that matrix (it only satisfies dA_g v = d(A_g v)/dt); its error is a multiple of A_g's linear
        rows, which vanish on the momentum-conserving directions, so J*'s derivative would come out the
        same, but the matrix derivative is the one to rely on.
        """
        model, data = self.model, self._data
        qf = self._configuration(q, base_pose)
        jacobian_rates = np.empty((self.n, 6, model.nv))
        centroidal_rates = np.empty((self.n, 6, model.nv))
        velocity = self._velocity
        for k, column in enumerate(self._velocity_index):
            velocity[column] = 1.0
            pin.dccrba(model, data, qf, velocity)
            velocity[column] = 0.0
            centroidal_rates[k] = data.dAg
            jacobian_rates[k] = pin.getFrameJacobianTimeVariation(
                model, data, self._ee_id, LOCAL_WORLD_ALIGNED
            )
        body_jacobian = pin.getFrameJacobian(model, data, self._ee_id, LOCAL_WORLD_ALIGNED)
        centroidal = data.Ag
        base_reaction = solve(centroidal[:, :6], centroidal[:, self._columns])
        jb_inverse_ab = solve(centroidal[:, :6].T, body_jacobian[:, :6].T).T
        jacobian = body_jacobian[:, self._columns] - body_jacobian[:, :6] @ base_reaction
        rates = jacobian_rates - jb_inverse_ab @ centroidal_rates
        derivative = rates[:, :, self._columns] - rates[:, :, :6] @ base_reaction
        if point is not None:
            point = as_vector("point", point, 3)
            offset = data.oMf[self._ee_id].rotation @ point
            # d(offset)/dq_k = w_k x offset, w_k the tool's angular velocity per unit rate with the base held.
            offset_rates = np.einsum("ijl,kj,l->ki", _LEVI_CIVITA, body_jacobian[3:, self._columns].T, offset)
            derivative[:, :3] -= skew(offset) @ derivative[:, 3:]
            derivative[:, :3] -= np.einsum("ijl,kj,lm->kim", _LEVI_CIVITA, offset_rates, jacobian[3:])
            jacobian[:3] -= skew(offset) @ jacobian[3:]
        return jacobian, derivative

    def _point_jacobian(self, joint_id: int, point_world: np.ndarray) -> np.ndarray:
        """Generalized Jacobian (6, n) of a point (world coordinates) of the body of ``joint_id``.

        Needs computeCentroidalMap at the current configuration.
        """
        body_jacobian = pin.getJointJacobian(self.model, self._data, joint_id, LOCAL_WORLD_ALIGNED)
        jacobian = self._momentum_conserving(body_jacobian)
        offset = point_world - self._data.oMi[joint_id].translation
        jacobian[:3] -= skew(offset) @ jacobian[3:]
        return jacobian

    # ------------------------------------------------------------------------------ poses and mass
    def ee_pose(self, q, base_pose) -> np.ndarray:
        """Pose 7-vector of the tool frame ``ee`` in ``world``."""
        return self._frame_pose(self._ee_id, q, base_pose)

    def frame_pose(self, frame_name: str, q, base_pose) -> np.ndarray:
        """Pose 7-vector of any model frame (link or fixed frame) in ``world``."""
        if not self.model.existFrame(frame_name):
            raise ValueError(f"{self.name} has no frame {frame_name!r}")
        return self._frame_pose(self.model.getFrameId(frame_name), q, base_pose)

    def _frame_pose(self, frame_id: int, q, base_pose) -> np.ndarray:
        qf = self._configuration(q, base_pose)
        pin.forwardKinematics(self.model, self._data, qf)
        return se3_to_pose(pin.updateFramePlacement(self.model, self._data, frame_id))

    def center_of_mass(self, q, base_pose) -> np.ndarray:
        """System centre of mass in ``world``."""
        return pin.centerOfMass(self.model, self._data, self._configuration(q, base_pose)).copy()

    def system_inertia(self, q, base_pose) -> np.ndarray:
        """Whole system's rotational inertia (3, 3) about its centre of mass, world axes (I_sys of (9))."""
        qf = self._configuration(q, base_pose)
        pin.ccrba(self.model, self._data, qf, self._velocity)
        return self._data.Ig.inertia.copy()

    def momentum(self, q, base_pose, qdot, base_twist) -> np.ndarray:
        """Total momentum ``[linear; angular about the system CoM]`` (world axes) of a full motion state.

        ``base_twist`` as returned by :meth:`base_twist` (base_link origin velocity, angular velocity).
        """
        velocity = self.full_velocity(q, base_pose, qdot, base_twist)
        pin.computeCentroidalMomentum(self.model, self._data, self._qf, velocity)
        return self._data.hg.vector.copy()

    def full_velocity(self, q, base_pose, qdot, base_twist) -> np.ndarray:
        """Pinocchio velocity vector (nv,): base twist in base axes, then joint rates."""
        qdot = as_vector("qdot", qdot, self.n)
        base_twist = as_vector("base_twist", base_twist, 6)
        self._configuration(q, base_pose)
        rotation = self._base_rotation()
        velocity = np.zeros(self.model.nv)
        velocity[:3] = rotation.T @ base_twist[:3]
        velocity[3:6] = rotation.T @ base_twist[3:]
        velocity[self._columns] = qdot
        return velocity

    # ----------------------------------------------------------------------------------- geometry
    def _chaser_geometry(self, include_arm: bool):
        """(coal geometry, world placement SE3, parent joint id) of the chaser bodies, after kinematics."""
        if self.collision_model is None or not self._base_geometry:
            raise ValueError(f"{self.name} has no collision geometry on its base")
        pin.updateGeometryPlacements(self.model, self._data, self.collision_model, self._geometry_data)
        placements = self._geometry_data.oMg
        bodies = self._base_geometry + (self._arm_geometry if include_arm else ())
        return [(shape, placements[i], joint) for i, shape, joint in bodies]


def _read_only(array: np.ndarray) -> np.ndarray:
    array.flags.writeable = False
    return array
