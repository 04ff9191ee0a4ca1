"""Closed-loop correction of the end-effector twist, paper eq. (13), and the references it tracks.

Conventions: poses are 7-vectors ``[x, y, z, qx, qy, qz, qw]`` in ``world``; twists are
``[vx, vy, vz, wx, wy, wz]`` in world axes, the linear part being the velocity of the frame's origin.

Worked example (a static reference 0.1 m ahead of the end-effector, gain 2 /s)::

    >>> import numpy as np
    >>> actual = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
    >>> desired = np.array([0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
    >>> closed_loop_twist(np.zeros(6), pose_error(desired, actual), tracking_gain(2.0))
    array([0.2, 0. , 0. , 0. , 0. , 0. ])
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from ff_kinematics.conventions import normalized_pose, pose_to_se3, se3_to_pose

IDENTITY_POSE = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
ZERO_TWIST = np.zeros(6)
IDENTITY_POSE.setflags(write=False)
ZERO_TWIST.setflags(write=False)


def quaternion_error(q_desired: np.ndarray, q_actual: np.ndarray) -> np.ndarray:
    """Orientation part of the error ``e`` of paper eq. (13), from unit quaternions (x, y, z, w).

    ``2 sgn(η) ε`` of the error quaternion ``(ε, η) = q_desired ⊗ q_actual⁻¹``, in world axes. The sign
    makes it the same for ``q`` and ``−q`` (both describe one rotation) and picks the shorter way round;
    for an error of angle θ about the unit axis ``a`` it equals ``2 sin(θ/2) a`` ≈ θ a, so a gain acts
    on orientation as it does on position. No Euler angles, hence no mathematical singularity.

    >>> quaternion_error(np.array([0.0, 0.0, math.sin(0.05), math.cos(0.05)]), np.array([0.0, 0.0, 0.0, 1.0]))
    array([0.        , 0.        , 0.09995834])
    """
    xd, yd, zd, wd = np.asarray(q_desired, dtype=float).tolist()
    xa, ya, za, wa = np.asarray(q_actual, dtype=float).tolist()
    # ε = η_a ε_d − η_d ε_a − ε_d × ε_a and η = η_d η_a + ε_d·ε_a (Hamilton product with the conjugate)
    scale = -2.0 if wd * wa + xd * xa + yd * ya + zd * za < 0.0 else 2.0
    return np.array(
        [
            scale * (wa * xd - wd * xa - (yd * za - zd * ya)),
            scale * (wa * yd - wd * ya - (zd * xa - xd * za)),
            scale * (wa * zd - wd * za - (xd * ya - yd * xa)),
        ]
    )


def orientation_error_angle(orientation_error: np.ndarray) -> float:
    """Rotation angle (rad) of an orientation error from :func:`quaternion_error` (``|e| = 2 sin(θ/2)``)."""
    return 2.0 * math.asin(min(1.0, 0.5 * math.sqrt(float(orientation_error @ orientation_error))))


def pose_error(pose_desired: np.ndarray, pose_actual: np.ndarray) -> np.ndarray:
    """The error ``e`` of paper eq. (13): position difference, then :func:`quaternion_error`, (6,)."""
    error = np.empty(6)
    np.subtract(pose_desired[:3], pose_actual[:3], out=error[:3])
    error[3:] = quaternion_error(pose_desired[3:], pose_actual[3:])
    return error


def closed_loop_twist(desired_twist: np.ndarray, error: np.ndarray, gain: np.ndarray) -> np.ndarray:
    """End-effector twist ``v_E = v_d + K e``, paper eq. (13).

    ``gain`` comes from :func:`tracking_gain`: a (6,) diagonal or a (6, 6) matrix. For a static
    reference achieved exactly, ``ė = −K e``: the position error decays as ``exp(−K t)``.
    """
    correction = gain * error if gain.ndim == 1 else gain @ error
    return desired_twist + correction


def tracking_gain(gain) -> np.ndarray:
    """Validated positive-definite ``K`` of paper eq. (13), in 1/s.

    Accepts a positive scalar (the same on all six rows), six positive diagonal entries, or a (6, 6)
    matrix whose symmetric part is positive definite (then ``eᵀ K e > 0`` for every error, so
    ``|e|`` decreases). Returns a (6,) diagonal or a (6, 6) array, read-only.
    """
    array = np.array(gain, dtype=float)
    if not np.all(np.isfinite(array)):
        raise ValueError(f"tracking gain must be finite, got {gain!r}")
    if array.ndim == 0:
        array = np.full(6, float(array))
    if array.shape == (6,):
        if np.any(array <= 0.0):
            raise ValueError(f"diagonal tracking gain must be positive, got {array.tolist()}")
    elif array.shape == (6, 6):
        if np.linalg.eigvalsh(0.5 * (array + array.T))[0] <= 0.0:
            raise ValueError("tracking gain matrix must be positive definite (its symmetric part is not)")
    else:
        raise ValueError(f"tracking gain must be a scalar, 6 values or 6x6, got shape {array.shape}")
    array.setflags(write=False)
    return array


def pose_after(pose: np.ndarray, twist: np.ndarray, dt: float) -> np.ndarray:
    """The pose ``dt`` s later of a frame moving with ``twist`` held constant (its origin's velocity and its
    angular velocity, world axes): the origin moves by ``v dt`` and the axes turn by ``exp(ω dt)``; first
    order in the origin's acceleration (``ω × v``), e.g. 1e-5 m for a 0.4 m arm at 4 deg/s over 0.1 s.

    >>> pose_after(np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]), np.array([0.01, 0, 0, 0, 0, 0.1]), 2.0).round(4)
    array([0.02  , 0.    , 0.    , 0.    , 0.    , 0.0998, 0.995 ])
    """
    later = pose_to_se3(pose)
    later.translation = later.translation + np.asarray(twist[:3]) * dt
    later.rotation = pin.exp3(np.asarray(twist[3:]) * dt) @ later.rotation
    return se3_to_pose(later)


def transfer_twist(twist: np.ndarray, from_point: np.ndarray, to_point: np.ndarray) -> np.ndarray:
    """Twist of a rigid body re-expressed at another of its points, paper eq. (7).

    ``v₂ = v₁ + ω × (p₂ − p₁)``, the angular velocity unchanged.
    """
    vx, vy, vz, wx, wy, wz = np.asarray(twist, dtype=float).tolist()
    dx, dy, dz = (np.asarray(to_point, dtype=float) - from_point).tolist()
    # ω × (p₂ − p₁) on Python floats: a 3-vector cross product costs less than through numpy arrays.
    return np.array(
        (vx + (wy * dz - wz * dy), vy + (wz * dx - wx * dz), vz + (wx * dy - wy * dx), wx, wy, wz)
    )


def rotate_twist(twist: np.ndarray, frame_quaternion: np.ndarray) -> np.ndarray:
    """A twist given in the axes of a frame (orientation ``frame_quaternion``, x y z w) in world axes.

    Same reference point, so both parts just rotate; e.g. a command stamped in ``ee``.
    """
    rotation = pin.Quaternion(frame_quaternion).matrix()
    return np.concatenate((rotation @ twist[:3], rotation @ twist[3:]))


def twist_in_frame_axes(twist: np.ndarray, frame_quaternion: np.ndarray) -> np.ndarray:
    """The inverse of :func:`rotate_twist`: a world-axes twist in the axes of a frame (quaternion x y z w)."""
    rotation = pin.Quaternion(frame_quaternion).matrix()
    return np.concatenate((rotation.T @ twist[:3], rotation.T @ twist[3:]))


def compose_motion(
    frame_pose: np.ndarray, frame_twist: np.ndarray, relative_pose: np.ndarray, relative_twist: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Pose and twist in ``world`` of a frame given relative to a moving frame F.

    ``relative_pose`` and ``relative_twist`` are in F's axes (the twist relative to F, at the child's
    origin). The child's twist is F's rigid motion carried to the child's origin, eq. (7), plus the
    relative twist rotated into world axes:
    ``ω = ω_F + R_F ω_rel`` and ``v = v_F + ω_F × (p − p_F) + R_F v_rel``.
    """
    return _compose(pose_to_se3(frame_pose), frame_twist, pose_to_se3(relative_pose), relative_twist)


