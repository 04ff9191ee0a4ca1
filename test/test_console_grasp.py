"""The console's grasp (issue 19), in a real browser: the Grasp button and the ``g`` key reach ff_teleop's
``~/grasp`` (the GRASP it publishes on ``tool_command``, heard by this test's own ROS node, not the page's
echo), and the capture-tolerance indicator turns green inside the tolerance and says by how much an error is
over it outside, from a capture status this test publishes in ff_sim's place (the suite runs the kinematic
plant, which publishes none); the band says captured or missed and the captured target is drawn held.

Its own module (as test_console_skeleton.py): its suite and page run alone.
"""

import math
import re
import time

import pytest
import rclpy
from geometry_msgs.msg import WrenchStamped

from browser_helpers import chromium, live_console
from ff_msgs.msg import CaptureStatus, ToolCommand
from ros_helpers import NodeProcess, wait_for_subscribers

NO_REGIONS = ("-p", "singular_regions:=false")
TOLERANCE = {"position": 0.01, "angle": math.radians(5.0), "speed": 0.01, "rate": math.radians(1.0)}
GREEN = "rgb(63, 185, 80)"  # console.css's --ok


@pytest.fixture(scope="module")
def suite():
    processes = [
        NodeProcess.ros_node("ff_kinematics", "sim_node"),
        NodeProcess.ros_node("ff_kinematics", "kinematics_node", *NO_REGIONS),
        # any distance to the docking point, and states late by seconds on a loaded machine (a grasp is
        # refused on a stale state): this test judges the console, not the grasp's refusals
        NodeProcess.ros_node(
            "ff_teleop",
            "teleop_node",
            *NO_REGIONS,
            "-p",
            "grasp_max_distance:=10.0",
            "-p",
            "state_timeout:=5.0",
        ),
    ]
    console = NodeProcess.ros_node(
        "ff_console", "console_node", "-p", "port:=0", "-p", "foxglove:=false", "-p", "scene_rate:=10.0"
    )
    processes.append(console)
    rclpy.init()
    node = rclpy.create_node("console_grasp_test")
    try:
        line = console.wait_for_line(r"ff console: open http://", 90)
        for process, ready in zip(processes[:3], ("simulating", "serving J", "teleop ready"), strict=True):
            process.wait_for_line(ready, 60)
        heard = []
        node.create_subscription(ToolCommand, "/tool_command", heard.append, 10)
        capture = node.create_publisher(CaptureStatus, "/ff_sim/capture_status", 10)
        wrench = node.create_publisher(WrenchStamped, "/ff_sim/contact_wrench", 10)
        wait_for_subscribers(node, capture, count=2)  # ff_teleop and the console
        wait_for_subscribers(node, wrench)
        url = re.search(r"(http://\S+)", line).group(1)
        yield type(
            "Suite", (), {"url": url, "node": node, "capture": capture, "wrench": wrench, "heard": heard}
        )
    finally:
        node.destroy_node()
        rclpy.shutdown()
        for process in reversed(processes):
            process.stop()


@pytest.fixture(scope="module")
def page(suite):
    with chromium() as browser, live_console(browser, suite) as page:
        yield page


def status(state, position, angle, speed, rate):
    """A capture status with the tolerance above; in_tolerance as a plant judges it, every error within."""
    inside = (
        position <= TOLERANCE["position"]
        and angle <= TOLERANCE["angle"]
        and speed <= TOLERANCE["speed"]
        and rate <= TOLERANCE["rate"]
    )
    return CaptureStatus(
        state=state,
        reason=f"test: {state}",
        position_error=position,
        angle_error=angle,
        relative_speed=speed,
        relative_rate=rate,
        in_tolerance=inside,
        position_tolerance=TOLERANCE["position"],
        angle_tolerance=TOLERANCE["angle"],
        speed_tolerance=TOLERANCE["speed"],
        rate_tolerance=TOLERANCE["rate"],
        max_contact_force=500.0,
    )


def show(suite, page, message, condition: str, what: str, force=(0.0, 0.0, 0.0), timeout=20.0):
    """Publish ``message`` (and a contact wrench of ``force``) until the page's ``condition`` holds."""
    deadline = time.monotonic() + timeout
    wrench = WrenchStamped()
    wrench.wrench.force.x, wrench.wrench.force.y, wrench.wrench.force.z = force
    while not page.evaluate(condition):
        assert time.monotonic() < deadline, f"{what}: not shown within {timeout} s"
        stamp = suite.node.get_clock().now().to_msg()
        message.header.stamp = wrench.header.stamp = stamp
        message.header.frame_id = wrench.header.frame_id = "world"
        suite.wrench.publish(wrench)
        suite.capture.publish(message)
        rclpy.spin_once(suite.node, timeout_sec=0.05)


