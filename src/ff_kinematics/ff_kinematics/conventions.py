"""The one place that defines the package's conventions and checks inputs against them.

- SI units, radians (REP 103).
- A pose is a 7-vector ``[x, y, z, qx, qy, qz, qw]``: position, then a unit quaternion in (x, y, z, w) order,
  of a frame in ``world`` (the base pose is that of ``base_link``).
- A twist is ``[vx, vy, vz, wx, wy, wz]`` in world axes: the linear velocity of a named point (the frame
  origin unless said otherwise) and the angular velocity.
- Momentum is ``[px, py, pz, lx, ly, lz]``: total linear momentum and angular momentum about the system
  centre of mass, world axes (Pinocchio's centroidal momentum ``h_g``).

Bad input raises ``ValueError`` with a message naming the argument (values in it shortened by :func:`brief`:
a hostile input must not make the message, or the log line carrying it, as large as itself).
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

QUATERNION_TOLERANCE = 1e-6
"""A pose quaternion whose norm differs from 1 by more than this is rejected; closer ones are normalised."""
MAX_POSITION = 1e4
"""m: the largest coordinate a pose's position may have. The world frame is local to the rendezvous (the
suite's scenes lie within metres of its origin); at 1e4 m double precision still resolves 2e-12 m and the
momentum residual of ff_sim's integration over 2 s of motion is 6e-11 N s (2e-14 at the origin;
test_hostile_state.py holds it below 2e-10), while at 1e15 m issue 15 measured 1.44 N s, and beyond that
the momentum solve fails."""
IDENTITY_POSE = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
"""The identity pose; as a base pose it puts ``base_link`` at the world origin (world coordinates are
base_link's), where the singular regions and the figures are computed. Read-only."""
IDENTITY_POSE.flags.writeable = False


def as_vector(name: str, value, size: int) -> np.ndarray:
    """Return ``value`` as a finite float64 vector of length ``size`` or raise ValueError naming ``name``."""
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{name} must be a numeric vector of length {size}: {error}") from None
    if array.shape != (size,):
        raise ValueError(f"{name} must have shape ({size},), got {array.shape}")
    if not np.isfinite(array).all():
        bad = np.flatnonzero(~np.isfinite(array)).tolist()
        raise ValueError(f"{name} must be finite (no NaN or inf); entries {bad} are {array[bad].tolist()}")
    return array


def as_matrix(name: str, value, shape: tuple[int, ...]) -> np.ndarray:
    """Return ``value`` as a finite float64 array of ``shape`` or raise ValueError naming ``name``."""
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{name} must be a numeric array of shape {shape}: {error}") from None
    if array.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {array.shape}")
    if not np.isfinite(array).all():
        raise ValueError(f"{name} must be finite")
    return array


def as_scalar(name: str, value, *, positive: bool = False) -> float:
    """Return ``value`` as a finite float (optionally > 0) or raise ValueError naming ``name``."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a real number, got {value!r}") from None
    if not math.isfinite(number) or (positive and number <= 0.0):
        raise ValueError(f"{name} must be {'a positive' if positive else 'a'} finite number, got {number}")
    return number


def as_pose(name: str, pose) -> np.ndarray:
    """Validate a pose 7-vector (position within :data:`MAX_POSITION`, unit quaternion) and return a copy
    with its quaternion normalised.

    >>> as_pose("base_pose", [0, 0, 0, 0, 0, 0, 1]).tolist()
    [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]
    >>> as_pose("base_pose", [1e20, 0, 0, 0, 0, 0, 1])
    Traceback (most recent call last):
    ...
    ValueError: base_pose position [1e+20, 0.0, 0.0] is farther than 10000 m from the world origin in a coordinate
    """
    array = as_vector(name, pose, 7).copy()
    if max(map(abs, array[:3].tolist())) > MAX_POSITION:
        raise ValueError(
            f"{name} position {array[:3].tolist()} is farther than {MAX_POSITION:g} m from the world origin "
            "in a coordinate"
        )
    array[3:] /= quaternion_norm(name, array[3:])
    return array


def brief(value, limit: int = 80) -> str:
    """``repr(value)``, cut to about ``limit`` characters.

    >>> brief("x" * 1000, 20)
    "'xxxxxxxxxxxxxxxxxx… (1002 characters)"
    """
    text = repr(value)
    return text if len(text) <= limit else f"{text[: limit - 1]}… ({len(text)} characters)"


def normalized_pose(pose: np.ndarray) -> np.ndarray:
    """:func:`as_pose` without its checks, the same arithmetic: for a hot path whose poses are valid by
    construction (a simulation's own states)."""
    x, y, z, qx, qy, qz, qw = np.asarray(pose, dtype=float).tolist()  # on Python floats: fewer numpy calls
    norm = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)  # quaternion_norm's arithmetic
    return np.array((x, y, z, qx / norm, qy / norm, qz / norm, qw / norm))


def quaternion_norm(name: str, quaternion: np.ndarray) -> float:
    """Norm of a finite (x, y, z, w) quaternion; ValueError if it is not unit within QUATERNION_TOLERANCE."""
    qx, qy, qz, qw = quaternion.tolist()  # summed in this order wherever a pose is normalised
    norm = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    if abs(norm - 1.0) > QUATERNION_TOLERANCE:
        raise ValueError(
            f"{name} quaternion (x, y, z, w) = {quaternion.tolist()} has norm {norm:.9g}; "
            f"it must be unit within {QUATERNION_TOLERANCE:g}"
        )
    return norm


def pose_to_se3(pose, name: str = "pose") -> pin.SE3:
    """SE3 of a pose 7-vector (validated, quaternion normalised)."""
    return pin.XYZQUATToSE3(as_pose(name, pose))


def se3_to_pose(placement: pin.SE3) -> np.ndarray:
    """Pose 7-vector ``[x, y, z, qx, qy, qz, qw]`` of an SE3."""
    return pin.SE3ToXYZQUAT(placement)


def skew(vector: np.ndarray) -> np.ndarray:
    """The matrix S(x) with S(x) y = x × y (the paper's S)."""
    x, y, z = np.asarray(vector, dtype=float).tolist()  # Python floats: numpy scalars cost more
    return np.array(((0.0, -z, y), (z, 0.0, -x), (-y, x, 0.0)))


def check_rigid_body_inertia(name: str, mass: float, inertia: np.ndarray) -> None:
    """ValueError unless mass > 0 and the 3×3 inertia is symmetric with triangle-inequality moments."""
    if not mass > 0.0:
        raise ValueError(f"{name} mass must be positive, got {mass}")
    if not np.allclose(inertia, inertia.T, rtol=0.0, atol=1e-9 * max(1.0, np.abs(inertia).max())):
        raise ValueError(f"{name} inertia must be symmetric, got {inertia.tolist()}")
    moments = np.linalg.eigvalsh(inertia)
    slack = 1e-9 * max(1.0, moments.max())
    if moments.min() <= 0.0 or moments[0] + moments[1] < moments[2] - slack:
        raise ValueError(
            f"{name} inertia has principal moments {moments.tolist()}; they must be positive and obey the "
            "triangle inequality (I1 + I2 >= I3)"
        )
