"""numpy <-> message conversions: the one place that fixes the suite's conventions on the wire.

- Poses are 7-vectors ``[x, y, z, qx, qy, qz, qw]`` (quaternion (x, y, z, w), as geometry_msgs).
- Twists are 6-vectors ``[vx, vy, vz, wx, wy, wz]``; wrenches ``[fx, fy, fz, tx, ty, tz]``.
- Joint vectors are ordered by an explicit list of joint names, never by message order.

Every ``*_to_array`` validates what it reads and raises ``ValueError`` with the reason, so a node
can log it and publish nothing.
"""

import struct
from collections.abc import Sequence

import numpy as np
from geometry_msgs.msg import Pose, PoseStamped, Twist, TwistStamped, Wrench, WrenchStamped
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from ff_msgs.msg import CaptureStatus, Jacobian


def _finite(name: str, values: np.ndarray) -> np.ndarray:
    if not np.all(np.isfinite(values)):
        raise ValueError(f"{name} contains NaN or Inf: {values.tolist()}")
    return values


def pose_to_array(pose: Pose | PoseStamped) -> np.ndarray:
    """Pose (or PoseStamped) -> ``[x, y, z, qx, qy, qz, qw]``, rejecting NaN and Inf.

    Whether the quaternion is unit is the kinematics core's to judge (ff_kinematics.conventions.as_pose).
    """
    pose = pose.pose if isinstance(pose, PoseStamped) else pose
    p, o = pose.position, pose.orientation
    return _finite("pose", np.array([p.x, p.y, p.z, o.x, o.y, o.z, o.w]))


def array_to_pose(array: Sequence[float]) -> Pose:
    x, y, z, qx, qy, qz, qw = (float(v) for v in array)
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = x, y, z
    pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = qx, qy, qz, qw
    return pose


def twist_to_array(twist: Twist | TwistStamped) -> np.ndarray:
    """Twist (or TwistStamped) -> ``[vx, vy, vz, wx, wy, wz]``, rejecting NaN and Inf."""
    twist = twist.twist if isinstance(twist, TwistStamped) else twist
    linear, angular = twist.linear, twist.angular
    return _finite("twist", np.array([linear.x, linear.y, linear.z, angular.x, angular.y, angular.z]))


def array_to_twist(array: Sequence[float]) -> Twist:
    vx, vy, vz, wx, wy, wz = (float(v) for v in array)
    twist = Twist()
    twist.linear.x, twist.linear.y, twist.linear.z = vx, vy, vz
    twist.angular.x, twist.angular.y, twist.angular.z = wx, wy, wz
    return twist


def array_to_wrench(array: Sequence[float]) -> Wrench:
    """``[fx, fy, fz, tx, ty, tz]`` (N, N m) -> Wrench."""
    fx, fy, fz, tx, ty, tz = (float(v) for v in array)
    wrench = Wrench()
    wrench.force.x, wrench.force.y, wrench.force.z = fx, fy, fz
    wrench.torque.x, wrench.torque.y, wrench.torque.z = tx, ty, tz
    return wrench


def wrench_to_array(wrench: Wrench | WrenchStamped) -> np.ndarray:
    """Wrench (or WrenchStamped) -> ``[fx, fy, fz, tx, ty, tz]``, rejecting NaN and Inf.

    >>> wrench_to_array(array_to_wrench([1, 2, 3, 4, 5, 6])).tolist()
    [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    """
    wrench = wrench.wrench if isinstance(wrench, WrenchStamped) else wrench
    force, torque = wrench.force, wrench.torque
    return _finite("wrench", np.array([force.x, force.y, force.z, torque.x, torque.y, torque.z]))


def capture_status_message(status, tolerance=None) -> CaptureStatus:
    """ff_physics.capture's CaptureStatus (its ``state`` a StrEnum, errors in SI units) and the
    CaptureTolerance it was judged by (None: the tolerance fields stay 0) -> the message (header left to
    the caller)."""
    message = CaptureStatus(
        state=str(status.state),
        reason=str(status.reason),
        position_error=float(status.position_error_m),
        angle_error=float(status.angle_error_rad),
        relative_speed=float(status.relative_speed_m_s),
        relative_rate=float(status.relative_rate_rad_s),
        in_tolerance=bool(status.in_tolerance),
    )
    if tolerance is not None:
        message.position_tolerance = float(tolerance.position_m)
        message.angle_tolerance = float(tolerance.angle_rad)
        message.speed_tolerance = float(tolerance.linear_speed_m_s)
        message.rate_tolerance = float(tolerance.angular_rate_rad_s)
        message.max_contact_force = float(tolerance.max_contact_force_n)
    return message


def joint_positions_to_array(message: JointState, joint_names: Sequence[str]) -> np.ndarray:
    """Positions of ``joint_names`` (in that order) from a JointState carrying exactly those joints."""
    return joint_state_to_arrays(message, joint_names)[0]