def colour(page, selector: str) -> str:
    return page.evaluate(f"() => getComputedStyle(document.querySelector('{selector}')).backgroundColor")


def test_the_indicator_is_green_inside_the_tolerance_and_says_how_far_outside(suite, page):
    inside = status("in_tolerance", 0.004, math.radians(2.0), 0.003, math.radians(0.3))
    show(suite, page, inside, "() => ffConsole.ui.capture?.state === 'in_tolerance'", "in tolerance")
    assert page.locator("#capture-indicator").get_attribute("class").split() == ["chip", "inside"]
    assert colour(page, "#capture-indicator") == GREEN
    for gauge in ("position", "angle", "speed", "rate"):
        assert colour(page, f"#c-{gauge} .fill") == GREEN, gauge
    # 4 mm of a 10 mm tolerance: 6 mm inside
    assert "6.0 inside" in page.locator("#c-position .value").text_content()

    outside = status("approaching", 0.025, math.radians(2.0), 0.003, math.radians(0.3))
    show(suite, page, outside, "() => ffConsole.ui.capture?.state === 'approaching'", "outside")
    assert "inside" not in page.locator("#capture-indicator").get_attribute("class").split()
    assert colour(page, "#capture-indicator") != GREEN
    assert colour(page, "#c-position .fill") != GREEN
    assert [colour(page, f"#c-{g} .fill") for g in ("angle", "speed", "rate")] == [GREEN] * 3
    over = 1000 * (0.025 - TOLERANCE["position"])  # mm over the tolerance
    assert f"position +{over:.1f} mm" in page.locator("#capture-indicator").text_content()


def grasp_heard(suite, page, press, what: str) -> ToolCommand:
    """The GRASP ff_teleop publishes on tool_command after ``press()`` (the page's reply in the failure)."""
    before = len(suite.heard)
    press()
    deadline = time.monotonic() + 20.0
    while len(suite.heard) <= before:
        reply = page.locator("#message").text_content()
        assert time.monotonic() < deadline, f"no GRASP on /tool_command after {what}; the page says {reply!r}"
        rclpy.spin_once(suite.node, timeout_sec=0.05)
    return suite.heard[-1]


def test_the_grasp_button_and_g_reach_ff_teleop(suite, page):
    show(
        suite,
        page,
        status("in_tolerance", 0.004, 0.01, 0.003, 0.001),
        "() => !!ffConsole.ui.capture",
        "status",
    )
    assert (
        grasp_heard(suite, page, lambda: page.click("#btn-grasp"), "the button").command == ToolCommand.GRASP
    )
    page.wait_for_function(
        "() => /grasp: grasp commanded/.test(document.getElementById('message').textContent)"
    )
    page.evaluate("() => { document.getElementById('message').textContent = ''; }")
    page.focus("#scene")
    assert grasp_heard(suite, page, lambda: page.keyboard.press("g"), "g").command == ToolCommand.GRASP


def test_contact_force_captured_and_missed(suite, page):
    closing = status("closing", 0.004, 0.01, 0.003, 0.001)
    show(
        suite,
        page,
        closing,
        "() => /N/.test(document.getElementById('contact-force').textContent)",
        "contact force",
        force=(3.0, 4.0, 0.0),
    )
    assert page.locator("#contact-force").text_content().startswith("5.0 N")  # |(3, 4, 0)|

    captured = status("captured", 0.0, 0.0, 0.0, 0.0)
    show(suite, page, captured, "() => ffConsole.targetHeld()", "the target held")
    banner = page.locator("#banner")
    page.wait_for_function("() => document.getElementById('banner').textContent.includes('CAPTURED')")
    assert "ok" in banner.get_attribute("class").split()
    assert page.locator("#legend-held").is_visible()

    missed = status("missed", 0.03, 0.01, 0.003, 0.001)
    show(suite, page, missed, "() => !ffConsole.targetHeld()", "no longer held")
    page.wait_for_function("() => document.getElementById('banner').textContent.includes('MISSED')")
    assert "bad" in banner.get_attribute("class").split()
    assert page.errors == []
