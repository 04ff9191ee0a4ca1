"""ff_teleop over a delayed link (issue 20): ``expected_link_delay`` widens the stamp rule by the link's
delay and only that; each command drives the arm for the interval it was sent for, on the sender's clock,
however late or jittered it arrives; bad values of the parameter stop the node with the reason."""

import json
import os
import pathlib
import subprocess
import sys

import numpy as np
import pytest

from ff_kinematics import FreeFloatingRobot, TargetSatellite
from ff_teleop import Controller, ControllerConfig, Resolver, Status
from ff_teleop.command_age import staleness
from hostile import one_line_refusal

ROBOT = FreeFloatingRobot.reference("tecsas")
Q = np.array([0.392, -0.475, -0.45, 1.43, -1.133, 0.497, -1.728])
BASE = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
TWIST = np.array([0.01, -0.004, 0.003, 0.0, 0.01, -0.006])
RESOLVER = Resolver(ROBOT, target=TargetSatellite.reference())


def controller(**config) -> Controller:
    return Controller(Resolver(ROBOT, target=TargetSatellite.reference()), ControllerConfig(**config))


def fresh_state(c: Controller, now: float) -> None:
    c.update_joint_positions(Q, now)
    c.update_base_pose(BASE, now)


@pytest.mark.parametrize(("stamp_age", "moves"), [(0.6, True), (0.69, True), (0.71, False), (2.0, False)])
def test_with_a_0_6_s_link_a_twist_stamped_0_6_s_ago_moves_the_arm_and_one_2_s_old_does_not(stamp_age, moves):
    c = controller(expected_link_delay=0.6)  # incoming_command_timeout 0.1 s: fresh up to 0.7 s
    fresh_state(c, 100.0)
    c.update_command(TWIST, "world", 100.0, sent=100.0 - stamp_age)
    result = c.step(100.0)
    if moves:  # the resolver's answer to the twist, as on a LAN
        assert result.status is Status.NO_WARNING
        np.testing.assert_array_equal(result.joint_rates, RESOLVER.resolve(Q, BASE, TWIST).joint_rates)
        assert np.abs(result.joint_rates).max() > 1e-4
    else:
        assert result.status is Status.COMMAND_STALE and f"stamped {stamp_age:.3f} s ago" in result.detail
        assert "expected_link_delay 0.6 s" in result.detail and not np.any(result.joint_rates)


@pytest.mark.parametrize(
    ("arrival", "stamp", "why"),
    [
        (9.85, 9.3, "no command for 0.150 s"),  # by arrival: unchanged, the link's delay does not widen it
        (9.99, 10.15, "0.150 s in the future"),  # the clock tolerance: unchanged
        (9.99, 6.0, "command stamped 4.000 s ago"),  # resent after a 4 s partition
    ],
)
def test_the_other_stale_rules_are_unchanged_by_the_link_delay(arrival, stamp, why):
    age = staleness(10.0, arrival, stamp, timeout=0.1, expected_delay=0.6)
    assert why in age.reason
    assert staleness(10.0, 9.99, 9.4, timeout=0.1, expected_delay=0.6).reason == ""  # 0.6 s: fresh


def test_the_parameter_has_a_hard_bound():
    assert ControllerConfig(expected_link_delay=10.0).expected_link_delay == 10.0
    for bad, why in ((10.01, "<= 10 (s)"), (-0.1, ">= 0 (s)"), (float("nan"), "got NaN")):
        with pytest.raises(ValueError, match=rf"expected_link_delay must .*{why[:4]}"):
            ControllerConfig(expected_link_delay=bad)


