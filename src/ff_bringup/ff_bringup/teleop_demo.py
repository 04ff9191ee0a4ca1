"""`make demo`: the grasp approach of section 5.2 run by the whole suite, recorded, summarised and plotted.

First the planner (ff_planner's node, asked through `ff optimize`) gives the optimal initial
configuration of section 5 and the chaser's pose for it; then the approach runs twice, from that
planned start and from a naive one. In each, ff_sim carries `tecsas` with the target spinning at
4 deg/s from the instant ff_teleop tracks (track_start: before, the target is held at rest, so tracking begins
where the plan assumed); the end-effector starts on the docking point (which moves on a 0.4 m circle), oriented
as it must be relative to the target, as in the planner's problem (or ``standoff`` m off it). ff_teleop tracks
the docking frame by (13) while the scripted operator station holds the end-effector there (or closes the
standoff) with the reaction delay, gain and tremor of a human. After ``duration`` s everything stops, the bag is
read back and the summary printed, every row over the tracked span (ff_planner.tracked: from the start of
tracking to the first constraint of Figure 3 exceeded, or the run's end, as the planner counts): arc tracked,
the ee's distance to the docking point when tracking began, tracking error (RMS, max), minimum manipulability,
maximum joint rate, minimum distance between the satellites, the closest approach to a singular region
of section 4 (computed once before the runs, given to ff_kinematics and ff_teleop; ff_teleop's status carries the
distance), base
attitude change, and why tracking stopped if it did. Plots go next to the bag as ``<bag>.png``.

    python -m ff_bringup.teleop_demo [--bag-root bags] [--duration 60] [--standoff 0] [--no-planner]
        [--urdf robot.urdf --ee-frame tool0] [--naive-start q1,...,qn] [--json summary.json]
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import math
import os
import pathlib
import subprocess
import sys

import numpy as np
import pinocchio as pin

from ff_kinematics import FreeFloatingRobot, TargetSatellite
from ff_kinematics.simulation import PLANTS
from ff_kinematics.sources import RobotSource
from ff_planner.cost import TrackingCost, start_near_middle
from ff_planner.problem import PlanningProblem
from ff_planner.tracked import TrackedSpan, tracked_span
from ff_teleop.resolver import Status

# A start chosen by hand (a coarse random search for a configuration that tracks at all): the tool on the
# docking point, pointing into the target, the base at the world origin.
NAIVE_START = (0.392, -0.475, -0.45, 1.43, -1.133, 0.497, -1.728)
IDENTITY_POSE = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)
SPIN_RATE = math.radians(4.0)


def tool_in_target(satellite: TargetSatellite, standoff: float) -> pin.SE3:
    """The end-effector relative to the target: the target model's grasp pose, backed off ``standoff`` m
    along the tool's approach axis z (which points into the target)."""
    return satellite.grasp_placement * pin.SE3(np.eye(3), np.array([0.0, 0.0, -standoff]))


def start_state(robot, satellite, q0, base_pose, standoff: float, spin_rate: float = SPIN_RATE):
    """Target pose and world angular velocity that put the docking frame ``standoff`` m from the ee at q0,
    spinning about the target's z axis (its major principal axis)."""
    ee = pin.XYZQUATToSE3(robot.ee_pose(np.asarray(q0, dtype=float), np.asarray(base_pose, dtype=float)))
    target = ee * tool_in_target(satellite, standoff).inverse()
    return pin.SE3ToXYZQUAT(target), target.rotation @ np.array([0.0, 0.0, spin_rate])


@dataclasses.dataclass(frozen=True)
class Constraints:
    """The constraints of Figure 3 a run is judged by: the planner's problem's (ff_planner.tracked)."""

    lower: np.ndarray  # rad, joint limits
    upper: np.ndarray
    min_distance: float  # m, chaser-target
    min_manipulability: float

    @classmethod
    def of(cls, problem: PlanningProblem) -> Constraints:
        return cls(problem.lower, problem.upper, problem.min_distance, problem.min_manipulability)


