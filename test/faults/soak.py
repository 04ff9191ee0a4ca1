"""`make soak`: the full approach on two hosts for 10 minutes (``--duration`` for longer), faults periodically.

Robot host: ff_sim (tecsas from the demo's naive start, the target spinning at 4 deg/s with the tool on
its docking point), ff_kinematics, ff_teleop, ff_planner (asked for the section-5 start every
``--planner-period`` s from the operator host), a recorder. Operator host: the scripted operator
station (approach behaviour, tracking mode), a recorder. Every ``--fault-period`` s the next fault of a
cycle: partition 2 s, 20 % loss for 10 s, partition 0.3 s, SIGSTOP of the operator station for 1 s,
50 % loss for 5 s, a 3 s partition toward the operator only (its view freezes while its twists still get
through), SIGSTOP of ff_sim for 0.5 s.

Every 5 s the resident memory and CPU time of each process is read from /proc. At the end: RSS at start
and end and its slope (a line fitted past the first minute, MiB/h), CPU (% of one core), ff_teleop's
and ff_sim's missed cycles (gaps in the recorded status and joint-state stamps), the messages each host's
recorder lost (the sequence numbers both hosts publish, as make faults counts them), and the chaser's
momentum and centre-of-mass drift over the run, recomputed with Pinocchio from the robot host's bag.
Writes docs/soak.json and docs/soak.png, then rewrites docs/faults.md.

    python -m faults.soak [--duration 600] [--fault-period 60] [--work DIR]
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import pathlib
import signal
import subprocess
import sys
import tempfile
import time

import numpy as np

from faults import measure as m
from faults import report
from faults.hosts import has_root
from faults.scenarios import recorded_everything
from faults.suite import TwoHostSuite, python_module, recorders, ros_node, start_sequences

REPO = pathlib.Path(__file__).resolve().parents[2]
PAGE = os.sysconf("SC_PAGE_SIZE")
TICK = os.sysconf("SC_CLK_TCK")


def suite_specs(work: pathlib.Path) -> list:
    from ff_bringup.teleop_demo import IDENTITY_POSE, NAIVE_START, start_state
    from ff_kinematics import FreeFloatingRobot, TargetSatellite

    robot, satellite = FreeFloatingRobot.reference("tecsas"), TargetSatellite.reference()
    target_pose, spin = start_state(robot, satellite, NAIVE_START, IDENTITY_POSE, 0.0)
    return [
        *recorders(work),
        ros_node("ff_sim", "robot", "ff_kinematics", "sim_node", "simulating",
                 "-p", f"initial_joint_positions:={list(NAIVE_START)}",
                 "-p", f"target_initial_pose:={target_pose.tolist()}",
                 "-p", f"target_angular_velocity:={spin.tolist()}"),
        ros_node("ff_kinematics", "robot", "ff_kinematics", "kinematics_node", "serving J",
                 "-p", "singular_regions:=false"),
        ros_node("ff_teleop", "robot", "ff_teleop", "teleop_node", "teleop ready"),
        ros_node("ff_planner", "robot", "ff_planner", "planner_node", "ready:", "-p", "workers:=1"),
        python_module("probe_robot", "robot", "faults.probe", "^ready", "--role", "seq", observer=True),
        python_module("probe_view", "operator", "faults.probe", "^ready", "--role", "view", observer=True),
        ros_node("operator_station", "operator", "ff_teleop", "operator_station", "operator station",
                 "-p", "behaviour:=approach"),
    ]  # fmt: skip


def sample(pid: int) -> tuple[float, float]:
    """(resident MiB, CPU seconds) of one process."""
    with open(f"/proc/{pid}/statm") as statm:
        rss = int(statm.read().split()[1]) * PAGE / 2**20
    with open(f"/proc/{pid}/stat") as stat:
        fields = stat.read().rsplit(")", 1)[1].split()
    return rss, (int(fields[11]) + int(fields[12])) / TICK


FAULTS = ("partition 2 s", "loss 20 % 10 s", "partition 0.3 s", "SIGSTOP operator station 1 s",
          "loss 50 % 5 s", "one-way partition toward the operator 3 s", "SIGSTOP ff_sim 0.5 s")  # fmt: skip


def inject(s: TwoHostSuite, index: int) -> tuple[int, int]:
    """Inject the ``index``-th fault of the cycle; (start, end) ns, the end when the link began to heal."""
    fault = FAULTS[index % len(FAULTS)]
    start = time.time_ns()
    if fault.startswith("one-way"):
        s.partition(toward="operator")
        time.sleep(3.0)
        return start, s.heal()
    if fault.startswith("partition"):
        s.partition()
        time.sleep(float(fault.split()[1]))
        return start, s.heal()
    if fault.startswith("loss"):
        s.loss(float(fault.split()[1]))
        time.sleep(float(fault.split()[3]))
        return start, s.heal()
    name = "operator_station" if "operator" in fault else "ff_sim"
    s.freeze(name)
    time.sleep(float(fault.split()[-2]))
    return start, s.thaw(name)


def ask_planner(s: TwoHostSuite) -> subprocess.Popen:
    command = s.hosts.operator.command(
        [
            sys.executable,
            "-m",
            "ff_bringup.cli",
            "optimize",
            "--json",
            "--plots",
            "",
            "--no-progress",
            "--timeout",
            "300",
        ]
    )
    return subprocess.Popen(command, env=s.env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def missed_cycles(stamps_ns: np.ndarray, period: float) -> tuple[int, int]:
    """(cycles missed, cycles expected) from the gaps between consecutive stamps."""
    gaps = np.diff(np.sort(stamps_ns)) * m.NS
    missed = int(np.maximum(np.round(gaps / period) - 1, 0).sum())
    return missed, round((stamps_ns.max() - stamps_ns.min()) * m.NS / period)


def analyse_bag(bag: pathlib.Path) -> dict:
    from ff_bag.messages import decoded_messages
    from ff_bringup.kinematics_demo import momentum_series
    from ff_kinematics import FreeFloatingRobot

    stamps = {"/ff_teleop/status": [], "/joint_states": []}
    codes = []
    for topic, _, message in decoded_messages(bag, list(stamps)):
        stamps[topic].append(message.header.stamp.sec * 10**9 + message.header.stamp.nanosec)
        if topic == "/ff_teleop/status":
            codes.append(message.code)
    series = momentum_series(FreeFloatingRobot.reference("tecsas"), bag)
    teleop_missed, teleop_cycles = missed_cycles(np.array(stamps["/ff_teleop/status"]), m.CYCLE)
    sim_missed, sim_cycles = missed_cycles(np.array(stamps["/joint_states"]), m.SIM_CYCLE)
    return {
        "teleop_missed": teleop_missed,
        "teleop_cycles": teleop_cycles,
        "sim_missed": sim_missed,
        "sim_cycles": sim_cycles,
        "stale_fraction": m.fraction(np.array(codes) == m.COMMAND_STALE),
        "momentum": series,
    }


def commands_while_blind(bag: pathlib.Path, injected, view_timeout: float, rate: float = 50.0) -> int:
    """Twists the operator station published, during a partition toward it, later than ``view_timeout``
    (and one tick of its ``rate``) after the last joint state it could have received: 0 if it stops
    commanding from a stale picture. The operator host's recorder saw the same joint states."""
    from ff_bag.reader import BagReader

    with BagReader(bag) as reader:
        sent = [r.publish_time for r in reader.messages(["/ff_teleop/twist_cmds"])]
    with BagReader(bag) as reader:
        states = np.array(sorted(r.log_time for r in reader.messages(["/joint_states"])), dtype=np.int64)
    blind = 0
    for _, name, start, end in injected:
        if name.startswith("one-way"):
            before = states[(states >= start - int(1e9)) & (states < start + int(0.5e9))]
            seen = int(before.max()) if len(before) else start
            limit = seen + int((view_timeout + 1.0 / rate) * 1e9)
            blind += sum(1 for t in sent if limit < t <= end)
    return blind


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=600.0, help="s of soak (default 600)")
    parser.add_argument("--fault-period", type=float, default=60.0, help="s between faults")
    parser.add_argument("--planner-period", type=float, default=300.0, help="s between planner requests")
    parser.add_argument("--work", type=pathlib.Path)
    parser.add_argument("--docs", type=pathlib.Path, default=REPO / "docs")
    args = parser.parse_args(argv)
    if not has_root("make soak"):
        return 2
    work = args.work or pathlib.Path(tempfile.mkdtemp(prefix="ff_soak_"))
    samples: dict[str, list[tuple[float, float, float]]] = {}
    load = [os.getloadavg()[0]]
    injected = []
    with TwoHostSuite(work, suite_specs(work)) as s:
        start_sequences(s)
        s["operator_station"].wait_for_line("ff_teleop: mode track", timeout=120.0)
        start = time.monotonic()
        next_sample = next_fault = next_plan = start
        next_fault += args.fault_period / 2
        planner = None
        while (now := time.monotonic()) - start < args.duration:
            if now >= next_sample:
                for name, process in s.processes.items():
                    if process.process.poll() is None:
                        samples.setdefault(name, []).append((now - start, *sample(process.pid)))
                next_sample += 5.0
            if now >= next_plan and (planner is None or planner.poll() is not None):
                planner = ask_planner(s)
                next_plan += args.planner_period
            if now >= next_fault:
                window = inject(s, len(injected))
                injected.append((now - start, FAULTS[len(injected) % len(FAULTS)], *window))
                print(f"{now - start:6.0f} s: {injected[-1][1]} (load {os.getloadavg()[0]:.1f})", flush=True)
                next_fault += args.fault_period
                load.append(os.getloadavg()[0])
            time.sleep(0.2)
        if planner is not None and planner.poll() is None:
            planner.send_signal(signal.SIGINT)
            planner.wait(30)
        load.append(os.getloadavg()[0])
        # The nodes stop first, the last started first: at nice -5 in the harness's session they would leave
        # the counting below (an hour's bags read several times) a fraction of a core.
        for name in reversed(list(s.processes)):
            if not name.startswith(("recorder_", "probe_")):  # what the counting needs
                s.stop(name)
        (recorded,) = recorded_everything(s, "the soak's faults")
    bag = analyse_bag(work / "bag_robot")
    blind = commands_while_blind(work / "bag_operator", injected, 0.5)
    series = bag.pop("momentum")
    processes = {}
    for name, rows in samples.items():
        table = np.array(rows)
        steady = table[table[:, 0] >= min(60.0, table[-1, 0] / 2)]
        slope = np.polyfit(steady[:, 0], steady[:, 1], 1)[0] * 3600 if len(steady) > 2 else float("nan")
        cpu = 100 * (table[-1, 2] - table[0, 2]) / max(table[-1, 0] - table[0, 0], 1e-9)
        processes[name] = {"rss_start": table[0, 1], "rss_end": table[-1, 1], "rss_slope": slope, "cpu": cpu}
    p0 = series.linear_momentum[0], series.angular_momentum[0]
    measures = {
        "ff_teleop cycles missed": f"{bag['teleop_missed']} of {bag['teleop_cycles']} "
        f"({100 * bag['teleop_missed'] / max(bag['teleop_cycles'], 1):.2f} %)",
        "ff_sim steps missed": f"{bag['sim_missed']} of {bag['sim_cycles']} "
        f"({100 * bag['sim_missed'] / max(bag['sim_cycles'], 1):.2f} %)",
        "ff_teleop cycles halted (stale command or state)": f"{100 * bag['stale_fraction']:.2f} %",
        "linear momentum |P| (start, max)": f"{p0[0]:.2e}, {series.linear_momentum.max():.2e} N s",
        "angular momentum |L| about the CoM (start, max)": f"{p0[1]:.2e}, {series.angular_momentum.max():.2e} N m s",
        "centre-of-mass drift (max over the run)": f"{series.com_drift.max():.2e} m",
        "operator station twists sent more than view_timeout into a partition toward it": f"{blind}",
        "faults injected": f"{len(injected)}",
        "messages lost by the recorders (sequence numbers, both hosts)": f"{recorded.lost}: {recorded.measured}",
    }
    soak = {
        "date": datetime.datetime.now().isoformat(timespec="seconds"),
        "duration": args.duration,
        "fault_period": args.fault_period,
        "faults": list(FAULTS),
        "load": load,
        "processes": processes,
        "measures": measures,
        "work": str(work),
    }
    args.docs.mkdir(parents=True, exist_ok=True)
    soak["injected"] = injected
    (args.docs / "soak.json").write_text(json.dumps(soak, indent=1, default=float))
    plot(samples, series, injected, args.docs / "soak.png")
    report.render(args.docs)
    for key, value in measures.items():
        print(f"{key}: {value}")
    for name, row in processes.items():
        print(
            f"{name}: RSS {row['rss_start']:.1f} -> {row['rss_end']:.1f} MiB ({row['rss_slope']:+.2f} MiB/h), CPU {row['cpu']:.1f} %"
        )
    return 0


