"""The operator console in a real browser (Debian's Chromium, Playwright) against the suite as processes.

ff_sim, ff_kinematics, ff_teleop, ff_planner and the console run as separate processes; this process is
the browser's driver and an rclpy node that listens to what the console publishes and to the suite.
Each check compares the page with an independent source: the rclpy subscriber, the planner's own cost
function, the chaser's position projected into the page's camera.
"""

import io
import json
import math
import re
import threading
import time
import urllib.parse

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import PoseStamped, TwistStamped
from PIL import Image
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from browser_helpers import chromium, live_console
from ff_kinematics import FreeFloatingRobot
from ff_msgs.msg import TeleopStatus
from ff_msgs_py.convert import joint_state_to_arrays, pose_to_array
from foxglove_client import FoxgloveClient
from ros_helpers import NodeProcess, wait_until

ROBOT = FreeFloatingRobot.reference("tecsas")
BACKGROUND = (5, 7, 10)  # the scene's clear colour, 0x05070a
LINEAR_SPEED = 0.02  # the page's default linear speed slider (m/s)
MAX_JOINT_RATE = 0.05  # rad/s, ff_teleop's max_joint_rate here: below tecsas's URDF limit (5 deg/s)


class Suite:
    """The test's rclpy node, spun in a thread: what the console and ff_teleop publish, as it comes."""

    def __init__(self):
        self.node = rclpy.create_node("console_probe")
        self.lock = threading.Lock()
        self.twists: list[tuple[float, TwistStamped]] = []  # (arrival time.time(), message)
        self.statuses: list[tuple[float, TeleopStatus]] = []
        self.commands: list[tuple[float, np.ndarray]] = []
        self.states: dict[tuple[int, int], JointState] = {}
        self.base_pose = None
        self.node.create_subscription(TwistStamped, "/ff_teleop/twist_cmds", self.keep(self.twists), 100)
        self.node.create_subscription(TeleopStatus, "/ff_teleop/status", self.keep(self.statuses), 100)
        self.node.create_subscription(
            Float64MultiArray,
            "joint_velocity_commands",
            lambda m: self.add(self.commands, np.array(m.data)),
            100,
        )
        self.node.create_subscription(JointState, "joint_states", self.on_state, 100)
        self.node.create_subscription(PoseStamped, "base_pose", self.on_base, 10)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def add(self, store: list, item) -> None:
        with self.lock:
            store.append((time.time(), item))
            del store[:-3000]

    def keep(self, store: list):
        return lambda message: self.add(store, message)

    def on_state(self, message: JointState) -> None:
        with self.lock:
            self.states[(message.header.stamp.sec, message.header.stamp.nanosec)] = message
            if len(self.states) > 500:
                del self.states[next(iter(self.states))]

    def on_base(self, message: PoseStamped) -> None:
        self.base_pose = pose_to_array(message)

    def copy(self, store: list) -> list:
        with self.lock:
            return list(store)

    def close(self) -> None:
        self.executor.shutdown()
        self.thread.join(5)
        self.node.destroy_node()


@pytest.fixture(scope="module")
def suite():
    processes = [
        NodeProcess.ros_node("ff_kinematics", "sim_node"),
        NodeProcess.ros_node("ff_kinematics", "kinematics_node", "-p", "singular_regions:=false"),
        NodeProcess.ros_node("ff_teleop", "teleop_node", "-p", f"max_joint_rate:={MAX_JOINT_RATE}"),
        NodeProcess.ros_node(
            "ff_planner",
            "planner_node",
            "-p",
            "max_iterations:=1",
            "-p",
            "sample_starts:=0",
            "-p",
            "dt:=0.9",
            "-p",
            "workers:=1",
        ),
    ]
    # scene_rate 20: the page renders in software; at the default 50 Hz it would load the machine the
    # timing checks run on (the rate itself is measured by bench/bench_console.py)
    console = NodeProcess.ros_node(
        "ff_console",
        "console_node",
        "-p",
        "port:=0",
        "-p",
        "foxglove_port:=0",
        "-p",
        "scene_rate:=20.0",
        "-p",
        "foxglove_teleop:=true",  # the Foxglove Teleop test below publishes
    )
    processes.append(console)
    rclpy.init()
    suite = Suite()
    try:
        line = console.wait_for_line(r"ff console: open http://", 30)
        suite.url = re.search(r"(http://\S+)", line).group(1)
        suite.foxglove_port = int(console.wait_for_line(r"Foxglove .*on ws://", 5).rsplit(":", 1)[1])
        suite.console = console
        for process, ready in zip(
            processes[:4], ("simulating", "serving J", "teleop ready", "ready"), strict=True
        ):
            process.wait_for_line(ready, 60)
        yield suite
    finally:
        suite.close()
        rclpy.try_shutdown()
        for process in reversed(processes):
            process.stop()


