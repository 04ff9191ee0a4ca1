"""Helpers for tests that drive the suite's nodes as separate processes.

Waiting is always on a condition with a deadline (a log line, a message count, a matched
endpoint), never a sleep.
"""

import contextlib
import os
import pathlib
import queue
import re
import signal
import subprocess
import sys
import threading
import time

REPO = pathlib.Path(__file__).resolve().parents[1]


def executable(package: str, name: str) -> str:
    """The installed node executable, as `ros2 run PACKAGE NAME` finds it."""
    from ament_index_python.packages import get_package_prefix

    return str(pathlib.Path(get_package_prefix(package), "lib", package, name))


class NodeProcess:
    """A node (or any command) in its own process, its merged output collected line by line."""

    def __init__(self, command: list[str], env: dict | None = None):
        self.lines: list[str] = []
        self._new_lines: queue.Queue[str] = queue.Queue()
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
        return cls([sys.executable, "-m", "ff_msgs_py.cli", *args], env=env)

    def _read(self) -> None:
        for line in self.process.stdout:
            self.lines.append(line)
            self._new_lines.put(line)

    def wait_for_line(self, pattern: str, timeout: float = 20.0) -> str:
        """Block until an output line (past or future) matches ``pattern``; fail with the output otherwise."""
        regex = re.compile(pattern)
        for line in list(self.lines):
            if regex.search(line):
                return line
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                line = self._new_lines.get(timeout=min(0.1, max(deadline - time.monotonic(), 0.001)))
            except queue.Empty:
                if (
                    self.process.poll() is not None
                    and self._new_lines.empty()
                    and not self._reader.is_alive()
                ):
                    break
                continue
            if regex.search(line):
                return line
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


@contextlib.contextmanager
def running(process: NodeProcess):
    try:
        yield process
    finally:
        process.stop()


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
