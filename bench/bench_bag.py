"""Bag tools benchmark: sustained lossless recording rate, loss when the recorder is killed, and
the writer's own throughput.

1. ``ff record`` in one process, ``bench/paced_publisher.py`` in another sending
   sensor_msgs/JointState (7 joints, reliable) at 100 Hz ... 20 kHz for 2 s each, with rclpy's
   default SingleThreadedExecutor and with ``rclpy.experimental.EventsExecutor``. Lossless means
   every index 0..N-1 is in the bag once.
2. The recorder SIGKILLed while this process publishes at 1 kHz, then ``ff bag recover``: messages
   lost with the default 100 ms flush period and with flushing left to full 768 KiB chunks
   (rosbag2's behaviour).
3. :class:`~ff_bag.writer.BagWriter` alone writing 50 000 JointStates per storage setting, and split
   into a file per MiB.

Run with the workspace sourced: ``python bench/bench_bag.py`` (``make bench`` runs it with the others).
"""

import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

from ff_bag.reader import BagReader
from ff_bag.recover import recover
from ff_bag.schema import type_description_hash
from ff_bag.writer import BagWriter, storage_options

RATES_HZ = (100, 1000, 5000, 10000, 20000)
EXECUTORS = ("single", "events")
SECONDS_PER_RATE = 2.0
KILL_RATE_HZ, KILL_COUNT = 1000, 2000
WRITER_MESSAGES = 50_000
WRITER_SETTINGS = {
    "none (rosbag2 default)": storage_options("none", flush_period=None),
    "zstd default level": storage_options("none", compression="zstd", flush_period=None),
    "zstd_fast preset": storage_options("zstd_fast", flush_period=None),
    "zstd_small preset": storage_options("zstd_small", flush_period=None),
    "lz4 default level": storage_options("none", compression="lz4", flush_period=None),
    # Splitting's cost: a file finished (summary, footer, metadata) and one opened every 1 MiB.
    "none, split every 1 MiB": storage_options("none", flush_period=None, max_bag_size=2**20),
}
TOPIC = "/bench/joint_states"
JOINT_STATE = "sensor_msgs/msg/JointState"
_TOOL = [sys.executable, "-m", "ff_bringup.cli"]
_PUBLISHER = [sys.executable, str(Path(__file__).with_name("paced_publisher.py"))]


def _start_recorder(bag: Path, *options) -> subprocess.Popen:
    recorder = subprocess.Popen(
        [*_TOOL, "record", "-o", str(bag), TOPIC, *options],
        stdout=subprocess.PIPE,
        text=True,
        env=dict(os.environ),
    )
    for line in recorder.stdout:
        if "ready" in line:
            return recorder
    raise RuntimeError(f"recorder for {bag} exited before it was ready")


def _publish(count: int, rate: float) -> float:
    """Run the paced publisher to completion; returns the rate it achieved (Hz)."""
    result = subprocess.run(
        [*_PUBLISHER, "--count", str(count), "--rate", str(rate), "--topic", TOPIC],
        capture_output=True,
        text=True,
        timeout=120,
    )
    if result.returncode != 0 or "acked=True" not in result.stdout:
        raise RuntimeError(f"publisher failed: {result.stdout} {result.stderr}")
    return float(result.stdout.split("(")[1].split(" Hz")[0])


def _indices(bag: Path) -> list[int]:
    with BagReader(bag) as reader:
        return [deserialize_message(m.data, JointState).header.stamp.sec for m in reader.messages()]


def recording_rates(workdir: Path) -> list[dict]:
    rows = []
    for executor in EXECUTORS:
        for rate in RATES_HZ:
            count = int(rate * SECONDS_PER_RATE)
            bag = workdir / f"rate_{executor}_{rate}"
            recorder = _start_recorder(bag, "--executor", executor)
            try:
                achieved = _publish(count, rate)
            finally:
                recorder.send_signal(signal.SIGINT)
                recorder.wait(30)
            indices = _indices(bag)
            rows.append(
                {
                    "case": "record",
                    "executor": executor,
                    "rate_hz": rate,
                    "achieved_hz": round(achieved),
                    "published": count,
                    "recorded": len(indices),
                    "lossless": indices == list(range(count)),
                }
            )
    return rows