@pytest.fixture(scope="module")
def browser():
    with chromium() as browser:
        yield browser


@pytest.fixture(scope="module")
def page(browser, suite):
    """One console page for the module's tests (each leaves it as it found it)."""
    with live_console(browser, suite) as page:
        yield page


def banners_while(page, pattern: str, count: int = 10) -> list[dict]:
    """The band (class, text) at ``count`` successive statuses whose text, as the page shows it, matches
    the regex ``pattern`` (read in the page at the instant the status is shown)."""
    seen = []
    for _ in range(count):
        after = page.evaluate("() => ffConsole.ui.statusCount")
        handle = page.wait_for_function(
            """([after, pattern]) => {
                const text = document.getElementById('status-text').textContent;
                const band = document.getElementById('banner');
                return ffConsole.ui.statusCount > after && new RegExp(pattern).test(text)
                    && { status: text, code: document.getElementById('status-code').textContent,
                         banner: band.className, headline: band.textContent };
            }""",
            arg=[after, pattern],
            timeout=20000,
        )
        seen.append(handle.json_value())
    return seen


def test_an_idle_console_shows_no_stale_band(page, suite):
    """Before anyone touched anything: ff_teleop (jogging) says COMMAND_STALE, "no command received" —
    an idle arm at rest, which the page shows as such, not as a red "STALE: arm halted" band. (On this
    loaded machine a state can go stale now and then: that band is the truth, and not what is checked.)"""
    shown = banners_while(page, r"^command stale; no command (received|for [\d.]+ s)$")
    assert all(s["code"] == "COMMAND_STALE" and s["banner"] == "banner hidden" for s in shown), shown
    ros = {m.text for _, m in suite.copy(suite.statuses)}
    assert ros & {s["status"] for s in shown}  # what ff_teleop said, as rclpy received it


def test_page_loads_with_no_console_errors_and_nothing_from_elsewhere(page, suite):
    page.wait_for_function("() => ffConsole.stats.sceneUpdates > 10", timeout=20000)
    assert page.errors == []
    host = urllib.parse.urlsplit(suite.url).netloc
    assert page.requests and all(urllib.parse.urlsplit(url).netloc == host for url in page.requests), (
        page.requests
    )
    assert page.evaluate("() => !!document.querySelector('canvas#scene').getContext('webgl2')")


def test_canvas_renders_the_robot(page, suite):
    """The pixel where the chaser's base stands (its pose from ROS, projected with the page's camera) is
    the chaser's grey, not the background; a point of empty space far from every body is the background."""
    base = suite.base_pose
    assert base is not None
    box = page.locator("#scene").bounding_box()
    project = """([x, y, z]) => { const v = ffConsole.camera.position.clone(); v.set(x, y, z).project(ffConsole.camera);
        const c = document.getElementById('scene'); return [(v.x + 1) / 2 * c.clientWidth, (1 - v.y) / 2 * c.clientHeight]; }"""
    u, v = page.evaluate(project, base[:3].tolist())
    eu, ev = page.evaluate(project, [base[0], base[1] - 20.0, base[2] + 12.0])  # empty space above and aside
    image = Image.open(io.BytesIO(page.screenshot(clip=box))).convert("RGB")
    chaser = np.array([image.getpixel((int(u) + du, int(v) + dv)) for du in (-2, 0, 2) for dv in (-2, 0, 2)])
    empty = np.array(image.getpixel((int(eu), int(ev))))
    assert 0 < u < box["width"] and 0 < v < box["height"], (u, v)
    assert np.all(np.abs(chaser.astype(int) - BACKGROUND).sum(axis=1) > 150), chaser  # lit grey body
    assert np.abs(empty.astype(int) - BACKGROUND).sum() < 40, empty


