"""The capture tool, the grasp fixture and the capture sequence of the MuJoCo plant (issue 19).

The tool is a three-finger cage at the chaser's end-effector (``ee``): a palm (a disc of the last link's
radius at ``ee``) and three fingers hinged on its rim at 120 degrees, each a capsule pointing along the
tool's approach axis z, open by default (tilted outward: the cage is a funnel opening toward the target).
The fixture is the target's grapple post (the target URDF's collision cylinder nearest the docking point),
whose tip is the docking point: at the grasp pose (:attr:`ff_kinematics.target.TargetSatellite.grasp_pose`)
the post stands on the axis of the cage, its tip on the palm. Commanded to grasp, the fingers turn inward
at :attr:`CaptureTool.closing_rate`, driven by torque-limited velocity servos (:attr:`CaptureTool.grip_torque`);
the physics (MuJoCo's contacts: palm and fingers against the post and the target's body, nothing else)
decides what follows. The latch closes the instant the three fingers touch the post together (the post is
then caged: three contacts 120 degrees apart leave it no way out sideways): a weld equality between the last
link and the target, at the relative pose they have then, is activated, and the target is carried rigidly.
Fingers that reach their closed stop without caging the post, or that are still closing after
:attr:`CaptureTool.closing_timeout`, have **missed**; a contact force above the tool's structural limit
(:attr:`CaptureTolerance.max_contact_force_n`) while closing or latched opens the tool (**released**).

The fingers' mass is taken out of the last link's (their hinges, centres of mass and inertias at the open
position subtracted from the link's inertia), so the chaser's mass, centre of mass and inertia are the
URDF's while the tool is open and the kinematic plant's numbers hold.

Why a fair stand-in for a real end-effector: real capture tools for free-flying targets (the three-finger
hand of ETS-VII, ROTEX's gripper, the snare end-effectors of the shuttle and station arms) all capture by
caging a fixture whose shape guides it into the tool while the tool closes, then rigidise the connection;
their capture envelope is the clearance between the open tool and the fixture, and the relative motion
they accept is what keeps the fixture inside that envelope while they close. This model has exactly those
ingredients, with geometric contacts (friction 0.3, metal on metal) and a closing time of the order of a
second; it does not model the rigidisation stroke (the weld is instantaneous) or the structure's
compliance (the contact's and the weld's softness stand for it: :data:`CONTACT_SOLREF`).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import mujoco
import numpy as np
import pinocchio as pin

TOOL_CONTYPE = 2
"""MuJoCo contact bits: the tool's geoms collide with the target's (TARGET_CONTYPE) and nothing else; the
arm and the base have no geoms, so the approach is the same as without the tool until the tool touches."""
TARGET_CONTYPE = 4
CONTACT_SOLREF = (0.01, 1.0)
"""(time constant s, damping ratio) of the contacts: critically damped, five of the
plant's 0.002 s steps (MuJoCo needs at least two). The impact's impulse is what the momenta make it; its
duration, hence its peak force, follows this time constant (docs/capture.md measures how)."""
LATCH_SOLREF = (0.05, 1.0)
"""(time constant s, damping ratio) of the latch's weld: a compliant latch (a spring-loaded rigidisation,
the tool's structure) that stops the relative motion left at the latch instant in some 0.1 s: at the
tolerance's 1 cm/s on the 400 kg target, about 80 N, where a 0.01 s latch would take 500 N."""
FRICTION = 0.3
"""Sliding friction coefficient of the tool on the fixture (dry metal on metal, anodised aluminium/steel)."""


