"""Robot descriptions for the hostile-input suite: chains of any size, and the reference arm with one
element changed (the generated cases of test_hostile_descriptions.py), and the measurement of the cost of
the largest description the bounds let in (docs/hostile_input.md).

    cd test && python -m hostile.descriptions        (prints the load time and memory at the bounds)
"""

from __future__ import annotations

import json
import resource
import sys
import time
import xml.etree.ElementTree as ElementTree

from ff_kinematics.description import MAX_COLLISIONS, MAX_DESCRIPTION_BYTES, MAX_LINKS, MAX_MOVING_JOINTS
from ff_kinematics.robot import reference_urdf

_BASE_INERTIAL = (
    '<inertial><mass value="700"/><inertia ixx="263" iyy="303" izz="338" ixy="0" ixz="0" iyz="0"/></inertial>'
)
_LINK_INERTIAL = (
    '<inertial><origin xyz="0 0 0.05"/><mass value="1"/>'
    '<inertia ixx="0.01" iyy="0.01" izz="0.005" ixy="0" ixz="0" iyz="0"/></inertial>'
)
_BOX = '<collision><origin xyz="0 0 0.05"/><geometry><box size="0.05 0.05 0.05"/></geometry></collision>'
_VISUAL = '<visual><geometry><box size="0.05 0.05 0.05"/></geometry></visual>'


def chain(moving: int, fixed: int = 0, boxes: int = 1, visuals: int = 0, pad_to: int = 0) -> str:
    """A serial arm on a base: ``moving`` revolute joints, then ``fixed`` fixed links, then the tool
    frame ``ee``; ``boxes`` collision boxes spread over the base and the moving links, ``visuals`` visual
    boxes likewise; padded with a comment to ``pad_to`` bytes."""
    links = ["base_link", *(f"link{i}" for i in range(moving)), *(f"fixed{i}" for i in range(fixed))]
    carriers = links[: moving + 1]
    parts = ['<robot name="chain">']
    for index, name in enumerate(links):
        extra = [_BOX] * sum(1 for k in range(boxes) if carriers[k % len(carriers)] == name)
        extra += [_VISUAL] * sum(1 for k in range(visuals) if carriers[k % len(carriers)] == name)
        inertial = _BASE_INERTIAL if index == 0 else _LINK_INERTIAL if index <= moving else ""
        parts.append(f'<link name="{name}">{inertial}{"".join(extra)}</link>')
        if index:
            moves = index <= moving
            axis = "0 0 1" if index % 2 else "0 1 0"
            parts.append(
                f'<joint name="joint_{name}" type="{"revolute" if moves else "fixed"}">'
                f'<parent link="{links[index - 1]}"/><child link="{name}"/><origin xyz="0 0 0.1"/>'
                + (
                    f'<axis xyz="{axis}"/><limit lower="-3" upper="3" effort="10" velocity="1"/>'
                    if moves
                    else ""
                )
                + "</joint>"
            )
    parts.append(
        f'<link name="ee"/><joint name="ee_joint" type="fixed"><parent link="{links[-1]}"/>'
        '<child link="ee"/></joint>'
    )
    text = "\n".join(parts)
    padding = pad_to - len(text) - len("\n<!--  -->\n</robot>")
    if padding > 0:
        text += f"\n<!-- {'x' * padding} -->"
    return text + "\n</robot>"


def largest() -> str:
    """The largest description the bounds accept: MAX_LINKS links (MAX_MOVING_JOINTS of them moving),
    MAX_COLLISIONS boxes, padded to MAX_DESCRIPTION_BYTES."""
    return chain(
        MAX_MOVING_JOINTS, MAX_LINKS - MAX_MOVING_JOINTS - 2, MAX_COLLISIONS, 0, MAX_DESCRIPTION_BYTES
    )


def reference_tree() -> ElementTree.Element:
    """The reference arm's URDF as an ElementTree, to mutate."""
    return ElementTree.fromstring(reference_urdf("tecsas"))


def measure() -> dict:
    """Check and load time, and the process's peak memory, for :func:`largest` (one process each)."""
    from ff_kinematics.description import check_description
    from ff_kinematics.robot import FreeFloatingRobot

    text = largest()
    began = time.perf_counter()
    check_description(text)
    checked = time.perf_counter()
    robot = FreeFloatingRobot.from_urdf_string(text)
    loaded = time.perf_counter()
    robot.create_data()
    return {
        "bytes": len(text.encode()),
        "joints": robot.n,
        "check_s": round(checked - began, 3),
        "load_s": round(loaded - began, 3),
        "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024),
    }


if __name__ == "__main__":
    json.dump(measure(), sys.stdout)
    print()
