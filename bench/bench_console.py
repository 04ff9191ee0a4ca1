"""The operator console live: scene updates per second in the browser, stamp-to-frame latency, server CPU.

ff_sim (100 Hz), ff_kinematics (with the singular regions), ff_teleop and the console run as processes;
headless Chromium (Debian's, software WebGL: no GPU here) shows the page at 1280x720 (the 3D view at the
resolution the page settles on: it steps down to half while it draws fewer than 20 frames/s). The page itself
measures: scene updates drawn per second and, for each, the time from the joint state's stamp to the
end of the frame that drew it (same machine clock). The console's CPU is read from /proc over the same
window, beside ff_sim's (a 100 Hz node of the same suite, measured in the same run) for scale: with no
client, with the page, and with the page plus a Foxglove client subscribed to /joint_states and /tf.
"""

import json
import os
import pathlib
import re
import subprocess
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "test"))
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

WINDOW = 10.0
"""s of each measurement window."""
CLOCK_TICK = os.sysconf("SC_CLK_TCK")


def cpu_seconds(pid: int) -> float:
    fields = pathlib.Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLOCK_TICK  # utime + stime


def descendants(pid: int) -> list[int]:
    """Every process below ``pid`` (here: Playwright's driver and the Chromium it started)."""
    children: dict[int, list[int]] = {}
    for stat in pathlib.Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        children.setdefault(int(fields[1]), []).append(int(stat.parent.name))
    found, pending = [], [pid]
    while pending:
        for child in children.get(pending.pop(), []):
            found.append(child)
            pending.append(child)
    return found


def browser_cpu_seconds() -> float:
    total = 0.0
    for pid in descendants(os.getpid()):
        try:
            if "chromium" in pathlib.Path(f"/proc/{pid}/cmdline").read_text():
                total += cpu_seconds(pid)
        except OSError:
            continue
    return total


def load() -> str:
    return " ".join(pathlib.Path("/proc/loadavg").read_text().split()[:3])


def measure(console, sim, page=None) -> dict:
    start_console, start_sim, start = cpu_seconds(console), cpu_seconds(sim), time.monotonic()
    start_browser = browser_cpu_seconds()
    before = (
        page.evaluate(
            "() => [ffConsole.stats.sceneUpdates, ffConsole.stats.frames, ffConsole.stats.latencies.length]"
        )
        if page
        else None
    )
    time.sleep(WINDOW)  # the measurement window itself
    elapsed = time.monotonic() - start
    row = {
        "console CPU %": 100 * (cpu_seconds(console) - start_console) / elapsed,
        "ff_sim CPU %": 100 * (cpu_seconds(sim) - start_sim) / elapsed,
    }
    if page:
        updates, frames, count = page.evaluate(
            "() => [ffConsole.stats.sceneUpdates, ffConsole.stats.frames, ffConsole.stats.latencies.length]"
        )
        latencies = (
            np.array(page.evaluate(f"() => ffConsole.stats.latencies.slice({before[2] - count})")) * 1000
        )
        browser = browser_cpu_seconds() - start_browser
        row |= {
            "scene updates/s": (updates - before[0]) / elapsed,
            # load-independent: Chromium's CPU (all its processes) per frame drawn, and what one free core gives
            "browser CPU ms/frame": 1000 * browser / max(1, frames - before[1]),
            "updates/s per free core": min(50.0, max(1, frames - before[1]) / max(browser, 1e-9)),
            "frames/s": (frames - before[1]) / elapsed,
            "render scale": page.evaluate("() => ffConsole.stats.renderScale ?? 1"),
            "stamp→frame p50 ms": float(np.median(latencies)),
            "p95 ms": float(np.percentile(latencies, 95)),
        }
    return row | {"load": load()}


def run() -> list[dict]:
    from browser_helpers import chromium
    from foxglove_client import FoxgloveClient
    from ros_helpers import NodeProcess

    directory = tempfile.TemporaryDirectory(prefix="bench_console_")
    regions = pathlib.Path(directory.name, "regions.json")
    subprocess.run(
        [sys.executable, "-m", "ff_bringup.cli", "regions", "--robot", "tecsas", "--json", str(regions)],
        check=True,
        capture_output=True,
    )
    processes = [
        NodeProcess.ros_node("ff_kinematics", "sim_node"),
        NodeProcess.ros_node("ff_kinematics", "kinematics_node", "-p", f"singular_regions_file:={regions}"),
        NodeProcess.ros_node("ff_teleop", "teleop_node"),
        NodeProcess.ros_node("ff_console", "console_node", "-p", "port:=0", "-p", "foxglove_port:=0"),
    ]
    sim, console = processes[0], processes[3]
    rows = []
    try:
        url = re.search(r"(http://\S+)", console.wait_for_line(r"ff console: open http://", 30)).group(1)
        foxglove_port = int(console.wait_for_line(r"Foxglove .*on ws://", 5).rsplit(":", 1)[1])
        processes[2].wait_for_line("teleop ready", 60)
        rows.append({"case": "no client", **measure(console.process.pid, sim.process.pid)})
        with chromium() as browser:
            page = browser.new_page(viewport={"width": 1280, "height": 720})
            page.goto(url)
            page.wait_for_function(
                "() => window.ffConsole && ffConsole.stats.sceneUpdates > 20", timeout=60000
            )
            page.wait_for_function(
                "() => document.getElementById('region-label').textContent !== ''", timeout=60000
            )
            rows.append(
                {"case": "page (regions drawn)", **measure(console.process.pid, sim.process.pid, page)}
            )
            client = FoxgloveClient(foxglove_port)
            client.receive(lambda: {"/joint_states", "/tf"} <= set(client.channels), 10, "channels")
            client.send_json(
                {
                    "op": "subscribe",
                    "subscriptions": [
                        {"id": i, "channelId": client.channels[t]["id"]}
                        for i, t in enumerate(("/joint_states", "/tf"))
                    ],
                }
            )
            drain = FoxgloveDrain(client)
            rows.append(
                {
                    "case": "page + Foxglove (joint_states, tf)",
                    **measure(console.process.pid, sim.process.pid, page),
                    "Foxglove msgs/s": drain.rate(),
                }
            )
            client.close()
    finally:
        for process in reversed(processes):
            process.stop()
        directory.cleanup()
    return rows


class FoxgloveDrain:
    """Reads the Foxglove client's socket in a thread during the window (a client that keeps up)."""

    def __init__(self, client):
        import threading

        self.client, self.count, self.start = client, 0, time.monotonic()
        self.thread = threading.Thread(target=self.read, daemon=True)
        self.thread.start()

    def read(self) -> None:
        try:
            while True:
                if isinstance(self.client.socket.recv(timeout=30), bytes):
                    self.count += 1
        except Exception:  # the socket closes when the window ends
            return

    def rate(self) -> float:
        return self.count / (time.monotonic() - self.start)


if __name__ == "__main__":
    print(json.dumps(run(), indent=1))
