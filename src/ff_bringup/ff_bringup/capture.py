"""`ff capture`: the approach and the grasp of the tumbling target in the MuJoCo plant, a scripted operator.

A ROS-free run (the suite's cores, no node; only :func:`write_bag` serialises messages): ff_physics's plant
(the chaser, the capture tool, the target spinning at 4 deg/s about its major axis) and ff_teleop's
controller (ff_teleop.controller: what ff_teleop runs each cycle) tracking the docking frame by (13), the
controller at 100 Hz, the plant recorded at every MuJoCo step (0.002 s). The chaser starts from the
planner's start (``planned``: ff_planner's optimisation of the paper's problem, as `make demo` asks it) or
the demo's hand-picked one (``naive``, ff_bringup.teleop_demo.NAIVE_START), the tool ``standoff`` m back
from the grasp pose along its approach axis. The scripted operator closes that standoff at
``closing_speed`` (a tracking-mode twist along the tool's axis, a correction in the docking frame) and goes
on ``overtravel`` m past the grasp pose (the palm pushed onto the post, as an operator makes sure of the
contact), drifting ``lateral_error`` m to the side (tool x) over the closing when asked; he commands the
grasp at the closing's end, inside the capture tolerance or not (the operator insists: the capture status
says which, and the physics decides), and from the latch (or the miss) on ramps the joint rates down to rest over ``settle`` s
or (``stabilise``, once latched) runs ff_teleop.stabilise's law on the grasped system: the arm to rest and
with ``tecsas_rw`` the wheels absorbing the momentum to bring the bus to rest; the run goes on for
``after`` s after the latch.

    ff capture --start planned|naive --json PATH [--bag DIR] [--closing-speed 0.01] [--standoff 0.1]
        [--lateral-error 0] [--overtravel 0.01] [--after 5] [--settle 2] [--robot tecsas|tecsas_rw]
        [--stabilise]

The JSON (one run): ``start``, ``captured``, ``capture_time_s``, ``first_contact`` {``time_s``,
``relative_speed_mm_s``, ``relative_rate_deg_s``}, ``contact`` {``peak_force_n``, ``impulse_ns``,
``duration_s``} (the impact: from the first contact to the latch, or the run's end without one),
``momentum`` {``linear_before``, ``linear_after``, ``angular_before``, ``angular_after``} (chaser + target,
world axes, about the world origin, N s and N m s, just before the first contact and ``after`` s after the
latch), ``after`` {``base_rate_deg_s``, ``target_rate_deg_s``, ``relative_rate_deg_s``, and
:func:`settled`'s} then, and ``bag``
(the run's rosbag2 MCAP bag: :func:`write_bag`). Bad arguments exit 2 with the reason.
"""

from __future__ import annotations

import dataclasses
import json
import math
import pathlib
import sys

import numpy as np

ROBOTS = ("tecsas", "tecsas_rw")
BUS_AT_REST = 0.01  # deg/s: the bus is at rest below this base rate (stabilise with reaction wheels)
RATE = 100.0  # Hz: ff_sim's and ff_teleop's cycle
DT = 1.0 / RATE


