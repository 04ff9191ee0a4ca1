"""predictor_node (node ``ff_predictor``): the predicted present of a robot flown over a delayed link.

Runs on the operator's side. Subscribes the telemetry as it arrives over the downlink — ``joint_states``,
``base_pose``, ``target_pose``, ``target_twist``, and ff_teleop's ``~/status`` (its mode, paused) and
``~/desired_pose`` (the tracking reference) — and the operator's own commands on ff_teleop's
``~/twist_cmds`` (seen here as they are sent, before the uplink). Every 1/``rate`` s it propagates the
newest telemetry to the present and to the present plus the uplink delay (ff_teleop.prediction: the
target by Euler's equations, the chaser by a twin of ff_teleop's Controller fed the commands sent but
not yet seen in telemetry, and the momentum-conserving integrator), and publishes ``~/predicted_state``
(ff_msgs/PredictedState): the predicted state, the delays, and the error of the newest prediction whose
time the telemetry has since reached (the tool's position and orientation).

The on-board controller's parameters (``expected_link_delay``, the timeouts, ``tracking_gain``, the
resolver's) are declared here too: give it the robot's (one YAML for both). Times are the robot's clock,
``telemetry_clock_offset`` (this host's clock minus the robot's) puts them on this host's.
"""

import collections
import dataclasses
import math

import pinocchio as pin
from geometry_msgs.msg import PoseStamped, TwistStamped
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.time import Time
from sensor_msgs.msg import JointState

from ff_kinematics.nodes.common import RECORDABLE_DEPTH
from ff_kinematics.nodes.node_tools import NodeSettings, ReasonLog, declare_configs, run_node
from ff_kinematics.parameters import check_fields, parameter
from ff_kinematics.sources import RobotSource, TargetSource
from ff_msgs.msg import PredictedState, TeleopStatus
from ff_msgs_py.convert import (
    array_to_pose,
    array_to_twist,
    joint_positions_to_array,
    pose_to_array,
    twist_to_array,
)
from ff_teleop import MODES, ControllerConfig, Mode, Resolver, ResolverConfig
from ff_teleop.nodes.qos import OPERATOR_LINK_QOS
from ff_teleop.prediction import MAX_HORIZON, Predictor, SentCommand, Telemetry, prediction_error


@dataclasses.dataclass(frozen=True)
class PredictorSettings(NodeSettings):
    rate: float = parameter(
        5.0,
        "predictions per second (each costs about 7 ms of CPU per prediction_step propagated: 0.3 s for "
        "a 2 s horizon at 0.05 s; a late one delays the next)",
        unit="Hz",
        minimum=0.1,
        maximum=100.0,
    )
    prediction_step: float = parameter(
        0.05,
        "integration step of the prediction (at most ff_teleop's max_reference_step, 0.05 s)",
        unit="s",
        minimum=0.001,
        maximum=0.05,
    )
    telemetry_clock_offset: float = parameter(
        0.0, "this host's clock minus the robot host's (0: synchronised clocks, or one host)", unit="s"
    )
    teleop_node: str = parameter("/ff_teleop", "name of the ff_teleop node commanded")

    def __post_init__(self):
        check_fields(self)


CONFIGS = (RobotSource, TargetSource, ResolverConfig, ControllerConfig, PredictorSettings)
"""The dataclasses predictor_node's parameters are derived from."""
KEPT = 1000
"""Predictions kept for checking against later telemetry, and commands kept (10 s at 100 Hz)."""
CHECK_GAP = 0.2
"""s: the longest gap between two telemetry samples a prediction between them is checked across (the
tool interpolated between them: at 1 cm/s and 0.2 s a 2 mm chord on a curved path errs far less)."""


