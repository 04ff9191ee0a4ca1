"""`ff launch`: start a set of nodes as processes, forward their logs, stop them all together.

PyPI has no ros2 launch, so this is the suite's own. A launch description is a YAML file::

    arguments:                      # defaults, overridable with `ff launch FILE name:=value`
      bag_dir: bags/run
      urdf_path: ""
    ros_arguments: [-p, 'urdf_path:="$(var urdf_path)"']   # optional: given to every node (as launch's
                                                           # SetParameter), before its own
    processes:
      - name: recorder
        command: [ff, record, -o, $(var bag_dir), --all]
        ready: "ready"              # optional: wait for a log line matching this regex before going on
        required: false             # default true: when a required process exits, everything stops
      - name: ff_sim                # node name (remapped with __node:=) and log prefix
        package: ff_kinematics      # runs <prefix>/lib/<package>/<executable>, as `ros2 run` does
        executable: sim_node
        parameters: [$(find-pkg-share ff_kinematics)/config/sim.yaml]
        ros_arguments: [-p, "publish_rate:=100.0"]
      - name: motion
        package: ff_kinematics
        executable: scripted_joint_motion
        wait_for:                   # optional: start only once earlier processes have printed these lines
          - {process: recorder, line: "subscribed /joint_states"}

Substitutions: ``$(find-pkg-share PKG)``, ``$(env NAME)`` / ``$(env NAME default)``, ``$(var NAME)``.
Shutdown (Ctrl-C, SIGTERM, ``--duration`` elapsed, or a required process ending): SIGINT to every
process, SIGTERM after ``--grace`` seconds, SIGKILL after as long again, in reverse start order so
that a recorder started first is the last to stop. ``--duration`` bounds the whole launch, waits for
``ready`` and ``wait_for`` lines included.

A description is checked whole before anything starts: every key known and of its type (a list where a
list is meant, a bool for ``required``, regular expressions that compile), names unique, substitutions
resolvable; anything else is one line saying what is wrong, and exit code 2.
"""

import argparse
import dataclasses
import math
import os
import pathlib
import re
import shutil
import signal
import subprocess
import sys
import threading
import time

import yaml

_SUBSTITUTION = re.compile(r"\$\((find-pkg-share|env|var)\s+([^)\s]+)(?:\s+([^)]*))?\)")
_TOP_LEVEL_KEYS = ("arguments", "ros_arguments", "processes")
_PROCESS_KEYS = (
    "name",
    "command",
    "package",
    "executable",
    "arguments",
    "parameters",
    "ros_arguments",
    "ready",
    "required",
    "wait_for",
)
_NODE_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
MAX_DESCRIPTION_BYTES = 1 << 20
"""The largest launch description read (the suite's are 3 kB)."""


class LaunchError(RuntimeError):
    """A launch description that cannot be carried out (unknown package, bad substitution, ...)."""


def substitute(text: str, variables: dict[str, str]) -> str:
    """Expand ``$(find-pkg-share PKG)``, ``$(env NAME [default])`` and ``$(var NAME)`` in ``text``."""

    def expand(match: re.Match) -> str:
        kind, name, default = match.group(1), match.group(2), match.group(3)
        if kind == "find-pkg-share":
            return package_share(name)
        if kind == "env":
            if name in os.environ:
                return os.environ[name]
            if default is None:
                raise LaunchError(f"$(env {name}): environment variable {name} is not set")
            return default
        if name not in variables:
            raise LaunchError(
                f"$(var {name}): no argument {name!r} (known: {', '.join(variables) or 'none'})"
            )
        return variables[name]

    return _SUBSTITUTION.sub(expand, text)


def package_share(package: str) -> str:
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

    try:
        return get_package_share_directory(package)
    except PackageNotFoundError as error:
        raise LaunchError(
            f"package {package!r} not found on AMENT_PREFIX_PATH; is install/setup.bash sourced?"
        ) from error


def package_executable(package: str, executable: str) -> str:
    """The path `ros2 run PACKAGE EXECUTABLE` would run: <prefix>/lib/<package>/<executable>."""
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix

    try:
        prefix = get_package_prefix(package)
    except PackageNotFoundError as error:
        raise LaunchError(
            f"package {package!r} not found on AMENT_PREFIX_PATH; is install/setup.bash sourced?"
        ) from error
    path = pathlib.Path(prefix, "lib", package, executable)
    if not os.access(path, os.X_OK):
        raise LaunchError(f"package {package!r} has no executable {executable!r} (looked for {path})")
    return str(path)


