"""Hostile robot descriptions (issue 23): one check (ff_kinematics.description) before any node or command
builds a model from a URDF, from a file or from ``/robot_description``.

- The issue's cases by name, each refused in one line that names the element and the rule; the physical
  ones against an independent computation (numpy's eigenvalues of the inertia matrix).
- Generated cases: the reference arm with one element changed (an axis, an origin, a mass, an inertia, a
  limit), the verdict computed here from the value drawn; an accepted one must load, and its model carry
  exactly the value drawn (the axis normalised).
- As processes: kinematics_node and teleop_node with a bad ``urdf_path`` exit 2 with the line; ``ff regions``,
  ``ff envelope --urdf`` exit 2 on a 5,000-joint chain and a 65 MB file, quickly and without a segfault; a
  bad ``/robot_description`` published from this process leaves console_node on its robot, and its page is
  told the reason.
"""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
import time
import xml.etree.ElementTree as ElementTree

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st
from robot_variants import VARIANTS, variant
from test_hostile_files import TOOL_BOUND, ff_process, node_refusals

from ff_bringup.cli import main as ff_main
from ff_kinematics import FreeFloatingRobot, TargetSatellite
from ff_kinematics.description import (
    MAX_DESCRIPTION_BYTES,
    MAX_LENGTH,
    MAX_MASS,
    check_description,
)
from ff_kinematics.robot import reference_urdf
from hostile import generated, one_line_refusal
from hostile.descriptions import chain, largest, reference_tree

REFUSAL_BOUND = 0.5  # s: a refusal in this process, the largest description included


def mutated(change) -> str:
    """The reference arm's URDF after ``change(root)``."""
    root = reference_tree()
    change(root)
    return ElementTree.tostring(root, encoding="unicode")


def element(root, tag: str, name: str):
    return next(e for e in root.iter(tag) if e.get("name") == name)


def set_inertia(root, link: str, matrix) -> None:
    tensor = element(root, "link", link).find("inertial/inertia")
    for (i, j), key in zip(
        ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)),
        ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"),
        strict=True,
    ):
        tensor.set(key, repr(float(matrix[i][j])))


def refusal(text: str) -> str:
    """The one-line reason of a refused description, from the robot loader (the path of every node and
    command), in at most REFUSAL_BOUND seconds."""
    began = time.perf_counter()
    with pytest.raises(ValueError) as caught:
        FreeFloatingRobot.from_urdf_string(text)
    took = time.perf_counter() - began
    reason = str(caught.value)
    assert "\n" not in reason and len(reason) < 600, reason
    assert took < REFUSAL_BOUND, f"refused in {took:.2f} s: {reason}"
    return reason


def moments(matrix) -> np.ndarray:
    return np.linalg.eigvalsh(np.asarray(matrix, dtype=float))


# ----------------------------------------------------------------------------- the issue's cases
def _axis(root, joint, xyz):
    element(root, "joint", joint).find("axis").set("xyz", xyz)


def _origin(root, joint, xyz):
    element(root, "joint", joint).find("origin").set("xyz", xyz)


def _mass(root, link, value):
    element(root, "link", link).find("inertial/mass").set("value", value)


def _limit(root, joint, **values):
    for key, value in values.items():
        element(root, "joint", joint).find("limit").set(key, value)


def _no_inertial(root, link):
    owner = element(root, "link", link)
    owner.remove(owner.find("inertial"))


def _mimic(root, joint):
    ElementTree.SubElement(element(root, "joint", joint), "mimic", joint="joint1", multiplier="1")


