"""The suite on two hosts: robot nodes, recorders and probes started inside the namespaces, and stopped.

``TwoHostSuite`` owns a :class:`~faults.hosts.TwoHosts` and every process it starts; leaving the
context stops the processes (SIGINT, then SIGKILL), lets the recorders finish their bags, and removes
the namespaces. Waiting is always on a condition with a deadline.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import pathlib
import re
import signal
import subprocess
import sys
import threading
import time
from collections import defaultdict

from faults.hosts import Host, TwoHosts, dds_environment

FAULTS_DIR = pathlib.Path(__file__).resolve().parent
# Priorities, relative to the harness's: on this shared 2-core machine the observers (probes, recorders)
# are the heaviest processes, and a robot host runs its control loop above everything else.
OBSERVER_NICENESS = 5
CONTROL_NICENESS = -5
CONTROL_NODES = ("ff_sim", "ff_teleop")
OBSERVATIONS = {
    "cmd",
    "status",
    "twist_rel",
    "twist_be",
    "js",
    "js_rel",
    "js_be",
    "seq",
    "base",
    "target",
    "manip",
}  # faults.probe's keys
# Tool on the docking point of a still target, as in test_teleop_node: room to jog in every direction.
Q_START = [0.392, -0.475, -0.45, 1.43, -1.133, 0.497, -1.728]


def executable(package: str, name: str) -> str:
    from ament_index_python.packages import get_package_prefix

    return str(pathlib.Path(get_package_prefix(package), "lib", package, name))


@dataclasses.dataclass(frozen=True)
class NodeSpec:
    name: str
    host: str  # operator | robot
    argv: tuple[str, ...]
    ready: str  # a line the process prints once it serves
    niceness: int = 0  # added to the harness's own

    def command(self) -> list[str]:
        return ["nice", "-n", str(self.niceness), *self.argv] if self.niceness else list(self.argv)


def ros_node(name, host, package, exe, ready, *ros_args) -> NodeSpec:
    """A node; the robot's control loop (ff_sim, ff_teleop) runs above the rest of its host, as on a robot."""
    niceness = CONTROL_NICENESS if name in CONTROL_NODES else 0
    return NodeSpec(name, host, (executable(package, exe), "--ros-args", *ros_args), ready, niceness)


def python_module(name, host, module, ready, *args, observer: bool = False) -> NodeSpec:
    """``python -m module``; an ``observer`` (probe, recorder) runs at lower priority than the suite's
    own nodes, as a host's recording and monitoring would: on this 2-core machine they are the heaviest."""
    return NodeSpec(
        name, host, (sys.executable, "-m", module, *args), ready, OBSERVER_NICENESS if observer else 0
    )


class HostProcess:
    """One process on one host; its output is kept line by line, probe observations parsed by key."""

    def __init__(self, spec: NodeSpec, host: Host, env: dict, log_dir: pathlib.Path):
        self.spec = spec
        self.lines: list[str] = []
        self.observations: dict[str, list[list[str]]] = defaultdict(list)
        self._changed = threading.Condition()
        self.ended = False
        self.log = open(log_dir / f"{spec.name}.log", "a", buffering=1)
        self.process = subprocess.Popen(
            host.command(spec.command()),
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            bufsize=1,
            env=env,
            cwd=FAULTS_DIR.parent,
            # A process group of its own (a Ctrl-C on the harness's terminal is the harness's to forward), not
            # a session: the kernel's autogroup scheduling gives every session an equal share of the CPU
            # whatever its niceness, so in sessions of their own CONTROL_NICENESS and OBSERVER_NICENESS did
            # nothing (ff_teleop, ff_sim, the recorders and the probes each got 20-27 % of a core, measured).
            process_group=0,
        )
        self.pid = self.process.pid
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.process.stdout:
            key = line.split(" ", 1)[0]
            with self._changed:
                if key in OBSERVATIONS:
                    self.observations[key].append(line.split())
                else:
                    self.lines.append(line)
                    self.log.write(line)
                self._changed.notify_all()
        with self._changed:
            self.ended = True
            self._changed.notify_all()

    def wait(self, predicate, timeout: float, what: str):
        deadline = time.monotonic() + timeout
        with self._changed:
            while not (result := predicate()):
                remaining = deadline - time.monotonic()
                if remaining <= 0 or self.ended:
                    raise AssertionError(
                        f"{self.spec.name}: no {what} within {timeout} s; output:\n{''.join(self.lines[-40:])}"
                    )
                self._changed.wait(min(remaining, 0.5))
        return result

    def wait_for_line(self, pattern: str, timeout: float = 30.0, after: int = 0) -> str:
        regex = re.compile(pattern)
        return self.wait(
            lambda: next((line for line in self.lines[after:] if regex.search(line)), None),
            timeout,
            repr(pattern),
        )

    def wait_for_observation(self, key: str, count: int = 1, timeout: float = 30.0, after: int | None = None):
        start = len(self.observations[key]) if after is None else after
        self.wait(
            lambda: len(self.observations[key]) >= start + count, timeout, f"{count} {key} observations"
        )

    def send(self, line: str) -> None:
        self.process.stdin.write(line + "\n")
        self.process.stdin.flush()

    def signal(self, sig: int) -> None:
        self.process.send_signal(sig)

    def stop(self, timeout: float = 15.0) -> int:
        if self.process.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                self.process.send_signal(signal.SIGCONT)  # a frozen process cannot handle SIGINT
                self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(timeout)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        self._reader.join(5.0)
        self.log.close()
        return self.process.returncode