@dataclasses.dataclass
class ProcessSpec:
    """One process of a launch: a ROS node of a package, or any command."""

    name: str
    command: list[str]
    required: bool = True
    ready: str | None = None
    wait_for: tuple[tuple[str, str], ...] = ()  # (process name, regex of a line it must have printed)

    @classmethod
    def from_description(
        cls, entry: dict, variables: dict[str, str], common_ros_arguments: list[str] = ()
    ) -> "ProcessSpec":
        if not isinstance(entry, dict):
            raise LaunchError(
                f"each process must be a mapping (name, command or package/executable, ...), got {_shown(entry)}"
            )
        if "name" not in entry:
            raise LaunchError(f"process entry without a name: {_shown(entry)}")
        name = _scalar(entry["name"], "a process name")
        unknown = sorted(str(key) for key in entry if key not in _PROCESS_KEYS)
        if unknown:
            raise LaunchError(f"process {name!r}: unknown keys {unknown} (known: {', '.join(_PROCESS_KEYS)})")
        sub = lambda value: substitute(value, variables)  # noqa: E731
        words = lambda key: [sub(_scalar(part, f"an entry of {key}")) for part in _list(entry, key, name)]  # noqa: E731
        if "command" in entry and ("package" in entry or "executable" in entry):
            raise LaunchError(
                f"process {name!r}: give either 'command' or 'package' and 'executable', not both"
            )
        if "command" in entry:
            command = words("command")
            if not command:
                raise LaunchError(f"process {name!r}: empty command")
            resolved = shutil.which(command[0])
            if resolved is None:
                raise LaunchError(f"process {name!r}: command {command[0]!r} not found on PATH")
            command[0] = resolved
        elif "package" in entry and "executable" in entry:
            if not _NODE_NAME.fullmatch(name):
                raise LaunchError(
                    f"process {name!r}: a node's name is letters, digits and _, not starting with a digit"
                )
            command = [
                package_executable(
                    sub(_scalar(entry["package"], "a package name")),
                    sub(_scalar(entry["executable"], "an executable name")),
                )
            ]
            command += words("arguments")
            command += ["--ros-args", "-r", f"__node:={name}"]
            parameters = entry.get("parameters", [])
            files = parameters if isinstance(parameters, str) else _list(entry, "parameters", name)
            for parameter_file in [files] if isinstance(files, str) else files:
                path = sub(_scalar(parameter_file, "a parameter file"))
                if not os.path.isfile(path):
                    raise LaunchError(f"process {name!r}: parameter file {path} does not exist")
                command += ["--params-file", path]
            command += [sub(_scalar(part, "an entry of ros_arguments")) for part in common_ros_arguments]
            command += words("ros_arguments")
        else:
            raise LaunchError(f"process {name!r}: give either 'command' or 'package' and 'executable'")
        wait_for = []
        for condition in _list(entry, "wait_for", name):
            if not isinstance(condition, dict) or set(condition) != {"process", "line"}:
                raise LaunchError(f"process {name!r}: each wait_for entry needs exactly 'process' and 'line'")
            line = _regex(
                sub(_scalar(condition["line"], "a wait_for line")), f"process {name!r}: wait_for line"
            )
            wait_for.append((_scalar(condition["process"], "a process name"), line))
        required = entry.get("required", True)
        if not isinstance(required, bool):
            raise LaunchError(f"process {name!r}: required must be true or false, got {_shown(required)}")
        ready = entry.get("ready")
        if ready is not None:
            ready = _regex(sub(_scalar(ready, "a ready line")), f"process {name!r}: ready")
        return cls(name=name, command=command, required=required, ready=ready, wait_for=tuple(wait_for))


def _shown(value) -> str:
    """A value as a reason quotes it: its type and the start of its repr."""
    return f"{type(value).__name__} {repr(value)[:60]}"


def _scalar(value, what: str) -> str:
    """A string, number or bool as text; LaunchError for a list, a mapping or nothing."""
    if isinstance(value, str | int | float):  # bool is an int
        return str(value)
    raise LaunchError(f"expected {what} (text or a number), got {_shown(value)}")


def _list(entry: dict, key: str, name: str) -> list:
    value = entry.get(key, [])
    if not isinstance(value, list):
        raise LaunchError(f"process {name!r}: {key} must be a list, got {_shown(value)}")
    return value


def _regex(pattern: str, what: str) -> str:
    try:
        re.compile(pattern)
    except re.error as error:
        raise LaunchError(f"{what} {pattern!r} is not a regular expression: {error}") from None
    return pattern