# Statuses of cycles in which no tracking step ran (no command yet or any more, paused): not samples.
NOT_RESOLVED = (Status.COMMAND_STALE.value, Status.PAUSED.value)
REFUSED = (Status.HALT_FOR_SINGULARITY.value, Status.INVALID_COMMAND.value)


@dataclasses.dataclass
class RunSeries:
    """Signals of a recorded approach, on the time of the teleop status (s from the first)."""

    time: np.ndarray
    code: np.ndarray
    text: list[str]
    scale: np.ndarray  # ff_teleop's rate-limit scale (1: none; < 1: the rates were 1/scale times the limit)
    position_error: np.ndarray  # m, ff_teleop's tracking error to its reference
    orientation_error: np.ndarray  # rad
    manipulability: np.ndarray
    min_distance: np.ndarray
    singular_region_distance: np.ndarray  # m, NaN until ff_teleop has the regions
    state_time: np.ndarray
    joint_positions: np.ndarray  # (K, n) rad
    docking_distance: np.ndarray  # m, ee to docking point, from the simulator's own poses
    max_joint_rate: np.ndarray  # rad/s
    base_attitude: np.ndarray  # (K, 4) quaternion x y z w of the base
    target_angle: np.ndarray  # rad, the target's rotation since the start, accumulated
    motion_start: float  # s: when the target began to turn (tracking began), -inf: turning from the start

    def span(self, constraints: Constraints) -> tuple[TrackedSpan, np.ndarray]:
        """The run's tracked span by the one definition (ff_planner.tracked), over its samples: the statuses
        of the tracking steps that ran from the instant the target began to turn (that instant first); and
        those samples' status indices (-1: the instant the target began to turn, when no status fell on it)."""
        samples = np.flatnonzero((self.time >= self.motion_start) & ~np.isin(self.code, NOT_RESOLVED))
        if samples.size == 0:
            raise RuntimeError("the run recorded no tracking step after the target began to turn")
        time = self.time[samples]
        # The newest joint state at each status (ff_sim stops a joint on its limit: margin 0, not below).
        latest = np.clip(np.searchsorted(self.state_time, time, side="right") - 1, 0, None)
        q = self.joint_positions[latest]
        scale = self.scale[samples]
        margins = np.column_stack([
            np.minimum(q - constraints.lower, constraints.upper - q).min(axis=1),
            np.where(scale < 1.0, 1.0 - 1.0 / np.maximum(scale, 1e-12), np.inf),  # unscaled: inside
            self.min_distance[samples] - constraints.min_distance,
            self.manipulability[samples] - constraints.min_manipulability,
        ])  # fmt: skip
        refused = np.isin(self.code[samples], REFUSED)
        if math.isfinite(self.motion_start) and self.motion_start < time[0]:
            # The span starts when the target does, also when the first step after it came late (a stale
            # cycle is no sample: it neither tracks nor exceeds a constraint).
            time = np.concatenate(([self.motion_start], time))
            margins = np.vstack((np.full(margins.shape[1], np.inf), margins))
            refused = np.concatenate(([False], refused))
            samples = np.concatenate(([-1], samples))
        turned = np.interp(time, self.state_time, self.target_angle)
        return tracked_span(time, turned, margins, refused), samples

    def summary(self, constraints: Constraints) -> dict:
        """The run's figures, every one over its tracked span (:meth:`span`): from the instant the target
        began to turn (tracking began) to the first constraint exceeded, or to the run's last tracking step."""
        span, samples = self.span(constraints)
        window = samples[: span.end]
        window = window[window >= 0]  # the statuses inside
        if window.size == 0:
            raise RuntimeError("the run tracked no step before it stopped")
        inside = (self.state_time >= span.start_time) & (self.state_time <= span.stop_time)
        at = lambda series, t: float(np.interp(t, self.state_time, series))  # noqa: E731
        first = int(np.searchsorted(self.state_time, span.start_time))
        attitude = self.base_attitude[inside]
        turned_base = 2.0 * np.arccos(
            np.clip(np.abs(attitude @ self.base_attitude[min(first, len(self.base_attitude) - 1)]), 0.0, 1.0)
        )
        region_distances = self.singular_region_distance[window]
        region_distances = region_distances[~np.isnan(region_distances)]
        if span.stop_reason is None:
            why = "did not stop (run ended)"
        else:
            why = f"{span.stop_reason.value}: {self.text[samples[min(span.end, samples.size - 1)]]}"
        return {
            "tracking began at (s)": span.start_time,
            "ee to docking point then (mm)": 1e3 * at(self.docking_distance, span.start_time),
            "arc tracked (deg)": span.arc_deg,
            "tracked for (s)": span.duration,
            "stopped because": why,
            "position error RMS (mm)": 1e3 * float(np.sqrt(np.mean(self.position_error[window] ** 2))),
            "position error max (mm)": 1e3 * float(self.position_error[window].max()),
            "orientation error RMS (mrad)": 1e3
            * float(np.sqrt(np.mean(self.orientation_error[window] ** 2))),
            "orientation error max (mrad)": 1e3 * float(self.orientation_error[window].max()),
            "max ee to docking point (mm)": 1e3 * float(self.docking_distance[inside].max(initial=0.0)),
            "ee to docking point at the end (mm)": 1e3 * at(self.docking_distance, span.stop_time),
            "min manipulability": float(self.manipulability[window].min()),
            "max joint rate (deg/s)": math.degrees(float(self.max_joint_rate[inside].max(initial=0.0))),
            "min chaser-target distance (m)": float(self.min_distance[window].min()),
            "min distance to a singular region (m)": float(region_distances.min())
            if region_distances.size
            else math.nan,
            "base attitude change (deg)": math.degrees(float(turned_base.max(initial=0.0))),
        }