def test_a_command_drives_the_arm_for_the_interval_it_was_sent_for_however_it_arrives():
    """An operator at 50 Hz: twist k stamped s_k = 20 ms k, each arriving after a delay drawn between
    0.5 and 0.63 s (seeded) over a link expected at 0.6 s: a quarter arrive later than that. Stepped at
    1 kHz, a command whose successor arrived in time is in effect (its tag) for at most the 20 ms to the
    next stamp — exactly that when it was in time too, less when it was late; one whose successor is late
    or lost, until it goes stale (as a lost packet on a LAN). Taking each command on arrival instead would
    hold some for the link's jitter (checked: the test can tell the two apart)."""
    delay, period, moving = 0.6, 0.02, 25
    rng = np.random.default_rng(20)
    stamps = period * np.arange(100)
    arrivals = stamps + rng.uniform(0.5, 0.63, stamps.size)
    c = controller(expected_link_delay=delay)
    events = sorted(
        [(a, 0, k) for k, a in enumerate(arrivals)] + [(t, 1, None) for t in np.arange(0, 2.8, 1e-3)]
    )
    in_effect: dict[int, int] = {}  # tag -> steps in effect
    moving_steps = 0
    for time, kind, k in events:
        if kind == 0:
            c.update_command(TWIST if k < moving else np.zeros(6), "world", time, sent=stamps[k], tag=k)
            continue
        fresh_state(c, time)
        result = c.step(time)
        if result.status is not Status.COMMAND_STALE and c.command_tag is not None:
            in_effect[c.command_tag] = in_effect.get(c.command_tag, 0) + 1
            if c.command_tag < moving:
                moving_steps += 1
                np.testing.assert_array_equal(
                    result.joint_rates, RESOLVER.resolve(Q, BASE, TWIST).joint_rates
                )
    step, timeout = 1e-3, 0.1
    on_time = arrivals - stamps <= delay
    for k, steps in in_effect.items():
        if k + 1 < stamps.size and on_time[k + 1]:  # the next one came in time: its sent interval at most
            assert steps * step <= period + 1.5 * step, (k, steps)
            if on_time[k]:
                assert steps * step == pytest.approx(period, abs=1.5 * step), (k, steps)
        else:  # the next one late or none: as a lost packet on a LAN, until it goes stale at the latest
            assert steps * step <= timeout + 1.5 * step, (k, steps)
    late_with_next_on_time = [
        k for k in in_effect if not on_time[k] and k + 1 < stamps.size and on_time[k + 1]
    ]
    assert len(late_with_next_on_time) >= 5
    assert moving_steps * step > 0.3  # it moved
    by_arrival = np.sort(arrivals)
    assert np.diff(by_arrival).max() > period + 0.04  # taken on arrival, some would be held 60 ms or more


def test_a_late_command_takes_effect_on_arrival_and_only_for_what_is_left_of_its_interval():
    c = controller(expected_link_delay=0.6)
    fresh_state(c, 10.0)
    c.update_command(np.zeros(6), "world", 10.0, sent=9.4, tag="zero")  # 0.6 s on the way: at once
    assert c.step(10.0).status is Status.NO_WARNING and c.command_tag == "zero"
    c.update_command(TWIST, "world", 10.05, sent=9.42, tag="late")  # 0.63 s: 30 ms late, at once
    assert c.step(10.05).status is Status.NO_WARNING and c.command_tag == "late"
    c.update_command(np.zeros(6), "world", 10.06, sent=9.44, tag="next")  # 20 ms late
    assert c.step(10.06).status is Status.NO_WARNING and c.command_tag == "next"  # "late": 10 of its 20 ms
    c.update_command(TWIST, "world", 10.07, sent=9.43, tag="reordered")  # older than the one in effect
    fresh_state(c, 10.07)
    assert c.step(10.07).status is Status.NO_WARNING and c.command_tag == "next"  # dropped
    assert c.next_deadline(10.07) == pytest.approx(10.14)  # "next" stale 0.7 s after its stamp


def test_an_invalid_command_halts_at_once_and_drops_those_waiting():
    c = controller(expected_link_delay=0.6, state_timeout=1.0)
    fresh_state(c, 10.0)
    c.update_command(TWIST, "world", 10.0, sent=9.9)  # 0.1 s on the way: due at 10.5
    assert c.next_deadline(10.0) == pytest.approx(10.5)
    with pytest.raises(ValueError, match="NaN"):
        c.update_command([np.nan, 0, 0, 0, 0, 0], "world", 10.01, sent=9.91)
    fresh_state(c, 10.6)
    result = c.step(10.6)
    assert result.status is Status.INVALID_COMMAND and not np.any(result.joint_rates)


@pytest.mark.parametrize(
    ("value", "why"),
    [("-0.1", "value: -0.1"), (".nan", "value: nan"), ("10.5", "value: 10.5")],
)
def test_bad_link_delays_stop_the_node_with_the_reason(value, why):
    """teleop_node started with the parameter (a forked child of one process that imported the node:
    hostile.node_arguments) exits 2 and prints the reason."""
    run = subprocess.run(
        [sys.executable, "-m", "hostile.node_arguments", "--timeout", "30"],
        input=json.dumps([["ff_teleop", "teleop_node", ["-p", f"expected_link_delay:={value}"]]]),
        capture_output=True,
        text=True,
        timeout=90,
        cwd=pathlib.Path(__file__).parent,
        env={**os.environ, "RCUTILS_COLORIZED_OUTPUT": "0"},
    )
    assert run.returncode == 0, run.stderr
    [(code, output, _)] = json.loads(run.stdout)
    reason = one_line_refusal(code, output)
    assert "expected_link_delay" in reason and "Min: 0.0, Max: 10.0" in reason and why in reason, reason


