"""The kinematics demo (`make demo`): ff_sim under a scripted joint motion, ff_kinematics publishing J*.

Runs the launch description ``launch/kinematics_demo.yaml`` (simulator, kinematics node, scripted
joint motion, recorder) for the motion's duration, then reads the recorded bag back and prints,
over time, the manipulability the node published and the momentum residual of the simulated
chaser: the total momentum recomputed with Pinocchio from the recorded joint states, base pose and
base twist (zero if the plant conserves momentum), and the drift of the system centre of mass.
Plots go next to the bag as ``<bag>.png``.

    python -m ff_bringup.kinematics_demo [--bag-root bags] [--duration 20]
"""

import argparse
import dataclasses
import datetime
import pathlib
import sys

import numpy as np

from ff_kinematics.robot import FreeFloatingRobot
from ff_kinematics.simulation import PLANTS


@dataclasses.dataclass
class MomentumSeries:
    """Signals of a recorded run on a common time axis (s from the first joint state)."""

    time: np.ndarray
    linear_momentum: np.ndarray  # |P|, N s
    angular_momentum: np.ndarray  # |L| about the CoM, N m s
    com_drift: np.ndarray  # |c(t) - c(0)|, m
    max_joint_rate: np.ndarray  # max_i |q̇_i|, rad/s
    manipulability_time: np.ndarray
    manipulability: np.ndarray


def momentum_series(robot: FreeFloatingRobot, bag_dir: pathlib.Path) -> MomentumSeries:
    """Recompute momentum and CoM from the bag's joint states, base poses and base twists of equal stamps."""
    from ff_bag.messages import decoded_messages
    from ff_msgs_py.convert import joint_state_to_arrays, pose_to_array, stamp_seconds, twist_to_array

    by_stamp: dict[str, dict] = {"/joint_states": {}, "/base_pose": {}, "/base_twist": {}}
    manipulability = []
    for topic, _log_time, message in decoded_messages(bag_dir, [*by_stamp, "/ff_kinematics/manipulability"]):
        if topic == "/ff_kinematics/manipulability":
            manipulability.append((_log_time * 1e-9, message.data))
        else:
            stamp = stamp_seconds(message.header.stamp)
            by_stamp[topic][stamp] = message
    stamps = sorted(
        set(by_stamp["/joint_states"]) & set(by_stamp["/base_pose"]) & set(by_stamp["/base_twist"])
    )
    if not stamps:
        raise RuntimeError(f"{bag_dir}: no instant with a joint state, base pose and base twist recorded")
    rows = []
    com0 = None
    for stamp in stamps:
        q, qdot = joint_state_to_arrays(by_stamp["/joint_states"][stamp], robot.joint_names)
        base_pose = pose_to_array(by_stamp["/base_pose"][stamp])
        momentum = robot.momentum(q, base_pose, qdot, twist_to_array(by_stamp["/base_twist"][stamp]))
        com = robot.center_of_mass(q, base_pose)
        com0 = com if com0 is None else com0
        rows.append((stamp - stamps[0], *np.linalg.norm([momentum[:3], momentum[3:]], axis=1),
                     np.linalg.norm(com - com0), np.abs(qdot).max()))  # fmt: skip
    table = np.array(rows)
    m = np.array(manipulability) if manipulability else np.zeros((0, 2))
    t0 = m[0, 0] if len(m) else 0.0
    return MomentumSeries(*table.T, manipulability_time=m[:, 0] - t0, manipulability=m[:, 1])


def print_summary(series: MomentumSeries, every: float = 2.0) -> None:
    print(
        f"{'t (s)':>7} {'manipulability':>15} {'|P| (N s)':>11} {'|L| (N m s)':>12} {'CoM drift (m)':>14} {'max |q̇| (deg/s)':>17}"
    )
    for t in np.arange(0.0, series.time[-1] + 1e-9, every):
        i = int(np.searchsorted(series.time, t))
        j = min(int(np.searchsorted(series.manipulability_time, t)), len(series.manipulability) - 1)
        m = series.manipulability[j] if len(series.manipulability) else float("nan")
        print(f"{series.time[i]:7.2f} {m:15.6g} {series.linear_momentum[i]:11.3g} {series.angular_momentum[i]:12.3g}"
              f" {series.com_drift[i]:14.3g} {np.degrees(series.max_joint_rate[i]):17.3f}")  # fmt: skip
    print(
        f"\n{len(series.time)} states; manipulability {series.manipulability.min():.6g} .. "
        f"{series.manipulability.max():.6g}; max |P| {series.linear_momentum.max():.3g} N s, "
        f"max |L| {series.angular_momentum.max():.3g} N m s, max CoM drift {series.com_drift.max():.3g} m"
    )


def plot(series: MomentumSeries, path: pathlib.Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    axes[0].plot(series.manipulability_time, series.manipulability)
    axes[0].set_ylabel("manipulability (5)")
    axes[1].semilogy(series.time, np.maximum(series.linear_momentum, 1e-18), label="|P| (N s)")
    axes[1].semilogy(series.time, np.maximum(series.angular_momentum, 1e-18), label="|L| (N m s)")
    axes[1].semilogy(series.time, np.maximum(series.com_drift, 1e-18), label="CoM drift (m)")
    axes[1].set_ylabel("momentum residual")
    axes[1].legend()
    axes[2].plot(series.time, np.degrees(series.max_joint_rate))
    axes[2].set_ylabel("max |q̇| (deg/s)")
    axes[2].set_xlabel("time (s)")
    figure.suptitle("ff kinematics demo: tecsas under a scripted joint motion")
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)


def main(argv: list[str] | None = None) -> int:
    from ament_index_python.packages import get_package_share_directory

    from ff_bringup.launch import Launcher, load_description

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bag-root", default="bags", help="directory the run's bag is written under")
    parser.add_argument("--duration", type=float, default=20.0, help="seconds of scripted motion")
    parser.add_argument("--plant", default="kinematic", choices=tuple(PLANTS), help="ff_sim's plant")
    args = parser.parse_args(argv)
    bag_dir = pathlib.Path(args.bag_root) / datetime.datetime.now().strftime("kinematics_demo_%Y%m%d_%H%M%S")
    bag_dir.parent.mkdir(parents=True, exist_ok=True)
    description = pathlib.Path(get_package_share_directory("ff_bringup"), "launch", "kinematics_demo.yaml")
    processes = load_description(
        str(description), {"bag_dir": str(bag_dir), "duration": str(args.duration), "plant": args.plant}
    )
    # The scripted motion exits when done and, being required, stops the rest; the timeout is a backstop.
    exit_code = Launcher(processes).run(duration=args.duration + 30.0)
    if exit_code != 0:
        print(f"demo: the launch failed (exit code {exit_code})", file=sys.stderr)
        return exit_code
    series = momentum_series(FreeFloatingRobot.reference("tecsas"), bag_dir)
    print(f"\nbag: {bag_dir}")
    print_summary(series)
    figure = bag_dir.with_suffix(".png")
    plot(series, figure)
    print(f"plots: {figure}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
