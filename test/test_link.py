"""The delayed link of issue 20: ff_teleop.link's delay line against its stated distribution (delay
uniform on delay * [1 - jitter, 1 + jitter], Bernoulli loss, seeded), and ``ff link`` across two DDS
domains: messages arrive after the set delay, measured against the sender's stamp, each direction its own,
and the fraction lost matches the set loss within a binomial bound."""

import math
import os
import time

import numpy as np
import pytest

from ff_teleop.link import DelayLine, delay_summary
from ros_helpers import NodeProcess, running

Z_BOUND = 4.5
"""Standard deviations a count may stray from its expectation (a false failure once in ~300,000 runs)."""


def binomial_bound(n: int, p: float) -> float:
    return Z_BOUND * math.sqrt(n * p * (1.0 - p))


def uniform_ks_distance(samples: np.ndarray, low: float, high: float) -> float:
    """Kolmogorov-Smirnov distance of ``samples`` from the uniform distribution on [low, high]."""
    x = np.sort(samples)
    cdf = np.clip((x - low) / (high - low), 0.0, 1.0)
    n = x.size
    return float(max(np.max(np.arange(1, n + 1) / n - cdf), np.max(cdf - np.arange(n) / n)))


def test_the_delay_line_draws_its_stated_distribution():
    n, delay, jitter, loss = 20_000, 0.6, 0.1, 0.05
    line = DelayLine(delay, jitter, loss, seed=7)
    releases = [line.push(i, now=100.0) for i in range(n)]
    kept = np.array([r for r in releases if r is not None]) - 100.0
    assert abs(line.lost - n * loss) <= binomial_bound(n, loss)
    assert line.lost + kept.size == n == line.received
    # KS at a 1e-4 level: 1.95 / sqrt(n) (the asymptotic critical value, Smirnov).
    assert uniform_ks_distance(kept, delay * (1 - jitter), delay * (1 + jitter)) < 1.95 / math.sqrt(kept.size)
    assert kept.min() >= delay * (1 - jitter) and kept.max() <= delay * (1 + jitter)
    # ... and a wrong distribution is told apart (the test can fail): the same samples against a 2 % shift.
    assert uniform_ks_distance(kept, delay * 1.02 * (1 - jitter), delay * 1.02 * (1 + jitter)) > 0.05
    # Released in release order, all of them, each once.
    out = line.due(100.0 + delay * (1 - jitter) - 1e-9)
    assert out == [] and len(line) == kept.size
    out = line.due(101.0)
    assert sorted(out) == sorted(i for i, r in enumerate(releases) if r is not None) and len(line) == 0
    order = [releases[i] for i in out]
    assert order == sorted(order)


def test_the_delay_line_is_reproduced_by_its_seed_and_refuses_bad_settings():
    a, b = DelayLine(0.3, 0.5, 0.2, seed=3), DelayLine(0.3, 0.5, 0.2, seed=3)
    assert [a.draw() for _ in range(50)] == [b.draw() for _ in range(50)]
    for bad, what in ((dict(delay=-1.0), "delay must be >= 0"), (dict(jitter=1.5), "jitter must be <= 1"),
                      (dict(loss=math.nan), "loss must be a number"), (dict(delay=61.0), "delay must be <= 60")):  # fmt: skip
        with pytest.raises(ValueError, match=what):
            DelayLine(**bad)
    assert delay_summary([0.5, 0.7])["mean_s"] == pytest.approx(0.6)


def _answer(request, response):
    response.success, response.message = True, f"answered {request.data}"
    return response


