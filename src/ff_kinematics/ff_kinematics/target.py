"""The target satellite: its mass properties, collision geometry and docking frame, and its tumbling motion.

The target frame is the URDF root link (``target``); its pose is a 7-vector in ``world`` like any pose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import coal
import numpy as np
import pinocchio as pin

from ff_kinematics.conventions import (
    as_matrix,
    as_pose,
    as_scalar,
    as_vector,
    check_rigid_body_inertia,
    pose_to_se3,
    se3_to_pose,
)
from ff_kinematics.description import build_models, read_description
from ff_kinematics.lie import rkmk_step, so3_bracket, tableau
from ff_kinematics.robot import reference_urdf

MAX_ANGULAR_RATE = 2.0 * np.pi
"""rad/s: the fastest target spin :class:`TumblingTarget` takes, one turn a second (tumbling debris is
observed at up to a few tens of deg/s; the paper's target spins at 4). At this rate its RK4 sub-steps of
0.01 s turn it 0.06 rad and keep the kinetic energy to 3e-11 and the angular momentum to 5e-9 (relative)
over a minute of tumbling; at 3700 rad/s they produced NaN poses (issue 15; test_hostile_state.py)."""
MAX_LINEAR_SPEED = 100.0
"""m/s: the fastest target centre-of-mass velocity :class:`TumblingTarget` takes (rendezvous relative
speeds are cm/s to m/s)."""


@dataclass(frozen=True, eq=False)
class TargetSatellite:
    """Rigid target: mass, centre of mass and inertia (about the CoM) in the target frame, docking frame.

    ``collision_geometries`` pairs each coal geometry with its placement in the target frame.
    ``grasp_orientation`` (x, y, z, w) turns the docking frame into the tool's orientation at the grasp
    (:attr:`grasp_pose`); by default a half turn about the docking x axis, so the tool's approach axis z
    points into the target, down the docking face's normal.

    >>> satellite = TargetSatellite.reference()
    >>> satellite.grasp_pose.round(6).tolist()  # on the docking point, turned half a turn about x
    [0.4, 0.0, 0.65, 1.0, 0.0, 0.0, 0.0]
    """

    mass: float
    com: np.ndarray
    inertia: np.ndarray
    docking_placement: pin.SE3 = field(default_factory=pin.SE3.Identity)
    collision_geometries: tuple[tuple[coal.CollisionGeometry, pin.SE3], ...] = ()
    name: str = "target"
    grasp_orientation: tuple[float, ...] = (1.0, 0.0, 0.0, 0.0)
    """A half turn about the docking frame's x axis."""

    def __post_init__(self):
        object.__setattr__(self, "mass", as_scalar("target mass", self.mass, positive=True))
        object.__setattr__(self, "com", as_vector("target com", self.com, 3).copy())
        object.__setattr__(self, "inertia", as_matrix("target inertia", self.inertia, (3, 3)).copy())
        check_rigid_body_inertia("target", self.mass, self.inertia)
        grasp = as_pose("grasp_orientation", [0.0, 0.0, 0.0, *np.ravel(self.grasp_orientation)])[3:]
        object.__setattr__(self, "grasp_orientation", tuple(grasp.tolist()))

    @classmethod
    def from_urdf(cls, path, docking_frame: str = "docking_point", **fields) -> TargetSatellite:
        """Load a one-body URDF (fixed children allowed) with a ``docking_frame``; ``fields`` (e.g.
        ``grasp_orientation``) as the constructor takes them."""
        return cls.from_urdf_string(read_description("target URDF", path), docking_frame, **fields)

    @classmethod
    def from_urdf_string(cls, xml: str, docking_frame: str = "docking_point", **fields) -> TargetSatellite:
        """As :meth:`from_urdf`, from the URDF text (checked first: :mod:`ff_kinematics.description`)."""
        model, collision = build_models(xml)
        if model.njoints != 2:
            raise ValueError("the target URDF must describe a single rigid body (only fixed joints)")
        if not model.existFrame(docking_frame):
            raise ValueError(f"target URDF has no frame {docking_frame!r}")
        body = model.inertias[1]
        geometries = tuple((g.geometry, g.placement.copy()) for g in collision.geometryObjects)
        return cls(
            mass=body.mass,
            com=body.lever.copy(),
            inertia=body.inertia.copy(),
            docking_placement=model.frames[model.getFrameId(docking_frame)].placement.copy(),
            collision_geometries=geometries,
            name=model.name,
            **fields,
        )

    @classmethod
    def reference(cls, **fields) -> TargetSatellite:
        """The packaged reference target (``target.urdf``; see ROBOTS.md)."""
        return cls.from_urdf_string(reference_urdf("target"), **fields)

    @property
    def docking_offset(self) -> np.ndarray:
        """Pose 7-vector of the docking frame in the target frame."""
        return se3_to_pose(self.docking_placement)

    @property
    def grasp_placement(self) -> pin.SE3:
        """The tool frame at the grasp, in the target frame: on the docking point, turned by
        ``grasp_orientation``. The one definition of the grasp the planner, the stations and the demo use."""
        turn = pin.Quaternion(np.array(self.grasp_orientation)).toRotationMatrix()
        return self.docking_placement * pin.SE3(turn, np.zeros(3))

    @property
    def grasp_pose(self) -> np.ndarray:
        """Pose 7-vector of :attr:`grasp_placement` (target frame)."""
        return se3_to_pose(self.grasp_placement)


class TumblingTarget:
    """Torque-free rigid body: Euler's equations I w' = -w × I w (body axes) and attitude on SO(3).

    The centre of mass moves uniformly with ``linear_velocity``. Integrated by RKMK4
    (:mod:`ff_kinematics.lie`) in sub-steps of at most ``max_step`` seconds.

    >>> satellite = TargetSatellite.reference()
    >>> target = TumblingTarget.uniform_spin(satellite, [0, 0, 0, 0, 0, 0, 1], np.radians(4))
    >>> start = target.docking_pose()
    >>> target.step(90.0)  # one revolution at 4 deg/s: the docking point is back
    >>> bool(np.allclose(target.docking_pose()[:3], start[:3], atol=1e-9))
    True
    """

    def __init__(
        self,
        satellite: TargetSatellite,
        pose,
        angular_velocity,
        linear_velocity=(0.0, 0.0, 0.0),
        max_step: float = 0.01,
    ):
        """``pose`` of the target frame, ``angular_velocity`` (world axes, rad/s, at most
        :data:`MAX_ANGULAR_RATE` in norm), CoM ``linear_velocity`` (at most :data:`MAX_LINEAR_SPEED`)."""
        self.satellite = satellite
        self.max_step = as_scalar("max_step", max_step, positive=True)
        placement = pose_to_se3(pose, "target pose")
        angular_velocity = _bounded("angular_velocity", angular_velocity, MAX_ANGULAR_RATE, "rad/s")
        self._rotation = placement.rotation.copy()
        self._com = placement.act(satellite.com)
        self._body_rate = self._rotation.T @ angular_velocity
        self._com_velocity = _bounded("linear_velocity", linear_velocity, MAX_LINEAR_SPEED, "m/s").copy()
        self._inverse_inertia = np.linalg.inv(satellite.inertia)
        self.time = 0.0
        self.turned = 0.0
        """Angle (rad) the target has turned through since its start: the integral of |w| dt, summed over
        the sub-steps' rotations (exact for a uniform spin: rate * time)."""

    @classmethod
    def uniform_spin(
        cls, satellite: TargetSatellite, pose, rate: float, axis=(0.0, 0.0, 1.0), **kwargs
    ) -> TumblingTarget:
        """Uniform spin at ``rate`` rad/s about ``axis`` (target-frame unit vector, a principal axis).

        The paper's scenario (section 5.2): ``rate = np.radians(4)`` about the target's z axis.
        """
        axis = as_vector("axis", axis, 3)
        axis = axis / np.linalg.norm(axis)
        moment = satellite.inertia @ axis
        if np.linalg.norm(moment - (axis @ moment) * axis) > 1e-9 * np.linalg.norm(satellite.inertia):
            raise ValueError(
                f"axis {axis.tolist()} is not a principal axis of the target; the spin would not be uniform"
            )
        rotation = pose_to_se3(pose, "target pose").rotation
        return cls(satellite, pose, rotation @ axis * as_scalar("rate", rate), **kwargs)

    def copy(self) -> TumblingTarget:
        """An independent copy of the current state."""
        other = object.__new__(TumblingTarget)
        other.__dict__.update(
            {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in self.__dict__.items()}
        )
        return other

    def step(self, dt: float) -> None:
        """Advance the state by ``dt`` seconds (sub-steps of at most ``max_step``)."""
        dt = as_scalar("dt", dt)
        count = max(1, int(np.ceil(abs(dt) / self.max_step)))
        scheme = tableau("rk4")
        for _ in range(count):
            self._substep(dt / count, scheme)
        self._com = self._com + dt * self._com_velocity
        self.time += dt

    def _substep(self, dt: float, scheme) -> None:
        inertia, inverse = self.satellite.inertia, self._inverse_inertia

        def euler_equations(_theta, body_rate, _node):
            return body_rate, inverse @ -so3_bracket(body_rate, inertia @ body_rate)  # so(3) bracket = a × b

        theta, self._body_rate = rkmk_step(euler_equations, so3_bracket, 3, self._body_rate, dt, scheme)
        self._rotation = self._rotation @ pin.exp3(theta)
        self.turned += math.sqrt(float(theta @ theta))

    # ----------------------------------------------------------------------------------- read-outs
    @property
    def _placement(self) -> pin.SE3:
        return pin.SE3(self._rotation, self._com - self._rotation @ self.satellite.com)

    def pose(self) -> np.ndarray:
        """Pose 7-vector of the target frame in ``world``."""
        return se3_to_pose(self._placement)

    @property
    def angular_velocity(self) -> np.ndarray:
        """Angular velocity, world axes."""
        return self._rotation @ self._body_rate

    @property
    def linear_velocity(self) -> np.ndarray:
        """Velocity of the centre of mass, world axes (constant)."""
        return self._com_velocity.copy()

    def _point_twist(self, point: np.ndarray) -> np.ndarray:
        omega = self.angular_velocity
        return np.concatenate((self._com_velocity + so3_bracket(omega, point - self._com), omega))

    def twist(self) -> np.ndarray:
        """Twist of the target frame: its origin's velocity and the angular velocity, world axes."""
        return self._point_twist(self._placement.translation)

    def docking_pose(self) -> np.ndarray:
        """Pose 7-vector of the docking frame in ``world``."""
        return se3_to_pose(self._placement * self.satellite.docking_placement)

    def docking_twist(self) -> np.ndarray:
        """Twist of the docking frame: the docking point's velocity and the angular velocity, world axes."""
        return self._point_twist((self._placement * self.satellite.docking_placement).translation)

    def center_of_mass(self) -> np.ndarray:
        """Centre of mass in ``world``."""
        return self._com.copy()

    def angular_momentum(self) -> np.ndarray:
        """Angular momentum about the centre of mass, world axes (conserved)."""
        return self._rotation @ (self.satellite.inertia @ self._body_rate)

    def kinetic_energy(self) -> float:
        """Rotational kinetic energy 1/2 w . I w (conserved)."""
        return 0.5 * float(self._body_rate @ self.satellite.inertia @ self._body_rate)


def _bounded(name: str, vector, bound: float, unit: str) -> np.ndarray:
    """A finite 3-vector of norm at most ``bound``, or ValueError naming it."""
    vector = as_vector(name, vector, 3)
    norm = float(np.linalg.norm(vector))
    if norm > bound * (1.0 + 1e-12):  # a vector scaled onto the bound may round just above it
        raise ValueError(
            f"{name} {vector.tolist()} has norm {norm:.6g} {unit}, above the bound {bound:.6g} {unit}"
        )
    return vector