@dataclasses.dataclass(frozen=True)
class Scenario:
    """One scripted approach and grasp."""

    start: str = "planned"
    closing_speed: float = 0.01  # m/s, the operator's closing of the standoff
    standoff: float = 0.1  # m, the tool back from the grasp pose at the start
    lateral_error: float = 0.0  # m, to the side (tool x) of the grasp pose at the end of the closing
    overtravel: float = 0.01  # m, the closing's end past the grasp pose: the tool is pushed onto the post
    after: float = 5.0  # s, run on after the latch (or the miss)
    settle: float = 2.0  # s, the operator's ramp of the joint rates to rest after the latch (or the miss)
    robot: str = "tecsas"  # the chaser: tecsas (no attitude control) or tecsas_rw (reaction wheels)
    stabilise: bool = False  # after the latch, ff_teleop.stabilise's law instead of the ramp

    def __post_init__(self):
        if self.start not in ("planned", "naive"):
            raise ValueError(f"start must be planned or naive, not {self.start!r}")
        if self.robot not in ROBOTS:
            raise ValueError(f"robot must be one of {', '.join(ROBOTS)}, not {self.robot!r}")
        for name in ("closing_speed", "standoff", "overtravel", "after", "settle"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a finite positive number, got {value!r}")
        if not math.isfinite(self.lateral_error):
            raise ValueError(f"lateral_error must be finite, got {self.lateral_error!r}")


def start_configuration(start: str) -> tuple[np.ndarray, np.ndarray]:
    """(q0, base pose) of the planned or the naive start, as `make demo` chooses them."""
    from ff_bringup.teleop_demo import IDENTITY_POSE, NAIVE_START

    if start == "naive":
        return np.array(NAIVE_START), np.array(IDENTITY_POSE)
    from ff_planner.planner import optimize
    from ff_planner.problem import PlanningProblem

    answer = optimize(PlanningProblem())
    return np.asarray(answer.best.q, dtype=float), np.asarray(answer.base_pose, dtype=float)


def run(scenario: Scenario, q0=None, base_pose=None) -> tuple[dict, Series, object]:
    """The run's JSON summary (``bag`` None: :func:`write_bag` writes it), its time series and the plant at
    the end (an ff_physics.MujocoSimulation). ``q0``, ``base_pose``: the start (default the scenario's)."""
    from ff_bringup.teleop_demo import start_state
    from ff_kinematics import FreeFloatingRobot, TargetSatellite, TumblingTarget
    from ff_kinematics.grasp import grasped_at
    from ff_physics import CaptureState, MujocoSimulation
    from ff_physics.plant import TIMESTEP
    from ff_teleop.controller import Controller, ControllerConfig, Mode
    from ff_teleop.resolver import Resolver, ResolverConfig
    from ff_teleop.stabilise import stabilise

    robot, satellite = FreeFloatingRobot.reference(scenario.robot), TargetSatellite.reference()
    if q0 is None:
        q0, base_pose = start_configuration(scenario.start)
    q0 = np.concatenate((q0, np.zeros(robot.n - len(q0))))  # the wheels (if any) at rest, at 0
    target_pose, spin = start_state(robot, satellite, q0, base_pose, scenario.standoff)
    plant = MujocoSimulation(robot, TumblingTarget(satellite, target_pose, spin), q0, base_pose)
    controller = Controller(Resolver(robot, ResolverConfig(), satellite), ControllerConfig())
    closing_time = (scenario.standoff + scenario.overtravel) / scenario.closing_speed
    operator = np.array([scenario.lateral_error / closing_time, 0.0, scenario.closing_speed, 0, 0, 0])
    substeps = max(1, round(DT / TIMESTEP))
    series = Series(robot.joint_names)
    before, commanded_at, ended_at, impact, rates = None, None, None, None, np.zeros(robot.n)
    grasped, law = None, None
    while True:
        now = plant.time
        status = plant.capture_status()
        if status.state is CaptureState.CAPTURED or (
            commanded_at is not None and status.state is not CaptureState.CLOSING
        ):
            ended_at = now if ended_at is None else ended_at
            if now >= ended_at + scenario.after - 1e-9:
                break
            if scenario.stabilise and status.state is CaptureState.CAPTURED:
                state = plant.state
                if grasped is None:  # what ff_teleop switches to when ff_sim says captured
                    grasped = grasped_at(robot, satellite, state.q, state.base_pose, plant.target.pose())
                law = stabilise(grasped, state.q, state.base_pose, state.joint_rates, state.base_twist, DT)
                plant.command(law.joint_rates)
            else:  # latched (or missed): the operator brings the joints to rest over ``settle`` s
                plant.command(rates * max(0.0, 1.0 - (now - ended_at) / scenario.settle))
        else:
            controller.update_joint_positions(plant.state.q, now)
            controller.update_base_pose(plant.state.base_pose, now)
            controller.update_target(plant.target.pose(), plant.target.twist())
            if controller.mode is not Mode.TRACK:
                controller.set_mode(Mode.TRACK)
            closing = now < closing_time
            controller.update_command(operator if closing else np.zeros(6), "ee", now)
            rates = np.asarray(controller.step(now).joint_rates, dtype=float)
            plant.command(rates)
            if commanded_at is None and not closing:
                plant.command_grasp()  # whatever the tolerance: the operator insists (the status says)
                commanded_at = now
        for _ in range(substeps):
            if plant.contact_record.first_time is None:
                before = plant.total_momentum()  # the last one before the first contact
            latched = plant.latch_time is not None
            plant.step(TIMESTEP)
            if not latched and plant.latch_time is not None:
                impact = dataclasses.replace(plant.contact_record)  # the contact up to the latch
            series.add(plant)
    record = impact or plant.contact_record
    first, final = record.first_time, plant.capture_status()
    after_momentum = plant.total_momentum()
    base_rate, target_rate = plant.state.base_twist[3:], plant.target.angular_velocity
    captured = final.state is CaptureState.CAPTURED
    series.reason, series.grasp_commanded_s, series.latch_s = final.reason, commanded_at, plant.latch_time
    summary = {
        "start": scenario.start,
        "captured": captured,
        "capture_time_s": plant.latch_time if captured else None,
        "first_contact": {
            "time_s": first,
            "relative_speed_mm_s": None if first is None else 1e3 * record.first_speed,
            "relative_rate_deg_s": None if first is None else math.degrees(record.first_rate),
        },
        "contact": {
            "peak_force_n": record.peak_force,
            "impulse_ns": record.impulse,
            "duration_s": record.duration,
        },
        "momentum": {
            "linear_before": None if before is None else before[0].tolist(),
            "linear_after": after_momentum[0].tolist(),
            "angular_before": None if before is None else before[1].tolist(),
            "angular_after": after_momentum[1].tolist(),
        },
        "after": {
            "base_rate_deg_s": math.degrees(float(np.linalg.norm(base_rate))),
            "target_rate_deg_s": math.degrees(float(np.linalg.norm(target_rate))),
            "relative_rate_deg_s": math.degrees(float(np.linalg.norm(target_rate - base_rate))),
            **settled(plant, series, law),
        },
        "bag": None,
    }
    return summary, series, plant


def settled(plant, series: Series, law) -> dict:
    """The ``after`` block's fields on what the grasped system settles to: ``law`` (``stabilise`` or
    ``ramp``), ``rigid_rate_deg_s`` (I^-1 h from MuJoCo's state: the rate chaser + target turn at as one
    body, the wheels locked; with tecsas and the joints at rest, the common rate), ``rate_gap_deg_s`` (the
    base's rate's distance from it), ``bus_rest_time_s`` (s after the latch from which the base rate stays
    below :data:`BUS_AT_REST`; None: not by the run's end), and with reaction wheels ``wheel_speed_rad_s``
    (at the end), ``wheel_speed_limit_rad_s``, and, under the stabilise law, ``wheel_speed_needed_rad_s``
    (to hold the bus at rest), ``wheel_speed_ratio`` (needed over limit, the largest: above 1 the wheels
    cannot hold it) and ``bus_rate_left_deg_s`` (what they leave with the arm at rest)."""
    rigid = plant.rigid_rate()
    fields = {
        "law": "stabilise" if law is not None else "ramp",
        "rigid_rate_deg_s": math.degrees(float(np.linalg.norm(rigid))),
        "rate_gap_deg_s": math.degrees(float(np.linalg.norm(plant.state.base_twist[3:] - rigid))),
        "bus_rest_time_s": None,
    }
    if plant.latch_time is not None:
        time, rate = np.asarray(series.time), np.degrees(np.asarray(series.base_rate))
        moving = np.flatnonzero((time >= plant.latch_time) & (rate >= BUS_AT_REST))
        start = np.flatnonzero(time >= plant.latch_time)[0] if len(moving) == 0 else moving[-1] + 1
        if start < len(time):
            fields["bus_rest_time_s"] = float(time[start] - plant.latch_time)
    wheels = len(plant.robot.wheel_joint_names)
    if wheels:
        fields["wheel_speed_rad_s"] = plant.state.joint_rates[-wheels:].tolist()
        fields["wheel_speed_limit_rad_s"] = plant.robot.velocity_limits[-wheels:].tolist()
        if law is not None:
            fields["wheel_speed_needed_rad_s"] = law.wheel_rates_at_rest.tolist()
            fields["wheel_speed_ratio"] = law.wheel_speed_ratio
            fields["bus_rate_left_deg_s"] = math.degrees(float(np.linalg.norm(law.bus_rate_left)))
    return fields


@dataclasses.dataclass
class Series:
    """A run's history at every MuJoCo step: time, joint states, the tool's contact wrench (world axes,
    torque about ee), the capture status (ff_physics.capture.CaptureStatus, judged by ``tolerance``), the
    relative speed, the base's angular rate."""

    joint_names: tuple[str, ...]
    time: list = dataclasses.field(default_factory=list)
    q: list = dataclasses.field(default_factory=list)
    dq: list = dataclasses.field(default_factory=list)
    wrench: list = dataclasses.field(default_factory=list)
    status: list = dataclasses.field(default_factory=list)
    tolerance: object = None  # the plant's ff_physics.capture.CaptureTolerance
    relative_speed: list = dataclasses.field(default_factory=list)
    base_rate: list = dataclasses.field(default_factory=list)
    reason: str = ""
    grasp_commanded_s: float | None = None
    latch_s: float | None = None

    def add(self, plant) -> None:
        status = plant.capture_status()
        state = plant.state
        self.time.append(plant.time)
        self.q.append(state.q.copy())
        self.dq.append(state.joint_rates.copy())
        self.wrench.append(plant.contact_wrench())
        self.status.append(status)
        self.tolerance = plant.tolerance
        self.relative_speed.append(status.relative_speed_m_s)
        self.base_rate.append(float(np.linalg.norm(state.base_twist[3:])))

    def force(self) -> np.ndarray:
        """N: the contact force's norm at each sample."""
        return np.linalg.norm(np.asarray(self.wrench)[:, :3], axis=1)


CONTACT_TOPIC = "/ff_sim/contact_wrench"
STATE_TOPIC = "/ff_sim/capture_state"
JOINT_TOPIC = "/joint_states"


def write_bag(series: Series, directory: pathlib.Path) -> None:
    """A rosbag2 (MCAP) bag of the run, written by ff_bag's writer, stamped on the plant's clock (t = 0 at
    the epoch): ``/joint_states`` (sensor_msgs/JointState) at 100 Hz, ``/ff_sim/contact_wrench``
    (geometry_msgs/WrenchStamped, frame ``world``) and ``/ff_sim/capture_state`` (ff_msgs/CaptureStatus, the
    message ff_sim publishes on ``ff_sim/capture_status``, with the plant's tolerance) at every MuJoCo step."""
    from builtin_interfaces.msg import Time
    from geometry_msgs.msg import WrenchStamped
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from ff_bag.qos import QosProfile
    from ff_bag.schema import type_description_hash
    from ff_bag.writer import BagWriter
    from ff_msgs_py.convert import capture_status_message

    types = {JOINT_TOPIC: "sensor_msgs/msg/JointState", CONTACT_TOPIC: "geometry_msgs/msg/WrenchStamped",
             STATE_TOPIC: "ff_msgs/msg/CaptureStatus"}  # fmt: skip
    every = max(1, round(DT / (series.time[1] - series.time[0]))) if len(series.time) > 1 else 1
    with BagWriter(directory) as writer:
        channels = {
            topic: writer.add_topic(topic, kind, [QosProfile(depth=10)], type_description_hash(kind))
            for topic, kind in types.items()
        }
        for k, t in enumerate(series.time):
            stamp_ns = round(t * 1e9)
            stamp = Time(sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9)
            wrench = WrenchStamped()
            wrench.header.stamp, wrench.header.frame_id = stamp, "world"
            f, tau = series.wrench[k][:3], series.wrench[k][3:]
            wrench.wrench.force.x, wrench.wrench.force.y, wrench.wrench.force.z = map(float, f)
            wrench.wrench.torque.x, wrench.wrench.torque.y, wrench.wrench.torque.z = map(float, tau)
            writer.write(channels[CONTACT_TOPIC], stamp_ns, stamp_ns, serialize_message(wrench))
            status = capture_status_message(series.status[k], series.tolerance)
            status.header.stamp = stamp
            writer.write(channels[STATE_TOPIC], stamp_ns, stamp_ns, serialize_message(status))
            if k % every == 0:
                joints = JointState(name=list(series.joint_names))
                joints.header.stamp = stamp
                joints.position, joints.velocity = series.q[k].tolist(), series.dq[k].tolist()
                writer.write(channels[JOINT_TOPIC], stamp_ns, stamp_ns, serialize_message(joints))


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "capture",
        help="the approach and the grasp in the MuJoCo plant, a scripted operator (docs/capture.md)",
        description=__doc__.split("\n\n")[0],
    )
    parser.add_argument("--start", choices=("planned", "naive"), required=True)
    parser.add_argument("--json", type=pathlib.Path, required=True, help="write the run's summary there")
    parser.add_argument("--bag", type=pathlib.Path, help="the run's bag directory (default: PATH's, .bag)")
    parser.add_argument("--closing-speed", type=float, default=Scenario.closing_speed, help="m/s")
    parser.add_argument("--standoff", type=float, default=Scenario.standoff, help="m")
    parser.add_argument("--lateral-error", type=float, default=Scenario.lateral_error, help="m")
    parser.add_argument("--overtravel", type=float, default=Scenario.overtravel, help="m past the grasp pose")
    parser.add_argument("--after", type=float, default=Scenario.after, help="s after the latch")
    parser.add_argument("--settle", type=float, default=Scenario.settle, help="s to bring the joints to rest")
    parser.add_argument("--robot", choices=ROBOTS, default=Scenario.robot, help="the chaser")
    parser.add_argument(
        "--stabilise", action="store_true", help="after the latch, ff_teleop's stabilise law (not the ramp)"
    )
    parser.set_defaults(func=main)


def main(args) -> int:
    bag = args.bag or args.json.with_suffix(".bag")
    try:
        scenario = Scenario(
            args.start, args.closing_speed, args.standoff, args.lateral_error, args.overtravel, args.after,
            args.settle, args.robot, args.stabilise,
        )  # fmt: skip
        if bag.exists():
            raise ValueError(f"the bag {bag} exists already: give another --bag or remove it")
        if not args.json.parent.is_dir():
            raise ValueError(f"no directory {args.json.parent} for --json")
    except ValueError as error:
        print(f"ff capture: {error}", file=sys.stderr)
        return 2
    summary, series, _ = run(scenario)
    write_bag(series, bag)
    summary["bag"] = str(bag)
    text = json.dumps(summary, indent=1)
    args.json.write_text(text + "\n")
    print(text)
    print(series.reason, file=sys.stderr)
    return 0
