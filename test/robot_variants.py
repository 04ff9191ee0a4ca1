"""Robots the suite does not ship, made from the reference arm's URDF the way a user's would differ from it.

- ``renamed``: the root link is ``base``, the tool frame ``gripper_tcp``, the robot ``orbital_arm``, and the
  links and joints are listed in the file in another order;
- ``six_joint``: joint 7 fixed (an arm without redundancy: the null space is empty);
- ``eight_joint``: an extra pitch joint and link between link 7 and the tool;
- ``no_visuals``: no ``<visual>`` but the base's, as a dynamics model has (the console draws a skeleton);
  not in VARIANTS: only its drawing differs, which the console's browser test checks.

Each is written as a file, as a user would give it (``urdf_path``), with its tool frame (``ee_frame``).
"""

from __future__ import annotations

import dataclasses
import pathlib
import random
import xml.etree.ElementTree as ElementTree

from ff_kinematics.robot import reference_urdf

VARIANTS = ("renamed", "six_joint", "eight_joint")


@dataclasses.dataclass(frozen=True)
class Variant:
    name: str
    urdf: str
    ee_frame: str
    base_frame: str
    joints: int

    def write(self, directory: pathlib.Path) -> pathlib.Path:
        path = pathlib.Path(directory) / f"{self.name}.urdf"
        path.write_text(self.urdf)
        return path


def _rename_link(root: ElementTree.Element, old: str, new: str) -> None:
    for link in root.iter("link"):
        if link.get("name") == old:
            link.set("name", new)
    for tag in ("parent", "child"):
        for element in root.iter(tag):
            if element.get("link") == old:
                element.set("link", new)


def variant(name: str) -> Variant:
    root = ElementTree.fromstring(reference_urdf("tecsas"))
    ee_frame, base_frame, joints = "ee", "base_link", 7
    if name == "renamed":
        root.set("name", "orbital_arm")
        _rename_link(root, "base_link", "base")
        _rename_link(root, "ee", "gripper_tcp")
        ee_frame, base_frame = "gripper_tcp", "base"
        elements = list(root)
        for element in elements:
            root.remove(element)
        random.Random(7).shuffle(elements)  # any order: URDF defines the tree by parent/child, not by order
        root.extend(elements)
    elif name == "six_joint":
        root.set("name", "six_joint_arm")
        joint7 = next(j for j in root.iter("joint") if j.get("name") == "joint7")
        joint7.set("type", "fixed")
        for tag in ("axis", "limit"):
            joint7.remove(joint7.find(tag))
        joints = 6
    elif name == "eight_joint":
        root.set("name", "eight_joint_arm")
        ee_joint = next(j for j in root.iter("joint") if j.get("name") == "ee_joint")
        ee_joint.find("parent").set("link", "link8")
        joint8 = ElementTree.fromstring(
            '<joint name="joint8" type="revolute"><parent link="link7"/><child link="link8"/>'
            '<origin xyz="0.0 0.0 0.15" rpy="0 0 0"/><axis xyz="0 1 0"/>'
            '<limit lower="-2.0" upper="2.0" effort="50.0" velocity="0.08726646259971647"/></joint>'
        )
        link8 = ElementTree.fromstring(
            '<link name="link8"><inertial><origin xyz="0 0 0.05" rpy="0 0 0"/><mass value="4.0"/>'
            '<inertia ixx="0.005" ixy="0" ixz="0" iyy="0.005" iyz="0" izz="0.004"/></inertial>'
            '<collision><origin xyz="0 0 0.05" rpy="0 0 0"/><geometry><cylinder radius="0.05" length="0.1"/>'
            "</geometry></collision></link>"
        )
        ee_joint.find("origin").set("xyz", "0.0 0.0 0.1")
        root.extend([joint8, link8])
        joints = 8
    elif name == "no_visuals":
        root.set("name", "dynamics_model")
        for link in root.iter("link"):
            if link.get("name") != base_frame:
                for visual in link.findall("visual"):
                    link.remove(visual)
    else:
        raise ValueError(f"unknown variant {name!r}; choose from {VARIANTS}")
    return Variant(name, ElementTree.tostring(root, encoding="unicode"), ee_frame, base_frame, joints)