def load_description(path: str, overrides: dict[str, str]) -> list[ProcessSpec]:
    """The processes of the description at ``path``, every field checked; LaunchError with the reason."""
    try:
        if os.path.getsize(path) > MAX_DESCRIPTION_BYTES:
            raise LaunchError(f"{path}: larger than {MAX_DESCRIPTION_BYTES} bytes: not a launch description")
        with open(path, encoding="utf-8") as stream:
            description = yaml.safe_load(stream)  # safe: a python tag is refused, never executed
    except (OSError, UnicodeDecodeError, yaml.YAMLError, RecursionError) as error:
        raise LaunchError(f"{path}: {' '.join(str(error).split()) or type(error).__name__}") from None
    if description is None:
        description = {}
    if not isinstance(description, dict):
        raise LaunchError(
            f"{path}: a launch description is a mapping with 'processes', got {_shown(description)}"
        )
    unknown = sorted(str(key) for key in description if key not in _TOP_LEVEL_KEYS)
    if unknown:
        raise LaunchError(f"{path}: unknown keys {unknown} (known: {', '.join(_TOP_LEVEL_KEYS)})")
    arguments = description.get("arguments") or {}
    if not isinstance(arguments, dict):
        raise LaunchError(f"{path}: arguments must be a mapping of name: default, got {_shown(arguments)}")
    variables = {
        str(key): _scalar(value, f"a default of argument {key!r}") for key, value in arguments.items()
    }
    unknown = set(overrides) - set(variables)
    if unknown:
        raise LaunchError(f"{path}: unknown arguments {sorted(unknown)}; declared: {sorted(variables)}")
    variables.update(overrides)
    entries = description.get("processes") or []
    if not isinstance(entries, list):
        raise LaunchError(f"{path}: processes must be a list, got {_shown(entries)}")
    common = description.get("ros_arguments") or []
    if not isinstance(common, list):
        raise LaunchError(f"{path}: ros_arguments must be a list, got {_shown(common)}")
    processes = [ProcessSpec.from_description(entry, variables, common) for entry in entries]
    if not processes:
        raise LaunchError(f"{path}: no processes")
    names = [process.name for process in processes]
    if len(set(names)) != len(names):
        raise LaunchError(f"{path}: process names must be unique, got {names}")
    for index, process in enumerate(processes):
        for waited, _ in process.wait_for:
            if waited not in names[:index]:
                raise LaunchError(
                    f"{path}: process {process.name!r} waits for {waited!r}, which does not start before it"
                )
    return processes


