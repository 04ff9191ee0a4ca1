"""The harness's hands and eyes on the two hosts: ROS nodes in their own processes, driven by stdin lines.

Roles: ``robot`` (robot host) and ``view`` (operator host) observe and publish ``/faults/<host>_seq``
(std_msgs/UInt64, 100 Hz, reliable, a history deep enough to resend a whole partition): the sequence
numbers the recorders are checked against. ``station`` (operator host) is the scripted operator station:
it only commands, so nothing else competes for its timer.

Observers print one line per message — ``<key> <receive ns> <publish ns> <values...>`` — with the times
from the rmw message info (system clock; both hosts share the machine's clock):

    robot: cmd (joint_velocity_commands), status (code, stamp ns, command_stamp ns, text), twist_rel /
           twist_be (~/twist_cmds by a reliable / best-effort reader: stamp ns, vx), js (stamp ns, q, qdot),
           base (base_pose: stamp ns, x y z qx qy qz qw), target (target_pose: likewise), manip (ff_kinematics' manipulability), seq
    view:  js_rel / js_be (joint_states by a reliable / best-effort reader: stamp ns), seq

Commands (stdin): ``seq N`` starts the sequence numbers once N subscriptions matched, ``seq_end`` stops
them and prints ``sequence_ended <t ns> <count> <all acknowledged>`` once every reliable reader has
acknowledged them (or 30 s passed); ``twist RATE STAMP_OFFSET vx vy vz wx wy wz`` publishes TwistStamped (frame
``world``, stamped now + STAMP_OFFSET s) on ``/ff_teleop/twist_cmds`` at RATE Hz with ``--twist-qos``
(``twist_reliable ...``: from a reliable writer, depth 10, as a third-party station's may be);
``unstamped RATE vx ...`` publishes geometry_msgs/Twist on ``/ff_teleop/twist_cmds_unstamped`` (reliable
writer); ``stop`` stops publishing (the node stays alive, and so do its writers); ``pause true|false``
and ``mode jog|track`` call ff_teleop's services, ``reset q1 ... q7 [target x y z qx qy qz qw wx wy wz]``
ff_sim's (the target's pose and angular velocity too, if given), and print ``response
<name> <sent ns> <received ns> <success> <message>``; ``quit`` (or SIGINT) ends it, printing
``published <t ns> <count>`` (sequence numbers sent).

    python -m faults.probe --role robot|view|station [--twist-qos best_effort|reliable]
"""

import argparse
import queue
import sys
import threading
import time

import rclpy
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray, UInt64
from std_srvs.srv import SetBool

from ff_msgs.msg import TeleopStatus
from ff_msgs.srv import ResetSimulation, SetTeleopMode

SEQ_RATE = 100.0  # Hz
SEQ_QOS = QoSProfile(depth=6000, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
BEST_EFFORT = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)


def ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


# robot host observer (seq: its sequence numbers only); operator host observer; the operator station
ROLES = ("robot", "seq", "view", "station")