def seconds(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


class PredictorNode(Node):
    default_name = "ff_predictor"

    def __init__(self, **kwargs):
        super().__init__(self.default_name, **kwargs)
        robot, target, resolver_config, controller_config, self.settings = declare_configs(self, *CONFIGS)
        self.robot, satellite = robot.load(), target.load()
        self.config = controller_config
        self.predictor = Predictor(
            Resolver(self.robot, resolver_config, satellite),
            satellite,
            controller_config,
            step=self.settings.prediction_step,
        )
        self.reject = ReasonLog(self.get_logger().warning, self.settings.log_throttle_period)
        self.latest = {}  # joint_states (stamp, q), base_pose, target_pose, target_twist, desired_pose
        self.mode, self.paused = MODES[self.config.initial_mode], False
        self.commands: collections.deque[SentCommand] = collections.deque(maxlen=KEPT)
        self.predictions: collections.deque = collections.deque(maxlen=KEPT)  # (time, ee pose) made
        self.error = (math.nan, math.nan)
        self.previous_truth = None  # (stamp, tool pose as SE3) of the telemetry before the newest
        teleop = self.settings.teleop_node.rstrip("/")
        link = OPERATOR_LINK_QOS  # over the downlink: only the newest sample is of use
        self.create_subscription(JointState, "joint_states", self.on_joint_state, link)
        for name, kind, convert in (
            ("base_pose", PoseStamped, pose_to_array),
            ("target_pose", PoseStamped, pose_to_array),
            ("target_twist", TwistStamped, twist_to_array),
            (f"{teleop}/desired_pose", PoseStamped, pose_to_array),
        ):
            self.create_subscription(kind, name, self.keeper(name.rsplit("/", 1)[-1], convert), link)
        self.create_subscription(TeleopStatus, f"{teleop}/status", self.on_status, link)
        # Every command sent (the stations' writers are best effort: a reliable reader would match none).
        commands = QoSProfile(depth=KEPT, reliability=ReliabilityPolicy.BEST_EFFORT)
        self.create_subscription(TwistStamped, f"{teleop}/twist_cmds", self.on_twist, commands)
        self.publisher = self.create_publisher(PredictedState, "~/predicted_state", RECORDABLE_DEPTH)
        self.create_timer(1.0 / self.settings.rate, self.on_tick)
        self.get_logger().info(
            f"predictor ready: uplink {self.predictor.uplink_delay:g} s, {self.settings.rate:g} Hz"
        )

    def keeper(self, name: str, convert):
        def keep(message) -> None:
            try:
                self.latest[name] = (seconds(message.header.stamp), convert(message))
            except ValueError as error:
                self.reject(f"{name} rejected: {error}")

        return keep

    def on_joint_state(self, message: JointState) -> None:
        try:
            q = joint_positions_to_array(message, self.robot.joint_names)
        except ValueError as error:
            self.reject(f"joint_states rejected: {error}")
            return
        self.latest["joint_states"] = (seconds(message.header.stamp), q)
        self.check(seconds(message.header.stamp))

    def on_status(self, message: TeleopStatus) -> None:
        self.mode, self.paused = Mode(message.mode), message.code == TeleopStatus.PAUSED

    def on_twist(self, message: TwistStamped) -> None:
        frame = "ee" if message.header.frame_id in ("ee", self.robot.ee_frame) else "world"
        try:
            self.commands.append(SentCommand(seconds(message.header.stamp), twist_to_array(message), frame))
        except ValueError as error:
            self.reject(f"twist rejected: {error}")

    def now(self) -> float:
        """The robot's clock now."""
        return self.get_clock().now().nanoseconds * 1e-9 - self.settings.telemetry_clock_offset

    def telemetry(self) -> Telemetry | None:
        parts = [
            self.latest.get(name) for name in ("joint_states", "base_pose", "target_pose", "target_twist")
        ]
        if any(part is None for part in parts):
            return None
        (time, q), (_, base), (target_time, target), (_, twist) = parts
        return self.predictor.telemetry_of(time, q, base, target_time, target, twist)

    def reference(self, telemetry: Telemetry):
        """The tracking reference: ff_teleop's desired pose relative to the target pose."""
        desired = self.latest.get("desired_pose")
        if self.mode is not Mode.TRACK or desired is None:
            return None
        return pin.SE3ToXYZQUAT(pin.XYZQUATToSE3(telemetry.target_pose).actInv(pin.XYZQUATToSE3(desired[1])))

    def check(self, stamp: float) -> None:
        """The error of the newest prediction made for a time between the previous telemetry's stamp and
        this one's (at most :data:`CHECK_GAP` apart), against the tool's pose interpolated between the two
        (on SE(3)'s geodesic); the predictions up to this stamp are then done with."""
        telemetry = self.telemetry()
        if telemetry is None:
            return
        truth = pin.XYZQUATToSE3(self.robot.ee_pose(telemetry.q, telemetry.base_pose))
        previous, self.previous_truth = self.previous_truth, (stamp, truth)
        if previous is None or not 0.0 < stamp - previous[0] <= CHECK_GAP:
            return
        checked = [made for made in self.predictions if previous[0] <= made[0] <= stamp]
        while self.predictions and self.predictions[0][0] <= stamp:
            self.predictions.popleft()
        if not checked:
            return
        time, ee_pose = checked[-1]
        self.error = prediction_error(ee_pose, time, previous, (stamp, truth))

    def on_tick(self) -> None:
        telemetry = self.telemetry()
        if telemetry is None:
            return
        now, uplink = self.now(), self.predictor.uplink_delay
        if not 0.0 <= now + uplink - telemetry.time <= MAX_HORIZON:
            self.reject(
                f"telemetry {now - telemetry.time:.3f} s old: not propagated (at most {MAX_HORIZON:g} s)"
            )
            return
        horizon = (
            telemetry.time - uplink - self.config.expected_link_delay - self.config.incoming_command_timeout
        )
        commands = [command for command in self.commands if command.sent >= horizon]
        try:
            present, arrival = self.predictor.predict_at(
                telemetry, commands, [now, now + uplink], self.mode, self.reference(telemetry), self.paused
            )
        except ValueError as error:
            self.reject(f"no prediction: {error}")
            return
        self.predictions.append((now, present.ee_pose))
        message = PredictedState(
            telemetry_stamp=Time(seconds=telemetry.time).to_msg(),
            downlink_delay=now - telemetry.time,
            uplink_delay=uplink,
            mode=self.mode.name.lower(),
            status=present.status,
            joint_names=list(self.robot.joint_names),
            joint_positions=[float(x) for x in present.q],
            base_pose=array_to_pose(present.base_pose),
            target_pose=array_to_pose(present.target_pose),
            target_twist=array_to_twist(present.target_twist),
            ee_pose=array_to_pose(present.ee_pose),
            ee_pose_at_arrival=array_to_pose(arrival.ee_pose),
            position_error=self.error[0],
            orientation_error=self.error[1],
        )
        message.header.stamp = Time(seconds=now).to_msg()
        message.header.frame_id = self.settings.world_frame
        self.publisher.publish(message)


def main(args=None) -> None:
    run_node(PredictorNode, args)