@dataclass(frozen=True)
class CaptureTool:
    """The three-finger cage's geometry and drive (tool frame ``ee``: z the approach axis).

    >>> tool = CaptureTool()
    >>> round(math.degrees(tool.contact_angle(0.04)), 2)   # the fingers touch a centred 4 cm post here
    20.74
    """

    hinge_radius: float = 0.06
    """m: the fingers' hinges on the palm's rim, the last link's radius (0.06 m for tecsas)."""
    finger_length: float = 0.10
    """m: from hinge to fingertip; 2/3 of the 0.15 m grapple post, so a post whose tip is on the palm is
    caged over most of the fingers' length."""
    finger_radius: float = 0.01
    """m: the fingers are capsules of this radius."""
    finger_mass: float = 0.05
    """kg per finger (taken out of the last link's mass)."""
    open_angle: float = math.radians(15.0)
    """rad: the open fingers lean outward by this angle (a funnel: 7.6 cm clearance at the tips)."""
    closed_angle: float = math.radians(20.0)
    """rad: the closed stop, leaning inward; a centred post stops the fingers well before it."""
    closing_rate: float = 0.6
    """rad/s: the fingers' closing rate: open to the closed stop in 1 s, onto a centred
    4 cm post (:meth:`contact_angle`, 0.36 rad) in 0.6 s."""
    grip_torque: float = 5.0
    """N m per finger: the drives' torque limit, 50 N at the fingertip."""
    drive_inertia: float = 0.01
    """kg m^2: a finger drive's reflected inertia (MuJoCo's joint armature): a 1e-6 kg m^2 rotor behind a
    100:1 gear. Its servo (gain grip_torque / closing_rate: the grip torque when stalled) then settles in
    1.2 ms; without it the 0.05 kg finger would be a 2e-4 kg m^2 inertia that no 2 ms step can drive.
    It changes no momentum: the free joints' momenta, the system's, do not contain it."""
    closing_timeout: float = 3.0
    """s: fingers still closing (blocked, not caging the post) after this long have missed."""
    palm_thickness: float = 0.01
    """m: the palm disc, at ee, on the tool side."""

    @property
    def travel(self) -> float:
        """rad: the finger joints' range, from open (0) to the closed stop."""
        return self.open_angle + self.closed_angle

    def contact_angle(self, post_radius: float) -> float:
        """Finger joint angle (rad, 0 open) at which a finger touches a centred post of ``post_radius``: its
        tip's inner side on the post's surface, ``hinge_radius + L sin(open_angle - a) - r_f = post_radius``.

        The closing time onto the post, hence the speed tolerances, follows (:class:`CaptureTolerance`)."""
        lean = math.asin((post_radius + self.finger_radius - self.hinge_radius) / self.finger_length)
        return self.open_angle - lean

    def finger_placements(self) -> list[tuple[pin.SE3, np.ndarray]]:
        """(placement in ee at the open position, hinge axis) of each finger: z along the finger, the joint
        turning it inward for a positive angle."""
        placements = []
        for k in range(3):
            azimuth = 2.0 * math.pi * k / 3.0
            axis = np.array([math.sin(azimuth), -math.cos(azimuth), 0.0])  # -tangent: positive turns inward
            hinge = self.hinge_radius * np.array([math.cos(azimuth), math.sin(azimuth), 0.0])
            placements.append((pin.SE3(pin.exp3(-self.open_angle * axis), hinge), axis))
        return placements

    def finger_inertia(self) -> pin.Inertia:
        """A finger's inertia in its own frame: a thin rod from the hinge along z."""
        m, length, radius = self.finger_mass, self.finger_length, self.finger_radius
        across = m * length**2 / 12.0
        return pin.Inertia(m, np.array([0.0, 0.0, length / 2]), np.diag([across, across, m * radius**2 / 2]))


@dataclass(frozen=True)
class CaptureTolerance:
    """Capture tolerance: the tool (``ee``) relative to the target's grasp frame
    (:attr:`ff_kinematics.target.TargetSatellite.grasp_pose`), and the tool's structural limit.

    The defaults are the reference cage's (:class:`CaptureTool` on the reference target's 4 cm grapple
    post), derived from its geometry as a real tool's capture envelope is; they are of the order published
    for ETS-VII/ROTEX-class tools (a centimetre, a few degrees, a centimetre per second), which is our
    reading, not a quotation.
    """

    position_m: float = 0.01
    """m: the open cage's radial clearance at the palm (hinge radius 0.06 - finger 0.01 - post 0.04): a
    post tip within 1 cm of the grasp point enters the cage without touching a finger; axially, 1 cm leaves
    9 of the fingers' 10 cm around the post."""
    angle_rad: float = math.radians(5.0)
    """rad: a post tilted by the clearance over the finger length (1 cm / 10 cm, 5.7 degrees) still stands
    clear of the fingers; 5 degrees rounded down."""
    linear_speed_m_s: float = 0.01
    """m/s: the fixture must not leave the envelope while the fingers close onto it (0.6 s from open): 1 cm
    in under a second; also the order of contact speeds in docking and berthing (1-10 cm/s)."""
    angular_rate_rad_s: float = math.radians(1.0)
    """rad/s: 1 deg/s turns the post by 0.6 degree while the fingers close (an eighth of the angle
    tolerance) and moves a point 10 cm down the post, the fingertips' reach, by 1 mm."""
    max_contact_force_n: float = 500.0
    """N: the tool's structural limit (the latch opens above it): about three times the force the arm's
    200 N m drives can exert at the tool a metre or two away, so the arm's own push never opens it and an
    impact that does is one the arm's structure should not take either."""

    def __post_init__(self):
        for name in (
            "position_m",
            "angle_rad",
            "linear_speed_m_s",
            "angular_rate_rad_s",
            "max_contact_force_n",
        ):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"capture tolerance {name} must be a finite positive number, got {value!r}")