def plot(samples, series, injected, path: pathlib.Path) -> None:
    plt = report._plt()
    figure, axes = plt.subplots(1, 3, figsize=(15, 4))
    for name, rows in samples.items():
        table = np.array(rows)
        axes[0].plot(table[:, 0] / 60, table[:, 1], label=name)
        axes[1].plot(table[1:, 0] / 60, 100 * np.diff(table[:, 2]) / np.diff(table[:, 0]), label=name)
    axes[0].set_ylabel("resident memory (MiB)")
    axes[1].set_ylabel("CPU (% of one core, 5 s windows)")
    axes[2].semilogy(series.time / 60, np.maximum(series.linear_momentum, 1e-18), label="|P| (N s)")
    axes[2].semilogy(series.time / 60, np.maximum(series.angular_momentum, 1e-18), label="|L| (N m s)")
    axes[2].semilogy(series.time / 60, np.maximum(series.com_drift, 1e-18), label="CoM drift (m)")
    for axis in axes:
        axis.set_xlabel("min")
        axis.grid(True, alpha=0.3)
        for t, *_ in injected:
            axis.axvline(t / 60, color="k", alpha=0.15)
    axes[0].legend(fontsize=7)
    axes[2].legend(fontsize=7)
    figure.suptitle("soak: grey lines are the injected faults")
    figure.tight_layout()
    figure.savefig(path, dpi=90)
    plt.close(figure)


if __name__ == "__main__":
    sys.exit(main())
