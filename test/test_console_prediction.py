"""The console's predictive display (issue 20), in a real browser: with ff_predictor's
``/ff_predictor/predicted_state`` coming, the scene is drawn at the predicted present, the last telemetry as
a translucent ghost, the tool's frame on the arrival of a command sent now, and the delays and the
prediction's error are read out and plotted; without it, none of that is drawn.

This test's own node publishes the PredictedState in ff_predictor's place (known values) and hears the
joint states the page draws its ghost from; where the page draws a link is checked against the
kinematics (pinocchio's forward kinematics of the same URDF), not against what the page was sent.
Its own module (as test_console_grasp.py): its suite and page run alone.
"""

import math
import re
import time

import numpy as np
import pytest
import rclpy
from builtin_interfaces.msg import Time
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import JointState

from browser_helpers import chromium, live_console
from ff_kinematics import FreeFloatingRobot
from ff_msgs.msg import PredictedState
from ff_msgs_py.convert import array_to_pose, array_to_twist, stamp_seconds
from ros_helpers import NodeProcess, wait_for_subscribers

ROBOT = FreeFloatingRobot.reference("tecsas")
NO_REGIONS = ("-p", "singular_regions:=false")
Q_PREDICTED = np.array([0.6, -0.3, -0.2, 1.1, -0.9, 0.7, -1.4])  # rad, ROBOT.joint_names order
BASE_PREDICTED = np.array([0.05, -0.03, 0.02, *Rotation.from_rotvec([0, 0, 0.1]).as_quat()])
TARGET_PREDICTED = np.array([3.4, 0.9, 0.1, *Rotation.from_rotvec([0.1, 0, 0.5]).as_quat()])
ARRIVAL = np.array([1.9, 0.4, 0.5, *Rotation.from_rotvec([0, 0.3, 0]).as_quat()])
DOWNLINK, UPLINK = 1.25, 0.6  # s
POSITION_ERROR, ORIENTATION_ERROR = 0.0123, math.radians(1.5)
SHOWN = """() => ({
    prediction: ffConsole.prediction(),
    ghost: ffConsole.delayedGhostVisible(),
    arrival: ffConsole.arrivalPose(),
    panel: !document.getElementById('prediction-panel').classList.contains('hidden'),
    delays: document.getElementById('link-delays').textContent,
    error: document.getElementById('prediction-error').textContent,
    ee: ffConsole.linkPose('chaser', 'ee'),
    target: ffConsole.linkPose('target'),
    ghost_ee: ffConsole.linkPose('delayedChaser', 'ee'),
    scene: ffConsole.lastScene(),
    recorded: ffConsole.series().prediction_error.map(([, v]) => v).filter((v) => v !== null),
})"""


