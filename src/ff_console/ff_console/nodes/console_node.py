"""console_node (node ``ff_console``): the operator console in a browser, and the Foxglove bridge beside it.

Subscribes ``/robot_description`` and ``/target_description`` (std_msgs/String, transient local: the page
draws both URDFs), ``joint_states``, ``base_pose``, ``target_pose``, ``target_twist``, ``/ff_teleop/status``,
``/ff_teleop/joint_rate_limits`` (the rate limits ff_teleop enforces: the page's rate bars are against
them), ``/ff_kinematics/singular_regions``, ``/ff_predictor/predicted_state`` (ff_msgs/PredictedState:
over a delayed link the page draws the predicted present, the telemetry as a ghost, the tool on the
arrival of a command sent now, the delays and the prediction's error), and ff_sim's ``~/capture_status`` (ff_msgs/CaptureStatus: the
page's capture-tolerance indicator and its captured / missed band) and ``~/contact_wrench``
(geometry_msgs/WrenchStamped: the contact force shown while in contact); publishes ``/ff_teleop/twist_cmds`` (geometry_msgs/TwistStamped,
frame ``world`` or ``ee``) for the page's held keys, gamepad and sliders; calls ``/ff_teleop/set_mode``,
``/ff_teleop/pause``, ``/ff_teleop/grasp`` (Grasp, ``g``), the ``/ff_planner/optimize`` action (Plan, with
progress) and ``/ff_sim/reset`` (Reset to plan). The page is served on ``http://<host>:<port>/`` (:mod:`ff_console.server`), the Foxglove
WebSocket server on ``ws://<foxglove_host>:<foxglove_port>`` (:mod:`ff_console.nodes.foxglove_bridge`).

A twist is published when a page sends one, stamped on arrival, and never repeated here: the page sends
them only while it has focus and an input is active, so a hidden page, a closed tab or a dropped
connection leaves ff_teleop without commands: after its ``incoming_command_timeout`` a jogging arm halts
and a tracking one holds the docking point (the on-board loop, no operator correction).

The robot is the one ff_kinematics publishes on ``/robot_description`` (this node takes no ``urdf_path``:
it draws whatever robot the suite runs, its tool frame named by ``ee_frame``).
"""

from __future__ import annotations

import dataclasses
import math
import queue
import secrets
import sys
from pathlib import Path

import numpy as np
from ament_index_python.packages import get_package_share_directory
from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
from rclpy.action import ActionClient
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, String
from std_srvs.srv import SetBool, Trigger
from visualization_msgs.msg import MarkerArray

from ff_console.protocol import (
    CancelPlan,
    Grasp,
    Limits,
    MotionControl,
    Pause,
    Plan,
    ResetToPlan,
    SetMode,
    Twist,
)
from ff_console.scene import SceneModel, carried
from ff_console.server import CONTROL_HOLD, LOOPBACK_HOSTS, TWIST_BURST, TWIST_RATE, ConsoleServer
from ff_kinematics import FreeFloatingRobot, TargetSatellite
from ff_kinematics.conventions import as_pose
from ff_kinematics.frames import LinkTree
from ff_kinematics.nodes.common import REGIONS_QOS, REGIONS_TOPIC
from ff_kinematics.nodes.node_tools import NodeSettings, ReasonLog, declare_configs, run_node
from ff_kinematics.nodes.regions_markers import region_polylines
from ff_kinematics.nodes.tf_publisher import LATCHED_QOS, ROBOT_DESCRIPTION_TOPIC, TARGET_DESCRIPTION_TOPIC
from ff_kinematics.parameters import check_fields, default_of, parameter
from ff_kinematics.sources import RobotSource, TargetSource
from ff_msgs.action import Optimize
from ff_msgs.msg import CaptureStatus, PredictedState, TeleopStatus
from ff_msgs.srv import ResetSimulation, SetTeleopMode
from ff_msgs_py.convert import (
    array_to_twist,
    joint_positions_to_array,
    joint_state_to_arrays,
    pose_to_array,
    stamp_seconds,
    twist_to_array,
    wrench_to_array,
)
from ff_teleop.prediction import MAX_HORIZON