def test_across_ff_link_a_twist_0_6_s_on_the_way_moves_the_arm_and_one_stamped_2_s_ago_does_not():
    """teleop_node (expected_link_delay 0.6) in the robot's domain, twists from the operator's through
    ``ff link`` (uplink 0.6 s): the arm is commanded by twists 0.6 s old — the status names them, no
    warning — and twists stamped 1.4 s before they were sent (2 s old on arrival) leave it stale."""
    import time

    import rclpy
    from geometry_msgs.msg import PoseStamped, TwistStamped
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import JointState

    from ff_msgs.msg import TeleopStatus
    from ff_msgs_py.convert import array_to_pose, array_to_twist
    from ros_helpers import NodeProcess, running

    operator_domain = int(os.environ["ROS_DOMAIN_ID"])
    robot_domain = operator_domain % 232 + 1
    bridge = NodeProcess.ff(
        "link", "--operator-domain", str(operator_domain), "--robot-domain", str(robot_domain),
        "--uplink-delay", "0.6", "--discovery-period", "0.1",
    )  # fmt: skip
    teleop = NodeProcess.ros_node(
        "ff_teleop", "teleop_node", "-p", "expected_link_delay:=0.6", "-p", "singular_regions:=false",
        env={"ROS_DOMAIN_ID": str(robot_domain)},
    )  # fmt: skip
    with running(bridge), running(teleop):
        bridge.wait_for_line("ff link ready")
        teleop.wait_for_line("teleop ready")
        contexts, nodes = [Context(), Context()], []
        for context, domain, name in zip(
            contexts, (operator_domain, robot_domain), ("operator", "robot"), strict=True
        ):
            rclpy.init(context=context, domain_id=domain)
            nodes.append(rclpy.create_node(f"link_delay_{name}", context=context))
        try:
            operator, robot = nodes
            twists = operator.create_publisher(TwistStamped, "/ff_teleop/twist_cmds", 10)
            joints = robot.create_publisher(JointState, "joint_states", 10)
            base = robot.create_publisher(PoseStamped, "base_pose", 10)
            statuses: list[TeleopStatus] = []
            robot.create_subscription(TeleopStatus, "/ff_teleop/status", statuses.append, 1000)
            executors = [SingleThreadedExecutor(context=c) for c in contexts]
            for node, executor in zip(nodes, executors, strict=True):
                executor.add_node(node)
            sent: set[tuple[int, int]] = set()

            def publish(stamp_lag: float) -> None:
                now = robot.get_clock().now()
                state = JointState(name=list(ROBOT.joint_names), position=[float(x) for x in Q])
                state.header.stamp = now.to_msg()
                joints.publish(state)
                pose = PoseStamped(pose=array_to_pose(BASE))
                pose.header.stamp, pose.header.frame_id = now.to_msg(), "world"
                base.publish(pose)
                twist = TwistStamped(twist=array_to_twist(TWIST))
                stamp = rclpy.time.Time(nanoseconds=now.nanoseconds - int(stamp_lag * 1e9)).to_msg()
                twist.header.stamp, twist.header.frame_id = stamp, "world"
                twists.publish(twist)
                sent.add((stamp.sec, stamp.nanosec))

            def commanding(stamp_lag: float, until, timeout: float, what: str) -> None:
                deadline, next_at = time.monotonic() + timeout, 0.0
                while not until():
                    assert time.monotonic() < deadline, f"timed out: {what}\n{''.join(bridge.lines[-20:])}"
                    if time.monotonic() >= next_at:
                        publish(stamp_lag)
                        next_at = time.monotonic() + 0.01
                    for executor in executors:
                        executor.spin_once(timeout_sec=0.002)

            def applied(status: TeleopStatus) -> bool:
                return status.code == TeleopStatus.NO_WARNING and (
                    (status.command_stamp.sec, status.command_stamp.nanosec) in sent
                )

            commanding(0.0, lambda: sum(map(applied, statuses)) >= 50, 60, "50 statuses of applied twists")
            ages = [
                (s.header.stamp.sec - s.command_stamp.sec)
                + (s.header.stamp.nanosec - s.command_stamp.nanosec) * 1e-9
                for s in statuses
                if applied(s)
            ]
            assert min(ages) >= 0.6 - 1e-3 and np.median(ages) < 0.7, (min(ages), np.median(ages))
            statuses.clear()

            def stale_by_stamp() -> bool:
                return sum("stamped 2.0" in s.text for s in statuses) >= 20

            commanding(1.4, stale_by_stamp, 30, "statuses of twists stamped 2 s before")
            late = [s for s in statuses if "stamped 2.0" in s.text]
            assert all(s.code == TeleopStatus.COMMAND_STALE for s in late)
        finally:
            for node in nodes:
                node.destroy_node()
            for context in contexts:
                context.try_shutdown()