class TwoHostSuite:
    """Context manager: TwoHosts plus the processes given by ``specs`` (started in order, each waited for)."""

    def __init__(self, workdir: pathlib.Path, specs: list[NodeSpec], domain_id: int = 7):
        self.workdir = pathlib.Path(workdir)
        self.specs = {spec.name: spec for spec in specs}
        self.env = {
            **os.environ,
            **dds_environment(domain_id),
            "PYTHONUNBUFFERED": "1",
            "RCUTILS_COLORIZED_OUTPUT": "0",
            "PYTHONPATH": os.pathsep.join([str(FAULTS_DIR.parent), os.environ.get("PYTHONPATH", "")]),
        }
        self.processes: dict[str, HostProcess] = {}
        self.events: list[tuple[int, str]] = []
        self.hosts: TwoHosts | None = None

    def __enter__(self) -> TwoHostSuite:
        self.workdir.mkdir(parents=True, exist_ok=True)
        self.hosts = TwoHosts().__enter__()
        try:
            started = [self.start(name, wait=False) for name in self.specs]
            for process in started:
                process.wait_for_line(process.spec.ready, timeout=60.0)
        except BaseException:
            self.__exit__(*sys.exc_info())
            raise
        return self

    def __exit__(self, *exc) -> None:
        try:
            # Reverse start order: the recorders (started first) stop last and see everything.
            for process in reversed(list(self.processes.values())):
                process.stop()
        finally:
            self.hosts.__exit__(*exc)

    def host(self, name: str) -> Host:
        return self.hosts.operator if name == "operator" else self.hosts.robot

    def start(self, name: str, wait: bool = True) -> HostProcess:
        spec = self.specs[name]
        process = HostProcess(spec, self.host(spec.host), self.env, self.workdir)
        self.processes[name] = process
        if wait:
            process.wait_for_line(spec.ready, timeout=60.0)
        return process

    def stop(self, name: str) -> int:
        """Stop one process (SIGINT): a recorder finishes its bag, a probe prints what it published."""
        return self.processes[name].stop()

    def restart(self, name: str) -> HostProcess:
        self.processes[name].stop()
        self.mark(f"restart {name}")
        return self.start(name)

    def __getitem__(self, name: str) -> HostProcess:
        return self.processes[name]

    def mark(self, label: str) -> int:
        now = time.time_ns()
        self.events.append((now, label))
        return now

    # ------------------------------------------------------------------------------- faults
    def partition(self, toward: str | None = None) -> int:
        self.hosts.partition(None if toward is None else self.host(toward))
        return self.mark("partition" if toward is None else f"partition toward the {toward} host")

    def loss(self, percent: float) -> int:
        self.hosts.loss(percent)
        return self.mark(f"loss {percent:g} %")

    def heal(self) -> int:
        """Heal the link; returns when healing began (packets may pass from then on)."""
        began = time.time_ns()
        self.hosts.heal()
        self.events.append((began, "heal"))
        return began

    def freeze(self, name: str) -> int:
        self.processes[name].signal(signal.SIGSTOP)
        return self.mark(f"SIGSTOP {name}")

    def thaw(self, name: str) -> int:
        self.processes[name].signal(signal.SIGCONT)
        return self.mark(f"SIGCONT {name}")

    def kill(self, name: str) -> int:
        self.processes[name].signal(signal.SIGKILL)
        self.processes[name].process.wait()
        return self.mark(f"SIGKILL {name}")


def robot_nodes(
    teleop_args: tuple[str, ...] = (), kinematics: bool = False, planner: bool = False
) -> list[NodeSpec]:
    specs = [
        ros_node("ff_sim", "robot", "ff_kinematics", "sim_node", "simulating",
                 "-p", f"initial_joint_positions:={Q_START}", "-p", "target_angular_velocity:=[0.0, 0.0, 0.0]"),
        ros_node("ff_teleop", "robot", "ff_teleop", "teleop_node", "teleop ready",
                 "-p", "log_throttle_period:=0.0", *teleop_args),
    ]  # fmt: skip
    if kinematics:
        specs.append(ros_node("ff_kinematics", "robot", "ff_kinematics", "kinematics_node", "serving J",
                              "-p", "singular_regions:=false"))  # fmt: skip
    if planner:
        specs.append(
            ros_node("ff_planner", "robot", "ff_planner", "planner_node", "ready:", "-p", "workers:=1")
        )
    return specs


# A new bag file every 64 MiB or 10 minutes, whichever comes first: each file stays quick to copy and
# open, and the chunk index a recorder keeps in memory for a file's summary (one entry per 0.1 s flush,
# about 15 kB/s in the soak) stays under 10 MB, so an hour's recording no longer grows without bound.
RECORD_SPLIT = ("--max-bag-size", str(64 * 2**20), "--max-bag-duration", "600")


def recorders(workdir: pathlib.Path) -> list[NodeSpec]:
    return [
        python_module(f"recorder_{host}", host, "ff_bringup.cli", "ff record: ready",
                      "record", "-o", str(workdir / f"bag_{host}"), "--all", *RECORD_SPLIT, observer=True)
        for host in ("robot", "operator")
    ]  # fmt: skip


def probes(twist_qos: str = "best_effort") -> list[NodeSpec]:
    return [
        python_module("probe_robot", "robot", "faults.probe", "^ready", "--role", "robot", observer=True),
        python_module("probe_view", "operator", "faults.probe", "^ready", "--role", "view", observer=True),
        python_module("probe_operator", "operator", "faults.probe", "^ready", "--role", "station",
                      "--twist-qos", twist_qos),
    ]  # fmt: skip


def start_sequences(s: TwoHostSuite, subscribers: int = 3) -> None:
    """The sequence numbers start once both recorders and the other host's observer subscribed them."""
    for name in ("probe_robot", "probe_view"):
        s[name].send(f"seq {subscribers}")
    for name in ("probe_robot", "probe_view"):
        s[name].wait_for_line("^sequence_started", timeout=60.0)