class CaptureState(enum.StrEnum):
    """Where the capture sequence is."""

    APPROACHING = "approaching"
    IN_TOLERANCE = "in_tolerance"
    CLOSING = "closing"
    CAPTURED = "captured"
    MISSED = "missed"
    RELEASED = "released"
    """The latch (or the closing tool) opened: a contact force above the tool's limit."""


@dataclass(frozen=True)
class CaptureStatus:
    """The capture state and the tool's errors relative to the target's grasp frame."""

    state: CaptureState
    reason: str
    position_error_m: float
    angle_error_rad: float
    relative_speed_m_s: float
    relative_rate_rad_s: float
    in_tolerance: bool


@dataclass(frozen=True)
class RelativeMotion:
    """The tool relative to the grasp frame: errors (m, rad) and relative velocity (m/s, rad/s)."""

    position: float
    angle: float
    speed: float
    rate: float

    def within(self, tolerance: CaptureTolerance) -> bool:
        return (
            self.position <= tolerance.position_m
            and self.angle <= tolerance.angle_rad
            and self.speed <= tolerance.linear_speed_m_s
            and self.rate <= tolerance.angular_rate_rad_s
        )


def _quaternion_wxyz(rotation: np.ndarray) -> np.ndarray:
    x, y, z, w = pin.Quaternion(rotation).coeffs()
    return np.array([w, x, y, z])


def _set_contact(geom, contype: int, conaffinity: int) -> None:
    geom.contype, geom.conaffinity, geom.condim = contype, conaffinity, 3
    geom.friction = [FRICTION, 0.005, 0.0001]
    geom.solref = list(CONTACT_SOLREF)


def _add_target_geometry(target_body, geometries) -> None:
    """The target URDF's collision shapes (coal cylinders, boxes, spheres, capsules) as MuJoCo geoms."""
    for index, (shape, placement) in enumerate(geometries):
        kind = type(shape).__name__
        if kind == "Cylinder":
            gtype, size = mujoco.mjtGeom.mjGEOM_CYLINDER, [shape.radius, shape.halfLength, 0.0]
        elif kind == "Capsule":
            gtype, size = mujoco.mjtGeom.mjGEOM_CAPSULE, [shape.radius, shape.halfLength, 0.0]
        elif kind == "Box":
            gtype, size = mujoco.mjtGeom.mjGEOM_BOX, list(shape.halfSide)
        elif kind == "Sphere":
            gtype, size = mujoco.mjtGeom.mjGEOM_SPHERE, [shape.radius, 0.0, 0.0]
        else:
            raise ValueError(f"target collision shape {kind} has no MuJoCo counterpart here")
        geom = target_body.add_geom(
            name=f"target_geom{index}",
            type=gtype,
            size=size,
            pos=placement.translation,
            quat=_quaternion_wxyz(placement.rotation),
        )
        _set_contact(geom, TARGET_CONTYPE, TOOL_CONTYPE)


def fixture_index(satellite) -> int:
    """Index of the grapple fixture among the target's collision shapes: the one whose centre is nearest
    the docking point."""
    if not satellite.collision_geometries:
        raise ValueError(f"target {satellite.name!r} has no collision geometry: no fixture to grasp")
    docking = satellite.docking_placement.translation
    distances = [np.linalg.norm(p.translation - docking) for _, p in satellite.collision_geometries]
    return int(np.argmin(distances))


@dataclass
class ToolModel:
    """Names and indices of the tool in a compiled model."""

    finger_joints: list[int] = field(default_factory=list)
    finger_qpos: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    finger_qvel: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    finger_actuators: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    finger_geoms: list[int] = field(default_factory=list)
    fixture_geom: int = -1
    target_geoms: set[int] = field(default_factory=set)
    tool_geoms: set[int] = field(default_factory=set)
    weld: int = -1
    ee_site: int = -1
    grasp_site: int = -1
    tool_body: int = -1
    target_body: int = -1


