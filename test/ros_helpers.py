"""Helpers for tests that drive the suite's nodes as separate processes.

Waiting is always on a condition with a deadline (a log line, a message count, a matched
endpoint), never a sleep.
"""

import contextlib
import os
import pathlib
import re
import signal
import subprocess
import sys
import threading
import time
from typing import ClassVar

REPO = pathlib.Path(__file__).resolve().parents[1]


def executable(package: str, name: str) -> str:
    """The installed node executable, as `ros2 run PACKAGE NAME` finds it."""
    from ament_index_python.packages import get_package_prefix

    return str(pathlib.Path(get_package_prefix(package), "lib", package, name))


class NodeProcess:
    """A node (or any command) in its own process, its merged output collected line by line."""

    # Every one started, so that a test module whose fixture did not stop one (its teardown failed first)
    # leaves nothing running into the next module's DDS domain: conftest's ``no_process_left`` stops them.
    started: ClassVar[list["NodeProcess"]] = []

    def __init__(self, command: list[str], env: dict | None = None):
        NodeProcess.started.append(self)
        self.lines: list[str] = []
        self._changed = threading.Condition()
        self._ended = False
        self.process = subprocess.Popen(
            command,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            text=True,
            bufsize=1,
            env={**os.environ, "PYTHONUNBUFFERED": "1", "RCUTILS_COLORIZED_OUTPUT": "0", **(env or {})},
        )
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    @classmethod
    def ros_node(cls, package: str, name: str, *ros_args: str, env: dict | None = None) -> "NodeProcess":
        return cls([executable(package, name), "--ros-args", *ros_args], env=env)

    @classmethod
    def ff(cls, *args: str, env: dict | None = None) -> "NodeProcess":
        return cls([sys.executable, "-m", "ff_bringup.cli", *args], env=env)

    def _read(self) -> None:
        for line in self.process.stdout:
            with self._changed:
                self.lines.append(line)
                self._changed.notify_all()
        with self._changed:
            self._ended = True
            self._changed.notify_all()

    def mark(self) -> int:
        """A position in the output: ``wait_for_line(..., after=mark)`` then sees only later lines."""
        return len(self.lines)

    def wait_for_line(self, pattern: str, timeout: float = 20.0, after: int = 0) -> str:
        """Block until an output line past ``after`` (default: any, past or future) matches ``pattern``."""
        regex = re.compile(pattern)
        deadline = time.monotonic() + timeout
        checked = after
        with self._changed:
            while True:
                for line in self.lines[checked:]:
                    if regex.search(line):
                        return line
                checked = max(checked, len(self.lines))
                remaining = deadline - time.monotonic()
                if remaining <= 0 or self._ended:
                    break
                self._changed.wait(remaining)
        raise AssertionError(
            f"no line matching {pattern!r} within {timeout} s; output:\n{''.join(self.lines)}"
        )

    def stop(self, sig: int = signal.SIGINT, timeout: float = 10.0) -> int:
        if self.process.poll() is None:
            self.process.send_signal(sig)
            try:
                self.process.wait(timeout)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        self._reader.join(timeout)
        return self.process.returncode

    @classmethod
    def stop_leftovers(cls) -> list[str]:
        """Stop every process still running (SIGKILL after 10 s of SIGINT); their commands."""
        left = [process for process in cls.started if process.process.poll() is None]
        cls.started = []
        for process in left:
            process.stop()
        return [" ".join(process.process.args[:2]) for process in left]


@contextlib.contextmanager
def running(process: NodeProcess):
    try:
        yield process
    finally:
        process.stop()


@contextlib.contextmanager
def node_process_and_probe(package: str, executable: str, ready: str, *ros_args: str, probe: str):
    """Start ``package executable`` with ``ros_args``, wait for its ``ready`` line, and yield a node
    ``probe`` of this process (global rclpy context); the node, rclpy and the process are stopped after."""
    import rclpy

    process = NodeProcess.ros_node(package, executable, *ros_args)
    rclpy.init()
    try:
        process.wait_for_line(ready)
        node = rclpy.create_node(probe)
        try:
            yield node
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown()
        process.stop()


def wait_until(condition, timeout: float, what: str, poll: float = 0.01) -> None:
    """Poll ``condition()`` (something another thread or process makes true) until it holds; fail with
    ``what`` after ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(poll)


def spin_until(node, predicate, timeout: float = 20.0, what: str = "condition") -> None:
    """Spin ``node`` until ``predicate()`` holds; fail after ``timeout`` seconds."""
    import rclpy

    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        rclpy.spin_once(node, timeout_sec=0.05)


def wait_for_subscribers(node, publisher, count: int = 1, timeout: float = 20.0) -> None:
    spin_until(
        node,
        lambda: publisher.get_subscription_count() >= count,
        timeout,
        f"subscribers of {publisher.topic_name}",
    )


def wait_for_publishers(node, topic: str, count: int = 1, timeout: float = 20.0) -> None:
    spin_until(node, lambda: node.count_publishers(topic) >= count, timeout, f"publishers of {topic}")