class Probe:
    def __init__(self, node, role: str, twist_qos: str):
        self.node = node
        self.out = sys.stdout
        self.lock = threading.Lock()
        self.seq = 0
        self.twist_timer = None
        self.pending = []  # service calls waiting for their server to be discovered
        self.seq_subscribers = None  # sequence numbers start once this many subscriptions matched
        if role != "station":  # the station only commands: nothing else competes for its timer
            host, other = ("robot", "operator") if role in ("robot", "seq") else ("operator", "robot")
            self.seq_pub = node.create_publisher(UInt64, f"/faults/{host}_seq", SEQ_QOS)
            node.create_timer(1.0 / SEQ_RATE, self.publish_seq)
            node.create_subscription(
                UInt64, f"/faults/{other}_seq", self.observer("seq", lambda m: [m.data]), SEQ_QOS
            )
        if role == "robot":
            node.create_subscription(
                Float64MultiArray,
                "/joint_velocity_commands",
                self.observer("cmd", lambda m: list(m.data)),
                100,
            )
            node.create_subscription(
                TeleopStatus,
                "/ff_teleop/status",
                self.observer(
                    "status",
                    lambda m: [
                        m.code,
                        ns(m.header.stamp),
                        ns(m.command_stamp),
                        m.text.replace("\n", " ") or "-",
                    ],
                ),
                100,
            )
            twist_values = lambda m: [ns(m.header.stamp), m.twist.linear.x]  # noqa: E731
            node.create_subscription(
                TwistStamped, "/ff_teleop/twist_cmds", self.observer("twist_rel", twist_values), RELIABLE
            )
            node.create_subscription(
                TwistStamped, "/ff_teleop/twist_cmds", self.observer("twist_be", twist_values), BEST_EFFORT
            )
            node.create_subscription(
                JointState,
                "/joint_states",
                self.observer("js", lambda m: [ns(m.header.stamp), *m.position, *m.velocity]),
                100,
            )
            node.create_subscription(PoseStamped, "/base_pose", self.observer("base", pose_values), 100)
            node.create_subscription(PoseStamped, "/target_pose", self.observer("target", pose_values), 100)
            node.create_subscription(
                Float64, "/ff_kinematics/manipulability", self.observer("manip", lambda m: [m.data]), 100
            )
            self.reset = node.create_client(ResetSimulation, "/ff_sim/reset")
        elif role == "view":
            stamp_of = lambda m: [ns(m.header.stamp)]  # noqa: E731
            node.create_subscription(JointState, "/joint_states", self.observer("js_rel", stamp_of), RELIABLE)
            node.create_subscription(
                JointState, "/joint_states", self.observer("js_be", stamp_of), BEST_EFFORT
            )
        else:
            qos = RELIABLE if twist_qos == "reliable" else BEST_EFFORT
            self.twist_pub = node.create_publisher(TwistStamped, "/ff_teleop/twist_cmds", qos)
            # A reliable writer (as a third-party station's may be) resends its history when a partition heals.
            self.reliable_twist_pub = node.create_publisher(TwistStamped, "/ff_teleop/twist_cmds", RELIABLE)
            self.unstamped_pub = node.create_publisher(Twist, "/ff_teleop/twist_cmds_unstamped", RELIABLE)
            self.pause = node.create_client(SetBool, "/ff_teleop/pause")
            self.mode = node.create_client(SetTeleopMode, "/ff_teleop/set_mode")

    def emit(self, *fields) -> None:
        with self.lock:
            self.out.write(" ".join(str(f) for f in fields) + "\n")
            self.out.flush()

    def observer(self, key, values):
        def on_message(message, info) -> None:
            self.emit(key, info["received_timestamp"], info["source_timestamp"], *values(message))

        return on_message

    def publish_seq(self) -> None:
        if self.seq_subscribers is None or (
            self.seq == 0 and self.seq_pub.get_subscription_count() < self.seq_subscribers
        ):
            return  # not asked yet, or not every recorder matched: what they never could get is no loss
        if self.seq == 0:
            self.emit("sequence_started", time.time_ns())
        self.seq_pub.publish(UInt64(data=self.seq))
        self.seq += 1

    def command(self, line: str) -> bool:
        words = line.split()
        if not words:
            return True
        verb, args = words[0], words[1:]
        if verb == "quit":
            return False
        if verb in ("twist", "twist_reliable", "unstamped", "stop") and self.twist_timer is not None:
            self.node.destroy_timer(self.twist_timer)
            self.twist_timer = None
        if verb in ("twist", "twist_reliable"):
            rate, offset, values = float(args[0]), float(args[1]), [float(v) for v in args[2:8]]
            publisher = self.reliable_twist_pub if verb == "twist_reliable" else self.twist_pub
            self.twist_timer = self.node.create_timer(
                1.0 / rate, lambda: self.send_twist(publisher, offset, values)
            )
        elif verb == "unstamped":
            rate, values = float(args[0]), [float(v) for v in args[1:7]]
            self.twist_timer = self.node.create_timer(
                1.0 / rate, lambda: self.unstamped_pub.publish(twist(values))
            )
        elif verb == "pause":
            self.call("pause", self.pause, SetBool.Request(data=args[0] == "true"))
        elif verb == "seq":
            self.seq_subscribers = int(args[0])
        elif verb == "seq_end":  # stop, and wait until every reliable reader acknowledged every number
            self.seq_subscribers = None
            acked = self.seq_pub.wait_for_all_acked(Duration(seconds=float(args[0]) if args else 30.0))
            self.emit("sequence_ended", time.time_ns(), self.seq, acked)
        elif verb == "reset":  # ff_sim back to the joint positions given, base at the origin
            joints, target = (
                (args[: args.index("target")], args[args.index("target") + 1 :])
                if "target" in args
                else (args, [])
            )
            request = ResetSimulation.Request(
                joint_positions=[float(v) for v in joints], base_pose=[0.0] * 6 + [1.0]
            )
            if target:  # its pose and angular velocity (rad/s, world axes)
                request.target_pose = [float(v) for v in target[:7]]
                request.target_angular_velocity = [float(v) for v in target[7:10]]
            self.call("reset", self.reset, request)
        elif verb == "mode":
            mode = SetTeleopMode.Request.MODE_TRACK if args[0] == "track" else SetTeleopMode.Request.MODE_JOG
            self.call("mode", self.mode, SetTeleopMode.Request(mode=mode))
        elif verb != "stop":
            self.emit("error", f"unknown command {line!r}")
        self.emit("done", time.time_ns(), verb)
        return True

    def send_twist(self, publisher, offset: float, values) -> None:
        message = TwistStamped(twist=twist(values))
        stamp = self.node.get_clock().now().nanoseconds + int(offset * 1e9)
        message.header.stamp.sec, message.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
        message.header.frame_id = "world"
        publisher.publish(message)

    def call(self, name: str, client, request) -> None:
        """Send once the service is known (a request sent before that is lost), print the response."""
        self.pending.append((name, client, request, time.time_ns()))

    def send_pending(self) -> None:
        for call in [c for c in self.pending if c[1].service_is_ready()]:
            self.pending.remove(call)
            name, client, request, sent = call
            client.call_async(request).add_done_callback(
                lambda f, name=name, sent=sent: self.emit(
                    "response", name, sent, time.time_ns(), f.result().success, f.result().message
                )
            )

    def matched(self) -> str:
        """Endpoints matched so far, for the harness to wait on discovery."""
        if hasattr(self, "twist_pub"):
            return f"twist_subscribers {self.twist_pub.get_subscription_count()}"
        return f"seq_subscribers {self.seq_pub.get_subscription_count()}"


