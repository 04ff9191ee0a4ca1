"""The one gate every robot description (URDF) passes before Pinocchio builds a model from it.

A description reaches the suite as a file (``urdf_path``, ``target_urdf``, ``--urdf`` of every ``ff``
command) and as ``/robot_description`` or ``/target_description``, which any process on the DDS graph can
publish. :func:`check_description` reads it with expat (no DTD: entities cannot expand), counting as it
goes, so a description past a bound is refused before anything grows with it; then it checks the tree and
the physics of what urdfdom and Pinocchio would read. :func:`build_models` is the only place that hands
URDF text to Pinocchio, and only text that passed. A refusal is a :class:`DescriptionError`: one line
naming the element and the rule it breaks.

The bounds (costs measured on the 2-core development machine, docs/hostile_input.md):

- :data:`MAX_DESCRIPTION_BYTES` (4 MiB), the one size cap of every URDF file and message;
- :data:`MAX_MOVING_JOINTS` (64): Pinocchio's ``Data`` grows with the cube of the velocity dimension
  (560 MB for 200 joints), and every thread and planner worker holds one;
- :data:`MAX_LINKS` (256) and :data:`MAX_XML_DEPTH` (32): urdfdom and Pinocchio walk the tree
  recursively (a 5,000-link chain overflowed their stack);
- :data:`MAX_COLLISIONS` (64) and :data:`MAX_VISUALS` (256): Pinocchio's geometry build grows faster than
  the square of the collision elements (4,000 boxes on one link took 75 s), and every distance query
  pairs them;
- :data:`MAX_LENGTH` (1e3 m) for every origin, geometry size and prismatic limit; :data:`MAX_MASS`
  (1e6 kg, more than the International Space Station) per link, :data:`MAX_INERTIA` (1e12 kg m²).

>>> from ff_kinematics.robot import reference_urdf
>>> check_description(reference_urdf("tecsas")).moving_joints
7
>>> check_description(reference_urdf("tecsas").replace('<axis xyz="0.0 0.0 1.0"/>', '<axis xyz="0 0 0"/>', 1))
Traceback (most recent call last):
...
ff_kinematics.description.DescriptionError: joint 'joint1' <axis xyz="0 0 0">: an axis must be a finite direction, its norm between 0.001 and 1000 (it is normalised); this one's norm is 0
"""

from __future__ import annotations

import dataclasses
import math
import re
import xml.parsers.expat

import numpy as np

from ff_kinematics.conventions import brief, check_rigid_body_inertia

MAX_DESCRIPTION_BYTES = 4 * 2**20
"""The largest robot description read or accepted, as UTF-8 bytes (the reference robots' are 10 kB)."""
MAX_LINKS = 256
"""Links of a description (so at most 255 joints)."""
MAX_MOVING_JOINTS = 64
"""Revolute, continuous and prismatic joints (fixed ones become frames and cost little)."""
MAX_COLLISIONS = 64
"""``<collision>`` elements, all links together."""
MAX_VISUALS = 256
"""``<visual>`` elements, all links together (drawn by the console and Foxglove, not by Pinocchio)."""
MAX_XML_ELEMENTS = 20_000
"""XML elements in all (a URDF needs about ten per link)."""
MAX_XML_DEPTH = 32
"""XML nesting (a URDF's is 5: robot, link, collision, geometry, box)."""
MAX_LENGTH = 1e3
"""m: the largest coordinate of an origin, size of a geometry and prismatic limit."""
MAX_MASS = 1e6
"""kg: the heaviest link (the International Space Station is 4.2e5 kg)."""
MAX_INERTIA = MAX_MASS * MAX_LENGTH**2
"""kg m²: the largest principal moment of a link (1e12)."""
AXIS_NORM = (1e-3, 1e3)
"""The norms a joint axis may have (Pinocchio normalises it; 1e-200 it would keep unnormalised)."""
MOVING_TYPES = ("revolute", "continuous", "prismatic")
JOINT_TYPES = (*MOVING_TYPES, "fixed")
"""The joint types the suite models (a floating or planar joint inside the arm is not a manipulator's)."""
GEOMETRIES = {"box": ("size",), "cylinder": ("radius", "length"), "sphere": ("radius",)}
"""The collision primitives and their size attributes. Meshes are refused: a mesh names a file the
description's publisher chooses, which this process would then read (any size, or a device)."""