def add_tool(
    spec, last_body, ee_in_last: pin.SE3, last_inertia: pin.Inertia, tool: CaptureTool
) -> pin.Inertia:
    """Add the palm, the fingers (bodies, hinges, velocity servos) and the ``ee`` site to ``last_body``;
    return the last link's inertia with the fingers' taken out (open position)."""
    palm = last_body.add_geom(
        name="tool_palm",
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        size=[tool.hinge_radius, tool.palm_thickness / 2, 0.0],
        pos=ee_in_last.act(np.array([0.0, 0.0, -tool.palm_thickness / 2])),
        quat=_quaternion_wxyz(ee_in_last.rotation),
    )
    _set_contact(palm, TOOL_CONTYPE, TARGET_CONTYPE)
    last_body.add_site(name="ee", pos=ee_in_last.translation, quat=_quaternion_wxyz(ee_in_last.rotation))
    remaining = last_inertia
    for k, (placement, axis) in enumerate(tool.finger_placements()):
        in_last = ee_in_last * placement
        finger = last_body.add_body(
            name=f"tool_finger{k}", pos=in_last.translation, quat=_quaternion_wxyz(in_last.rotation)
        )
        inertia = tool.finger_inertia()
        finger.explicitinertial = True
        finger.mass, finger.ipos = inertia.mass, inertia.lever
        finger.fullinertia = [*np.diag(inertia.inertia), 0.0, 0.0, 0.0]
        remaining = remaining - in_last.act(inertia)
        finger.add_joint(
            name=f"tool_finger{k}",
            type=mujoco.mjtJoint.mjJNT_HINGE,
            axis=placement.rotation.T @ axis,
            range=[0.0, tool.travel],
            limited=mujoco.mjtLimited.mjLIMITED_TRUE,
            armature=tool.drive_inertia,
        )
        geom = finger.add_geom(
            name=f"tool_finger{k}",
            type=mujoco.mjtGeom.mjGEOM_CAPSULE,
            size=[tool.finger_radius, 0.0, 0.0],
            fromto=[0.0, 0.0, 0.0, 0.0, 0.0, tool.finger_length],
        )
        _set_contact(geom, TOOL_CONTYPE, TARGET_CONTYPE)
        actuator = spec.add_actuator(
            name=f"tool_finger{k}", target=f"tool_finger{k}", trntype=mujoco.mjtTrn.mjTRN_JOINT
        )
        actuator.set_to_velocity(kv=tool.grip_torque / tool.closing_rate)  # stalled: the grip torque
        actuator.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        actuator.forcerange = [-tool.grip_torque, tool.grip_torque]
    return remaining


def add_fixture(spec, target_body, satellite, last_body_name: str) -> None:
    """The target's collision shapes as geoms, the grasp site, and the latch (a weld, inactive)."""
    _add_target_geometry(target_body, satellite.collision_geometries)
    grasp = satellite.grasp_placement
    target_body.add_site(name="grasp", pos=grasp.translation, quat=_quaternion_wxyz(grasp.rotation))
    weld = spec.add_equality(
        name="latch",
        type=mujoco.mjtEq.mjEQ_WELD,
        objtype=mujoco.mjtObj.mjOBJ_BODY,
        name1=last_body_name,
        name2=target_body.name,
    )
    weld.active = False
    weld.solref = list(LATCH_SOLREF)


def tool_model(model: mujoco.MjModel, satellite, last_body_name: str, target_body_name: str) -> ToolModel:
    """Indices of the tool's and the fixture's parts in the compiled ``model``."""
    joints = [model.joint(f"tool_finger{k}") for k in range(3)]
    found = ToolModel()
    found.finger_joints = [j.id for j in joints]
    found.finger_qpos = np.array([int(j.qposadr[0]) for j in joints])
    found.finger_qvel = np.array([int(j.dofadr[0]) for j in joints])
    found.finger_actuators = np.array([model.actuator(f"tool_finger{k}").id for k in range(3)])
    found.finger_geoms = [model.geom(f"tool_finger{k}").id for k in range(3)]
    found.tool_geoms = {*found.finger_geoms, model.geom("tool_palm").id}
    found.target_geoms = {
        model.geom(f"target_geom{i}").id for i in range(len(satellite.collision_geometries))
    }
    if satellite.collision_geometries:
        found.fixture_geom = model.geom(f"target_geom{fixture_index(satellite)}").id
    found.weld = model.equality("latch").id
    found.ee_site, found.grasp_site = model.site("ee").id, model.site("grasp").id
    found.tool_body, found.target_body = model.body(last_body_name).id, model.body(target_body_name).id
    return found


def _site_placement(data, site: int) -> pin.SE3:
    return pin.SE3(data.site_xmat[site].reshape(3, 3).copy(), data.site_xpos[site].copy())


