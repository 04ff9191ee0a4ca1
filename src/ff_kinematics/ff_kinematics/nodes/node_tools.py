"""Small pieces every ff node shares: parameters derived from the cores' dataclasses, reason-throttled
logging, and the entry point that turns a refused parameter into exit code 2."""

import dataclasses
import math
import re
import sys
import time
from collections.abc import Callable

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType
from rclpy.parameter import Parameter

from ff_kinematics.fast_linalg import single_threaded_blas
from ff_kinematics.parameters import parameter, parameter_fields

_TYPES = {
    bool: ParameterType.PARAMETER_BOOL,
    int: ParameterType.PARAMETER_INTEGER,
    float: ParameterType.PARAMETER_DOUBLE,
    str: ParameterType.PARAMETER_STRING,
}
_ARRAY_TYPES = {
    bool: ParameterType.PARAMETER_BOOL_ARRAY,
    int: ParameterType.PARAMETER_INTEGER_ARRAY,
    float: ParameterType.PARAMETER_DOUBLE_ARRAY,
    str: ParameterType.PARAMETER_STRING_ARRAY,
}
_TYPE_NAMES = {
    ParameterType.PARAMETER_BOOL: "a bool",
    ParameterType.PARAMETER_INTEGER: "an integer",
    ParameterType.PARAMETER_DOUBLE: "a number",
    ParameterType.PARAMETER_STRING: "a string",
    ParameterType.PARAMETER_BOOL_ARRAY: "a list of bools",
    ParameterType.PARAMETER_INTEGER_ARRAY: "a list of integers",
    ParameterType.PARAMETER_DOUBLE_ARRAY: "a list of numbers",
    ParameterType.PARAMETER_STRING_ARRAY: "a list of strings",
}


@dataclasses.dataclass(frozen=True)
class NodeParameter:
    """A ROS parameter derived from a dataclass field: its name, default, type and descriptor."""

    name: str
    default: object
    descriptor: ParameterDescriptor


def node_parameters(*config_classes) -> list[NodeParameter]:
    """The ROS parameters of the parameter fields (:func:`ff_kinematics.parameters.parameter`) of
    ``config_classes``: type from the default, description with unit and choices, range from the bounds.
    A name declared by two classes is one parameter (e.g. ``world_frame``) and must have one default."""
    declared: dict[str, NodeParameter] = {}
    for config_class in config_classes:
        for field, spec in parameter_fields(config_class):
            default = field.default
            if isinstance(default, tuple):
                if not default:
                    raise ValueError(f"parameter {field.name}: an array default must not be empty")
                kind = _ARRAY_TYPES[type(default[0])]
                default = list(default)
            else:
                kind = _TYPES[type(default)]
            descriptor = ParameterDescriptor(
                name=field.name, type=kind, description=spec.text, read_only=True
            )
            low, high = spec.minimum, spec.maximum
            if kind == ParameterType.PARAMETER_INTEGER and (low is not None or high is not None):
                descriptor.integer_range = [
                    IntegerRange(
                        from_value=int(low) if low is not None else -(2**63),
                        to_value=int(high) if high is not None and math.isfinite(high) else 2**63 - 1,
                        step=1,
                    )
                ]
            elif kind in (ParameterType.PARAMETER_DOUBLE, ParameterType.PARAMETER_DOUBLE_ARRAY) and (
                low is not None or high is not None
            ):
                descriptor.floating_point_range = [
                    FloatingPointRange(
                        from_value=-math.inf if low is None else float(low),
                        to_value=math.inf if high is None else float(high),
                    )
                ]
            parameter_ = NodeParameter(field.name, default, descriptor)
            earlier = declared.setdefault(field.name, parameter_)
            if earlier.default != default:
                raise ValueError(f"parameter {field.name} has two defaults: {earlier.default!r}, {default!r}")
    return list(declared.values())


def declare_configs(node, *config_classes):
    """Declare the parameters of ``config_classes`` on ``node`` and return one instance of each, built
    from the values (the dataclass validates them: ValueError with the reason, which
    :func:`run_node` turns into exit code 2). Overrides of the wrong type are refused with the reason
    (an integer where a number is expected is taken as that number). Every override the node received
    that it does not declare is logged as a warning naming it: a misspelt or misdirected parameter is
    never ignored in silence (a shared ``/**`` file stays usable: it is a warning, not an error)."""
    values = {}
    # rclpy's parsed --ros-args -p / --params-file values, read from its private attribute: rclpy has no
    # public read of a node's overrides before they are declared. Its public alternative,
    # Node(automatically_declare_parameters_from_overrides=True), declares every override with the type
    # it was given and an empty descriptor; each would then have to be undeclared and declared again with
    # its range, description and type (an integer given for a double re-typed on the way), and the
    # unknown ones undeclared again, in every node's constructor, while the node's parameter services
    # already answer. One dictionary read (unchanged from rclpy Foxy to Jazzy) is the smaller dependence;
    # test_any_robot.py's warning about an undeclared override fails if it goes.
    overrides = node._parameter_overrides
    for declared in node_parameters(*config_classes):
        _coerce_override(overrides, declared)
        try:
            value = node.declare_parameter(declared.name, declared.default, declared.descriptor).value
        except Exception as error:  # rclpy's parameter exceptions share no useful base class
            raise ValueError(f"parameter {declared.name}: {error}") from None
        values[declared.name] = (
            tuple(value) if isinstance(value, list | tuple) or hasattr(value, "tolist") else value
        )
    unknown = sorted(name for name in overrides if not node.has_parameter(name))
    if unknown:
        node.get_logger().warning(
            f"ignoring parameters this node does not declare: {', '.join(unknown)} "
            f"(declared: {', '.join(sorted(values))})"
        )
    instances = []
    for config_class in config_classes:
        names = {field.name for field, _ in parameter_fields(config_class)}
        instances.append(config_class(**{name: values[name] for name in names}))
    return instances[0] if len(instances) == 1 else tuple(instances)