_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?\Z")


class DescriptionError(ValueError):
    """A robot description refused: one line, ``<element>: <rule>``."""


@dataclasses.dataclass(frozen=True)
class Description:
    """What :func:`check_description` found in a valid description."""

    name: str
    root: str
    links: int
    moving_joints: int
    collisions: int


class _Element:
    __slots__ = ("attributes", "children", "tag")

    def __init__(self, tag: str, attributes: dict):
        self.tag, self.attributes, self.children = tag, attributes, []

    def only(self, tag: str, where: str) -> _Element | None:
        """The one child ``tag`` (None if absent); DescriptionError if there are several (urdfdom reads
        the first and ignores the others: a second one is a mistake or an attempt to mislead)."""
        found = [child for child in self.children if child.tag == tag]
        if len(found) > 1:
            raise DescriptionError(f"{where}: has {len(found)} <{tag}> elements; at most one is allowed")
        return found[0] if found else None

    def show(self, names: tuple[str, ...]) -> str:
        shown = " ".join(f"{n}={brief(self.attributes[n], 60)}" for n in names if n in self.attributes)
        return f"<{self.tag}{' ' if shown else ''}{shown}>".replace("'", '"')


_COUNTED = {  # (parent tag, tag) -> (what, bound) of the elements counted as they are read
    ("robot", "link"): ("links", MAX_LINKS),
    ("robot", "moving joint"): ("moving joints", MAX_MOVING_JOINTS),
    ("link", "collision"): ("<collision> elements", MAX_COLLISIONS),
    ("link", "visual"): ("<visual> elements", MAX_VISUALS),
}
_CHUNK = 1 << 16


def _tag(name: str) -> str:
    """``<name>``, a long name cut (an XML name has no quotes or spaces to escape)."""
    return f"<{name[:40]}{'…' if len(name) > 40 else ''}>"


def _parse(text: str) -> _Element:
    """The XML tree of ``text``, refused past the size, element, depth and count bounds as it is read
    (fed in 64 KiB pieces: expat stops at the piece where a bound is passed)."""
    data = text.encode("utf-8", errors="surrogatepass")
    if len(data) > MAX_DESCRIPTION_BYTES:
        raise DescriptionError(
            f"description: {len(data)} bytes; at most {MAX_DESCRIPTION_BYTES} "
            f"({MAX_DESCRIPTION_BYTES // 2**20} MiB)"
        )
    parser = xml.parsers.expat.ParserCreate("utf-8")
    stack: list[_Element] = [_Element("", {})]
    counts = dict.fromkeys(_COUNTED, 0)
    elements = 0

    def start(tag, attributes):
        nonlocal elements
        elements += 1
        if elements > MAX_XML_ELEMENTS:
            raise DescriptionError(f"description: more than {MAX_XML_ELEMENTS} XML elements")
        if len(stack) > MAX_XML_DEPTH:
            raise DescriptionError(f"{_tag(tag)}: XML nested deeper than {MAX_XML_DEPTH} elements")
        parent = stack[-1].tag
        key = (parent, "moving joint" if tag == "joint" and attributes.get("type") in MOVING_TYPES else tag)
        if key in counts and (parent != "link" or len(stack) == 3):
            counts[key] += 1
            what, bound = _COUNTED[key]
            if counts[key] > bound:
                raise DescriptionError(f"robot: more than {bound} {what}")
        element = _Element(tag, attributes)
        stack[-1].children.append(element)
        stack.append(element)

    def doctype(*_):
        raise DescriptionError("<!DOCTYPE>: a robot description must not declare a document type (DTD)")

    parser.StartElementHandler = start
    parser.EndElementHandler = lambda tag: stack.pop()
    parser.StartDoctypeDeclHandler = doctype
    try:
        for offset in range(0, len(data), _CHUNK):
            parser.Parse(data[offset : offset + _CHUNK], False)
        parser.Parse(b"", True)
    except xml.parsers.expat.ExpatError as error:
        raise DescriptionError(f"description: not well-formed XML ({error})") from None
    (root,) = stack[0].children
    if root.tag != "robot" or len(stack) != 1:
        raise DescriptionError(f"{_tag(root.tag)}: the root element of a URDF must be <robot>")
    return root