NOT_PD = [[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]]  # eigenvalues -1, 1, 3
TRIANGLE = np.diag([0.1, 0.1, 0.3])  # positive definite, 0.1 + 0.1 < 0.3
ISSUE_CASES = {
    "zero axis": (lambda r: _axis(r, "joint3", "0 0 0"), ("joint 'joint3'", "axis", "norm is 0")),
    "1e300 origin": (lambda r: _origin(r, "joint2", "1e300 0 0"), ("joint 'joint2'", "origin", "1000 m")),
    "mass -5": (lambda r: _mass(r, "link3", "-5"), ("link 'link3'", "mass must be positive")),
    "mass 1e308": (lambda r: _mass(r, "link4", "1e308"), ("link 'link4'", f"at most {MAX_MASS:g} kg")),
    "no inertial": (lambda r: _no_inertial(r, "link5"), ("link 'link5'", "joint 'joint5'", "no <inertial>")),
    "no inertial on the base": (lambda r: _no_inertial(r, "base_link"), ("link 'base_link'", "root link")),
    "zero inertia": (lambda r: set_inertia(r, "link2", np.zeros((3, 3))), ("link 'link2'", "positive")),
    "non-PD inertia": (lambda r: set_inertia(r, "link6", NOT_PD), ("link 'link6'", "positive")),
    "triangle inequality": (lambda r: set_inertia(r, "link1", TRIANGLE), ("link 'link1'", "triangle")),
    "lower > upper": (
        lambda r: _limit(r, "joint4", lower="1", upper="-1"),
        ("joint 'joint4'", "lower limit"),
    ),
    "velocity 0": (
        lambda r: _limit(r, "joint7", velocity="0"),
        ("joint 'joint7'", "velocity limit", "positive"),
    ),
    "mimic": (lambda r: _mimic(r, "joint2"), ("joint 'joint2'", "mimic joints are not supported")),
}


@pytest.mark.parametrize("case", ISSUE_CASES, ids=list(ISSUE_CASES))
def test_the_issues_descriptions_are_refused_naming_the_element_and_the_rule(case):
    change, expected = ISSUE_CASES[case]
    reason = refusal(mutated(change))
    for fragment in expected:
        assert fragment in reason, (case, reason)


def test_the_inertia_cases_are_what_they_claim():
    """Independently of the check: numpy's principal moments of the matrices the cases use."""
    assert moments(NOT_PD).min() < 0.0
    assert moments(np.zeros((3, 3))).max() == 0.0
    low = moments(TRIANGLE)
    assert low.min() > 0.0 and low[0] + low[1] < low[2]


LARGE_CASES = {
    "5,000-joint chain": (lambda: chain(5000), "more than 64 moving joints"),
    "400 joints": (lambda: chain(400), "more than 64 moving joints"),
    "4,000 boxes on one link": (lambda: chain(7, boxes=4000), "more than 64 <collision> elements"),
    "300 fixed links": (lambda: chain(7, fixed=300), "more than 256 links"),
    "65 MB": (lambda: chain(7, pad_to=65_000_000), f"at most {MAX_DESCRIPTION_BYTES}"),
    "XML nested 100,000 deep": (
        lambda: "<robot>" + "<a>" * 100_000 + "</a>" * 100_000 + "</robot>",
        "nested",
    ),
    "entity declaration": (lambda: '<!DOCTYPE r [<!ENTITY a "b">]><robot name="&a;"/>', "DTD"),
}


def _collision_mesh(root):
    geometry = element(root, "link", "link2").find("collision/geometry")
    geometry.remove(geometry[0])
    ElementTree.SubElement(geometry, "mesh", filename="/dev/zero")


def _retype(root, joint, kind):
    element(root, "joint", joint).set("type", kind)


def _second_root(root):
    ElementTree.SubElement(root, "link", name="stray")


def _cycle(root):
    element(root, "joint", "joint1").find("parent").set("link", "link7")


def _duplicate_link(root):
    root.append(ElementTree.fromstring('<link name="link3"/>'))


STRUCTURE_CASES = {
    "collision mesh": (_collision_mesh, ("link 'link2'", "<mesh>", "collision geometry must be")),
    "floating joint": (lambda r: _retype(r, "joint3", "floating"), ("joint 'joint3'", "type must be")),
    "two roots": (_second_root, ("2 root links",)),
    "cycle": (_cycle, ("link 'link1'", "cycle")),
    "duplicate link": (_duplicate_link, ("link 'link3'", "two links")),
    "unknown parent": (
        lambda r: element(r, "joint", "joint2").find("parent").set("link", "nowhere"),
        ("joint 'joint2'", "parent must be a link"),
    ),
    "two inertials": (
        lambda r: element(r, "link", "link2").append(element(r, "link", "link3").find("inertial")),
        ("link 'link2'", "2 <inertial> elements"),
    ),
}


@pytest.mark.parametrize("case", STRUCTURE_CASES, ids=list(STRUCTURE_CASES))
def test_malformed_structures_are_refused_naming_the_element(case):
    change, expected = STRUCTURE_CASES[case]
    reason = refusal(mutated(change))
    for fragment in expected:
        assert fragment in reason, (case, reason)