def held_key_twists(suite, page, key: str) -> tuple[float, list]:
    """Hold ``key`` until ten twists arrived, release it: the release time (the page's keyup event, s since
    the epoch like the twists' stamps) and every twist that arrived from the press on."""
    start = time.time()
    page.keyboard.down(key)
    wait_until(
        lambda: sum(1 for t, _ in suite.copy(suite.twists) if t > start) >= 10,
        10,
        f"twists while {key} is held",
    )
    page.keyboard.up(key)
    released = page.evaluate("() => ffConsole.ui.lastKeyUp")
    wait_until(lambda: time.time() > released + 0.6, 2, "0.6 s after release")
    return released, [(t, m) for t, m in suite.copy(suite.twists) if t > start]


def stamp_of(time_message) -> float:
    return time_message.sec + time_message.nanosec * 1e-9


def stamp(message) -> float:
    return stamp_of(message.header.stamp)


@pytest.mark.parametrize("frame", ["world", "ee"])
def test_holding_w_publishes_plus_x_and_release_stops(page, suite, frame):
    if frame == "ee":
        page.keyboard.press("e")
        page.wait_for_function("() => document.getElementById('frame').textContent === 'ee'")
    released, twists = held_key_twists(suite, page, "w")
    if frame == "ee":
        page.keyboard.press("e")  # back to world for the other tests
    moving = [m for _, m in twists if m.twist.linear.x != 0.0]
    assert len(moving) >= 10
    for message in moving:
        assert message.header.frame_id == frame
        assert message.twist.linear.x == pytest.approx(LINEAR_SPEED)
        v, w = message.twist.linear, message.twist.angular
        assert (v.y, v.z, w.x, w.y, w.z) == (0.0, 0.0, 0.0, 0.0, 0.0)
    # released: the last non-zero twist is stamped within 0.2 s of the release, then a zero one, then nothing
    assert stamp(moving[-1]) < released + 0.2
    after = [m for _, m in twists if stamp(m) > stamp(moving[-1])]
    assert after and all(m.twist.linear.x == 0.0 for m in after)
    assert len(after) <= 2
    # streamed at 50 Hz while held (ff_teleop's command timeout is 0.1 s); the median, because on a loaded
    # machine any process can be descheduled for longer than that now and then
    intervals = np.diff([stamp(m) for m in moving])
    assert np.median(intervals) < 0.03, intervals


@pytest.mark.parametrize("how", ["hidden", "closed"])
def test_hidden_or_closed_page_stops_twists_and_teleop_halts(browser, suite, how):
    """Hidden: another tab comes to the front. (Headless Chromium then takes the focus away but keeps
    visibilityState 'visible'; Playwright's focus emulation, which makes every page look focused, is off.)"""
    with live_console(browser, suite) as page:
        context = page.context
        context.new_cdp_session(page).send("Emulation.setFocusEmulationEnabled", {"enabled": False})
        page.bring_to_front()
        start = time.time()
        page.keyboard.down("w")
        wait_until(
            lambda: any(t > start and np.abs(c).max() > 0 for t, c in suite.copy(suite.commands)),
            10,
            "arm moving",
        )
        if how == "hidden":
            context.new_page().bring_to_front()  # the console's tab goes to the background
            page.wait_for_function("() => document.visibilityState === 'hidden' || !document.hasFocus()")
        else:
            page.close()
        gone = time.time()
        wait_until(lambda: time.time() > gone + 1.0, 2, "1 s after the page went")
        twists = [m for t, m in suite.copy(suite.twists) if t > start]
        last_moving = max(stamp(m) for m in twists if m.twist.linear.x != 0.0)
        assert last_moving < gone + 0.1
        assert all(m.twist.linear.x == 0.0 for m in twists if stamp(m) > last_moving)
        # ff_teleop uses the last command for at most its 0.1 s timeout (measured on its status stamps from the
        # first cycle that used it, which is at or after its arrival; one 100 Hz cycle of slack), then goes stale
        last = max(stamp(m) for m in twists)
        statuses = [m for _, m in suite.copy(suite.statuses) if stamp(m) > last - 1.0]
        used = [
            stamp(m)
            for m in statuses
            if stamp_of(m.command_stamp) == last and m.code != TeleopStatus.COMMAND_STALE
        ]
        assert used and used[-1] - used[0] <= 0.1 + 0.011, (used[0], used[-1])
        assert any(m.code == TeleopStatus.COMMAND_STALE and stamp(m) > used[-1] for m in statuses)
        commands = [c for t, c in suite.copy(suite.commands) if t > gone + 0.5]
        assert commands and all(np.abs(c).max() == 0.0 for c in commands)