@pytest.mark.link_timing
def test_ff_link_delays_each_direction_by_its_own_delay_and_loses_the_set_fraction():
    """``ff link`` between two domains of this test: 200 stamped messages each way at 100 Hz, uplink held
    0.3 s and downlink 0.15 s (jitter 10 %, loss 20 %). Each message that arrives arrived within the set
    delay's range of its stamp, with a tolerance of 100 ms late (this loaded machine's scheduling and
    delivery; 5 ms early: the two clocks are one), and the number that arrived is within 4.5 binomial
    standard deviations of 80 %. Waits on the bridge's own report (nothing held) and on the counts. A
    service of the robot side is answered on the operator side, after both delays at least.

    Run by ``make delay``, not ``make test``: on a loaded machine the bridge itself falls behind (measured
    at load 5-8 beside make test's other phase: held up to 0.55 s in the bridge for a 0.33 s delay, 0.93 s
    from the sender at the 95th percentile); what the link is measured to do is reported next to every
    result instead (``ff link``'s summary, docs/delay.md)."""
    import rclpy
    from geometry_msgs.msg import TwistStamped
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    operator_domain = int(os.environ["ROS_DOMAIN_ID"])
    robot_domain = operator_domain % 232 + 1
    n, jitter, loss, delays = 200, 0.1, 0.2, {"up": 0.3, "down": 0.15}
    bridge = NodeProcess.ff(
        "link", "--operator-domain", str(operator_domain), "--robot-domain", str(robot_domain),
        "--uplink-delay", str(delays["up"]), "--downlink-delay", str(delays["down"]),
        "--jitter", str(jitter), "--loss", str(loss), "--seed", "5", "--discovery-period", "0.1",
        "--report-period", "0.1",
    )  # fmt: skip
    contexts, nodes = [], []
    with running(bridge):
        bridge.wait_for_line("ff link ready")
        for domain, name in ((operator_domain, "operator_probe"), (robot_domain, "robot_probe")):
            context = Context()
            rclpy.init(context=context, domain_id=domain)
            contexts.append(context)
            nodes.append(rclpy.create_node(name, context=context))
        try:
            operator, robot = nodes
            qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
            received = {"up": [], "down": []}

            def on(way):
                def store(message, info):  # the time DDS received it, not when this loop took it
                    stamp = message.header.stamp.sec * 10**9 + message.header.stamp.nanosec
                    received[way].append(
                        ((info["received_timestamp"] - stamp) * 1e-9, message.header.frame_id)
                    )

                return store

            publishers = {
                "up": operator.create_publisher(TwistStamped, "/link_test/up", qos),
                "down": robot.create_publisher(TwistStamped, "/link_test/down", qos),
            }
            robot.create_subscription(TwistStamped, "/link_test/up", on("up"), qos)
            operator.create_subscription(TwistStamped, "/link_test/down", on("down"), qos)
            executors = [SingleThreadedExecutor(context=c) for c in contexts]
            for node, each in zip(nodes, executors, strict=True):
                each.add_node(node)

            def spin(until, timeout, what):
                deadline = time.monotonic() + timeout
                while not until():
                    assert time.monotonic() < deadline, (
                        f"timed out waiting for {what}\n{''.join(bridge.lines)}"
                    )
                    for each in executors:
                        each.spin_once(timeout_sec=0.005)

            # The bridge's subscriptions and publishers matched on both sides.
            spin(
                lambda: (
                    all(p.get_subscription_count() >= 1 for p in publishers.values())
                    and robot.count_publishers("/link_test/up") >= 1
                    and operator.count_publishers("/link_test/down") >= 1
                ),
                30,
                "the bridge's routes",
            )

            def send(frame_id: str) -> None:
                for publisher in publishers.values():
                    message = TwistStamped()
                    message.header.stamp = operator.get_clock().now().to_msg()
                    message.header.frame_id = frame_id
                    publisher.publish(message)

            # Seen in the graph is not yet matched end to end (a sample sent before the bridge's reader
            # matched is delivered on the match, late): the measured stream begins once a warm-up message
            # came through each way.
            warm_ups = 0

            def came_through() -> bool:
                nonlocal warm_ups
                if all(any(i == "warm-up" for _, i in received[w]) for w in received):
                    return True
                send("warm-up")
                warm_ups += 1
                return False

            spin(came_through, 30, "a warm-up message through each way")
            sent = 0
            next_send = time.monotonic()
            while sent < n:
                if time.monotonic() >= next_send:
                    send(str(sent))
                    sent += 1
                    next_send += 0.01
                for each in executors:
                    each.spin_once(timeout_sec=0.002)
            # The bridge reports every 0.1 s: wait until it holds nothing more, then for what it forwarded.
            forwarded = {}
            for way, name in (("up", "uplink"), ("down", "downlink")):
                line = bridge.wait_for_line(
                    rf"ff link {name}: \d+ forwarded of {n + warm_ups} \(\d+ lost, 0 held\)", 30
                )
                forwarded[way] = int(line.split(": ")[1].split()[0])
            spin(
                lambda: all(len(received[w]) >= forwarded[w] for w in received), 10, "the forwarded messages"
            )
            # A service on the robot side, called from the operator's: the request waits the uplink's
            # delay, the response the downlink's (each lost one costs a resend: one more delay).
            from std_srvs.srv import SetBool

            robot.create_service(
                SetBool, "/link_test/service", lambda request, response: _answer(request, response)
            )
            client = operator.create_client(SetBool, "/link_test/service")
            spin(client.service_is_ready, 30, "the service on the operator side")
            began = time.monotonic()
            future = client.call_async(SetBool.Request(data=True))
            spin(future.done, 30, "the service's answer")
            round_trip = time.monotonic() - began
            assert future.result().message == "answered True" and future.result().success
            assert round_trip >= (delays["up"] + delays["down"]) * (1 - jitter) - 0.005, round_trip
            # An action of the robot side (the planner's type), from the operator's: goal, feedback, result.
            from rclpy.action import ActionClient, ActionServer

            from ff_msgs.action import Optimize

            def execute(handle):
                for _ in range(20):  # 20 % loss: all 20 lost once in 1e14
                    handle.publish_feedback(Optimize.Feedback())
                handle.succeed()
                return Optimize.Result(success=True, message="optimized")

            ActionServer(robot, Optimize, "/link_test/optimize", execute)
            action = ActionClient(operator, Optimize, "/link_test/optimize")
            spin(action.server_is_ready, 30, "the action on the operator side")
            feedback = []
            goal = action.send_goal_async(Optimize.Goal(), feedback_callback=feedback.append)
            spin(goal.done, 30, "the goal's acceptance")
            result = goal.result().get_result_async()
            spin(result.done, 30, "the action's result")
            assert result.result().result.message == "optimized"
            spin(lambda: feedback, 10, "the action's feedback")  # a topic: each may be lost
        finally:
            for node in nodes:
                node.destroy_node()
            for context in contexts:
                context.try_shutdown()
    for way, delay in delays.items():
        measured = [(age, i) for age, i in received[way] if i != "warm-up"]
        ages = np.array([age for age, _ in measured])
        ids = [int(i) for _, i in measured]
        assert len(set(ids)) == len(ids), f"{way}: a message forwarded twice"
        assert len(received[way]) == forwarded[way]  # DDS lost none: reliable on both sides
        assert abs(len(ids) - n * (1 - loss)) <= binomial_bound(n, loss), (way, len(ids))
        low, high = delay * (1 - jitter), delay * (1 + jitter)
        assert ages.min() >= low - 0.005 and ages.max() <= high + 0.1, (
            way,
            ages.min(),
            ages.max(),
            [(i, round(a, 3)) for a, i in zip(ages, ids, strict=True) if a > high + 0.1][:20],
            "".join(bridge.lines[-60:]),
        )
        assert np.median(ages) == pytest.approx(delay, abs=0.03), way  # uniform: median = delay
    assert bridge.process.returncode == 0, "".join(bridge.lines)
    output = "".join(bridge.lines)
    assert "ff link uplink: " in output and "from_sender" in output


@pytest.mark.parametrize(
    ("arguments", "why"),
    [
        (["--robot-domain", "5"], "must differ"),
        (["--uplink-delay", "nan"], "delay must be a number"),
        (["--downlink-delay", "-1"], "delay must be >= 0"),
        (["--jitter", "1.5"], "jitter must be <= 1"),
        (["--loss", "2"], "loss must be <= 1"),
        (["--robot-domain", "300"], "DDS domain id"),
    ],
)
def test_ff_link_refuses_bad_settings_in_one_line_before_starting(arguments, why, capsys):
    from ff_bringup.cli import main

    assert main(["link", "--operator-domain", "5", "--robot-domain", "6", *arguments]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and why in err[0], err