@pytest.fixture(scope="module")
def suite():
    processes = [
        NodeProcess.ros_node("ff_kinematics", "sim_node"),
        NodeProcess.ros_node("ff_kinematics", "kinematics_node", *NO_REGIONS),
        NodeProcess.ros_node("ff_teleop", "teleop_node", *NO_REGIONS),
    ]
    console = NodeProcess.ros_node(
        "ff_console", "console_node", "-p", "port:=0", "-p", "foxglove:=false", "-p", "scene_rate:=10.0"
    )
    processes.append(console)
    rclpy.init()
    node = rclpy.create_node("console_prediction_test")
    try:
        line = console.wait_for_line(r"ff console: open http://", 90)
        for process, ready in zip(processes[:3], ("simulating", "serving J", "teleop ready"), strict=True):
            process.wait_for_line(ready, 60)
        states = {}  # stamp (s) -> joint positions (ROBOT.joint_names order), as this node hears them

        def heard(message: JointState) -> None:
            by_name = dict(zip(message.name, message.position, strict=True))
            states[stamp_seconds(message.header.stamp)] = np.array([by_name[n] for n in ROBOT.joint_names])
            while len(states) > 2000:
                del states[next(iter(states))]

        node.create_subscription(JointState, "/joint_states", heard, 50)
        publisher = node.create_publisher(PredictedState, "/ff_predictor/predicted_state", 10)
        wait_for_subscribers(node, publisher)
        url = re.search(r"(http://\S+)", line).group(1)
        yield type(
            "Suite",
            (),
            {"url": url, "node": node, "publisher": publisher, "states": states, "console": console},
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


def predicted(position_error: float) -> PredictedState:
    """The known prediction, its joints in reverse order (the console matches them by name)."""
    message = PredictedState(
        telemetry_stamp=Time(sec=1),
        downlink_delay=DOWNLINK,
        uplink_delay=UPLINK,
        mode="jog",
        status="NO_WARNING",
        joint_names=list(reversed(ROBOT.joint_names)),
        joint_positions=[float(v) for v in reversed(Q_PREDICTED)],
        base_pose=array_to_pose(BASE_PREDICTED),
        target_pose=array_to_pose(TARGET_PREDICTED),
        target_twist=array_to_twist([0, 0, 0, 0, 0, 0.07]),
        ee_pose=array_to_pose(ROBOT.ee_pose(Q_PREDICTED, BASE_PREDICTED)),
        ee_pose_at_arrival=array_to_pose(ARRIVAL),
        position_error=position_error,
        orientation_error=ORIENTATION_ERROR if math.isfinite(position_error) else math.nan,
    )
    message.header.frame_id = "world"
    return message


def when(condition: str) -> str:
    """A page function: what the page shows (SHOWN) once ``condition`` holds, read in the same turn of
    the page's event loop (no frame drawn between the two), else null."""
    return f"() => ({condition})() ? ({SHOWN})() : null"


def show(suite, page, message, condition: str, what: str, timeout=30.0) -> dict:
    """Publish ``message`` at about 5 Hz (ff_predictor's rate) until the page's ``condition`` holds; then
    what the page shows."""
    deadline = time.monotonic() + timeout
    while True:
        message.header.stamp = suite.node.get_clock().now().to_msg()
        suite.publisher.publish(message)
        end = time.monotonic() + 0.2
        while time.monotonic() < end:
            rclpy.spin_once(suite.node, timeout_sec=0.05)
            if shown := page.evaluate(when(condition)):
                return shown
        assert time.monotonic() < deadline, f"{what}: not shown within {timeout} s"


def close(pose, expected, tolerance=1e-4) -> bool:
    """Same position (m) and orientation (either sign of the quaternion) within ``tolerance``."""
    pose, expected = np.asarray(pose), np.asarray(expected)
    turn = min(np.abs(pose[3:] - expected[3:]).max(), np.abs(pose[3:] + expected[3:]).max())
    return bool(np.abs(pose[:3] - expected[:3]).max() < tolerance and turn < tolerance)


def telemetry_pose(suite, scene) -> np.ndarray:
    """The tool where the kinematics puts it at the telemetry the page shows, that joint state as this
    test's node heard it (by its stamp)."""
    deadline = time.monotonic() + 10.0
    while scene["stamp"] not in suite.states and time.monotonic() < deadline:
        rclpy.spin_once(suite.node, timeout_sec=0.05)
    heard = suite.states.get(scene["stamp"])
    assert heard is not None and np.allclose(heard, scene["q"]), "the page's state is not a joint state heard"
    return ROBOT.ee_pose(heard, np.array(scene["base"]))


def test_the_predicted_present_the_delayed_ghost_and_the_delays(suite, page):
    # Without the topic: the page as it always was, the chaser drawn at the telemetry.
    shown = page.evaluate(SHOWN)
    assert shown["prediction"] is None and not shown["ghost"] and shown["arrival"] is None
    assert not shown["panel"]
    assert close(shown["ee"], telemetry_pose(suite, shown["scene"]))
    # One out of bounds is refused with its reason (and nothing of it drawn): an uplink delay past 30 s.
    bad = predicted(math.nan)
    bad.uplink_delay = 31.0
    bad.header.stamp = suite.node.get_clock().now().to_msg()
    suite.publisher.publish(bad)
    suite.console.wait_for_line(r"predicted_state rejected: uplink_delay 31\.0 s is outside \[0, 30\] s", 20)
    assert page.evaluate("() => ffConsole.prediction() === null && !ffConsole.delayedGhostVisible()")

    # A prediction not checked yet (NaN error), then with an error.
    shown = show(suite, page, predicted(math.nan), "() => !!ffConsole.prediction()", "the prediction")
    assert shown["panel"] and shown["ghost"]
    assert shown["error"] == "not checked yet"
    condition = "() => ffConsole.prediction()?.position_error !== null"
    shown = show(suite, page, predicted(POSITION_ERROR), condition, "the prediction's error")
    assert shown["panel"] and shown["ghost"]
    assert shown["delays"] == (
        f"downlink {DOWNLINK:.3f} s · uplink {UPLINK:.3f} s · round trip {DOWNLINK + UPLINK:.3f} s"
    )
    assert shown["error"] == f"{1000 * POSITION_ERROR:.1f} mm, {math.degrees(ORIENTATION_ERROR):.2f}°"
    # the scene at the predicted present, the ghost at the delayed truth, the tool on the command's arrival
    present, truth = ROBOT.ee_pose(Q_PREDICTED, BASE_PREDICTED), telemetry_pose(suite, shown["scene"])
    assert np.linalg.norm(present[:3] - truth[:3]) > 0.05  # two distinct places to draw
    assert close(shown["ee"], present) and close(shown["target"], TARGET_PREDICTED)
    assert close(shown["ghost_ee"], truth)
    assert close(shown["arrival"], ARRIVAL)
    # the 30 s plot: the error recorded, and drawn in its colour (orange: red well above blue; nothing
    # else in the error's strip is) while the predictions keep coming
    orange = """() => !!ffConsole.prediction() && (() => {
        const plot = document.getElementById('prediction-plots');
        const pixels = plot.getContext('2d').getImageData(0, 0, plot.width, plot.height / 2).data;
        for (let i = 0; i < pixels.length; i += 4) if (pixels[i] - pixels[i + 2] > 60) return true;
        return false;
    })()"""
    shown = show(suite, page, predicted(POSITION_ERROR), orange, "the error's plot")
    assert shown["recorded"] and shown["recorded"][-1] == pytest.approx(POSITION_ERROR, abs=1e-12)

    # The topic stops: the ghost, the arrival frame and the read-out go; the chaser is drawn at the telemetry.
    shown = page.wait_for_function(when("() => ffConsole.prediction() === null"), timeout=20000).json_value()
    assert not shown["ghost"] and shown["arrival"] is None and not shown["panel"]
    assert close(shown["ee"], telemetry_pose(suite, shown["scene"]))
    assert page.errors == []