def read_run(bag_dir: pathlib.Path, robot: FreeFloatingRobot, satellite: TargetSatellite) -> RunSeries:
    from ff_bag.messages import decoded_messages
    from ff_msgs_py.convert import joint_state_to_arrays, pose_to_array, twist_to_array

    statuses, joint_states, base_poses, target_poses, spinning = [], {}, {}, {}, []
    topics = ["/ff_teleop/status", "/joint_states", "/base_pose", "/target_pose", "/target_twist"]
    for topic, _, message in decoded_messages(bag_dir, topics):
        stamp = message.header.stamp.sec * 10**9 + message.header.stamp.nanosec
        if topic == "/ff_teleop/status":
            statuses.append((stamp, message))
        elif topic == "/joint_states":
            joint_states[stamp] = joint_state_to_arrays(message, robot.joint_names)
        elif topic == "/target_twist":
            if np.linalg.norm(twist_to_array(message)[3:]) > 0.0:
                spinning.append(stamp)
        else:
            (base_poses if topic == "/base_pose" else target_poses)[stamp] = pose_to_array(message)
    stamps = sorted(set(joint_states) & set(base_poses) & set(target_poses))
    if not statuses or not stamps:
        raise RuntimeError(f"{bag_dir}: the run recorded no teleop status or no simulator state")
    t0 = statuses[0][0]
    docking_of_tool = tool_in_target(satellite, 0.0)
    previous_target = pin.XYZQUATToSE3(target_poses[stamps[0]]).rotation
    target_angle = 0.0  # accumulated step by step, so that it goes on past half a turn
    rows, positions, attitudes = [], [], []
    for stamp in stamps:
        (q, qdot), base, target = joint_states[stamp], base_poses[stamp], target_poses[stamp]
        ee = pin.XYZQUATToSE3(robot.ee_pose(q, base))
        target_placement = pin.XYZQUATToSE3(target)
        docking = target_placement * docking_of_tool
        target_angle += np.linalg.norm(pin.log3(previous_target.T @ target_placement.rotation))
        previous_target = target_placement.rotation
        rows.append((
            (stamp - t0) * 1e-9,
            np.linalg.norm(ee.translation - docking.translation),
            np.abs(qdot).max() if qdot is not None else 0.0,
            target_angle,
        ))  # fmt: skip
        positions.append(q)
        attitudes.append(base[3:])
    state = np.array(rows)
    return RunSeries(
        time=np.array([(stamp - t0) * 1e-9 for stamp, _ in statuses]),
        code=np.array([m.code for _, m in statuses]),
        text=[m.text for _, m in statuses],
        scale=np.array([m.scale for _, m in statuses]),
        position_error=np.array([m.position_error for _, m in statuses]),
        orientation_error=np.array([m.orientation_error for _, m in statuses]),
        manipulability=np.array([m.manipulability for _, m in statuses]),
        min_distance=np.array([m.min_distance for _, m in statuses]),
        singular_region_distance=np.array([m.singular_region_distance for _, m in statuses]),
        state_time=state[:, 0],
        joint_positions=np.array(positions),
        docking_distance=state[:, 1],
        max_joint_rate=state[:, 2],
        base_attitude=np.array(attitudes),
        target_angle=state[:, 3],
        motion_start=(min(spinning) - t0) * 1e-9 if spinning else -math.inf,
    )