@pytest.mark.parametrize("case", LARGE_CASES, ids=list(LARGE_CASES))
def test_large_descriptions_are_refused_before_anything_grows_with_them(case):
    make, expected = LARGE_CASES[case]
    assert expected in refusal(make())


def test_the_largest_description_the_bounds_accept_loads_within_its_bounds():
    """MAX_LINKS links, MAX_MOVING_JOINTS joints, MAX_COLLISIONS boxes, MAX_DESCRIPTION_BYTES bytes: in a
    process of its own (its peak memory is the process's), within the bounds docs/hostile_input.md states."""
    run = subprocess.run(
        [sys.executable, "-m", "hostile.descriptions"],
        capture_output=True,
        text=True,
        timeout=TOOL_BOUND,
        cwd=__file__.rsplit("/", 1)[0],
    )
    assert run.returncode == 0, run.stderr
    measured = json.loads(run.stdout)
    assert measured["bytes"] == MAX_DESCRIPTION_BYTES and measured["joints"] == 64
    assert measured["load_s"] < 10.0 and measured["peak_rss_mb"] < 600, measured


def test_every_robot_of_the_suite_passes():
    """The reference robots and target, the variants test_any_robot.py runs, the largest chain."""
    for name in ("tecsas", "tecsas_rw"):
        FreeFloatingRobot.reference(name)
    TargetSatellite.reference()
    for name in VARIANTS:
        made = variant(name)
        assert FreeFloatingRobot.from_urdf_string(made.urdf, made.ee_frame).n == made.joints
    assert check_description(largest()).moving_joints == 64


def _massless_frame(root, parent):
    """A tool-frame link as URDF exporters write it: mass 0 and zero inertia, fixed to ``parent``."""
    link = ElementTree.SubElement(root, "link", name="tool_frame")
    inertial = ElementTree.SubElement(link, "inertial")
    ElementTree.SubElement(inertial, "mass", value="0")
    ElementTree.SubElement(inertial, "inertia", ixx="0", ixy="0", ixz="0", iyy="0", iyz="0", izz="0")
    joint = ElementTree.SubElement(root, "joint", name="tool_frame_joint", type="fixed")
    ElementTree.SubElement(joint, "parent", link=parent)
    ElementTree.SubElement(joint, "child", link="tool_frame")
    ElementTree.SubElement(joint, "origin", xyz="0 0 0.1")


def test_a_massless_frame_link_is_accepted_and_weighs_nothing_but_a_massless_body_is_refused():
    plain = FreeFloatingRobot.from_urdf_string(mutated(lambda r: None))
    framed = FreeFloatingRobot.from_urdf_string(mutated(lambda r: _massless_frame(r, "link7")))
    assert framed.n == plain.n
    assert pin.computeTotalMass(framed.model) == pytest.approx(pin.computeTotalMass(plain.model), rel=1e-12)
    reason = refusal(mutated(lambda r: (_mass(r, "link7", "0"), set_inertia(r, "link7", np.zeros((3, 3))))))
    assert "link 'link7'" in reason and "no <inertial> with a mass" in reason, reason
    reason = refusal(mutated(lambda r: _mass(r, "link7", "0")))  # mass 0 but an inertia: no such body
    assert "link 'link7'" in reason and "massless link (mass 0) must have zero inertia" in reason, reason


# ----------------------------------------------------------------------------- generated cases
_ARM_JOINTS = [f"joint{i}" for i in range(1, 8)]
_ARM_LINKS = [f"link{i}" for i in range(1, 8)]
_MAGNITUDES = st.sampled_from([0.0, 1e-300, 1e-5, 1e-2, 1.0, 1e2, 1e5, 1e200, 1e308])
_SIGNED = st.builds(lambda m, s, f: s * m * f, _MAGNITUDES, st.sampled_from([-1.0, 1.0]), st.floats(0.5, 2.0))


def _margin(value: float, bound: float) -> bool:
    """Whether a drawn value is clearly on one side of a bound (no verdict on rounding)."""
    return abs(abs(value) - bound) > 1e-6 * bound