def _coerce_override(overrides: dict, declared: NodeParameter) -> None:
    """An integer override of a double parameter becomes that double; any other type mismatch is a
    ValueError naming the parameter, the expected and the given type."""
    override = overrides.get(declared.name)
    if override is None:
        return
    expected = declared.descriptor.type
    given = override.type_.value
    if given == expected:
        return
    if expected == ParameterType.PARAMETER_DOUBLE and given == ParameterType.PARAMETER_INTEGER:
        overrides[declared.name] = Parameter(declared.name, Parameter.Type.DOUBLE, float(override.value))
    elif expected == ParameterType.PARAMETER_DOUBLE_ARRAY and given == ParameterType.PARAMETER_INTEGER_ARRAY:
        values = [float(v) for v in override.value]
        overrides[declared.name] = Parameter(declared.name, Parameter.Type.DOUBLE_ARRAY, values)
    else:
        raise ValueError(
            f"parameter {declared.name} must be {_TYPE_NAMES[expected]}, got {override.value!r} "
            f"({_TYPE_NAMES.get(given, 'another type')})"
        )


@dataclasses.dataclass(frozen=True)
class NodeSettings:
    """What every ff node that reads poses or logs rejections shares."""

    world_frame: str = parameter("world", "frame of the poses in and out")
    log_throttle_period: float = parameter(
        1.0,
        "time between two log lines of the same rejection reason (0: log every one; at most an hour, so a "
        "recurring reason is logged again)",
        unit="s",
        minimum=0.0,
        maximum=3600.0,
    )


class ReasonLog:
    """Logs each kind of rejection at most once per ``period`` seconds (bad input can arrive at 1 kHz).

    The kind is the reason itself unless ``kind`` is given: a reason naming the rejected message
    (its stamp, its values) then still shares one throttle with the others of its kind.
    """

    def __init__(self, log: Callable[[str], None], period: float = 1.0):
        self._log = log
        self._period = period
        self._last: dict[str, float] = {}
        self.rejected = 0

    def __call__(self, reason: str, kind: str | None = None) -> None:
        self.rejected += 1
        now = time.monotonic()
        kind = reason if kind is None else kind
        if now - self._last.get(kind, -float("inf")) >= self._period:
            self._last[kind] = now
            self._log(reason)


def run_node(node_class, args=None, executor_factory=None) -> None:
    """Entry point of a node executable: construct, spin until SIGINT or SIGTERM, then clean up.

    rclpy's own signal handler shuts the context down under the executor's feet, and a message
    being taken at that instant raises from inside the executor; so the signals only set a flag
    here, and the node stops spinning between callbacks. A node that cannot start from its arguments
    exits with code 2 and one line saying why, not a traceback: malformed ROS arguments (a ``-p`` without
    ``:=``, an unreadable ``--params-file``, a bad remapping), a parameter rejected by the node
    (ValueError while constructing) or by rclpy (e.g. ``use_sim_time:=5``), a file it cannot read.
    ``executor_factory`` (default: rclpy's SingleThreadedExecutor) makes the executor; a node with
    long-running callbacks defines ``before_shutdown()``, called before the executor shuts down.
    """
    import signal
    import threading

    import rclpy
    from rclpy.exceptions import NameValidationException, ParameterException
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.impl.implementation_singleton import rclpy_implementation
    from rclpy.signals import SignalHandlerOptions

    single_threaded_blas()  # a node's matrices are small: threaded LAPACK only waits for its threads
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except rclpy_implementation.RCLError as error:
        print(
            f"[FATAL] [{node_class.default_name}]: invalid ROS arguments: {rcl_reason(error)}",
            file=sys.stderr,
        )
        raise SystemExit(2) from None
    try:
        node = node_class()
    except (
        ValueError,
        OSError,
        ParameterException,
        NameValidationException,
        rclpy_implementation.RCLError,
    ) as error:
        reason = rcl_reason(error) if isinstance(error, rclpy_implementation.RCLError) else str(error)
        rclpy.logging.get_logger(node_class.default_name).fatal(reason)
        rclpy.try_shutdown()
        raise SystemExit(2) from None
    executor = (executor_factory or SingleThreadedExecutor)()
    executor.add_node(node)
    try:
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.1)
    finally:
        if hasattr(node, "before_shutdown"):
            node.before_shutdown()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()


def rcl_reason(error: Exception) -> str:
    """rcl's error text without the C source locations it appends (``, at /project/src/...c:238``)."""
    return re.sub(r",? at /\S+:\d+", "", str(error)).strip()
