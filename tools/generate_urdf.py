"""Write the reference URDFs and ROBOTS.md from one table of parameters.

Run from anywhere: ``python tools/generate_urdf.py`` (a development tool, not installed). It rewrites
``tecsas.urdf``, ``tecsas_rw.urdf`` and ``target.urdf`` in ``src/ff_kinematics/ff_kinematics/urdf/``,
``src/ff_kinematics/ROBOTS.md``; the outputs are committed, so edit the table here, never the URDFs.

The paper (sections 1 and 5) gives only the arm's 7 DOF, the arm/base mass ratio of about 1/7,
the 5 deg/s joint-rate limit and the 0.4 m docking circle; every other number is our engineering
choice and each entry says why.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
URDF_DIR = ROOT / "src/ff_kinematics/ff_kinematics/urdf"
ROBOTS_MD = ROOT / "src/ff_kinematics/ROBOTS.md"

DEG = math.pi / 180.0


@dataclass(frozen=True)
class Param:
    """One tabulated number (or tuple) with its unit and the reason for its value."""

    value: float | tuple
    unit: str
    source: str


# ---------------------------------------------------------------------------------------------
# The table. Every number in the URDFs comes from here.
# ---------------------------------------------------------------------------------------------
BASE = {
    "size": Param(
        (1.8, 1.6, 1.4),
        "m",
        "A 1.5-2 m box bus is typical of small servicer spacecraft of this mass; our choice.",
    ),
    "mass": Param(
        700.0,
        "kg",
        "Chosen so that arm/base = 100/700 = 1/7, the ratio the paper states (sec. 1). For tecsas_rw "
        "this is base body + three wheels, so the ratio is kept.",
    ),
    "com": Param(
        (0.0, 0.0, 0.0),
        "m",
        "base_link origin at the bus centre of mass (uniform box), so the base twist at the base_link "
        "origin is the v_B of eq. (8).",
    ),
}

ARM_MOUNT = {
    "xyz": Param(
        (0.9, 0.5, 0.0),
        "m",
        "Centre of the first joint on the +x face, 0.5 m off the face centre: a real bus keeps the face "
        "centre for the docking interface, and a non-zero offset a_0 between the base centre of mass "
        "and joint 1's axis is what sec. 4.3's frame needs.",
    ),
    "rpy": Param(
        (0.0, math.pi / 2, 0.0),
        "rad",
        "Joint 1 axis along the face normal (+x of base_link); the arm points away from the bus.",
    ),
}

# S-R-S 7-DOF layout (roll-pitch-roll shoulder, pitch elbow, roll-pitch-roll wrist), the layout of
# most redundant space arms (SSRMS, ERA, DLR LWR-based servicing arms). Each link is a cylinder
# from its joint along the link's +z axis; the next joint sits at the far end.
ARM_SOURCE_LENGTH = (
    "Shoulder 0.3 m, upper arm and forearm 1.0 m each (two 0.5 m links), wrist 0.3 m: reach 2.6 m from "
    "the face, so a docking point 1-2 m from the face is mid-workspace while the 0.5 m minimum "
    "chaser-target distance of sec. 5.2 can be kept; a 2-3 m reach is the order of the arms proposed "
    "for ~100 kg-class manipulators on small servicers (the JEM small fine arm is about 2 m). Our choice."
)
ARM_SOURCE_MASS = (
    "Arm total 100 kg (1/7 of the base, paper sec. 1), heavier at the shoulder where the largest drives "
    "sit, as in most serial arms; link 7 carries the end-effector/grapple. Our choice."
)
ARM_SOURCE_RADIUS = (
    "Drive housing / boom radius shrinking from shoulder to wrist; used for the cylinder inertia and "
    "the collision cylinder. Our choice."
)
ARM_SOURCE_LIMIT = (
    "Roll joints +-170 deg (cable wrap, like most industrial/space arms), pitch joints +-120 deg, "
    "elbow +-150 deg and wrist pitch +-165 deg; wide enough that the joint values the paper reports "
    "in Figure 4 (|q2| <= 1.56, q4 <= 2.42, q6 <= 2.71 rad) lie inside, although the paper's zero "
    "positions and axis signs are unknown, so this is only loose consistency. Our choice."
)
ARM_SOURCE_VELOCITY = "5 deg/s: the joint maximum rate of the paper (sec. 5.2)."
ARM_SOURCE_EFFORT = (
    "Typical of ~100 kg space-arm drives (tens to a few hundred N m); not used by the kinematics."
)

ARM_LINKS = [
    # name, joint axis in the link frame, length (m), radius (m), mass (kg), lower, upper (deg)
    ("link1", (0, 0, 1), 0.30, 0.10, 18.0, -170.0, 170.0),
    ("link2", (0, 1, 0), 0.50, 0.09, 16.0, -120.0, 120.0),
    ("link3", (0, 0, 1), 0.50, 0.08, 17.0, -170.0, 170.0),
    ("link4", (0, 1, 0), 0.50, 0.08, 14.0, -150.0, 150.0),
    ("link5", (0, 0, 1), 0.50, 0.07, 14.0, -170.0, 170.0),
    ("link6", (0, 1, 0), 0.15, 0.06, 12.0, -165.0, 165.0),
    ("link7", (0, 0, 1), 0.15, 0.06, 9.0, -170.0, 170.0),
]
ARM_VELOCITY_LIMIT = 5.0 * DEG
ARM_EFFORT = 200.0

# Three reaction wheels, axes along base x, y, z (orthogonal triad, hence never coplanar, the usual
# three-wheel layout). Positions sum to zero so that base body + wheels keep their centre of mass at
# the base_link origin (the point B of sec. 4.3).
WHEELS = {
    "mass": Param(
        6.0, "kg", "Rotor mass of the ~50 N m s class of wheel used on spacecraft of this mass; our choice."
    ),
    "radius": Param(0.16, "m", "Rotor modelled as a solid disc, 0.16 m radius."),
    "thickness": Param(0.05, "m", "Rotor disc thickness."),
    "velocity_limit": Param(
        6000.0 * 2.0 * math.pi / 60.0,
        "rad/s",
        "6000 rpm, a typical maximum wheel speed; capacity I_zz w_max = 48 N m s per wheel, above the "
        "arm's angular momentum at 5 deg/s on every joint (median 14, max 36 N m s over random "
        "configurations of tecsas).",
    ),
    "positions": Param(
        ((0.0, 0.4, -0.4), (-0.4, 0.0, 0.4), (0.4, -0.4, 0.0)),
        "m",
        "Inside the bus; they sum to zero so base + wheels keep their CoM at the base_link origin.",
    ),
    "axes": Param(
        ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)),
        "-",
        "Orthogonal triad: not coplanar (sec. 4.2). Each rotor's CoM is on its axis and the axis is a "
        "principal axis (disc), as sec. 4.2 assumes.",
    ),
    "effort": Param(0.2, "N m", "Typical wheel torque; not used by the kinematics."),
}

TARGET = {
    "radius": Param(
        0.7,
        "m",
        "Cylindrical small satellite; radius larger than the 0.4 m docking circle so the docking point "
        "lies on the top face, as a grapple fixture would. Our choice.",
    ),
    "length": Param(
        1.0, "m", "Cylinder height; with r = 0.7 m the spin axis z is the major axis (stable flat spin)."
    ),
    "mass": Param(
        400.0,
        "kg",
        "Half the chaser's 800 kg: heavy enough for the impact concern of sec. 1. Our choice.",
    ),
    "fixture_radius": Param(0.04, "m", "Grapple post on the top face (collision geometry only, massless)."),
    "fixture_height": Param(0.15, "m", "Grapple post height above the top face."),
    "docking_radius": Param(
        0.4,
        "m",
        "Docking point 0.4 m from the spin axis: the paper's circle of radius 0.4 m concentric with the "
        "target (sec. 5.2).",
    ),
    "spin_rate": Param(
        4.0 * DEG,
        "rad/s",
        "The paper's 4 deg/s (sec. 5.2), about the target z (major principal) axis; used by the scenario, "
        "not written to the URDF.",
    ),
}


# ---------------------------------------------------------------------------------------------
# Inertia of the primitive shapes (about their centroid, in their own axes).
# ---------------------------------------------------------------------------------------------
def box_inertia(mass: float, size: tuple[float, float, float]) -> tuple[float, float, float]:
    """Principal moments of a uniform box."""
    a, b, c = size
    return (mass * (b * b + c * c) / 12.0, mass * (a * a + c * c) / 12.0, mass * (a * a + b * b) / 12.0)


def cylinder_inertia(mass: float, radius: float, length: float) -> tuple[float, float, float]:
    """Principal moments of a uniform solid cylinder whose axis is z."""
    transverse = mass * (3.0 * radius * radius + length * length) / 12.0
    return (transverse, transverse, 0.5 * mass * radius * radius)


# ---------------------------------------------------------------------------------------------
# URDF writing.
# ---------------------------------------------------------------------------------------------
def _num(value: float) -> str:
    """Shortest text that reads back to the same double (+0.0 turns -0.0 into 0.0)."""
    return repr(float(value) + 0.0)


def _vec(values) -> str:
    return " ".join(_num(v) for v in values)


def _inertial(mass: float, com, moments) -> str:
    ixx, iyy, izz = moments
    return (
        "    <inertial>\n"
        f'      <origin xyz="{_vec(com)}" rpy="0 0 0"/>\n'
        f'      <mass value="{_num(mass)}"/>\n'
        f'      <inertia ixx="{_num(ixx)}" ixy="0" ixz="0" iyy="{_num(iyy)}" iyz="0" izz="{_num(izz)}"/>\n'
        "    </inertial>\n"
    )


def _shape(kind: str, origin, geometry: str, name: str = "", rpy=(0, 0, 0)) -> str:
    name_attr = f' name="{name}"' if name else ""
    rpy_text = "0 0 0" if not any(rpy) else _vec(rpy)
    return (
        f"    <{kind}{name_attr}>\n"
        f'      <origin xyz="{_vec(origin)}" rpy="{rpy_text}"/>\n'
        f"      <geometry>{geometry}</geometry>\n"
        f"    </{kind}>\n"
    )


def _visual_and_collision(origin, geometry: str, name: str = "", rpy=(0, 0, 0)) -> str:
    return _shape("visual", origin, geometry, name, rpy) + _shape("collision", origin, geometry, name, rpy)


def _capture_fingers(ee_xyz) -> str:
    """The capture tool's three fingers, open, as massless shapes of the last link (ff_physics.capture's
    CaptureTool, the one definition of the tool: the MuJoCo plant moves them, viewers draw them open)."""
    import pinocchio as pin

    from ff_physics.capture import CaptureTool

    tool = CaptureTool()
    text = ""
    for k, (placement, _axis) in enumerate(tool.finger_placements()):
        centre = np.asarray(ee_xyz) + placement.act(np.array([0.0, 0.0, tool.finger_length / 2]))
        rpy = tuple(pin.rpy.matrixToRpy(placement.rotation))
        geometry = _cylinder(tool.finger_radius, tool.finger_length)
        text += _visual_and_collision(tuple(centre), geometry, f"capture_finger{k}", rpy)
    return text


def _link(name: str, body: str = "") -> str:
    return f'  <link name="{name}">\n{body}  </link>\n'


def _joint(name, kind, parent, child, xyz, rpy=(0, 0, 0), axis=None, limit=None) -> str:
    text = f'  <joint name="{name}" type="{kind}">\n'
    text += f'    <parent link="{parent}"/>\n    <child link="{child}"/>\n'
    text += f'    <origin xyz="{_vec(xyz)}" rpy="{_vec(rpy)}"/>\n'
    if axis is not None:
        text += f'    <axis xyz="{_vec(axis)}"/>\n'
    if limit is not None:
        text += "    <limit " + " ".join(f'{k}="{_num(v)}"' for k, v in limit.items()) + "/>\n"
    return text + "  </joint>\n"


def _box(size) -> str:
    return f'<box size="{_vec(size)}"/>'


def _cylinder(radius, length) -> str:
    return f'<cylinder radius="{_num(radius)}" length="{_num(length)}"/>'


def _base_link(mass: float) -> str:
    size = BASE["size"].value
    body = _inertial(mass, BASE["com"].value, box_inertia(mass, size))
    body += _visual_and_collision((0, 0, 0), _box(size), "bus")
    return _link("base_link", body)


def _arm() -> str:
    text = ""
    parent = "base_link"
    xyz, rpy = ARM_MOUNT["xyz"].value, ARM_MOUNT["rpy"].value
    for index, (name, axis, length, radius, mass, lower, upper) in enumerate(ARM_LINKS, start=1):
        limit = {
            "lower": lower * DEG,
            "upper": upper * DEG,
            "effort": ARM_EFFORT,
            "velocity": ARM_VELOCITY_LIMIT,
        }
        text += _joint(f"joint{index}", "revolute", parent, name, xyz, rpy, axis, limit)
        body = _inertial(mass, (0, 0, length / 2), cylinder_inertia(mass, radius, length))
        body += _visual_and_collision((0, 0, length / 2), _cylinder(radius, length))
        if index == len(ARM_LINKS):
            body += _capture_fingers((0, 0, length))
        text += _link(name, body)
        parent, xyz, rpy = name, (0, 0, length), (0, 0, 0)
    # Tool frame ee at the far end of link 7 (the grapple interface), z along the approach direction.
    text += _joint("ee_joint", "fixed", parent, "ee", xyz)
    text += _link("ee")
    return text


def _rpy_aligning_z_with(axis) -> tuple[float, float, float]:
    """URDF roll-pitch-yaw whose rotation maps the link z axis onto the unit vector `axis`.

    Rz(0) Ry(p) Rx(r) z = (cos r sin p, -sin r, cos r cos p), so r = -asin(a_y), p = atan2(a_x, a_z).
    The wheel link's z axis is its spin axis and its disc's symmetry axis.
    """
    x, y, z = axis
    return (-math.asin(y), math.atan2(x, z), 0.0)


def _wheels() -> str:
    mass, radius = WHEELS["mass"].value, WHEELS["radius"].value
    thickness = WHEELS["thickness"].value
    text = ""
    for index, (position, axis) in enumerate(
        zip(WHEELS["positions"].value, WHEELS["axes"].value, strict=True), start=1
    ):
        limit = {"effort": WHEELS["effort"].value, "velocity": WHEELS["velocity_limit"].value}
        text += _joint(
            f"wheel{index}",
            "continuous",
            "base_link",
            f"wheel{index}_link",
            position,
            _rpy_aligning_z_with(axis),
            (0, 0, 1),
            limit,
        )
        body = _inertial(mass, (0, 0, 0), cylinder_inertia(mass, radius, thickness))
        body += _shape("visual", (0, 0, 0), _cylinder(radius, thickness))
        text += _link(f"wheel{index}_link", body)
    return text


def _robot(name: str, body: str) -> str:
    header = "<!-- Generated by tools/generate_urdf.py from its parameter table; do not edit. -->\n"
    return f'<?xml version="1.0"?>\n{header}<robot name="{name}">\n{body}</robot>\n'


def tecsas_urdf() -> str:
    # Arm joints precede the wheels in the file; FreeFloatingRobot orders columns arm-first anyway.
    return _robot("tecsas", _base_link(BASE["mass"].value) + _arm())


def tecsas_rw_urdf() -> str:
    base_body_mass = BASE["mass"].value - 3 * WHEELS["mass"].value
    return _robot("tecsas_rw", _base_link(base_body_mass) + _arm() + _wheels())


def target_urdf() -> str:
    radius, length, mass = TARGET["radius"].value, TARGET["length"].value, TARGET["mass"].value
    post_r, post_h = TARGET["fixture_radius"].value, TARGET["fixture_height"].value
    dock_r = TARGET["docking_radius"].value
    body = _inertial(mass, (0, 0, 0), cylinder_inertia(mass, radius, length))
    body += _visual_and_collision((0, 0, 0), _cylinder(radius, length), "body")
    body += _visual_and_collision(
        (dock_r, 0, length / 2 + post_h / 2), _cylinder(post_r, post_h), "grapple_fixture"
    )
    text = _link("target", body)
    text += _joint("docking_joint", "fixed", "target", "docking_point", (dock_r, 0, length / 2 + post_h))
    text += _link("docking_point")
    return _robot("target", text)


# ---------------------------------------------------------------------------------------------
# ROBOTS.md
# ---------------------------------------------------------------------------------------------
def _fmt(value) -> str:
    if isinstance(value, tuple):
        return "(" + ", ".join(_fmt(v) for v in value) + ")"
    return f"{value:.6g}"


def _row(*cells) -> str:
    return "| " + " | ".join(str(c) for c in cells) + " |\n"


def robots_md() -> str:
    base_moments = box_inertia(BASE["mass"].value, BASE["size"].value)
    rw_body_mass = BASE["mass"].value - 3 * WHEELS["mass"].value
    rw_moments = box_inertia(rw_body_mass, BASE["size"].value)
    wheel_moments = cylinder_inertia(WHEELS["mass"].value, WHEELS["radius"].value, WHEELS["thickness"].value)
    target_moments = cylinder_inertia(TARGET["mass"].value, TARGET["radius"].value, TARGET["length"].value)
    arm_mass = sum(link[4] for link in ARM_LINKS)

    text = "# Reference robots\n\n"
    text += (
        "Generated by `tools/generate_urdf.py` (do not edit by hand). The paper gives only the arm's "
        "7 DOF, the arm/base mass ratio of about 1/7 (sec. 1), the 5 deg/s joint-rate limit and the 0.4 m / "
        "4 deg/s docking circle (sec. 5.2). **Every other number is our choice**; the last column says why. "
        "Inertias are those of uniform primitives (box, solid cylinder), so they satisfy the triangle "
        "inequality by construction. Frames: `base_link` at the bus centre of mass, tool frame `ee`, "
        "target frame `target` at its centre of mass, `docking_point` on its top face.\n\n"
    )
    text += "## Chaser `tecsas` (and the shared part of `tecsas_rw`)\n\n"
    text += _row("parameter", "value", "unit", "source / reasoning")
    text += _row("---", "---", "---", "---")
    text += _row("DOF", 7, "-", "Paper (sec. 1, 'Tecsas' 7 DOF manipulator).")
    for key, param in BASE.items():
        text += _row(f"base {key}", _fmt(param.value), param.unit, param.source)
    text += _row(
        "base inertia (Ixx, Iyy, Izz) about CoM",
        _fmt(base_moments),
        "kg m^2",
        "Uniform box of the size and mass above (real buses are roughly uniform to first order).",
    )
    text += _row("base collision", "box " + _fmt(BASE["size"].value), "m", "The bus box itself.")
    for key, param in ARM_MOUNT.items():
        text += _row(f"arm mount {key}", _fmt(param.value), param.unit, param.source)
    text += _row("arm total mass", _fmt(arm_mass), "kg", ARM_SOURCE_MASS)
    text += _row(
        "arm/base mass ratio",
        f"{arm_mass:.0f}/{BASE['mass'].value:.0f} = {arm_mass / BASE['mass'].value:.4f}",
        "-",
        "Paper: about 1/7.",
    )
    text += _row(
        "tool frame ee",
        _fmt((0.0, 0.0, ARM_LINKS[-1][2])),
        "m",
        "In the link7 frame: the far end of link 7 (grapple interface), z along the approach direction.",
    )
    text += _row("link collision", "one cylinder per link", "-", "Same cylinders as the inertia model.")
    text += "\n### Arm links (joint i moves link i; each link frame at its joint, the link along its +z)\n\n"
    text += _row(
        "joint / link", "axis", "length (m)", "radius (m)", "mass (kg)", "CoM (m)", "Ixx, Iyy, Izz (kg m^2)",
        "limits (deg)", "velocity (rad/s)", "effort (N m)",
    )  # fmt: skip
    text += _row(*["---"] * 10)
    for index, (name, axis, length, radius, mass, lower, upper) in enumerate(ARM_LINKS, start=1):
        geometry = (_fmt(tuple(float(a) for a in axis)), _fmt(length), _fmt(radius), _fmt(mass))
        inertial = (_fmt((0.0, 0.0, length / 2)), _fmt(cylinder_inertia(mass, radius, length)))
        limits = (f"[{lower:g}, {upper:g}]", _fmt(ARM_VELOCITY_LIMIT), _fmt(ARM_EFFORT))
        text += _row(f"joint{index} / {name}", *geometry, *inertial, *limits)
    text += "\nWhere the arm numbers come from:\n\n"
    text += "- axes: S-R-S layout (roll-pitch-roll shoulder, pitch elbow, roll-pitch-roll wrist).\n"
    text += f"- lengths: {ARM_SOURCE_LENGTH}\n- radii: {ARM_SOURCE_RADIUS}\n- masses: {ARM_SOURCE_MASS}\n"
    text += "- CoM and inertia: solid cylinder, CoM mid-length on the link axis.\n"
    text += (
        f"- limits: {ARM_SOURCE_LIMIT}\n- velocity: {ARM_SOURCE_VELOCITY}\n- effort: {ARM_SOURCE_EFFORT}\n"
    )
    text += "\n## Reaction wheels of `tecsas_rw`\n\n"
    text += _row("parameter", "value", "unit", "source / reasoning")
    text += _row("---", "---", "---", "---")
    text += _row(
        "base body mass",
        _fmt(rw_body_mass),
        "kg",
        "700 kg minus the three rotors, so base + wheels = 700 kg and the 1/7 ratio holds.",
    )
    text += _row("base body inertia (Ixx, Iyy, Izz)", _fmt(rw_moments), "kg m^2", "Uniform box of that mass.")
    for key, param in WHEELS.items():
        text += _row(f"wheel {key}", _fmt(param.value), param.unit, param.source)
    text += _row(
        "wheel inertia (Ixx, Iyy, Izz) about CoM, z = spin axis",
        _fmt(wheel_moments),
        "kg m^2",
        "Solid disc; I_zz is the ^iI_izz of sec. 4.2.",
    )
    text += _row(
        "wheel joints", "wheel1, wheel2, wheel3 (continuous)", "-", "After the arm joints in J* columns."
    )
    text += "\n## Target satellite `target`\n\n"
    text += _row("parameter", "value", "unit", "source / reasoning")
    text += _row("---", "---", "---", "---")
    for key, param in TARGET.items():
        text += _row(f"target {key}", _fmt(param.value), param.unit, param.source)
    text += _row(
        "target inertia (Ixx, Iyy, Izz) about CoM",
        _fmt(target_moments),
        "kg m^2",
        "Solid cylinder; z (spin axis) is the major axis.",
    )
    dock = (TARGET["docking_radius"].value, 0.0, TARGET["length"].value / 2 + TARGET["fixture_height"].value)
    text += _row(
        "docking_point in target frame",
        _fmt(dock),
        "m",
        "Tip of the grapple post; z axis along the face normal; 0.4 m from the spin axis.",
    )
    text += _row("target collision", "body cylinder + grapple post cylinder", "-", "As the geometry above.")
    return text


def main() -> None:
    outputs = {
        URDF_DIR / "tecsas.urdf": tecsas_urdf(),
        URDF_DIR / "tecsas_rw.urdf": tecsas_rw_urdf(),
        URDF_DIR / "target.urdf": target_urdf(),
        ROBOTS_MD: robots_md(),
    }
    for path, text in outputs.items():
        path.write_text(text)
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