class Launcher:
    """Runs processes, prefixes and forwards their output, and shuts them all down together."""

    def __init__(
        self, processes: list[ProcessSpec], grace: float = 5.0, output=None, ready_timeout: float = 60.0
    ):
        self._specs = processes
        self._grace = grace
        self._ready_timeout = ready_timeout
        self._output = output or sys.stdout
        self._output_lock = threading.Lock()
        self._running: list[tuple[ProcessSpec, subprocess.Popen, threading.Thread]] = []
        self._lines: dict[str, list[str]] = {}
        self._line_added = threading.Condition()
        self._stop = threading.Event()
        self._end = math.inf  # when the launch's duration ends (set by run)
        self._duration_note = ""
        self.exit_codes: dict[str, int] = {}
        self.stop_reason = ""

    def _forward(self, spec: ProcessSpec, process: subprocess.Popen) -> None:
        for line in process.stdout:
            with self._output_lock:
                self._output.write(f"[{spec.name}] {line}")
                self._output.flush()
            with self._line_added:
                self._lines[spec.name].append(line)
                self._line_added.notify_all()
        process.wait()
        with self._line_added:
            self._line_added.notify_all()
        if spec.required and not self._stop.is_set():
            self.stop_reason = f"required process {spec.name} exited with code {process.returncode}"
            self._stop.set()

    def _wait_for_line(self, name: str, pattern: str, process: subprocess.Popen, why: str) -> None:
        """Block until process ``name`` has printed a line matching ``pattern``; LaunchError otherwise
        (after ``ready_timeout``, or when the launch's duration ends first)."""
        regex = re.compile(pattern)
        deadline = min(time.monotonic() + self._ready_timeout, self._end)
        with self._line_added:
            while not any(regex.search(line) for line in self._lines[name]):
                remaining = deadline - time.monotonic()
                if process.poll() is not None or self._stop.is_set() or remaining <= 0:
                    ended = self._duration_note if time.monotonic() >= self._end else ""
                    raise LaunchError(f"{ended}{why}: {name} printed no line matching {pattern!r}")
                self._line_added.wait(min(remaining, 0.1))

    def _start(self, spec: ProcessSpec) -> None:
        for waited, pattern in spec.wait_for:
            waited_process = next(p for s, p, _ in self._running if s.name == waited)
            self._wait_for_line(waited, pattern, waited_process, f"process {spec.name} not started")
        self._lines[spec.name] = []
        # A process group of its own: a Ctrl-C in the terminal reaches only the launcher, which then
        # stops the children in order instead of all of them racing each other. Not a session of its
        # own: the kernel's autogroup scheduling gives each session an equal CPU share whatever its
        # niceness, so a child in its own session would escape the launcher's nice level.
        process = subprocess.Popen(
            spec.command,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            text=True,
            bufsize=1,
            process_group=0,
            env={**os.environ, "PYTHONUNBUFFERED": "1", "RCUTILS_COLORIZED_OUTPUT": "0"},
        )
        thread = threading.Thread(target=self._forward, args=(spec, process), daemon=True)
        thread.start()
        self._running.append((spec, process, thread))
        if spec.ready:
            self._wait_for_line(spec.name, spec.ready, process, f"process {spec.name} did not become ready")

    def run(self, duration: float | None = None) -> int:
        """Start every process, run until ``duration`` seconds after the start (starting included) or a
        stop, shut down; return the exit code."""
        self._end = time.monotonic() + duration if duration is not None else math.inf
        self._duration_note = f"duration of {duration} s elapsed while starting: "
        previous = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
        is_main_thread = threading.current_thread() is threading.main_thread()

        def request_stop(signum, _frame):
            self.stop_reason = f"received {signal.Signals(signum).name}"
            self._stop.set()

        if is_main_thread:
            for sig in previous:
                signal.signal(sig, request_stop)
        try:
            for spec in self._specs:
                if self._stop.is_set():
                    break
                self._start(spec)
            left = None if duration is None else max(0.0, self._end - time.monotonic())
            if not self._stop.is_set() and not self._stop.wait(left):
                self.stop_reason = f"duration of {duration} s elapsed"
        except LaunchError as error:
            self.stop_reason = str(error)
            launch_failed = True
            self._stop.set()
        else:
            launch_failed = False
        finally:
            self._shutdown()
            if is_main_thread:
                for sig, handler in previous.items():
                    signal.signal(sig, handler)
        failed = {name: code for name, code in self.exit_codes.items() if code not in (0, -signal.SIGINT)}
        with self._output_lock:
            self._output.write(f"[ff launch] stopped: {self.stop_reason}; exit codes {self.exit_codes}\n")
        return 1 if failed or launch_failed else 0

    def _shutdown(self) -> None:
        self._stop.set()
        for spec, process, thread in reversed(self._running):
            for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
                if process.poll() is not None:
                    break
                _signal_group(process, sig)
                try:
                    process.wait(self._grace)
                except subprocess.TimeoutExpired:
                    continue
            # Its output ends when the last process holding the pipe does: a child it left behind (a
            # shell's) is stopped with its group, after the same grace.
            thread.join(self._grace)
            if thread.is_alive():
                _signal_group(process, signal.SIGKILL)
                thread.join()
            self.exit_codes[spec.name] = process.returncode


def _signal_group(process: subprocess.Popen, sig: int) -> None:
    """``sig`` to the process and everything it started (its own session and process group)."""
    try:
        os.killpg(process.pid, sig)
    except ProcessLookupError:
        pass  # the whole group has exited


def _parse_overrides(pairs: list[str]) -> dict[str, str]:
    overrides = {}
    for pair in pairs:
        name, separator, value = pair.partition(":=")
        if not separator or not name:
            raise LaunchError(f"argument {pair!r} is not of the form name:=value")
        overrides[name] = value
    return overrides


def _run(args: argparse.Namespace) -> int:
    try:
        for name, value in (("--duration", args.duration), ("--grace", args.grace)):
            if value is not None and not (math.isfinite(value) and value > 0):
                raise LaunchError(f"{name} must be a positive number of seconds, got {value}")
        processes = load_description(args.file, _parse_overrides(args.arguments))
    except LaunchError as error:
        print(f"ff launch: {error}", file=sys.stderr)
        return 2
    return Launcher(processes, grace=args.grace).run(args.duration)


def register(subparsers) -> None:
    parser = subparsers.add_parser("launch", help="start a set of nodes from a YAML launch description")
    parser.add_argument("file", help="launch description (YAML)")
    parser.add_argument("arguments", nargs="*", metavar="name:=value", help="override a declared argument")
    parser.add_argument(
        "--duration", type=float, default=None, help="stop everything after this many seconds"
    )
    parser.add_argument(
        "--grace", type=float, default=5.0, help="seconds between SIGINT, SIGTERM and SIGKILL"
    )
    parser.set_defaults(func=_run)