@st.composite
def mutations(draw):
    """(kind, element name, value, text): one element of the reference arm changed, as text."""
    kind = draw(st.sampled_from(["axis", "origin", "mass", "inertia", "limits", "velocity"]))
    joint, link = draw(st.sampled_from(_ARM_JOINTS)), draw(st.sampled_from(_ARM_LINKS))
    if kind == "axis":
        value = draw(st.lists(_SIGNED, min_size=3, max_size=3))
        return kind, joint, value, mutated(lambda r: _axis(r, joint, " ".join(map(repr, value))))
    if kind == "origin":
        value = draw(st.lists(_SIGNED, min_size=3, max_size=3))
        return kind, joint, value, mutated(lambda r: _origin(r, joint, " ".join(map(repr, value))))
    if kind == "mass":
        value = draw(_SIGNED)
        return kind, link, value, mutated(lambda r: _mass(r, link, repr(value)))
    if kind == "inertia":  # a symmetric matrix: rotated principal moments, some of them broken
        principal = draw(st.lists(st.floats(-0.5, 2.0), min_size=3, max_size=3))
        angles = draw(st.lists(st.floats(-math.pi, math.pi), min_size=3, max_size=3))
        rotation = _rotation(*angles)
        value = rotation @ np.diag(principal) @ rotation.T
        value = (value + value.T) / 2.0
        return kind, link, value, mutated(lambda r: set_inertia(r, link, value))
    if kind == "limits":
        value = sorted(
            draw(st.lists(st.floats(-4.0, 4.0), min_size=2, max_size=2)), reverse=draw(st.booleans())
        )
        return (
            kind,
            joint,
            value,
            mutated(lambda r: _limit(r, joint, lower=repr(value[0]), upper=repr(value[1]))),
        )
    value = draw(_SIGNED)
    return kind, joint, value, mutated(lambda r: _limit(r, joint, velocity=repr(value)))


def _rotation(a: float, b: float, c: float) -> np.ndarray:
    def about(axis, angle):
        k = np.zeros((3, 3))
        k[(axis + 1) % 3, (axis + 2) % 3], k[(axis + 2) % 3, (axis + 1) % 3] = -1.0, 1.0
        return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k

    return about(0, a) @ about(1, b) @ about(2, c)


def expected_verdict(kind: str, value) -> bool | None:
    """Whether the changed description is valid, computed here; None when too close to a bound to say."""
    if kind == "axis":
        scale = max(map(abs, value))  # the norm without overflow at 1e308
        norm = scale * math.sqrt(sum((v / scale) ** 2 for v in value)) if scale else 0.0
        if not (_margin(norm, 1e-3) and _margin(norm, 1e3)):
            return None
        return 1e-3 < norm < 1e3
    if kind == "origin":
        return None if not all(_margin(v, MAX_LENGTH) for v in value) else max(map(abs, value)) < MAX_LENGTH
    if kind == "mass":
        return None if not _margin(value, MAX_MASS) else 0.0 < value < MAX_MASS
    if kind == "inertia":
        low, middle, high = moments(value)
        scale = max(abs(high), 1e-3)
        if min(abs(low), abs(low + middle - high)) < 1e-6 * scale:
            return None
        return low > 0.0 and low + middle > high
    if kind == "limits":
        return None if abs(value[0] - value[1]) < 1e-9 else value[0] < value[1]
    return 0.0 < value < math.inf


@generated(quick=60, exhaustive=3000)
@given(case=mutations())
def test_generated_mutations_are_refused_naming_the_element_or_loaded_as_written(case):
    kind, name, value, text = case
    valid = expected_verdict(kind, value)
    assume(valid is not None)
    if not valid:
        reason = refusal(text)
        assert f"'{name}'" in reason, (kind, value, reason)
        return
    robot = FreeFloatingRobot.from_urdf_string(text)
    model = robot.model
    if kind in ("mass", "inertia"):
        body = model.inertias[model.getJointId(name.replace("link", "joint"))]
        if kind == "mass":
            assert body.mass == pytest.approx(value, rel=1e-12)
        else:
            assert np.allclose(np.sort(moments(body.inertia)), np.sort(moments(value)), rtol=1e-9, atol=1e-12)
        return
    k = robot.joint_names.index(name)
    if kind == "axis":
        scaled = np.array(value) / max(map(abs, value))
        direction = scaled / np.linalg.norm(scaled)
        joint = model.joints[model.getJointId(name)]
        axis = (
            joint.extract().axis
            if "Unaligned" in joint.shortname()
            else np.eye(3)["XYZ".index(joint.shortname()[-1])]
        )
        assert np.allclose(axis, direction, atol=1e-12), (value, axis)
    elif kind == "origin":
        placement = model.jointPlacements[model.getJointId(name)]
        assert np.allclose(placement.translation, value, rtol=1e-12, atol=0.0)
    elif kind == "limits":
        assert (robot.lower[k], robot.upper[k]) == pytest.approx(tuple(value), rel=1e-12)
    else:
        assert robot.velocity_limits[k] == pytest.approx(value, rel=1e-12)