def _numbers(element: _Element, attribute: str, count: int, where: str, default=None) -> list[float]:
    """The ``count`` finite numbers of an attribute (``default`` if absent, an error if no default)."""
    text = element.attributes.get(attribute)
    shown = f"{where} {element.show((attribute,))}"
    if text is None:
        if default is None:
            raise DescriptionError(f"{where} <{element.tag}>: the attribute {attribute!r} is required")
        return list(default)
    tokens = text.split()
    if len(tokens) != count or not all(_NUMBER.match(token) for token in tokens):
        raise DescriptionError(f"{shown}: {attribute} must be {count} decimal number{'s' * (count > 1)}")
    values = [float(token) for token in tokens]
    if not all(math.isfinite(v) for v in values):
        raise DescriptionError(f"{shown}: {attribute} must be finite")
    return values


def _check_origin(parent: _Element, where: str) -> None:
    origin = parent.only("origin", where)
    if origin is None:
        return
    xyz = _numbers(origin, "xyz", 3, where, (0.0, 0.0, 0.0))
    rpy = _numbers(origin, "rpy", 3, where, (0.0, 0.0, 0.0))
    if max(map(abs, xyz)) > MAX_LENGTH:
        raise DescriptionError(
            f"{where} {origin.show(('xyz',))}: an origin coordinate must be within {MAX_LENGTH:g} m"
        )
    if max(map(abs, rpy)) > 2.0 * math.pi + 1e-6:
        raise DescriptionError(f"{where} {origin.show(('rpy',))}: each rpy angle must be within ±2π rad")


def _check_inertial(inertial: _Element, where: str) -> float:
    """Mass and inertia of one ``<inertial>``, returning the mass: positive finite mass up to MAX_MASS;
    the inertia tensor positive definite with principal moments obeying the triangle inequality
    (check_rigid_body_inertia). A mass of exactly 0 with an all-zero inertia is a massless frame link, as
    URDF exporters write for tool and sensor frames: accepted, but it gives its body no mass."""
    where = f"{where} <inertial>"
    _check_origin(inertial, where)
    mass_element = inertial.only("mass", where)
    if mass_element is None:
        raise DescriptionError(f"{where}: a <mass value=...> is required")
    (mass,) = _numbers(mass_element, "value", 1, where)
    if not 0.0 <= mass <= MAX_MASS:
        raise DescriptionError(
            f"{where} {mass_element.show(('value',))}: a mass must be positive and at most {MAX_MASS:g} kg"
        )
    tensor = inertial.only("inertia", where)
    if tensor is None:
        raise DescriptionError(
            f"{where}: an <inertia ixx=... iyy=... izz=... ixy=... ixz=... iyz=...> is required"
        )
    names = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    ixx, ixy, ixz, iyy, iyz, izz = (_numbers(tensor, name, 1, where)[0] for name in names)
    inertia = np.array(((ixx, ixy, ixz), (ixy, iyy, iyz), (ixz, iyz, izz)))
    shown = f"{where} {tensor.show(names)}"
    if np.abs(inertia).max() > MAX_INERTIA:
        raise DescriptionError(f"{shown}: inertia entries must be at most {MAX_INERTIA:g} kg m²")
    if mass == 0.0:
        if inertia.any():
            raise DescriptionError(f"{shown}: a massless link (mass 0) must have zero inertia")
        return mass
    try:
        check_rigid_body_inertia("the body", mass, inertia)
    except ValueError as error:
        raise DescriptionError(f"{shown}: {error}") from None
    return mass


