"""A burst of service calls (issue 15 item 7): ``count`` ``~/pause`` calls sent at once to ff_teleop by
one client, every answer awaited; how many were answered and how long the last took.

    python -m hostile.service_burst          (from test/)
"""

from __future__ import annotations

import sys
import time


def burst(node, client, count: int, timeout: float = 60.0) -> dict:
    """``count`` SetBool calls (alternating pause and resume, ending resumed) at once; answers awaited until
    none has come for ``timeout`` s (a loaded machine answers slower, not fewer: a lost call stalls)."""
    import rclpy
    from std_srvs.srv import SetBool

    from ros_helpers import spin_until

    spin_until(node, client.service_is_ready, what=f"service {client.srv_name}")
    start = time.monotonic()
    futures = [client.call_async(SetBool.Request(data=k % 2 == 0)) for k in range(count - count % 2)]
    sent = time.monotonic() - start
    deadline, answered_so_far = start + timeout, 0
    while not all(f.done() for f in futures) and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
        if (done := sum(f.done() for f in futures)) > answered_so_far:
            deadline, answered_so_far = time.monotonic() + timeout, done
    answered = [f for f in futures if f.done()]
    for future in futures:
        if not future.done():
            client.remove_pending_request(future)
    wrong = [
        k
        for k, f in enumerate(futures)
        if f.done() and f.result().message != ("paused" if k % 2 == 0 else "resumed")
    ]
    return {
        "calls": len(futures),
        "answered": len(answered),
        "wrong answers": len(wrong),
        "sent in (s)": sent,
        "all answered in (s)": time.monotonic() - start if len(answered) == len(futures) else float("nan"),
    }


def measure(count: int = 2000) -> list[dict]:
    import rclpy
    from rclpy.qos import QoSProfile, qos_profile_services_default
    from std_srvs.srv import SetBool

    from ros_helpers import NodeProcess

    teleop = NodeProcess.ros_node("ff_teleop", "teleop_node", "-p", "singular_regions:=false")
    rows = []
    try:
        teleop.wait_for_line("teleop ready", timeout=60)
        rclpy.init()
        node = rclpy.create_node("hostile_service_burst")
        deep = QoSProfile(depth=count, reliability=qos_profile_services_default.reliability)
        for name, qos in (("default (depth 10)", qos_profile_services_default), (f"depth {count}", deep)):
            client = node.create_client(SetBool, "/ff_teleop/pause", qos_profile=qos)
            rows.append({"client QoS": name, **burst(node, client, count)})
            node.destroy_client(client)
        node.destroy_node()
    finally:
        rclpy.try_shutdown()
        teleop.stop()
    return rows


if __name__ == "__main__":
    import pathlib

    sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))
    for row in measure():
        print(row)