_HOSTILE_TEXT = st.one_of(
    st.sampled_from(["", "0 0 0", "nan", "inf", "-1", "1e300", "1e-300", "0x10", "1_0", "1 2", "a", "&amp;"]),
    st.text(max_size=12),
)


@st.composite
def structural_mutations(draw):
    """The reference arm with one element removed or duplicated, or one attribute set to hostile text."""
    root = reference_tree()
    elements = [(parent, child) for parent in root.iter() for child in parent]
    parent, child = draw(st.sampled_from(elements))
    kind = draw(st.sampled_from(["remove", "duplicate", "attribute"]))
    if kind == "remove":
        parent.remove(child)
    elif kind == "duplicate":
        parent.append(ElementTree.fromstring(ElementTree.tostring(child)))
    else:
        name = draw(st.sampled_from(sorted(child.attrib) or ["name"]))
        child.set(name, draw(_HOSTILE_TEXT).replace("\x00", ""))
    return ElementTree.tostring(root, encoding="unicode")


@generated(quick=60, exhaustive=3000)
@given(text=structural_mutations())
def test_generated_structural_mutations_are_refused_in_one_line_or_load(text):
    """Anything else (a traceback, a RuntimeError, a crash) fails; an accepted robot answers J*."""
    try:
        robot = FreeFloatingRobot.from_urdf_string(text)
    except ValueError as error:
        assert str(error) and "\n" not in str(error) and len(str(error)) < 600, str(error)
        return
    jacobian = robot.generalized_jacobian(np.zeros(robot.n), [0, 0, 0, 0, 0, 0, 1])
    assert np.isfinite(jacobian).all()


# ----------------------------------------------------------------------------- processes
@pytest.fixture(scope="module")
def bad_files(tmp_path_factory):
    root = tmp_path_factory.mktemp("descriptions")
    files = {
        "zero_axis": mutated(ISSUE_CASES["zero axis"][0]),
        "velocity_0": mutated(ISSUE_CASES["velocity 0"][0]),
        "chain_5000": chain(5000),
        "mass_-5": mutated(ISSUE_CASES["mass -5"][0]),
        "mimic": mutated(ISSUE_CASES["mimic"][0]),
        "boxes_4000": chain(7, boxes=4000),
        "target_without_inertial": reference_urdf("target")
        .replace("<inertial>", "<!--")
        .replace("</inertial>", "-->"),
    }
    paths = {}
    for name, text in files.items():
        paths[name] = root / f"{name}.urdf"
        paths[name].write_text(text)
    paths["65MB"] = root / "65MB.urdf"
    paths["65MB"].write_text(chain(7, pad_to=65_000_000))
    return paths


NODE_FILE_CASES = [
    ("ff_kinematics", "kinematics_node", "zero_axis", ("joint 'joint3'", "axis")),
    ("ff_teleop", "teleop_node", "zero_axis", ("joint 'joint3'", "axis")),
    ("ff_kinematics", "kinematics_node", "chain_5000", ("more than 64 moving joints",)),
    ("ff_teleop", "teleop_node", "chain_5000", ("more than 64 moving joints",)),
    ("ff_teleop", "teleop_node", "velocity_0", ("joint 'joint7'", "velocity limit")),
    ("ff_kinematics", "kinematics_node", "65MB", ("larger than 4 MiB",)),
    ("ff_kinematics", "sim_node", "mass_-5", ("link 'link3'", "mass must be positive")),
    ("ff_planner", "planner_node", "mimic", ("joint 'joint2'", "mimic")),
    ("ff_kinematics", "scripted_joint_motion", "boxes_4000", ("more than 64 <collision>",)),
    ("ff_teleop", "operator_station", "zero_axis", ("joint 'joint3'", "axis")),
]
TARGET_FILE_CASES = [
    ("ff_kinematics", "sim_node", "target_without_inertial", ("link 'target'", "no <inertial>")),
    ("ff_kinematics", "kinematics_node", "target_without_inertial", ("link 'target'", "no <inertial>")),
]