def _check_geometry(element: _Element, where: str) -> None:
    where = f"{where} <{element.tag}>"
    _check_origin(element, where)
    geometry = element.only("geometry", where)
    shapes = [] if geometry is None else geometry.children
    if len(shapes) != 1:
        raise DescriptionError(f"{where}: a <geometry> with exactly one shape is required")
    shape = shapes[0]
    if element.tag == "visual":
        return  # drawn, never built: only its origin matters here (meshes are the viewer's business)
    if shape.tag not in GEOMETRIES:
        raise DescriptionError(
            f"{where} {_tag(shape.tag)}: collision geometry must be one of {sorted(GEOMETRIES)} "
            "(meshes are not read: their file is the publisher's choice)"
        )
    for attribute in GEOMETRIES[shape.tag]:
        values = _numbers(shape, attribute, 3 if attribute == "size" else 1, where)
        if not all(0.0 < v <= MAX_LENGTH for v in values):
            raise DescriptionError(
                f"{where} {shape.show((attribute,))}: a geometry's {attribute} must be positive and at most "
                f"{MAX_LENGTH:g} m"
            )


def _check_joint(joint: _Element, where: str) -> None:
    kind = joint.attributes.get("type")
    if kind not in JOINT_TYPES:
        raise DescriptionError(
            f"{where} {joint.show(('type',))}: the type must be one of {list(JOINT_TYPES)}"
        )
    if joint.only("mimic", where) is not None:
        raise DescriptionError(
            f"{where} <mimic>: mimic joints are not supported (each joint moves on its own)"
        )
    _check_origin(joint, where)
    if kind not in MOVING_TYPES:
        return
    axis = joint.only("axis", where)
    if axis is not None:
        norm = math.hypot(*_numbers(axis, "xyz", 3, where, (1.0, 0.0, 0.0)))
        if not AXIS_NORM[0] <= norm <= AXIS_NORM[1]:
            raise DescriptionError(
                f"{where} {axis.show(('xyz',))}: an axis must be a finite direction, its norm between "
                f"{AXIS_NORM[0]:g} and {AXIS_NORM[1]:g} (it is normalised); this one's norm is {norm:g}"
            )
    limit = joint.only("limit", where)
    if limit is None:
        raise DescriptionError(f"{where}: a moving joint needs a <limit effort=... velocity=...>")
    (velocity,) = _numbers(limit, "velocity", 1, where)
    if not velocity > 0.0:
        raise DescriptionError(
            f"{where} {limit.show(('velocity',))}: the velocity limit must be positive (0 is not 'unlimited')"
        )
    (effort,) = _numbers(limit, "effort", 1, where)
    if effort < 0.0:
        raise DescriptionError(f"{where} {limit.show(('effort',))}: the effort limit must not be negative")
    if kind == "continuous":
        return
    lower, upper = (_numbers(limit, bound, 1, where, (0.0,))[0] for bound in ("lower", "upper"))
    if lower > upper:
        raise DescriptionError(
            f"{where} {limit.show(('lower', 'upper'))}: the lower limit is above the upper"
        )
    if kind == "prismatic" and max(abs(lower), abs(upper)) > MAX_LENGTH:
        raise DescriptionError(
            f"{where} {limit.show(('lower', 'upper'))}: a prismatic limit must be within {MAX_LENGTH:g} m"
        )


def _named(elements: list[_Element], kind: str) -> dict[str, _Element]:
    named: dict[str, _Element] = {}
    for element in elements:
        name = element.attributes.get("name")
        if not name:
            raise DescriptionError(f"<{kind}>: every {kind} needs a name")
        if name in named:
            raise DescriptionError(f"{kind} {brief(name, 60)}: two {kind}s have this name")
        named[name] = element
    return named


def _link_of(joint: _Element, tag: str, where: str, links: dict) -> str:
    element = joint.only(tag, where)
    name = None if element is None else element.attributes.get("link")
    if name not in links:
        shown = "none" if name is None else brief(name, 60)
        raise DescriptionError(f"{where} <{tag} link={shown}>: a joint's {tag} must be a link of the robot")
    return name