def _compose(
    frame: pin.SE3, frame_twist: np.ndarray, relative: pin.SE3, relative_twist: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`compose_motion` on placements."""
    child = frame * relative
    rotation = frame.rotation
    twist = transfer_twist(frame_twist, frame.translation, child.translation)
    if relative_twist is not ZERO_TWIST:  # the planner's idle operator: nothing to add
        twist[:3] += rotation @ relative_twist[:3]
        twist[3:] += rotation @ relative_twist[3:]
    return se3_to_pose(child), twist


def docking_frame(
    target_pose: np.ndarray,
    target_twist: np.ndarray,
    docking_offset: np.ndarray,
    docking_orientation: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Pose and twist in ``world`` of the docking frame, fixed to the tumbling target.

    ``docking_offset`` is the docking point in the target's frame (m); ``docking_orientation`` the
    desired end-effector orientation relative to the target (quaternion x y z w), constant during the
    approach as in section 5.2. ``target_twist`` is the target's twist at its frame origin.
    """
    relative_pose = np.concatenate((docking_offset, docking_orientation))
    return compose_motion(target_pose, target_twist, relative_pose, ZERO_TWIST)


class RelativeReference:
    """Desired end-effector pose held relative to a frame F and moved by the operator's twist.

    In target tracking F is the target's frame (the operator's twist is relative to it, in its axes,
    and a zero twist keeps the end-effector where it is on the tumbling target); in free jogging F is
    ``world`` and the reference is the integral of the commanded twist. Either way (13) closes the
    loop on the result, so the drift of open-loop integration does not accumulate.
    """

    def __init__(self, relative_pose: np.ndarray = IDENTITY_POSE):
        self._relative = pose_to_se3(np.asarray(relative_pose, dtype=float))

    @property
    def relative_pose(self) -> np.ndarray:
        """The desired end-effector pose in F, 7-vector."""
        return se3_to_pose(self._relative)

    def resync(self, ee_pose: np.ndarray, frame_pose: np.ndarray = IDENTITY_POSE) -> None:
        """Make the reference coincide with the end-effector now (on a mode switch, after a halt)."""
        self._relative = pose_to_se3(frame_pose).actInv(pose_to_se3(ee_pose))

    def desired(
        self, frame_pose: np.ndarray, frame_twist: np.ndarray, operator_twist: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Desired pose and twist ``v_d`` now; ``operator_twist`` (F's axes, relative to F, at the
        end-effector) enters ``v_d`` as feed-forward. ``frame_pose`` is taken as valid (a unit quaternion)."""
        return _compose(
            pin.XYZQUATToSE3(normalized_pose(frame_pose)), frame_twist, self._relative, operator_twist
        )

    def advance(self, operator_twist: np.ndarray, dt: float) -> None:
        """Move the reference relative to F by ``operator_twist`` (F's axes) over ``dt`` seconds."""
        self._relative.rotation = pin.exp3(operator_twist[3:] * dt) @ self._relative.rotation
        self._relative.translation = self._relative.translation + operator_twist[:3] * dt

    def step(
        self,
        frame_pose: np.ndarray,
        frame_twist: np.ndarray,
        operator_twist: np.ndarray,
        dt: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`desired` now, then :meth:`advance` by the whole ``operator_twist``."""
        desired = self.desired(frame_pose, frame_twist, operator_twist)
        self.advance(operator_twist, dt)
        return desired