def pose_values(message: PoseStamped) -> list:
    p, o = message.pose.position, message.pose.orientation
    return [ns(message.header.stamp), p.x, p.y, p.z, o.x, o.y, o.z, o.w]


def twist(values) -> Twist:
    message = Twist()
    message.linear.x, message.linear.y, message.linear.z = values[:3]
    message.angular.x, message.angular.y, message.angular.z = values[3:]
    return message


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--role", choices=ROLES, required=True)
    parser.add_argument("--twist-qos", choices=("reliable", "best_effort"), default="best_effort")
    args = parser.parse_args()
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node(f"faults_probe_{args.role}")
    probe = Probe(node, args.role, args.twist_qos)
    lines: queue.Queue = queue.Queue()

    def read_stdin() -> None:
        for line in sys.stdin:
            lines.put(line)
        lines.put("quit")

    threading.Thread(target=read_stdin, daemon=True).start()
    # One executor for the whole run: rclpy.spin_once(node) adds the node to the global executor and removes
    # it again at every call, a new wait set for every message observed.
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    probe.emit("ready", time.time_ns(), args.role)
    last_matched, next_check = None, 0.0
    try:
        while True:
            executor.spin_once(timeout_sec=0.005)
            if (now := time.monotonic()) < next_check:
                continue  # the harness's commands, the pending calls and discovery: every 5 ms at most
            next_check = now + 0.005
            probe.send_pending()
            matched = probe.matched()
            if matched != last_matched:
                probe.emit("matched", time.time_ns(), matched)
                last_matched = matched
            try:
                while True:
                    if not probe.command(lines.get_nowait()):
                        return 0
            except queue.Empty:
                pass
    except KeyboardInterrupt:
        return 0
    finally:
        probe.emit("published", time.time_ns(), probe.seq)
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