def test_nodes_with_a_bad_urdf_path_or_target_urdf_exit_2_with_the_line(bad_files):
    cases = [(p, n, ["-p", f"urdf_path:={bad_files[f]}"]) for p, n, f, _ in NODE_FILE_CASES]
    cases += [(p, n, ["-p", f"target_urdf:={bad_files[f]}"]) for p, n, f, _ in TARGET_FILE_CASES]
    expectations = NODE_FILE_CASES + TARGET_FILE_CASES
    for (_, name, file, expected), (reason, took) in zip(expectations, node_refusals(cases), strict=True):
        for fragment in expected:
            assert fragment in reason, (name, file, reason)
        assert took < TOOL_BOUND


@pytest.mark.parametrize(
    "command",
    [["regions", "--urdf"], ["envelope", "--spin-rates", "4", "--json", "/dev/null", "--urdf"]],
    ids=["regions", "envelope"],
)
@pytest.mark.parametrize("file", ["zero_axis", "chain_5000", "65MB"])
def test_ff_commands_exit_2_on_a_bad_urdf(bad_files, capsys, command, file):
    began = time.perf_counter()
    code = ff_main([*command, str(bad_files[file])])
    took = time.perf_counter() - began
    reason = one_line_refusal(code, capsys.readouterr().err)
    assert reason.startswith(f"ff {command[0]}: ") and took < TOOL_BOUND, (reason, took)
    assert {"zero_axis": "axis", "chain_5000": "moving joints", "65MB": "larger than 4 MiB"}[file] in reason


def test_ff_regions_refuses_the_5000_joint_chain_as_a_process_without_a_segfault(bad_files):
    run, took = ff_process("regions", "--urdf", str(bad_files["chain_5000"]))
    reason = one_line_refusal(run.returncode, run.stderr)
    assert "more than 64 moving joints" in reason and took < TOOL_BOUND


def test_a_bad_robot_description_leaves_the_console_on_its_robot_and_the_page_is_told():
    import rclpy
    from rclpy.node import Node
    from std_msgs.msg import String
    from websockets.sync.client import connect

    from ff_kinematics.nodes.tf_publisher import (
        LATCHED_QOS,
        ROBOT_DESCRIPTION_TOPIC,
        TARGET_DESCRIPTION_TOPIC,
    )
    from ros_helpers import NodeProcess

    console = NodeProcess.ros_node("ff_console", "console_node", "-p", "port:=0", "-p", "foxglove:=false")
    rclpy.init()
    node = Node("hostile_description_publisher")
    try:
        url = re.search(r"http://(\S+)/", console.wait_for_line(r"ff console: open http://", 60)).group(1)
        robot_pub = node.create_publisher(String, ROBOT_DESCRIPTION_TOPIC, LATCHED_QOS)
        node.create_publisher(String, TARGET_DESCRIPTION_TOPIC, LATCHED_QOS).publish(
            String(data=reference_urdf("target"))
        )
        robot_pub.publish(String(data=reference_urdf("tecsas")))
        with connect(f"ws://{url}/ws", open_timeout=10) as socket:
            messages: list[dict] = []

            def received(kind: str, timeout: float = 30.0) -> dict:
                deadline = time.monotonic() + timeout
                while time.monotonic() < deadline:
                    try:
                        message = json.loads(socket.recv(timeout=max(0.01, deadline - time.monotonic())))
                    except TimeoutError:
                        break
                    messages.append(message)
                    if message["type"] == kind:
                        return message
                raise AssertionError(
                    f"no {kind!r} from the console in {timeout} s; got {[m['type'] for m in messages]}"
                )

            assert len(received("hello")["joint_names"]) == 7
            mark = console.mark()
            robot_pub.publish(String(data=mutated(ISSUE_CASES["zero axis"][0])))
            reason = received("rejected")["reason"]
            assert reason.startswith("robot_description rejected: ") and "joint 'joint3'" in reason, reason
            assert "axis" in reason and not any(m["type"] == "hello" for m in messages[1:])
            console.wait_for_line(r"robot_description rejected: joint 'joint3'", 10, after=mark)
            six = variant(
                "six_joint"
            )  # the console still takes a good description, and it replaces the robot
            robot_pub.publish(String(data=six.urdf))
            assert len(received("hello")["joint_names"]) == six.joints
        assert console.process.poll() is None and "Traceback" not in "".join(console.lines)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        console.stop()