STATUS_NAMES = {
    value: name
    for name, value in vars(TeleopStatus).items()
    if name.isupper() and not name.startswith("MODE_") and isinstance(value, int)
}
MODE_NAMES = {
    value: name.removeprefix("MODE_").lower()
    for name, value in vars(TeleopStatus).items()
    if name.startswith("MODE_") and isinstance(value, int)
}
"""ff_teleop's modes by value, as the page names them: jog, track, stabilise."""


@dataclasses.dataclass(frozen=True)
class ConsoleSettings(NodeSettings):
    host: str = parameter("127.0.0.1", "address the page is served on; anything but loopback needs expose")
    port: int = parameter(
        8080, "HTTP/WebSocket port of the page (0: any free port)", minimum=0, maximum=65535
    )
    expose: bool = parameter(False, "allow a non-loopback host; the page then needs the token")
    host_names: str = parameter(
        "",
        "comma-separated names or addresses the page is also reached by (the Host header of every request "
        "must name the console: its bound address, every loopback name on loopback, or one of these); "
        "ff console --expose NAME,...",
    )
    token: str = parameter("", "token the page must present (?token=); generated when exposed without one")
    foxglove: bool = parameter(True, "run the Foxglove WebSocket server")
    foxglove_host: str = parameter(
        "127.0.0.1", "Foxglove server address (loopback only: its protocol has no authentication)"
    )
    foxglove_port: int = parameter(8765, "Foxglove server port (0: any free port)", minimum=0, maximum=65535)
    foxglove_teleop: bool = parameter(
        False,
        "let Foxglove clients command the arm (the Teleop panel). Off: Foxglove is view-only, because its "
        "server checks no Origin, so any web page open in a browser on this machine could connect and "
        "publish twists",
    )
    ee_frame: str = parameter(default_of(RobotSource, "ee_frame"), "tool frame of /robot_description")
    scene_rate: float = parameter(
        50.0, "largest rate of scene updates sent to the page", unit="Hz", minimum=1.0, maximum=200.0
    )
    status_rate: float = parameter(
        20.0, "largest rate of status updates sent to the page", unit="Hz", minimum=1.0, maximum=100.0
    )
    max_linear_speed: float = parameter(
        0.1, "largest linear speed a page or Foxglove client may command", unit="m/s", minimum=0.0
    )
    max_angular_speed: float = parameter(
        0.1, "largest angular speed a page or Foxglove client may command", unit="rad/s", minimum=0.0
    )
    grasp_orientation: tuple[float, ...] = parameter(
        default_of(TargetSource, "grasp_orientation"),
        "tool orientation relative to the docking frame at the grasp, (x, y, z, w)",
    )
    teleop_node: str = parameter("/ff_teleop", "ff_teleop node: twist_cmds, status, set_mode, pause, grasp")
    planner_node: str = parameter("/ff_planner", "ff_planner node: the optimize action")
    sim_node: str = parameter("/ff_sim", "ff_sim node: reset, capture_status, contact_wrench")
    predictor_node: str = parameter("/ff_predictor", "ff_predictor node: predicted_state")

    def __post_init__(self):
        check_fields(self)


CONFIGS = (ConsoleSettings,)
MANIPULABILITY_TOPIC = "/ff_kinematics/manipulability"
MODES = {"jog": SetTeleopMode.Request.MODE_JOG, "track": SetTeleopMode.Request.MODE_TRACK}
DESIRED_FRESH = 0.5
"""s: ff_teleop's desired pose is drawn while its last one arrived at most this long ago."""


def web_root() -> Path:
    return Path(get_package_share_directory("ff_console")) / "web"