def plot(series: RunSeries, span: TrackedSpan, path: pathlib.Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    attitude = series.base_attitude
    base_change = 2.0 * np.arccos(np.clip(np.abs(attitude @ attitude[0]), 0.0, 1.0))
    figure, axes = plt.subplots(3, 2, figsize=(12, 9), sharex=True)
    panels = [
        (axes[0, 0], series.time, 1e3 * series.position_error, "tracking position error (mm)"),
        (axes[0, 1], series.time, 1e3 * series.orientation_error, "tracking orientation error (mrad)"),
        (axes[1, 0], series.time, series.manipulability, "manipulability (5)"),
        (axes[1, 1], series.state_time, np.degrees(series.max_joint_rate), "max joint rate (deg/s)"),
        (axes[2, 0], series.time, series.min_distance, "chaser-target distance (m)"),
        (
            axes[2, 1],
            series.state_time,
            np.degrees(base_change),
            "base attitude change (deg)",
        ),
    ]
    for axis, x, y, label in panels:
        axis.plot(x, y)
        axis.set_ylabel(label)
        axis.grid(True, alpha=0.3)
    axes[1, 1].axhline(5.0, color="r", linestyle="--", linewidth=0.8)
    axes[2, 0].axhline(0.5, color="r", linestyle="--", linewidth=0.8)
    axes[0, 0].plot(series.state_time, 1e3 * series.docking_distance, label="ee to docking point", alpha=0.6)
    axes[0, 0].legend()
    for axis in axes.flat:
        axis.axvspan(span.start_time, span.stop_time, color="g", alpha=0.08)
    for axis in axes[2]:
        axis.set_xlabel("time (s), shaded: the tracked span")
    figure.suptitle(title)
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    plt.close(figure)


def ask_planner(source: RobotSource, timeout: float = 300.0) -> dict:
    """The planner's answer for the paper's problem and ``source``'s robot: ff_planner's node in its own
    process, asked by `ff optimize`."""
    from ament_index_python.packages import get_package_prefix

    node = pathlib.Path(get_package_prefix("ff_planner"), "lib", "ff_planner", "planner_node")
    planner = subprocess.Popen(
        [str(node), "--ros-args", *robot_arguments(source)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        asked = subprocess.run(
            [sys.executable, "-m", "ff_bringup.cli", "optimize", "--json", "--no-progress", "--plots", "",
             "--timeout", str(timeout)],
            capture_output=True, text=True, timeout=timeout + 60.0, env={**os.environ, "PYTHONUNBUFFERED": "1"},
        )  # fmt: skip
    finally:
        planner.send_signal(subprocess.signal.SIGINT)
        planner.wait(30)
    if asked.returncode != 0:
        raise RuntimeError(f"ff optimize failed: {asked.stderr.strip() or asked.stdout.strip()}")
    answer = json.loads(asked.stdout.strip().splitlines()[-1])
    if not answer.get("success"):
        raise RuntimeError(f"the planner found no start: {answer.get('message')}")
    return answer


def robot_arguments(source: RobotSource) -> list[str]:
    """``--ros-args`` giving a node ``source``'s robot."""
    urdf_path = source.urdf_path or '""'  # an empty string, as YAML reads the value
    return ["-p", f"urdf_path:={urdf_path}", "-p", f"ee_frame:={source.ee_frame}"]


def write_regions(path: pathlib.Path, source: RobotSource) -> None:
    """Section 4's singular regions of the robot, written by the library's entry point (`ff regions --json`,
    through the regions cache): computed once for both runs, so that ff_kinematics and ff_teleop have
    them from the start instead of computing them during a run."""
    robot = (
        ["--urdf", source.urdf_path, "--ee-frame", source.ee_frame]
        if source.urdf_path
        else ["--robot", source.robot]
    )
    command = [*robot, "--cache", "--json", str(path)]
    written = subprocess.run(
        [sys.executable, "-m", "ff_kinematics.singular_regions", *command],
        capture_output=True,
        text=True,
    )
    if written.returncode != 0:
        raise RuntimeError(f"ff regions failed: {written.stderr.strip() or written.stdout.strip()}")


def run_approach(
    bag_dir: pathlib.Path,
    source: RobotSource,
    q0,
    base_pose,
    duration: float,
    standoff: float,
    regions_file: pathlib.Path | None,
    plant: str = "kinematic",
) -> RunSeries:
    """Launch the suite for one approach of ``source``'s robot from (q0, base_pose), record it to
    ``bag_dir``, and read it back."""
    from ament_index_python.packages import get_package_share_directory

    from ff_bringup.launch import Launcher, load_description

    robot, satellite = source.load(), TargetSatellite.reference()
    base_pose = np.asarray(base_pose, dtype=float)
    target_pose, spin = start_state(robot, satellite, q0, base_pose, standoff)
    description = pathlib.Path(get_package_share_directory("ff_bringup"), "launch", "teleop_demo.yaml")
    arguments = {
        "bag_dir": str(bag_dir),
        "duration": str(duration),
        "q0": str([float(v) for v in q0]),
        "base_pose": str(base_pose.tolist()),
        "target_pose": str(target_pose.tolist()),
        "target_angular_velocity": str(spin.tolist()),
        "singular_regions_file": str(regions_file or ""),
        "urdf_path": source.urdf_path,
        "ee_frame": source.ee_frame,
        "plant": plant,
    }
    exit_code = Launcher(load_description(str(description), arguments)).run(duration=duration + 60.0)
    if exit_code != 0:
        raise RuntimeError(f"the launch failed (exit code {exit_code})")
    return read_run(bag_dir, robot, satellite)


def print_summaries(summaries: dict[str, dict]) -> None:
    names = list(summaries)
    keys = list(next(iter(summaries.values())))
    width = max(len(k) for k in keys)
    print("\n" + " " * width + "".join(f"  {name:>24}" for name in names))
    for key in keys:
        cells = []
        for name in names:
            value = summaries[name][key]
            cells.append(f"  {value:>24.4g}" if isinstance(value, float) else f"  {str(value)[:60]:>24}")
        print(f"{key:<{width}}" + "".join(cells))
    for name in names:
        print(f"{name}: stopped because: {summaries[name]['stopped because']}")


def naive_start(problem: PlanningProblem, given: str) -> tuple[list[float] | None, str]:
    """The naive start's joint positions and where they come from: ``given`` (comma-separated rad), the
    hand-picked one on tecsas, else the feasible configuration nearest the middle of the joint ranges; None
    (and why) when there is none."""
    robot = problem.chaser
    if given:
        naive = [float(v) for v in given.split(",")]
        if len(naive) != robot.n:
            raise RuntimeError(f"--naive-start has {len(naive)} values, {robot.name} has {robot.n} joints")
        return naive, "given"
    if robot.name == "tecsas" and robot.n == len(NAIVE_START):
        return list(NAIVE_START), "hand-picked"
    q = start_near_middle(TrackingCost(problem))
    if q is None:
        return None, (
            "no configuration near the middle of the joint ranges is feasible at t = 0 (the chaser-target "
            "distance, manipulability and rate limits of the planner's problem); give one with --naive-start"
        )
    return q.tolist(), "the feasible configuration nearest the middle of the joint ranges"


def predicted_over(answer: dict, duration: float) -> str:
    """The planner's prediction over a run of ``duration`` s (the target turning at SPIN_RATE)."""
    if answer["stop_time"] <= duration:
        return (
            f"{answer['arc_deg']:.1f} deg, stopped by {answer['stop_reason']} at {answer['stop_time']:.1f} s"
        )
    return f"{math.degrees(SPIN_RATE * duration):.1f} deg over the run's {duration:g} s, not stopped"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bag-root", default="bags", help="directory the run's bags are written under")
    parser.add_argument("--duration", type=float, default=60.0, help="seconds of approach per start")
    parser.add_argument(
        "--standoff",
        type=float,
        default=0.0,
        help="m between ee and docking point at the start (0: on it, the planner's problem)",
    )
    parser.add_argument("--no-planner", action="store_true", help="run the naive start only")
    parser.add_argument("--urdf", default="", help="the chaser's URDF (root link: the base); default tecsas")
    parser.add_argument("--ee-frame", default="ee", help="the tool frame of --urdf's robot")
    parser.add_argument("--json", default="", help="also write the summaries here, with each run's bag")
    parser.add_argument("--plant", default="kinematic", choices=tuple(PLANTS), help="ff_sim's plant")
    parser.add_argument(
        "--naive-start",
        default="",
        help="comma-separated joint positions (rad) of the naive start; default the hand-picked one on "
        "tecsas, on another robot the feasible configuration nearest the middle of the joint ranges",
    )
    args = parser.parse_args(argv)
    source = RobotSource(urdf_path=args.urdf, ee_frame=args.ee_frame)
    run = datetime.datetime.now().strftime("%Y%m%d_%H%M%S")
    starts = {}
    try:
        robot = source.load()
        problem = PlanningProblem(robot=robot)
        constraints = Constraints.of(problem)
        naive, origin = naive_start(problem, args.naive_start)
        if args.no_planner and naive is None:
            raise RuntimeError(f"--no-planner, and no naive start for {robot.name}: {origin}")
        if not args.no_planner:
            answer = ask_planner(source)
            print(
                f"planner: q0 = {np.round(answer['joint_positions'], 3).tolist()}, predicted arc "
                f"{answer['arc_deg']:.1f} deg ({answer['stop_reason']} at {answer['stop_time']:.1f} s; over "
                f"this run: {predicted_over(answer, args.duration)}), {answer['compute_time']:.1f} s"
            )
            starts["planned start"] = (answer["joint_positions"], answer["base_pose"])
        if naive is None:
            print(f"demo: no naive run on {robot.name}: {origin}")
        else:
            print(f"naive start: q0 = {np.round(naive, 3).tolist()} ({origin})")
            starts["naive start"] = (naive, IDENTITY_POSE)
        regions_file = pathlib.Path(args.bag_root) / f"teleop_demo_{run}_singular_regions.json"
        regions_file.parent.mkdir(parents=True, exist_ok=True)
        try:
            write_regions(regions_file, source)
        except RuntimeError as error:  # e.g. an arm section 4's algorithm does not cover: run without
            print(f"demo: no singular regions for {robot.name} ({error})", file=sys.stderr)
            regions_file = None
        summaries, bags = {}, {}
        for name, (q0, base_pose) in starts.items():
            bag_dir = pathlib.Path(args.bag_root) / f"teleop_demo_{run}_{name.split()[0]}"
            series = run_approach(
                bag_dir, source, q0, base_pose, args.duration, args.standoff, regions_file, args.plant
            )
            span, _ = series.span(constraints)
            summaries[name] = series.summary(constraints)
            bags[name] = str(bag_dir)
            figure = bag_dir.with_suffix(".png")
            plot(series, span, figure, f"ff grasp approach from the {name} (q0 = {np.round(q0, 3).tolist()})")
            print(f"\n{name}: bag {bag_dir}, plots {figure}")
    except (RuntimeError, ValueError) as error:
        print(f"demo: {error}", file=sys.stderr)
        return 1
    print_summaries(summaries)
    if args.json:
        runs = {name: {"bag": bags[name], "summary": summaries[name]} for name in summaries}
        pathlib.Path(args.json).write_text(json.dumps(runs, indent=1))
    print(
        "\nEvery row covers the tracked span: from the instant the target began to turn (ff_teleop tracking) "
        "to the first constraint of Figure 3 exceeded, or to the run's end (docs/planner.md)."
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