def test_status_text_matches_teleop_status(page, suite):
    page.keyboard.press("p")  # pause: ff_teleop's status says so
    wait_until(lambda: suite.copy(suite.statuses)[-1][1].code == TeleopStatus.PAUSED, 5, "PAUSED status")
    page.wait_for_function(
        "() => document.getElementById('status-code').textContent === 'PAUSED'", timeout=5000
    )
    shown = page.locator("#status-text").text_content()
    recent = {m.text for t, m in suite.copy(suite.statuses) if t > time.time() - 1.0}
    assert shown in recent
    assert page.locator("#banner").text_content().startswith("PAUSED")
    page.keyboard.press("p")
    wait_until(lambda: suite.copy(suite.statuses)[-1][1].code != TeleopStatus.PAUSED, 5, "resumed")
    page.wait_for_function(
        "() => document.getElementById('status-code').textContent !== 'PAUSED'", timeout=5000
    )
    code = page.locator("#status-code").text_content()
    names = {
        value: name for name, value in vars(TeleopStatus).items() if name.isupper() and isinstance(value, int)
    }
    assert code in {names[m.code] for t, m in suite.copy(suite.statuses) if t > time.time() - 1.0}


def test_plan_shows_progress_then_the_planners_start_and_resets_to_it(page, suite):
    from ff_planner import PlanningProblem, TrackingCost

    page.click("#btn-plan")
    page.wait_for_function(
        "() => { const p = document.getElementById('plan-progress'); return p.dataset.running === 'true' && p.value > 0 && p.value < p.max; }",
        timeout=60000,
    )
    assert re.match(r"\d+/\d+ starts", page.locator("#plan-progress-text").text_content())
    page.wait_for_function(
        "() => document.getElementById('plan-result').dataset.success === 'true'", timeout=120000
    )
    result = page.locator("#plan-result")
    q = np.array(json.loads(result.get_attribute("data-joint-positions")))
    shown_arc = float(re.search(r"planned start: ([\d.]+)°", result.text_content()).group(1))
    # the planner's own cost function, on the problem it solved, gives the arc the page shows for that q
    problem = json.loads(page.evaluate("() => ffConsole.lastPlan.problem"))
    arc = TrackingCost(PlanningProblem(**problem["problem"])).evaluate(q).arc_deg
    assert arc == pytest.approx(shown_arc, abs=0.05) and arc > 0
    assert page.evaluate("() => ffConsole.ghostVisible()")
    # Reset to plan: ff_sim's joints go to the planned start
    reset = time.time()
    page.click("#btn-reset")
    wait_until(
        lambda: any(
            np.allclose(joint_state_to_arrays(m, ROBOT.joint_names)[0], q, atol=1e-6)
            for m in list(suite.states.values())[-20:]
        ),
        10,
        "joint states at the planned start",
    )
    assert time.time() - reset < 10


