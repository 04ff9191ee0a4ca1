"""The console draws a robot whose links have no <visual> as a skeleton, checked in a real browser.

Its own module, so that test_console's suite and page are torn down first: on 2 cores, two suites and two
pages rendering in software GL at once starved the page of frames in a CI run.
"""

import os
import re
import xml.etree.ElementTree as ElementTree

import numpy as np
import pytest
from robot_variants import variant
from scipy.spatial.transform import Rotation

from browser_helpers import chromium, live_console
from ff_kinematics import FreeFloatingRobot
from ros_helpers import NodeProcess

ROBOT = FreeFloatingRobot.reference("tecsas")


@pytest.fixture(scope="module")
def browser():
    with chromium() as browser:
        yield browser


def urdf_joints(urdf: str) -> list[dict]:
    """The URDF's joints, read with ElementTree: parent, child, type, origin (xyz, rpy), axis."""
    joints = []
    for joint in ElementTree.fromstring(urdf).iter("joint"):
        origin, axis = joint.find("origin"), joint.find("axis")
        joints.append(
            {
                "name": joint.get("name"),
                "type": joint.get("type"),
                "parent": joint.find("parent").get("link"),
                "child": joint.find("child").get("link"),
                "xyz": np.array(
                    [
                        float(v)
                        for v in (origin.get("xyz", "0 0 0") if origin is not None else "0 0 0").split()
                    ]
                ),
                "rpy": np.array(
                    [
                        float(v)
                        for v in (origin.get("rpy", "0 0 0") if origin is not None else "0 0 0").split()
                    ]
                ),
                "axis": np.array(
                    [float(v) for v in (axis.get("xyz") if axis is not None else "1 0 0").split()]
                ),
            }
        )
    return joints


def link_frames(joints: list[dict], root: str, base_pose, q: dict) -> dict:
    """World placement (R, p) of every link: the URDF's origins and joint rotations chained from the
    root at ``base_pose`` (x y z qx qy qz qw) — forward kinematics written here, from the file alone."""
    frames = {root: (Rotation.from_quat(base_pose[3:]), np.asarray(base_pose[:3], dtype=float))}
    pending = list(joints)
    while pending:
        joint = next(j for j in pending if j["parent"] in frames)
        pending.remove(joint)
        rotation, position = frames[joint["parent"]]
        at = position + rotation.apply(joint["xyz"])
        turned = rotation * Rotation.from_euler("xyz", joint["rpy"])  # URDF rpy: fixed axes x, y, z
        if joint["type"] in ("revolute", "continuous"):
            axis = joint["axis"] / np.linalg.norm(joint["axis"])
            turned = turned * Rotation.from_rotvec(axis * q[joint["name"]])
        frames[joint["child"]] = (turned, at)
    return frames


@pytest.fixture(scope="module")
def bare_suite(tmp_path_factory):
    """The suite on a robot whose links have no <visual> (the base's aside), in a DDS domain of its own."""
    made = variant("no_visuals")
    path = made.write(tmp_path_factory.mktemp("no_visuals"))
    env = {"ROS_DOMAIN_ID": str((int(os.environ.get("ROS_DOMAIN_ID", "0")) + 101) % 200 + 1)}
    robot = ["-p", f"urdf_path:={path}", "-p", f"ee_frame:={made.ee_frame}"]
    processes = [
        NodeProcess.ros_node("ff_kinematics", "sim_node", *robot, env=env),
        NodeProcess.ros_node(
            "ff_kinematics", "kinematics_node", *robot, "-p", "singular_regions:=false", env=env
        ),
        NodeProcess.ros_node("ff_teleop", "teleop_node", *robot, "-p", "singular_regions:=false", env=env),
    ]
    console = NodeProcess.ros_node(
        "ff_console",
        "console_node",
        "-p",
        "port:=0",
        "-p",
        "foxglove:=false",
        "-p",
        "scene_rate:=10.0",
        env=env,
    )
    processes.append(console)
    try:
        line = console.wait_for_line(r"ff console: open http://", 90)
        for process, ready in zip(processes[:3], ("simulating", "serving J", "teleop ready"), strict=True):
            process.wait_for_line(ready, 60)
        yield type("BareSuite", (), {"url": re.search(r"(http://\S+)", line).group(1), "variant": made})
    finally:
        for process in reversed(processes):
            process.stop()


def test_a_robot_without_visuals_is_drawn_as_a_skeleton(browser, bare_suite):
    """A segment from each link without a <visual> to each of its child joints and the axis of each moving
    joint into such a link, where forward kinematics of the URDF (computed here, from the file) puts
    them at the state the page shows; the legend says what the skeleton is."""
    with live_console(browser, bare_suite) as page:
        drawn, q, base = page.evaluate(
            "() => [ffConsole.skeleton(), ffConsole.lastScene().q, ffConsole.lastScene().base]"
        )
        made = bare_suite.variant
        joints = urdf_joints(made.urdf)
        links_of = ElementTree.fromstring(made.urdf).iter("link")
        visual = {link.get("name") for link in links_of if link.find("visual") is not None}
        assert visual == {made.base_frame}
        frames = link_frames(joints, made.base_frame, base, dict(zip(ROBOT.joint_names, q, strict=True)))
        links = [j for j in joints if j["parent"] not in visual]
        moving = [j for j in joints if j["type"] != "fixed" and j["child"] not in visual]
        assert len(drawn["link"]) == len(links) == 7 and len(drawn["axis"]) == len(moving) == 7
        segments = np.array(drawn["link"])  # (segments, 2 ends, xyz)
        for j in links:  # from the parent link's origin to the joint's
            ends = np.array([frames[j["parent"]][1], frames[j["child"]][1]])
            gaps = np.abs(segments - ends).max(axis=(1, 2))
            assert gaps.min() < 1e-4, (j["name"], gaps.min())
        for j in moving:  # an axis segment through the joint's origin along its world axis
            rotation, origin = frames[j["child"]]
            direction = rotation.apply(j["axis"] / np.linalg.norm(j["axis"]))
            match = [s for s in drawn["axis"] if np.linalg.norm((np.add(s[0], s[1]) / 2) - origin) < 1e-4]
            assert len(match) >= 1, j["name"]
            along = np.subtract(match[0][1], match[0][0])
            assert np.linalg.norm(np.cross(along / np.linalg.norm(along), direction)) < 1e-4
        assert page.locator("#legend-skeleton").is_visible()
        assert "skeleton" in page.locator("#legend-skeleton").text_content()
        assert page.errors == []