def joint_state_to_arrays(
    message: JointState, joint_names: Sequence[str]
) -> tuple[np.ndarray, np.ndarray | None]:
    """(positions, velocities or None) of ``joint_names`` from a JointState, matched by name.

    The message must name each joint exactly once and nothing else; positions must be finite;
    velocities, when present, must have one finite entry per name. A message naming more than twice as many
    joints as the robot has is refused by its lengths alone, before any name is compared: a 100,000-name
    message then costs no more than a good one (the reasons name at most a few names, each shortened).
    """
    count, robot_count = len(message.name), len(joint_names)
    if count > 2 * robot_count:
        raise ValueError(f"joint state has {count} names; the robot has {robot_count} joints")
    if len(message.position) != count:
        raise ValueError(f"joint state has {count} names but {len(message.position)} positions")
    if len(message.velocity) not in (0, count):
        raise ValueError(f"joint state has {count} names but {len(message.velocity)} velocities")
    names = list(message.name)
    if len(set(names)) != count:
        raise ValueError(f"joint state names a joint twice: {_shortened(names)}")
    missing = [name for name in joint_names if name not in names]
    unknown = [name for name in names if name not in joint_names]
    if missing or unknown:
        raise ValueError(
            f"joint state does not match the robot: missing {_shortened(missing)}, unknown {_shortened(unknown)}"
        )
    order = [names.index(name) for name in joint_names]
    positions = _finite("joint positions", np.asarray(message.position, dtype=float)[order])
    velocities = None
    if len(message.velocity):
        velocities = _finite("joint velocities", np.asarray(message.velocity, dtype=float)[order])
    return positions, velocities


def stamp_seconds(stamp) -> float:
    """A builtin_interfaces/Time in seconds (0.0: an unstamped message)."""
    return stamp.sec + stamp.nanosec * 1e-9


def joint_state_from_cdr(serialized: bytes, joint_count: int) -> JointState:
    """A JointState received serialized (a ``raw=True`` subscription), deserialized only if it names at most
    twice ``joint_count`` joints: the count is read from the CDR bytes first, so a 100,000-name message is
    refused in microseconds instead of the 12 ms rclpy takes to build its names (per subscriber, at every
    message of a flood). ValueError with the reason otherwise."""
    count = _cdr_sequence_after_header(serialized)
    if count > 2 * joint_count:
        raise ValueError(f"joint state has {count} names; the robot has {joint_count} joints")
    return deserialize_message(serialized, JointState)


def _cdr_sequence_after_header(serialized: bytes) -> int:
    """Length of the first sequence after a std_msgs/Header in a CDR message: the encapsulation (4 bytes;
    byte 1 odd: little endian), stamp (8), frame_id (uint32 length with its NUL, the characters), then the
    sequence's uint32 count aligned to 4 from the start of the data."""
    try:
        order = "<" if serialized[1] & 1 else ">"
        (frame_length,) = struct.unpack_from(f"{order}I", serialized, 12)
        offset = 12 + frame_length
        (count,) = struct.unpack_from(f"{order}I", serialized, 4 + offset + (-offset % 4))
    except (IndexError, struct.error):
        raise ValueError(
            f"joint state of {len(serialized)} bytes is not a CDR sensor_msgs/JointState"
        ) from None
    return count


def _shortened(names: Sequence[str], longest: int = 40) -> list[str]:
    """Names as a reason quotes them: each cut to ``longest`` characters."""
    return [name if len(name) <= longest else f"{name[:longest]}…" for name in names]


def float64_multi_array(values: Sequence[float], label: str = "") -> Float64MultiArray:
    """A 1-D Float64MultiArray, the ros2_control velocity-controller command convention."""
    message = Float64MultiArray()
    message.data = [float(v) for v in values]
    if label:
        message.layout.dim = [
            MultiArrayDimension(label=label, size=len(message.data), stride=len(message.data))
        ]
    return message


def float64_multi_array_to_array(message: Float64MultiArray, length: int) -> np.ndarray:
    if len(message.data) != length:  # before any copy: the message may be huge
        raise ValueError(f"expected {length} values, got {len(message.data)}")
    return _finite("command", np.asarray(message.data, dtype=float))


def jacobian_to_msg(
    jacobian: np.ndarray,
    column_names: Sequence[str],
    manipulability: float,
    singular_values: Sequence[float],
    point_frame: str = "ee",
    header=None,
) -> Jacobian:
    """A (rows, n) Jacobian and the quantities the caller computed from it -> ff_msgs/Jacobian (row-major)."""
    jacobian = np.asarray(jacobian, dtype=float)
    rows, cols = jacobian.shape
    if cols != len(column_names):
        raise ValueError(f"Jacobian has {cols} columns but {len(column_names)} column names")
    message = Jacobian()
    if header is not None:
        message.header = header
    message.point_frame = point_frame
    message.column_names = list(column_names)
    message.rows, message.cols = rows, cols
    message.data = jacobian.ravel().tolist()
    message.manipulability = float(manipulability)
    message.singular_values = [float(v) for v in singular_values]
    return message


def msg_to_jacobian(message: Jacobian) -> np.ndarray:
    data = np.asarray(message.data, dtype=float)
    if data.size != message.rows * message.cols:
        raise ValueError(f"Jacobian data has {data.size} entries, expected {message.rows} x {message.cols}")
    return data.reshape(message.rows, message.cols)