def _body_velocity_at(model, data, body: int, point: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(linear velocity of the body's material point at ``point``, angular velocity), world axes."""
    velocity = np.zeros(6)
    mujoco.mj_objectVelocity(model, data, mujoco.mjtObj.mjOBJ_BODY, body, velocity, 0)
    omega = velocity[:3]
    return velocity[3:] + np.cross(omega, point - data.xipos[body]), omega


def relative_motion(model, data, parts: ToolModel) -> RelativeMotion:
    """The tool (``ee`` site) relative to the target's grasp site, at the state MuJoCo last evaluated:
    position and angle errors, the speed of the ee relative to the target's point under it, and the
    relative angular rate."""
    ee, grasp = _site_placement(data, parts.ee_site), _site_placement(data, parts.grasp_site)
    error = grasp.actInv(ee)
    tool_velocity, tool_rate = _body_velocity_at(model, data, parts.tool_body, ee.translation)
    target_velocity, target_rate = _body_velocity_at(model, data, parts.target_body, ee.translation)
    return RelativeMotion(
        position=float(np.linalg.norm(error.translation)),
        angle=float(np.linalg.norm(pin.log3(error.rotation))),
        speed=float(np.linalg.norm(tool_velocity - target_velocity)),
        rate=float(np.linalg.norm(tool_rate - target_rate)),
    )


def tool_wrench(model, data, parts: ToolModel) -> np.ndarray:
    """Total wrench the target exerts on the tool (contacts and latch), (f, torque about ee), world axes.

    The target's only constraints are its contacts with the tool and the latch, so this is minus the
    target's constraint force (``qfrc_constraint`` on its free joint: force in world axes, torque about its
    frame origin in body axes), moved to the ee origin. Before the latch it equals the sum of
    ``mj_contactForce`` over the tool's contacts (test_capture.py checks).
    """
    adr = int(model.jnt_dofadr[model.body_jntadr[parts.target_body]])
    force = data.qfrc_constraint[adr : adr + 3]
    origin = data.xpos[parts.target_body]
    torque = data.xmat[parts.target_body].reshape(3, 3) @ data.qfrc_constraint[adr + 3 : adr + 6]
    ee = data.site_xpos[parts.ee_site]
    return -np.concatenate((force, torque + np.cross(origin - ee, force)))


def fingers_on_fixture(data, parts: ToolModel) -> set[int]:
    """Which fingers (0, 1, 2) touch the fixture in MuJoCo's current contacts."""
    touching = set()
    fixture = parts.fixture_geom
    for contact in data.contact[: data.ncon]:
        pair = (int(contact.geom1), int(contact.geom2))
        if fixture in pair:
            other = pair[1] if pair[0] == fixture else pair[0]
            if other in parts.finger_geoms:
                touching.add(parts.finger_geoms.index(other))
    return touching


def weld_relative_pose(data, parts: ToolModel) -> np.ndarray:
    """MuJoCo weld data holding the target where it is now relative to the tool body (the latch).

    MuJoCo's weld (engine_core_constraint.c) makes ``xpos1 + R1 relpos`` coincide with
    ``xpos2 + R2 anchor`` and ``q2 = q1 relquat``: the anchor is the target's grasp point (target frame),
    ``relpos`` the same point in the tool body's frame, ``relquat`` the target's orientation in the tool's.
    """
    tool = pin.SE3(data.xmat[parts.tool_body].reshape(3, 3).copy(), data.xpos[parts.tool_body].copy())
    target = pin.SE3(data.xmat[parts.target_body].reshape(3, 3).copy(), data.xpos[parts.target_body].copy())
    anchor = target.actInv(data.site_xpos[parts.grasp_site].copy())
    relative = tool.actInv(target)
    return np.concatenate(
        (anchor, tool.actInv(target.act(anchor)), _quaternion_wxyz(relative.rotation), [1.0])
    )


@dataclass
class ContactRecord:
    """The tool's contact history, accumulated at every MuJoCo step: the first contact (time, relative
    speed and rate then), the peak force, the impulse (integral of the force's norm) and the time in contact.
    The latch's load counts as contact once latched."""

    first_time: float | None = None
    first_speed: float = math.nan
    first_rate: float = math.nan
    peak_force: float = 0.0
    impulse: float = 0.0
    duration: float = 0.0

    def add(self, time: float, force: float, h: float, motion) -> None:
        """One step of ``h`` s ending at ``time`` with a contact force of norm ``force`` N; ``motion`` gives
        the :class:`RelativeMotion` then (called only at the first contact)."""
        if force <= 0.0:
            return
        if self.first_time is None:
            relative = motion()
            self.first_time, self.first_speed, self.first_rate = time - h, relative.speed, relative.rate
        self.peak_force = max(self.peak_force, force)
        self.impulse += force * h
        self.duration += h