def _publish_until_killed(recorder: subprocess.Popen) -> list[int]:
    """Publish at KILL_RATE_HZ from this process; SIGKILL the recorder once KILL_COUNT are out.
    Returns the send time (ns) of every message published before the kill."""
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node("ff_bench_kill_publisher", context=context, start_parameter_services=False)
        publisher = node.create_publisher(
            JointState, TOPIC, QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        )
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        while publisher.get_subscription_count() == 0:
            executor.spin_once(timeout_sec=0.01)
        message = JointState(name=["joint_1"], position=[0.0])
        sent_at: list[int] = []
        start = time.monotonic()

        def publish_due() -> None:
            while len(sent_at) < min(KILL_COUNT, int((time.monotonic() - start) * KILL_RATE_HZ) + 1):
                message.header.stamp.sec = len(sent_at)
                sent_at.append(time.time_ns())
                publisher.publish(message)

        node.create_timer(1.0 / KILL_RATE_HZ, publish_due)
        while len(sent_at) < KILL_COUNT:
            executor.spin_once(timeout_sec=0.01)
        recorder.send_signal(signal.SIGKILL)
        recorder.wait(30)
        executor.shutdown()
        return sent_at
    finally:
        rclpy.shutdown(context=context)


def kill_losses(workdir: Path) -> list[dict]:
    rows = []
    for label, flush_period in (("100 ms flush (default)", "0.1"), ("full chunks only (rosbag2)", "3600")):
        bag = workdir / f"kill_{flush_period}"
        recorder = _start_recorder(bag, "--flush-period", flush_period)
        try:
            sent_at = _publish_until_killed(recorder)
        finally:
            recorder.kill()
        recovered = recover(bag / f"{bag.name}_0.mcap", workdir / f"recovered_{flush_period}")
        lost = len(sent_at) - recovered.metadata.message_count
        rows.append(
            {
                "case": "kill",
                "flushing": label,
                "rate_hz": KILL_RATE_HZ,
                "published": len(sent_at),
                "recovered": recovered.metadata.message_count,
                "lost": lost,
                "lost_ms": round(lost / KILL_RATE_HZ * 1e3),
            }
        )
    return rows


def writer_throughput(workdir: Path) -> list[dict]:
    message = JointState(name=[f"joint_{i + 1}" for i in range(7)], position=[0.1] * 7, velocity=[0.2] * 7)
    payloads = []
    for i in range(WRITER_MESSAGES):
        message.header.stamp.sec = i
        message.position[0] = i * 1e-3
        payloads.append(serialize_message(message))
    type_hash = type_description_hash(JOINT_STATE)
    rows = []
    for label, options in WRITER_SETTINGS.items():
        bag = workdir / f"writer_{len(rows)}"
        start = time.perf_counter()
        with BagWriter(bag, options) as writer:
            channel = writer.add_topic(TOPIC, JOINT_STATE, [], type_hash)
            for i, payload in enumerate(payloads):
                writer.write(channel, 10**18 + i * 10**5, 10**18 + i * 10**5, payload)
        seconds = time.perf_counter() - start
        raw_bytes = sum(len(p) for p in payloads)
        rows.append(
            {
                "case": "writer",
                "storage": label,
                "messages": WRITER_MESSAGES,
                "msgs_per_s": round(WRITER_MESSAGES / seconds),
                "mb_per_s": round(raw_bytes / seconds / 1e6, 1),
                "files": len(writer.paths),
                "file_vs_payload": round(sum(path.stat().st_size for path in writer.paths) / raw_bytes, 3),
            }
        )
    return rows


def run() -> list[dict]:
    with tempfile.TemporaryDirectory(prefix="ff_bench_bag_") as workdir:
        workdir = Path(workdir)
        return recording_rates(workdir) + kill_losses(workdir) + writer_throughput(workdir)


def _table(rows: list[dict]) -> str:
    columns = [key for key in rows[0] if key != "case"]
    widths = {c: max(len(c), *(len(str(row[c])) for row in rows)) for c in columns}
    lines = ["  ".join(c.ljust(widths[c]) for c in columns), "  ".join("-" * widths[c] for c in columns)]
    lines += ["  ".join(str(row[c]).ljust(widths[c]) for c in columns) for row in rows]
    return "\n".join(lines)


def main() -> None:
    rows = run()
    for case, title in (
        ("record", "Recording JointState from another process (reliable, 2 s per rate)"),
        (
            "kill",
            f"Recorder SIGKILLed at {KILL_RATE_HZ} Hz after {KILL_COUNT} messages, then recovered",
        ),
        ("writer", f"BagWriter alone, {WRITER_MESSAGES} JointState messages"),
    ):
        print(f"\n{title}\n{_table([row for row in rows if row['case'] == case])}")
    print()
    for executor in EXECUTORS:
        lossless = [row["rate_hz"] for row in rows if row.get("executor") == executor and row["lossless"]]
        print(f"highest lossless rate, {executor} executor: {max(lossless) if lossless else 'none'} Hz")


if __name__ == "__main__":
    main()