def test_rate_bars_are_against_the_limit_teleop_enforces(page, suite):
    """While w is held, each joint's bar is |q̇| of the joint state the panel shows (the rclpy subscriber's
    copy of it) over ff_teleop's max_joint_rate as this test set it — not over the URDF's velocity limit."""
    page.wait_for_function("() => document.getElementById('rate-header').textContent === 'rate / limit'")
    names = list(ROBOT.joint_names)
    assert np.all(ROBOT.velocity_limits > 1.5 * MAX_JOINT_RATE)  # the URDF's limit would show other bars
    page.keyboard.down("w")
    try:
        compared = 0
        deadline = time.monotonic() + 20
        while compared < 5 and time.monotonic() < deadline:
            shown = page.evaluate(
                """(names) => ({ stamp: ffConsole.ui.jointsStamp, widths: names.map((n) =>
                    parseFloat(document.querySelector(`#joint-${n} .rate .fill`).style.width)) })""",
                names,
            )
            with suite.lock:
                state = next(
                    (
                        m
                        for (sec, ns), m in suite.states.items()
                        if abs(sec + ns * 1e-9 - shown["stamp"]) < 1e-6
                    ),
                    None,
                )
            if state is None or not any(state.velocity):  # not in this process's window, or not moving yet
                page.wait_for_function(
                    f"() => ffConsole.ui.jointsStamp !== {shown['stamp']!r}", timeout=10000
                )
                continue
            _, qdot = joint_state_to_arrays(state, names)
            expected = np.minimum(100.0, 100.0 * np.abs(qdot) / MAX_JOINT_RATE)
            np.testing.assert_allclose(shown["widths"], expected, atol=0.06)  # shown to 0.1 %
            assert expected.max() > 5.0  # a bar that shows something
            compared += 1
            page.wait_for_function(f"() => ffConsole.ui.jointsStamp !== {shown['stamp']!r}", timeout=10000)
        assert compared >= 5
    finally:
        page.keyboard.up("w")


def test_tracking_with_no_key_held_follows_the_target_and_is_no_warning(page, suite):
    """TRACK with nothing held: ff_teleop holds the tool on the target (the arm moves with it: the target
    spins), its status is no stale halt, and the page shows no STALE band."""
    page.keyboard.press("t")
    try:
        page.wait_for_function("() => ffConsole.ui.mode === 'track'", timeout=10000)
        start = time.time()
        shown = banners_while(page, "no operator correction, the tool held on the target's frame")
        assert all(s["code"] != "COMMAND_STALE" and "STALE" not in s["headline"] for s in shown), shown
        recent = [m for t, m in suite.copy(suite.statuses) if t > start]
        assert recent and all(m.mode == TeleopStatus.MODE_TRACK for m in recent)
        # never halted for want of a command (a state gone stale on this loaded machine may halt it)
        assert not any(m.code == TeleopStatus.COMMAND_STALE and "no command" in m.text for m in recent)
        commands = [c for t, c in suite.copy(suite.commands) if t > start]
        assert commands and np.median([np.abs(c).max() for c in commands]) > 1e-4, "the arm must follow"
        sent = [m for t, m in suite.copy(suite.twists) if t > start and m.twist.linear.x != 0.0]
        assert sent == [], "no key is held: the page sends no motion"
    finally:
        page.keyboard.press("t")
        page.wait_for_function("() => ffConsole.ui.mode === 'jog'", timeout=10000)


def test_a_robot_with_visuals_draws_no_skeleton(page):
    drawn = page.evaluate("() => ffConsole.skeleton()")
    assert drawn == {"link": [], "axis": []}
    assert page.locator("#legend-skeleton").is_hidden()


def test_malformed_messages_are_rejected_with_a_reason(page):
    replies = page.evaluate(
        """async () => {
        const url = `ws://${location.host}/ws`;
        const ws = new WebSocket(url);
        const replies = [];
        ws.onmessage = (e) => { const m = JSON.parse(e.data); if (m.type === 'rejected') replies.push(m.reason); };
        await new Promise((r) => { ws.onopen = r; });
        for (const text of ['not json', '{"type": "twist", "linear": [NaN, 0, 0], "angular": [0, 0, 0], "frame": "world"}',
          '{"type": "twist", "linear": [0.02, 0], "angular": [0, 0, 0], "frame": "world"}', '{"type": "eval", "code": "1"}',
          '{"type": "twist", "linear": [5, 0, 0], "angular": [0, 0, 0], "frame": "world"}', '{"type": "mode", "mode": "fly"}',
          'x'.repeat(5000)]) ws.send(text);
        await new Promise((r) => setTimeout(r, 500));
        const open = ws.readyState === WebSocket.OPEN;
        ws.close();
        return { replies, open };
    }"""
    )
    assert replies["open"]
    assert len(replies["replies"]) == 7, replies
    assert "not JSON" in replies["replies"][0] and "above the console's limit" in replies["replies"][4]