def check_description(text: str) -> Description:
    """Refuse (:class:`DescriptionError`) a URDF that breaks a bound or a rule, in one line naming the
    element and the rule; what was found otherwise. Structure: one ``<robot>``, links and joints uniquely
    named, a tree with one root, no DTD. Physics: every ``<inertial>`` a positive finite mass and a
    positive-definite inertia obeying the triangle inequality; every body that moves (the root, and each
    moving joint's child with the links fixed to it) has at least one ``<inertial>``; moving joints with
    axes of a usable norm, ``lower <= upper`` and a positive finite velocity limit; no mimic joints."""
    root = _parse(text)
    links = _named([c for c in root.children if c.tag == "link"], "link")
    joints = _named([c for c in root.children if c.tag == "joint"], "joint")
    collisions = sum(c.tag == "collision" for link in links.values() for c in link.children)
    moving = [n for n, j in joints.items() if j.attributes.get("type") in MOVING_TYPES]
    parent_of: dict[str, tuple[str, str]] = {}  # child link -> (parent link, joint name)
    for name, joint in joints.items():
        where = f"joint {brief(name, 60)}"
        _check_joint(joint, where)
        parent, child = (_link_of(joint, tag, where, links) for tag in ("parent", "child"))
        if child in parent_of:
            raise DescriptionError(
                f"{where} <child link={brief(child, 60)}>: this link already has a parent joint"
            )
        parent_of[child] = (parent, name)
    roots = [name for name in links if name not in parent_of]
    if len(roots) != 1:
        raise DescriptionError(f"robot: {len(roots)} root links ({brief(roots, 120)}); a URDF is one tree")
    _check_tree(roots[0], parent_of, links)
    weighed: set[str] = set()  # links with a positive mass
    for name, link in links.items():
        where = f"link {brief(name, 60)}"
        inertial = link.only("inertial", where)
        if inertial is not None and _check_inertial(inertial, where) > 0.0:
            weighed.add(name)
        for element in link.children:
            if element.tag in ("collision", "visual"):
                _check_geometry(element, where)
    # The body each link belongs to: its nearest ancestor (itself included) that a moving joint (or
    # nothing: the root) attaches.
    massive: set[str] = set()
    bodies: dict[str, None] = {}  # in the file's order: the same description, the same refusal
    for name in links:
        current = name
        while current in parent_of and joints[parent_of[current][1]].attributes["type"] not in MOVING_TYPES:
            current = parent_of[current][0]
        bodies[current] = None
        if name in weighed:
            massive.add(current)
    for body in bodies:
        if body not in massive:
            how = (
                "the root link (the base moves)"
                if body not in parent_of
                else f"moved by joint {brief(parent_of[body][1], 60)}"
            )
            raise DescriptionError(
                f"link {brief(body, 60)}: {how} has no <inertial> with a mass, nor do the links fixed to it; a "
                "body that moves needs a mass"
            )
    return Description(root.attributes.get("name", ""), roots[0], len(links), len(moving), collisions)


def _check_tree(root: str, parent_of: dict[str, tuple[str, str]], links: dict) -> None:
    """Every link reaches the root (no cycle hides a second tree)."""
    reached = {root}
    for name in links:
        path = []
        current = name
        while current not in reached:
            path.append(current)
            if current not in parent_of or len(path) > len(links):
                raise DescriptionError(f"link {brief(name, 60)}: its joints form a cycle; a URDF is one tree")
            current = parent_of[current][0]
        reached.update(path)


def build_models(text: str):
    """Pinocchio's model (a free-flyer root joint added) and collision model of a description that passed
    :func:`check_description`; DescriptionError or ValueError, one line each. The only place URDF text
    reaches Pinocchio."""
    import pinocchio as pin

    check_description(text)
    try:
        model = pin.buildModelFromXML(text, pin.JointModelFreeFlyer())
        collision = pin.buildGeomFromUrdfString(model, text, pin.GeometryType.COLLISION)
    except (RuntimeError, ValueError) as error:
        raise ValueError(f"cannot parse URDF: {brief(' '.join(str(error).split()), 300)}") from None
    return model, collision


def read_description(what: str, path) -> str:
    """The text of a description file, at most :data:`MAX_DESCRIPTION_BYTES`; ValueError naming
    ``what`` (a parameter or option) and ``path`` if it cannot be read."""
    try:
        with open(path, "rb") as stream:
            data = stream.read(MAX_DESCRIPTION_BYTES + 1)
        if len(data) > MAX_DESCRIPTION_BYTES:
            raise ValueError(f"larger than {MAX_DESCRIPTION_BYTES // 2**20} MiB")
        return data.decode()
    except (OSError, ValueError) as error:  # UnicodeDecodeError is a ValueError
        raise ValueError(f"{what} {brief(str(path))}: {getattr(error, 'strerror', None) or error}") from None