class ConsoleNode(Node):
    default_name = "ff_console"

    def __init__(self, **kwargs):
        super().__init__(self.default_name, **kwargs)
        self.params = params = vars(declare_configs(self, *CONFIGS))
        self.reject = ReasonLog(self.get_logger().warning, params["log_throttle_period"])
        token = self.check_exposure(params)
        teleop, planner, sim, predictor = (
            params[f"{n}_node"].rstrip("/") for n in ("teleop", "planner", "sim", "predictor")
        )
        self.robot: FreeFloatingRobot | None = None
        self.robot_xml = self.target_xml = ""
        self.satellite: TargetSatellite | None = None
        self.scene: SceneModel | None = None
        self.polylines: list[np.ndarray] | None = None
        self.state = None  # (stamp s, q, qdot or None)
        self.base_poses: dict[float, np.ndarray] = {}
        self.target_pose = self.target_twist = None
        self.scene_due = 0.0
        self.plan_goal = None
        self.plan_result: Optimize.Result | None = None
        self.pending: queue.SimpleQueue = queue.SimpleQueue()
        self.wake = self.create_guard_condition(self.run_pending)

        self.twist_pub = self.create_publisher(TwistStamped, f"{teleop}/twist_cmds", 10)
        self.mode_client = self.create_client(SetTeleopMode, f"{teleop}/set_mode")
        self.pause_client = self.create_client(SetBool, f"{teleop}/pause")
        self.reset_client = self.create_client(ResetSimulation, f"{sim}/reset")
        self.grasp_client = self.create_client(Trigger, f"{teleop}/grasp")
        self.optimize_client = ActionClient(self, Optimize, f"{planner}/optimize")
        self.create_subscription(String, ROBOT_DESCRIPTION_TOPIC, self.on_robot_description, LATCHED_QOS)
        self.create_subscription(String, TARGET_DESCRIPTION_TOPIC, self.on_target_description, LATCHED_QOS)
        self.create_subscription(JointState, "joint_states", self.on_joint_state, 10)
        self.create_subscription(PoseStamped, "base_pose", self.on_base_pose, 10)
        self.create_subscription(PoseStamped, "target_pose", self.on_target_pose, 10)
        self.desired = None  # (arrival s, pose): ff_teleop's tracking reference
        self.create_subscription(PoseStamped, f"{teleop}/desired_pose", self.on_desired_pose, 10)
        self.create_subscription(TwistStamped, "target_twist", self.on_target_twist, 10)
        self.status = None
        self.create_subscription(TeleopStatus, f"{teleop}/status", self.on_status, 10)
        self.rate_limits: JointState | None = None  # ff_teleop's enforced limits, as it published them
        self.create_subscription(JointState, f"{teleop}/joint_rate_limits", self.on_rate_limits, LATCHED_QOS)
        self.create_timer(1.0 / params["status_rate"], self.send_status)
        self.capture: CaptureStatus | None = None
        self.contact_force: float | None = None  # N, |force| of ff_sim's latest contact wrench
        self.create_subscription(CaptureStatus, f"{sim}/capture_status", self.on_capture_status, 10)
        self.create_subscription(WrenchStamped, f"{sim}/contact_wrench", self.on_contact_wrench, 10)
        self.create_timer(1.0 / params["status_rate"], self.send_capture)
        self.create_subscription(MarkerArray, REGIONS_TOPIC, self.on_regions, REGIONS_QOS)
        self.manipulability = None
        self.create_subscription(Float64, MANIPULABILITY_TOPIC, self.on_manipulability, 10)
        self.create_timer(0.1, self.flush_scene)
        self.create_subscription(PredictedState, f"{predictor}/predicted_state", self.on_predicted_state, 10)

        self.limits = Limits(params["max_linear_speed"], params["max_angular_speed"])
        # One commanding client at a time, and one twist rate, across the page and Foxglove
        self.motion = MotionControl(CONTROL_HOLD, TWIST_RATE, TWIST_BURST)
        self.server = ConsoleServer(
            web_root(),
            params["host"],
            params["port"],
            self.limits,
            self.on_command,
            token,
            {
                "scene": params["scene_rate"],
                "status": params["status_rate"],
                "prediction": params["status_rate"],
            },
            host_names=[name for name in params["host_names"].split(",") if name.strip()],
            motion=self.motion,
        )
        try:
            self.server.start()
        except OSError as error:
            raise ValueError(
                f"cannot serve the console on {params['host']}:{params['port']}: {error}"
            ) from None
        self.foxglove = None
        if params["foxglove"]:
            from ff_console.nodes.foxglove_bridge import FoxgloveBridge

            try:
                self.foxglove = FoxgloveBridge(
                    self,
                    params["foxglove_host"],
                    params["foxglove_port"],
                    self.limits,
                    f"{teleop}/twist_cmds",
                    self.motion if params["foxglove_teleop"] else None,
                )
            except (OSError, RuntimeError) as error:
                self.server.stop()
                raise ValueError(f"cannot start the Foxglove server: {error}") from None
        host = f"[{params['host']}]" if ":" in params["host"] else params["host"]
        self.url = f"http://{host}:{self.server.port}/" + (f"?token={token}" if token else "")
        access = "clients may command the arm" if params["foxglove_teleop"] else "view-only"
        foxglove = (
            f", Foxglove ({access}) on ws://{params['foxglove_host']}:{self.foxglove.port}"
            if self.foxglove
            else ""
        )
        self.get_logger().info(f"console at {self.url}{foxglove}")
        print(f"ff console: open {self.url}", flush=True)

    @staticmethod
    def check_exposure(params: dict) -> str:
        """The token the page needs ("" on loopback without one); ValueError for an unsafe host."""
        if params["host"] not in LOOPBACK_HOSTS and not params["expose"]:
            raise ValueError(
                f"host {params['host']!r} is not loopback: the console drives the arm, so serving it to the "
                "network needs expose:=true (ff console --expose), and it then takes a token"
            )
        if params["foxglove"] and params["foxglove_host"] not in LOOPBACK_HOSTS:
            raise ValueError(
                f"foxglove_host {params['foxglove_host']!r}: the Foxglove protocol has no authentication, so "
                "its server stays on loopback; reach it from another host through an SSH tunnel"
            )
        if params["expose"] and not params["token"]:
            return secrets.token_urlsafe(16)
        return params["token"]

    def destroy_node(self) -> None:
        if self.foxglove is not None:
            self.foxglove.stop()
        self.server.stop()
        super().destroy_node()

    # ------------------------------------------------------------------------------ descriptions
    def on_robot_description(self, message: String) -> None:
        try:
            robot = FreeFloatingRobot.from_urdf_string(message.data, self.params["ee_frame"])
        except ValueError as error:  # the robot drawn and commanded so far stays
            self.refuse_description(f"robot_description rejected: {error}")
            return
        self.robot, self.robot_xml = robot, message.data
        self.state = None
        self.setup_scene()

    def on_target_description(self, message: String) -> None:
        try:
            self.satellite = TargetSatellite.from_urdf_string(
                message.data, grasp_orientation=self.params["grasp_orientation"]
            )
        except ValueError as error:
            self.refuse_description(f"target_description rejected: {error}")
            return
        self.target_xml = message.data
        self.setup_scene()

    def on_rate_limits(self, message: JointState) -> None:
        self.rate_limits = message
        if self.scene is not None:
            self.send_hello()

    def enforced_rate_limits(self) -> list | None:
        """ff_teleop's joint rate limits in this robot's joint order (rad/s; None for a joint without
        one); None until they are known or when they are not this robot's joints (logged)."""
        message, robot = self.rate_limits, self.robot
        if message is None or robot is None:
            return None
        by_name = dict(zip(message.name, message.velocity, strict=False))
        if len(message.name) != len(message.velocity) or set(by_name) != set(robot.joint_names):
            self.reject(
                f"joint_rate_limits rejected: joints {list(message.name)} with {len(message.velocity)} "
                f"limits, expected the limits of {list(robot.joint_names)}"
            )
            return None
        return [
            by_name[name] if math.isfinite(by_name[name]) and by_name[name] > 0 else None
            for name in robot.joint_names
        ]

    def refuse_description(self, reason: str) -> None:
        """A description refused (ff_kinematics.description): logged, and shown on every page."""
        self.reject(reason)
        self.server.update("rejected", {"reason": reason})

    def setup_scene(self) -> None:
        if self.robot is None or self.satellite is None:
            return
        self.scene = SceneModel(self.robot, self.satellite)
        if self.polylines is not None:
            self.scene.set_regions(self.polylines)
        self.send_hello()

    def send_hello(self) -> None:
        """The page's "hello": both URDFs, the joints, their limits and the enforced rate limits."""
        robot = self.robot
        finite = lambda values: [v if math.isfinite(v) else None for v in values.tolist()]  # noqa: E731
        self.server.update(
            "hello",
            {
                "robot_urdf": self.robot_xml,
                "target_urdf": self.target_xml,
                "root_link": LinkTree(robot.model).root,
                "ee_frame": robot.ee_frame,
                "joint_names": list(robot.joint_names),
                "arm_joint_names": list(robot.arm_joint_names),
                "lower": finite(robot.lower),
                "upper": finite(robot.upper),
                "velocity_limits": finite(robot.velocity_limits),
                "rate_limits": self.enforced_rate_limits(),
                "max_linear_speed": self.limits.max_linear_speed,
                "max_angular_speed": self.limits.max_angular_speed,
            },
        )

    def on_regions(self, message: MarkerArray) -> None:
        try:
            self.polylines = region_polylines(
                message, message.markers[0].header.frame_id if message.markers else ""
            )
        except ValueError as error:
            self.reject(f"singular_regions rejected: {error}")
            return
        if self.scene is not None:
            self.scene.set_regions(self.polylines)
        dimensions = [m.color for m in message.markers if m.ns == "singular_regions"]
        self.server.update(
            "regions",
            {
                "frame": message.markers[0].header.frame_id,
                "curves": [np.round(points, 4).ravel().tolist() for points in self.polylines],
                "colours": [[c.r, c.g, c.b] for c in dimensions]
                if len(dimensions) == len(self.polylines)
                else [],
            },
        )

    # ----------------------------------------------------------------------------------- state
    def on_joint_state(self, message: JointState) -> None:
        if self.robot is None:
            return
        try:
            q, qdot = joint_state_to_arrays(message, self.robot.joint_names)
        except ValueError as error:
            self.reject(f"joint_states rejected: {error}")
            return
        self.state = (stamp_seconds(message.header.stamp), q, qdot)
        now = self.get_clock().now().nanoseconds * 1e-9
        if now >= self.scene_due:
            self.scene_due = now + 1.0 / self.params["scene_rate"]
            self.send_scene()

    def flush_scene(self) -> None:
        """The last state, if the rate limit held it back and nothing newer came."""
        if self.state is not None and self.state[0] != getattr(self, "sent_stamp", None):
            self.send_scene()

    def world_pose(self, message: PoseStamped) -> np.ndarray:
        if message.header.frame_id != self.params["world_frame"]:
            raise ValueError(f"frame {message.header.frame_id!r}, expected {self.params['world_frame']!r}")
        return pose_to_array(message)

    def on_base_pose(self, message: PoseStamped) -> None:
        try:
            self.base_poses[stamp_seconds(message.header.stamp)] = self.world_pose(message)
        except ValueError as error:
            self.reject(f"base_pose rejected: {error}")
            return
        while len(self.base_poses) > 20:
            del self.base_poses[next(iter(self.base_poses))]

    def on_manipulability(self, message: Float64) -> None:
        self.manipulability = message.data if math.isfinite(message.data) else None

    def on_target_pose(self, message: PoseStamped) -> None:
        try:
            self.target_pose = self.world_pose(message)
        except ValueError as error:
            self.reject(f"target_pose rejected: {error}")

    def on_desired_pose(self, message: PoseStamped) -> None:
        try:
            self.desired = (self.get_clock().now().nanoseconds * 1e-9, self.world_pose(message))
        except ValueError as error:
            self.reject(f"desired_pose rejected: {error}")

    def on_target_twist(self, message: TwistStamped) -> None:
        try:
            self.target_twist = twist_to_array(message)
        except ValueError as error:
            self.reject(f"target_twist rejected: {error}")

    def send_scene(self) -> None:
        if self.scene is None or not self.base_poses or self.server.client_count == 0:
            return  # nothing to compute for: no page is connected
        stamp, q, qdot = self.state
        base = self.base_poses.get(stamp)
        if base is None:
            base = self.base_poses[next(reversed(self.base_poses))]
        spin = None if self.target_twist is None else self.target_twist[3:]
        try:
            computed = self.scene.compute(q, base, self.target_pose, spin)
        except ValueError as error:
            self.reject(f"scene not computed: {error}")
            return
        # The tracking reference ff_teleop drives the tool to (the grasp pose until it tracks).
        if (desired := self.fresh_desired()) is not None:
            computed["desired_ee"] = desired.tolist()
        self.sent_stamp = stamp
        self.server.update(
            "scene",
            {
                "stamp": stamp,
                "q": q.tolist(),
                "qdot": None if qdot is None else qdot.tolist(),
                "base": base.tolist(),
                "target": None if self.target_pose is None else self.target_pose.tolist(),
                "manipulability": self.manipulability,
                **computed,
            },
        )

    def fresh_desired(self) -> np.ndarray | None:
        """ff_teleop's tracking reference (world), if its last one is at most DESIRED_FRESH s old."""
        if (
            self.desired is None
            or self.get_clock().now().nanoseconds * 1e-9 - self.desired[0] >= DESIRED_FRESH
        ):
            return None
        return self.desired[1]

    def on_predicted_state(self, message: PredictedState) -> None:
        """ff_predictor's predicted present, checked and handed to the page with its scene (the docking
        point, the circle, the regions at the predicted state), at most status_rate times a second."""
        if self.scene is None or self.server.client_count == 0:
            return
        try:
            payload = self.prediction(message)
        except ValueError as error:
            self.reject(f"predicted_state rejected: {error}")
            return
        self.server.update("prediction", payload)

    def prediction(self, message: PredictedState) -> dict:
        """The page's "prediction" from a PredictedState; ValueError with the reason for one out of bounds."""
        if message.header.frame_id != self.params["world_frame"]:
            raise ValueError(f"frame {message.header.frame_id!r}, expected {self.params['world_frame']!r}")
        named = JointState(name=list(message.joint_names), position=list(message.joint_positions))
        q = joint_positions_to_array(named, self.robot.joint_names)
        base, target, ee_arrival = (
            as_pose(name, pose_to_array(pose))
            for name, pose in (
                ("base_pose", message.base_pose),
                ("target_pose", message.target_pose),
                ("ee_pose_at_arrival", message.ee_pose_at_arrival),
            )
        )
        spin = twist_to_array(message.target_twist)[3:]
        for name, delay, low in (
            ("downlink_delay", message.downlink_delay, -MAX_HORIZON),
            ("uplink_delay", message.uplink_delay, 0.0),
        ):
            if not low <= delay <= MAX_HORIZON:  # NaN too
                raise ValueError(f"{name} {delay!r} s is outside [{low:g}, {MAX_HORIZON:g}] s")
        errors = []
        for name, error, bound in (
            ("position_error", message.position_error, float("inf")),
            ("orientation_error", message.orientation_error, math.pi + 1e-9),
        ):
            if not (math.isnan(error) or 0.0 <= error < bound):  # NaN: no prediction checked yet
                raise ValueError(f"{name} {error!r} is not NaN nor in [0, {bound:g})")
            errors.append(None if math.isnan(error) else error)
        if message.mode not in MODES:
            raise ValueError(f"mode {message.mode[:40]!r} is not one of {', '.join(MODES)}")
        if message.status not in STATUS_NAMES.values():
            raise ValueError(f"status {message.status[:40]!r} is not one of ff_teleop's status names")
        computed = self.scene.compute(q, base, target, spin)
        desired = self.fresh_desired()
        if desired is not None and self.target_pose is not None:
            # the tracking reference is fixed to the target: carried with it to the predicted present
            computed["desired_ee"] = carried(desired, self.target_pose, target).tolist()
        return {
            "stamp": stamp_seconds(message.header.stamp),
            "telemetry_stamp": stamp_seconds(message.telemetry_stamp),
            "downlink_delay": message.downlink_delay,
            "uplink_delay": message.uplink_delay,
            "mode": message.mode,
            "status": message.status,
            "q": q.tolist(),
            "base": base.tolist(),
            "target": target.tolist(),
            "ee_at_arrival": ee_arrival.tolist(),
            "position_error": errors[0],
            "orientation_error": errors[1],
            **computed,
        }

    def on_status(self, message: TeleopStatus) -> None:
        self.status = message

    def send_status(self) -> None:
        """The latest status, at status_rate (ff_teleop publishes one per cycle, 100 Hz)."""
        message, self.status = self.status, None
        if message is None or self.server.client_count == 0:
            return
        finite = lambda v: v if math.isfinite(v) else None  # noqa: E731
        self.server.update(
            "status",
            {
                "stamp": stamp_seconds(message.header.stamp),
                "code": message.code,
                "code_name": STATUS_NAMES.get(message.code, str(message.code)),
                "flags": [name for value, name in STATUS_NAMES.items() if message.flags & (1 << value)],
                "text": message.text,
                "mode": MODE_NAMES.get(message.mode, str(message.mode)),
                "manipulability": finite(message.manipulability),
                "min_distance": finite(message.min_distance),
                "scale": finite(message.scale),
                "position_error": finite(message.position_error),
                "orientation_error": finite(message.orientation_error),
                "singular_region_distance": finite(message.singular_region_distance),
                "locked_joints": list(message.locked_joints),
            },
        )

    def on_capture_status(self, message: CaptureStatus) -> None:
        self.capture = message

    def on_contact_wrench(self, message: WrenchStamped) -> None:
        try:
            self.contact_force = float(np.linalg.norm(wrench_to_array(message)[:3]))
        except ValueError as error:
            self.reject(f"contact_wrench rejected: {error}")

    def send_capture(self) -> None:
        """ff_sim's latest capture status and contact force, at status_rate (ff_sim publishes per step)."""
        message, self.capture = self.capture, None
        if message is None or self.server.client_count == 0:
            return
        finite = lambda v: v if math.isfinite(v) else None  # noqa: E731
        bound = lambda v: v if math.isfinite(v) and v > 0 else None  # noqa: E731  (0: not given)
        self.server.update(
            "capture",
            {
                "stamp": stamp_seconds(message.header.stamp),
                "state": message.state,
                "reason": message.reason,
                "in_tolerance": message.in_tolerance,
                "errors": [
                    finite(v)
                    for v in (
                        message.position_error,
                        message.angle_error,
                        message.relative_speed,
                        message.relative_rate,
                    )
                ],
                "tolerances": [
                    bound(v)
                    for v in (
                        message.position_tolerance,
                        message.angle_tolerance,
                        message.speed_tolerance,
                        message.rate_tolerance,
                    )
                ],
                "contact_force": self.contact_force,
                "max_contact_force": bound(message.max_contact_force),
            },
        )

    # -------------------------------------------------------------------------------- commands
    def on_command(self, client: int, command) -> None:
        """From the server thread: twists are published at once (publishing is thread-safe); the rest
        runs in the executor (service and action clients belong to it)."""
        if isinstance(command, Twist):
            message = TwistStamped(twist=array_to_twist((*command.linear, *command.angular)))
            message.header.stamp = self.get_clock().now().to_msg()
            message.header.frame_id = (
                self.params["world_frame"] if command.frame == "world" else command.frame
            )
            self.twist_pub.publish(message)
            return
        self.pending.put((client, command))
        self.wake.trigger()

    def run_pending(self) -> None:
        while not self.pending.empty():
            client, command = self.pending.get()
            if isinstance(command, SetMode):
                self.call(client, "mode", self.mode_client, SetTeleopMode.Request(mode=MODES[command.mode]))
            elif isinstance(command, Pause):
                self.call(client, "pause", self.pause_client, SetBool.Request(data=command.paused))
            elif isinstance(command, Plan):
                self.start_plan(client)
            elif isinstance(command, CancelPlan):
                self.cancel_plan(client)
            elif isinstance(command, ResetToPlan):
                self.reset_to_plan(client)
            elif isinstance(command, Grasp):
                self.call(client, "grasp", self.grasp_client, Trigger.Request())

    def reply(self, client: int, request: str, success: bool, message: str) -> None:
        self.server.send_to(client, "reply", {"request": request, "success": success, "message": message})

    def call(self, client: int, request: str, service_client, payload) -> None:
        if not service_client.service_is_ready():
            self.reply(client, request, False, f"{service_client.srv_name} is not available")
            return
        future = service_client.call_async(payload)
        future.add_done_callback(
            lambda f: (
                self.reply(client, request, bool(f.result().success), f.result().message)
                if f.result() is not None
                else self.reply(client, request, False, f"{service_client.srv_name} failed: {f.exception()}")
            )
        )

    def start_plan(self, client: int) -> None:
        if self.plan_goal is not None:
            self.reply(client, "plan", False, "a plan is already being computed")
            return
        if not self.optimize_client.server_is_ready():
            self.reply(
                client,
                "plan",
                False,
                f"{self.params['planner_node']}/optimize is not available (is ff_planner running?)",
            )
            return
        self.plan_goal = "sending"
        self.server.update(
            "plan_progress", {"running": True, "finished": 0, "total": 0, "best_arc_deg": None}
        )
        future = self.optimize_client.send_goal_async(
            Optimize.Goal(), feedback_callback=self.on_plan_feedback
        )
        future.add_done_callback(lambda f: self.on_plan_accepted(client, f))

    def on_plan_accepted(self, client: int, future) -> None:
        handle = future.result()
        if handle is None or not handle.accepted:
            self.plan_goal = None
            self.server.update(
                "plan_progress", {"running": False, "finished": 0, "total": 0, "best_arc_deg": None}
            )
            self.reply(client, "plan", False, "ff_planner did not accept the goal")
            return
        self.plan_goal = handle
        handle.get_result_async().add_done_callback(lambda f: self.on_plan_result(client, f))

    def on_plan_feedback(self, message) -> None:
        feedback = message.feedback
        self.server.update(
            "plan_progress",
            {
                "running": True,
                "finished": feedback.finished_starts,
                "total": feedback.total_starts,
                "best_arc_deg": feedback.best_arc_deg,
            },
        )

    def on_plan_result(self, client: int, future) -> None:
        self.plan_goal = None
        result = future.result().result
        self.plan_result = result if result.success else self.plan_result
        self.server.update(
            "plan_progress", {"running": False, "finished": 1, "total": 1, "best_arc_deg": result.arc_deg}
        )
        self.server.update(
            "plan_result",
            {
                "success": result.success,
                "message": result.message,
                "joint_names": list(result.joint_names),
                "joint_positions": list(result.joint_positions),
                "base_pose": list(result.base_pose),
                "target_pose": list(result.target_pose),
                "arc_deg": result.arc_deg,
                "stop_reason": result.stop_reason,
                "compute_time": result.compute_time,
                "problem": result.problem,
            },
        )
        self.reply(
            client, "plan", result.success, result.message or f"planned: {result.arc_deg:.1f} deg tracked"
        )

    def cancel_plan(self, client: int) -> None:
        if self.plan_goal is None or isinstance(self.plan_goal, str):
            self.reply(client, "cancel_plan", False, "no plan is being computed")
            return
        self.plan_goal.cancel_goal_async()
        self.reply(client, "cancel_plan", True, "cancelling: the planner returns the best start so far")

    def reset_to_plan(self, client: int) -> None:
        result = self.plan_result
        if result is None:
            self.reply(client, "reset", False, "no plan yet: press Plan first")
            return
        request = ResetSimulation.Request(
            joint_positions=list(result.joint_positions),
            joint_names=list(result.joint_names),
            base_pose=list(result.base_pose),
            target_pose=list(result.target_pose),
            target_angular_velocity=list(result.target_angular_velocity),
        )
        self.call(client, "reset", self.reset_client, request)


def main(args=None) -> None:
    run_node(ConsoleNode, args)


if __name__ == "__main__":
    main(sys.argv)