def test_foxglove_client_decodes_a_joint_state_equal_to_rclpys(suite):
    """The channel's ros2msg schema decodes its CDR payload (mcap_ros2's decoder, built from the schema text
    alone) to the very joint state the rclpy subscriber of this process received with that stamp."""
    from mcap.records import Schema
    from mcap_ros2.decoder import DecoderFactory

    client = FoxgloveClient(suite.foxglove_port)
    try:
        client.receive(lambda: "/joint_states" in client.channels, 10, "/joint_states advertised")
        channel = client.channels["/joint_states"]
        assert (channel["encoding"], channel["schemaName"], channel["schemaEncoding"]) == (
            "cdr",
            "sensor_msgs/msg/JointState",
            "ros2msg",
        )
        client.send_json({"op": "subscribe", "subscriptions": [{"id": 7, "channelId": channel["id"]}]})
        client.receive(lambda: len(client.data) >= 20, 10, "joint states")
        schema = Schema(id=1, name=channel["schemaName"], encoding="ros2msg", data=channel["schema"].encode())
        decode = DecoderFactory().decoder_for("cdr", schema)
        compared = 0
        for subscription, payload in client.data:
            assert subscription == 7
            decoded = decode(payload)
            received = suite.states.get((decoded.header.stamp.sec, decoded.header.stamp.nanosec))
            if received is None:
                continue  # older than the rclpy subscriber's window
            assert list(decoded.name) == list(received.name)
            assert list(decoded.position) == list(received.position)
            assert list(decoded.velocity) == list(received.velocity)
            compared += 1
        assert compared >= 10
    finally:
        client.close()


def test_foxglove_client_twist_reaches_teleop_and_bad_ones_are_refused(suite):
    from geometry_msgs.msg import Twist
    from rclpy.serialization import serialize_message

    client = FoxgloveClient(suite.foxglove_port)
    try:
        client.receive(lambda: "/joint_states" in client.channels, 10, "the server's advertisement")
        client.send_json(
            {
                "op": "advertise",
                "channels": [
                    {
                        "id": 1,
                        "topic": "/cmd_vel",
                        "encoding": "cdr",
                        "schemaName": "geometry_msgs/msg/Twist",
                    },
                    {
                        "id": 2,
                        "topic": "/joint_velocity_commands",
                        "encoding": "json",
                        "schemaName": "std_msgs/msg/Float64MultiArray",
                    },
                ],
            }
        )
        client.receive(lambda: client.statuses, 5, "refusal of /joint_velocity_commands")
        assert "/joint_velocity_commands" in client.statuses[0]["message"]
        start = time.time()
        twist = Twist()
        twist.angular.z = 0.01
        for _ in range(15):  # 0.3 s at 50 Hz, as the Teleop panel does at its publish rate
            client.publish(1, serialize_message(twist))
            time.sleep(0.02)  # pacing of the sender, not synchronisation
        wait_until(
            lambda: [m for t, m in suite.copy(suite.twists) if t > start], 5, "the client's twist on ROS"
        )
        published = [m for t, m in suite.copy(suite.twists) if t > start]
        assert all(m.twist.angular.z == 0.01 and m.header.frame_id == "world" for m in published)
        stamps = {(m.header.stamp.sec, m.header.stamp.nanosec) for m in published}
        wait_until(
            lambda: any(
                (m.command_stamp.sec, m.command_stamp.nanosec) in stamps
                for _, m in suite.copy(suite.statuses)
            ),
            5,
            "ff_teleop using the client's twist",
        )
        # a malformed or out-of-bounds twist is refused with a reason and never published
        before = len(client.statuses)
        twist.angular.z = math.nan
        client.publish(1, serialize_message(twist))
        client.publish(1, b"\x00\x01\x02")
        twist.angular.z = 5.0
        client.publish(1, serialize_message(twist))
        client.receive(lambda: len(client.statuses) >= before + 3, 5, "three refusals")
        reasons = " | ".join(s["message"] for s in client.statuses[before:])
        assert "not finite" in reasons and "not a CDR" in reasons and "above the console's limit" in reasons
        late = [m for t, m in suite.copy(suite.twists) if t > start and m.twist.angular.z != 0.01]
        assert late == []
    finally:
        client.close()


# ------------------------------------------------------------------ a robot without <visual> elements
