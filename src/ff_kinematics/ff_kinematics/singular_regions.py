"""The Cartesian singular regions of a free-floating robot with reaction wheels, paper section 4.

With three non-coplanar wheels the generalized Jacobian at the point of the last link that coincides with
the system centre of mass is block triangular, ``J* = [[J_lin, 0], [J_ang, J_wheel]]`` with ``J_wheel``
invertible (section 4.2), so ``rank J* = 3 + rank J_lin``: J* is singular exactly where ``L = m_TOT J_lin``
(3 x n, column formula (10)) is. In the frame of section 4.3 (:class:`PaperFrame`) L's first column is
``(0, m_0 a_0, 0)``, so L is singular exactly where the 2-vectors ``x_j = (L_1j, L_3j)``, j = 2..n, are all
parallel, eq. (11). Column j depends on q_1..q_{j-1} only, so (11) is solved joint by joint, the chain (12).

How :func:`singular_regions` runs section 4.3's iteration:

- Turning joint j rigidly rotates everything beyond it about its axis, so column j+1 as a function of q_j
  alone is exactly ``A + B cos q_j + C sin q_j`` (A, B, C from (10) at three values of q_j, a discrete
  Fourier transform), and eq. (12) for q_j is ``a + b cos q_j + c sin q_j = 0``: both roots in closed
  form, so no root is lost where two branches cross or merge (a fold, ``|a| = hypot(b, c)``), and no
  grid is involved. Roots are labelled by the sign in ``q_j = atan2(c, b) +- arccos(-a / hypot(b, c))``,
  which keeps each branch continuous.
- The reference for q_j is the largest of the previous columns, not only x_j: at a solution all non-zero
  columns are parallel, so this is (12) when every column is non-zero and stays (11) when some vanish
  (a zero column satisfies (12) trivially with both neighbours). It is oriented like the latest non-zero
  column, so that the labels do not swap where two columns trade places as the largest.
- q_j is *free* where the chain does not constrain it: all previous columns vanish (no reference), or (12)
  holds identically in q_j (a = b = c = 0). The paper assumes neither happens except at isolated points;
  on an arm with a spherical shoulder and the centres of mass of links 1-2 on their axes (our S-R-S
  ``tecsas``) columns 1-3 are ``z_j x V`` for one fixed vector V (the moment of base and link 1 about
  the shoulder, plus terms along z_j), so they are coplanar in every configuration, (12) for j = 2
  holds identically and the singular set has two- and three-dimensional pieces. The iteration handles
  this explicitly:

  * a *family* fixes q_1..q_{k-1} (each either a free value or a labelled root) and sweeps q_k; every
    deeper joint is a labelled root, so each label sequence traces one curve;
  * where a deeper joint is free along the whole sweep, a new family is started at every
    ``wire_spacing`` of q_k: a two-dimensional piece is drawn as a set of curves ("wires") that far apart;
  * where a deeper joint becomes free at isolated points (a vanishing reference or an identically
    satisfied equation), the points are found as zeros of that level's coefficients (local minima along
    the sweep, refined by least squares over the family's free coordinates) and start families of their
    own;
  * where every remaining joint is free (a "free tail", like q_n itself in section 3) the configuration
    is reported once with those joints listed in :attr:`SingularCurve.free_joints` (values mid-range).

- A sweep steps ``max_step`` in its parameter and halves a step (down to ``MIN_PARAMETER_STEP``) wherever a
  branch appears or disappears (a fold, a joint limit) or moves more than ``max_step`` in joint space.

Every configuration is finally checked against (11) directly: ``sigma_min(L) / sigma_max(L)`` must be
below ``SINGULARITY_TOLERANCE``. The Cartesian regions are traced by :func:`axis_point`, the point of the
n-th joint axis nearest to the (n-1)-th axis (the wrist centre for a spherical wrist): it belongs to link
n-1, so it depends on q_1..q_{n-1} only, as section 4.3 requires.

Without wheels (``tecsas``) the same L describes only the linear part of J* at that point: an L-singular
configuration is J*-singular (``rank J* <= rank J_lin + 3``), but J* is also singular where its angular
part or the coupling loses rank, which section 4.1 shows can fill the workspace; the regions are then a
subset of the singular set, which is how the paper's use of the method on Tecsas must be read.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from scipy.optimize import least_squares
from scipy.spatial import cKDTree

from ff_kinematics.conventions import as_vector
from ff_kinematics.robot import FreeFloatingRobot

BASE_FRAME = "base_link"
IDENTITY_POSE = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
"""Base pose used throughout: with ``base_link`` at the world origin, world coordinates are base_link's."""

DEFAULT_MAX_STEP = 0.05
"""Largest joint-space distance (rad, Euclidean over q_1..q_{n-1}) between consecutive curve points."""
DEFAULT_WIRE_SPACING = 0.1
"""Spacing (rad) of the curves that draw a two-dimensional piece of the singular set."""
MIN_PARAMETER_STEP = 1e-9
"""A sweep's parameter step is halved no further than this (rad)."""
A0_TOLERANCE = 1e-6
"""Distance (m) between B and the first joint axis below which a_0 counts as zero (no paper frame)."""
FREE_TOLERANCE = 1e-9
"""A joint is free where its reference column is shorter than this times m_TOT * reach, or where the
coefficients (a, b, c) of its equation (with a unit reference, divided by m_TOT * reach) are below this."""
SINGULARITY_TOLERANCE = 1e-6
"""Every reported configuration has sigma_min(L) / sigma_max(L) below this (checked)."""
WHEEL_AXIS_TOLERANCE = 1e-9
"""A wheel's centre of mass must lie within this distance (m) of its axis (section 4.2)."""

_REFERENCE_VANISHES, _EQUATION_VANISHES = 0, 1
_DFT_ANGLES = 2.0 * np.pi * np.arange(3) / 3
_DFT = np.array([np.full(3, 1.0 / 3.0), 2.0 / 3.0 * np.cos(_DFT_ANGLES), 2.0 / 3.0 * np.sin(_DFT_ANGLES)])
"""Maps samples of A + B cos t + C sin t at _DFT_ANGLES to (A, B, C)."""
_TAIL_TEST_FRACTIONS = (0.17, 0.5, 0.83)  # where in a joint's range a free tail is tested


# ------------------------------------------------------------------------------------------ results
@dataclass(frozen=True)
class PaperFrame:
    """The reference frame of section 4.3, in ``base_link`` coordinates.

    ``origin`` O lies on the first joint axis at the foot of the perpendicular from ``base_com`` B (the
    centre of mass of base plus wheels, mass ``base_mass`` m_0); ``axes`` holds x0, y0, z0 as rows, with
    z0 along the first joint axis and x0 from O towards B, so the first column of L is (0, m_0 a_0, 0);
    ``offset`` is a_0 = |OB|.
    """

    origin: np.ndarray
    axes: np.ndarray
    base_com: np.ndarray
    base_mass: float
    offset: float


@dataclass(frozen=True)
class SingularCurve:
    """One curve of singular configurations.

    ``joints`` (k, n - 1): q_1..q_{n-1} along the curve (q_n is free, section 3); ``points`` (k, 3): the
    matching :func:`axis_point` positions in ``base_link``. ``parameter`` names the joint swept along the
    curve. ``free_joints`` are joints that may take any value in their range without leaving the
    singular set (their column in ``joints``, and ``points``, hold their mid-range value). ``dimension``
    is that of the piece of the singular set the curve belongs to (in q_1..q_{n-1}, counting
    ``free_joints``): 1 for a curve proper, 2 for one wire of a surface, and so on.
    """

    joints: np.ndarray
    points: np.ndarray
    parameter: str
    free_joints: tuple[str, ...] = ()
    dimension: int = 1
    pinned: tuple[tuple[str, float], ...] = ()
    """Joints held at special values by the piece the curve belongs to (e.g. where a column of L vanishes),
    as (name, value); empty for the generic piece."""


@dataclass(frozen=True)
class SingularRegions:
    """The singular set of section 4.3 as curves in joint space and in ``base_link``."""

    robot: str
    joint_names: tuple[str, ...]
    """Names of the columns of every ``curve.joints`` (the arm joints but the last)."""
    free_joint: str
    """The last arm joint, whose coordinate does not affect singularity (section 3)."""
    point_joint: str
    """Joint whose frame holds the traced point (joint n-1: the point is fixed in link n-1)."""
    point_in_joint_frame: np.ndarray
    """The traced point in that joint's frame: on the n-th axis, nearest to the (n-1)-th."""
    joint_limits: bool
    """Whether the robot's joint limits bounded the search (else every revolute joint spans [-pi, pi])."""
    max_step: float
    wire_spacing: float
    curves: tuple[SingularCurve, ...]
    paper_frame: PaperFrame
    frame: str = BASE_FRAME

    @property
    def configurations(self) -> np.ndarray:
        """All curve configurations stacked, (K, n - 1)."""
        return _stack([curve.joints for curve in self.curves], len(self.joint_names))

    @property
    def points(self) -> np.ndarray:
        """All Cartesian curve points stacked, (K, 3), ``base_link``."""
        return _stack([curve.points for curve in self.curves], 3)

    @functools.cached_property
    def segments(self) -> _Segments:
        """The Cartesian curves as segments with a search tree (built on first use)."""
        return _Segments([curve.points for curve in self.curves])

    def cartesian_length(self) -> float:
        """Total length (m) of the Cartesian curves."""
        return float(sum(np.linalg.norm(np.diff(c.points, axis=0), axis=1).sum() for c in self.curves))

    def to_json(self) -> dict:
        """A JSON-serialisable dict (lists of floats); :meth:`from_json` reads it back."""
        frame = self.paper_frame
        return {
            "robot": self.robot,
            "frame": self.frame,
            "joint_names": list(self.joint_names),
            "free_joint": self.free_joint,
            "point_joint": self.point_joint,
            "point_in_joint_frame": self.point_in_joint_frame.tolist(),
            "joint_limits": self.joint_limits,
            "max_step": self.max_step,
            "wire_spacing": self.wire_spacing,
            "paper_frame": {
                "origin": frame.origin.tolist(),
                "axes": frame.axes.tolist(),
                "base_com": frame.base_com.tolist(),
                "base_mass": frame.base_mass,
                "offset": frame.offset,
            },
            "curves": [
                {
                    "parameter": c.parameter,
                    "free_joints": list(c.free_joints),
                    "dimension": c.dimension,
                    "pinned": [[name, value] for name, value in c.pinned],
                    "joints": c.joints.tolist(),
                    "points": c.points.tolist(),
                }
                for c in self.curves
            ],
        }

    @classmethod
    def from_json(cls, data: dict) -> SingularRegions:
        """Inverse of :meth:`to_json`; ValueError on a malformed document."""
        try:
            frame = data["paper_frame"]
            width = len(data["joint_names"])
            curves = tuple(
                SingularCurve(
                    np.asarray(c["joints"], dtype=float).reshape(-1, width),
                    np.asarray(c["points"], dtype=float).reshape(-1, 3),
                    str(c["parameter"]),
                    tuple(c["free_joints"]),
                    int(c["dimension"]),
                    tuple((str(name), float(value)) for name, value in c["pinned"]),
                )
                for c in data["curves"]
            )
            return cls(
                robot=str(data["robot"]),
                joint_names=tuple(data["joint_names"]),
                free_joint=str(data["free_joint"]),
                point_joint=str(data["point_joint"]),
                point_in_joint_frame=np.asarray(data["point_in_joint_frame"], dtype=float).reshape(3),
                joint_limits=bool(data["joint_limits"]),
                max_step=float(data["max_step"]),
                wire_spacing=float(data["wire_spacing"]),
                curves=curves,
                paper_frame=PaperFrame(
                    np.asarray(frame["origin"], dtype=float).reshape(3),
                    np.asarray(frame["axes"], dtype=float).reshape(3, 3),
                    np.asarray(frame["base_com"], dtype=float).reshape(3),
                    float(frame["base_mass"]),
                    float(frame["offset"]),
                ),
                frame=str(data["frame"]),
            )
        except (KeyError, TypeError, ValueError) as error:
            raise ValueError(f"not a singular-regions JSON document: {error!r}") from None


def _cross_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross products of two (N, 3) arrays."""
    return np.column_stack(
        (
            a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1],
            a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
            a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0],
        )
    )


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b of two 3-vectors (numpy's cross costs ~40 us per call on tiny arrays)."""
    return np.array((a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]))


def _stack(arrays: list[np.ndarray], width: int) -> np.ndarray:
    return np.concatenate(arrays) if arrays else np.zeros((0, width))


# --------------------------------------------------------------------------------- public functions
def paper_frame(robot: FreeFloatingRobot) -> PaperFrame:
    """The frame of section 4.3; ValueError when a_0 = 0 (B on the first joint axis)."""
    return _ColumnModel(robot).frame


def l_matrix(robot: FreeFloatingRobot, q) -> np.ndarray:
    """L = m_TOT J_CM^LIN, (3, n_arm), columns by eq. (10), in the :class:`PaperFrame` axes.

    Column j = m*_{j-1} z_j x (C*_{j-1} - P_j): z_j and P_j the axis and a point of arm joint j, m*_{j-1}
    and C*_{j-1} the mass and centre of mass of the base, the wheels and links 1..j-1 (the paper writes
    the axis of joint j as z_{j-1}). ``q`` in ``robot.joint_names`` order; wheel angles do not matter.
    J*'s linear rows at the point of the last link coinciding with the system centre of mass equal
    ``frame.axes.T @ L / m_TOT`` (base at the world origin), and its wheel columns vanish there.
    """
    q = as_vector("q", q, robot.n)
    return _ColumnModel(robot).columns(q[: len(robot.arm_joint_names)])


def singularity_ratio(robot: FreeFloatingRobot, q) -> float:
    """sigma_min(L) / sigma_max(L): zero exactly on the singular set of (11)."""
    values = np.linalg.svd(l_matrix(robot, q), compute_uv=False)
    return float(values[-1] / values[0])


def axis_point(robot: FreeFloatingRobot, q) -> np.ndarray:
    """The point the Cartesian regions trace, in ``base_link``, at configuration ``q`` (robot.n).

    It is the point of the n-th arm joint's axis nearest to the (n-1)-th axis (their intersection, the
    wrist centre, for a spherical wrist; the n-th joint's origin if the axes are parallel).
    """
    q = as_vector("q", q, robot.n)
    return _AxisPoint(robot)(q)


def singular_regions(
    robot: FreeFloatingRobot,
    *,
    joint_limits: bool = True,
    max_step: float = DEFAULT_MAX_STEP,
    wire_spacing: float = DEFAULT_WIRE_SPACING,
) -> SingularRegions:
    """The singular configurations of section 4.3 as curves in joint space and in ``base_link``.

    ``joint_limits`` bounds every joint by the robot's limits (section 4.3's "joint limits control"),
    otherwise revolute joints span [-pi, pi]. ``max_step`` (rad) is the largest joint-space distance
    between consecutive points of a curve; ``wire_spacing`` (rad, at least ``max_step``) that between the
    curves drawing a two-dimensional piece. Raises ValueError when the paper's frame does not exist
    (a_0 = 0), an arm joint is not revolute, a wheel's centre of mass is off its axis, or the arm has
    fewer than 3 joints.
    """
    for name, value, top in (("max_step", max_step, 0.5), ("wire_spacing", wire_spacing, 1.0)):
        if not (isinstance(value, int | float) and math.isfinite(value) and 0.0 < value <= top):
            raise ValueError(f"{name} must be in (0, {top}] rad, got {value!r}")
    if wire_spacing < max_step:
        raise ValueError(f"wire_spacing ({wire_spacing}) must be at least max_step ({max_step})")
    model = _ColumnModel(robot)
    lower, upper = model.joint_ranges(joint_limits)
    traced = _StratifiedChain(model, lower, upper, float(max_step), float(wire_spacing)).solve()
    names = robot.arm_joint_names
    curves = tuple(
        SingularCurve(
            joints,
            model.axis_points(joints),
            names[parameter],
            tuple(names[k] for k in range(tail, model.n_arm - 1)),
            dimension,
            tuple((names[k], float(value)) for k, value in pinned),
        )
        for joints, parameter, tail, dimension, pinned in traced
    )
    _check_singular(model, curves)
    return SingularRegions(
        robot=robot.name,
        joint_names=tuple(names[:-1]),
        free_joint=names[-1],
        point_joint=names[-2],
        point_in_joint_frame=model.point_in_joint_frame.copy(),
        joint_limits=bool(joint_limits),
        max_step=float(max_step),
        wire_spacing=float(wire_spacing),
        curves=curves,
        paper_frame=model.frame,
    )


def distance_to_singular_regions(regions: SingularRegions, point_in_base_link) -> float:
    """Distance (m) from a point (``base_link``) to the nearest Cartesian singular curve, piecewise-linear.

    Meant for the current :func:`axis_point`; ``inf`` when there is no singular curve. A surface drawn by
    wires ``wire_spacing`` apart is over-estimated by at most half that spacing's Cartesian image. Exact
    for the polylines and fast (a k-d tree of segment midpoints, built once per regions object).

    >>> curve = SingularCurve(np.zeros((2, 1)), np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]), "j1")
    >>> frame = PaperFrame(np.zeros(3), np.eye(3), np.zeros(3), 1.0, 1.0)
    >>> regions = SingularRegions("r", ("j1",), "j2", "j1", np.zeros(3), True, 0.02, 0.05, (curve,), frame)
    >>> distance_to_singular_regions(regions, [0.5, 3.0, 4.0])
    5.0
    """
    point = as_vector("point_in_base_link", point_in_base_link, 3)
    return regions.segments.distance(point)


class SingularRegionDistance:
    """Distance (m) from a robot's current :func:`axis_point` to the nearest singular-region polyline.

    Built once per robot and set of polylines (each (k, 3) in ``base_link``, k >= 1: a region curve's
    ``points``, or what :func:`ff_kinematics.nodes.regions_markers.region_polylines` reads back from
    the published markers), then called per configuration ``q`` (robot.n); ``inf`` without polylines.
    Same value as ``distance_to_singular_regions(regions, axis_point(robot, q))``, with the Pinocchio
    data and the search tree kept between calls.
    """

    def __init__(self, robot: FreeFloatingRobot, polylines):
        self.robot = robot
        self.axis_point = _AxisPoint(robot)
        self.segments = _Segments([_polyline(points) for points in polylines])

    def __call__(self, q) -> float:
        return self.segments.distance(self.axis_point(as_vector("q", q, self.robot.n)))


def _polyline(points) -> np.ndarray:
    points = np.asarray(points, dtype=float)
    if points.ndim != 2 or points.shape[1] != 3 or len(points) == 0 or not np.isfinite(points).all():
        raise ValueError(f"a polyline must be a non-empty finite (k, 3) array, got shape {points.shape}")
    return points


class _Segments:
    """Polylines as segments (single points as zero-length ones), with a k-d tree of their midpoints:
    a segment's distance is at least its midpoint's distance minus its half-length."""

    def __init__(self, polylines: list[np.ndarray]):
        pieces = [
            np.stack([points[:-1], points[1:]], axis=1) if len(points) > 1 else points[None, [0, 0]]
            for points in polylines
        ]
        self.ends = np.concatenate(pieces) if pieces else np.zeros((0, 2, 3))
        self.tree = cKDTree((self.ends[:, 0] + self.ends[:, 1]) / 2) if len(self.ends) else None
        self.half_length = float(np.linalg.norm(np.diff(self.ends, axis=1), axis=2).max(initial=0.0) / 2)

    def distance(self, point: np.ndarray) -> float:
        if self.tree is None:
            return math.inf
        _, nearest = self.tree.query(point)
        bound = _segment_distances(self.ends[[nearest]], point)[0]
        candidates = self.tree.query_ball_point(point, bound + self.half_length)
        return float(_segment_distances(self.ends[candidates], point).min(initial=bound))


def _segment_distances(ends: np.ndarray, point: np.ndarray) -> np.ndarray:
    """Distance from ``point`` to each segment (S, 2, 3)."""
    start, segment = ends[:, 0], ends[:, 1] - ends[:, 0]
    length_squared = np.einsum("ij,ij->i", segment, segment)
    along = np.einsum("ij,ij->i", point - start, segment) / np.where(
        length_squared > 0.0, length_squared, 1.0
    )
    nearest = start + np.clip(along, 0.0, 1.0)[:, None] * segment
    return np.sqrt(np.einsum("ij,ij->i", nearest - point, nearest - point))


@dataclass(frozen=True)
class ChaserSketch:
    """What Figure 2 draws beside the regions, in ``base_link``: the chaser body as boxes (each base
    collision geometry's local bounding box, exact for a box: centre, rotation (3, 3) whose columns are
    the box axes, half extents) and the first joint (its origin and unit axis)."""

    boxes: tuple[tuple[np.ndarray, np.ndarray, np.ndarray], ...]
    first_joint_origin: np.ndarray
    first_joint_axis: np.ndarray


def chaser_sketch(robot: FreeFloatingRobot) -> ChaserSketch:
    """The :class:`ChaserSketch` of a robot (no boxes if its base has no collision geometry)."""
    boxes = []
    if robot.collision_model is not None:
        for item in robot.collision_model.geometryObjects:
            if item.parentJoint != 1:
                continue
            item.geometry.computeLocalAABB()
            low, high = item.geometry.aabb_local.min_, item.geometry.aabb_local.max_
            placement = item.placement
            boxes.append((placement.act((low + high) / 2), placement.rotation.copy(), (high - low) / 2))
    model = _ColumnModel(robot)
    axes, points, _, _ = model._kinematics(model._evaluate(np.zeros(model.n_arm)), 1)
    return ChaserSketch(tuple(boxes), points[0].copy(), axes[0].copy())


def _check_singular(model: _ColumnModel, curves: tuple[SingularCurve, ...]) -> None:
    """Eq. (11) directly on every reported configuration: a failure here is a bug, not bad input."""
    for curve in curves:
        arm_q = np.column_stack([curve.joints, np.zeros(len(curve.joints))])
        values = np.linalg.svd(model.fast_columns(arm_q), compute_uv=False)
        ratio = values[:, -1] / values[:, 0]
        if (ratio > SINGULARITY_TOLERANCE).any():
            worst = int(np.argmax(ratio))
            raise RuntimeError(
                f"internal error: configuration {curve.joints[worst].tolist()} has sigma_min/sigma_max = "
                f"{ratio[worst]:.3g} > {SINGULARITY_TOLERANCE:g}"
            )


# ------------------------------------------------------------------------------- eq. (10) on a model
def _revolute_axis(robot: FreeFloatingRobot, joint_id: int) -> np.ndarray:
    """A joint's axis in its own frame, from its Pinocchio Jacobian column; revolute joints only."""
    model = robot.model
    data = model.createData()
    pin.computeJointJacobians(model, data, robot.full_configuration(np.zeros(robot.n), IDENTITY_POSE))
    column = pin.getJointJacobian(model, data, joint_id, pin.ReferenceFrame.LOCAL)[:, model.idx_vs[joint_id]]
    if np.linalg.norm(column[:3]) > 1e-12 or abs(np.linalg.norm(column[3:]) - 1.0) > 1e-9:
        raise ValueError(
            f"joint {model.names[joint_id]!r} is not revolute about an axis through its origin; "
            "eq. (10) and section 4.3 cover revolute joints"
        )
    return column[3:]


class _AxisPoint:
    """:func:`axis_point` with its own Pinocchio data: the point of the n-th arm joint's axis nearest to
    the (n-1)-th axis, fixed in link n-1 (``point_in_joint_frame``), placed with the base at the origin."""

    def __init__(self, robot: FreeFloatingRobot):
        model = robot.model
        ids = [model.getJointId(name) for name in robot.arm_joint_names]
        if len(ids) < 2:
            raise ValueError(
                f"the traced point needs an arm of at least 2 joints; {robot.name} has {len(ids)}"
            )
        self.robot, self.model, self.data = robot, model, model.createData()
        self.holder = ids[-2]
        placement = model.jointPlacements[ids[-1]]
        a = _revolute_axis(robot, ids[-2])
        b = placement.rotation @ _revolute_axis(robot, ids[-1])
        p = placement.translation
        # minimise |p + s b - r a| over s, r: s = (a.b a.p - b.p) / (1 - (a.b)^2) unless the axes are parallel
        ab = float(a @ b)
        parallel = 1.0 - ab * ab < 1e-12
        self.point_in_joint_frame = (
            p.copy() if parallel else p + b * ((ab * (a @ p) - b @ p) / (1.0 - ab * ab))
        )

    def __call__(self, q: np.ndarray) -> np.ndarray:
        """The point in base_link at ``q`` (robot.n, already validated)."""
        pin.forwardKinematics(self.model, self.data, self.robot.full_configuration(q, IDENTITY_POSE))
        return self.data.oMi[self.holder].act(self.point_in_joint_frame)


class _ColumnModel:
    """Eq. (10) evaluated with Pinocchio's kinematics and subtree centres of mass, in the paper frame."""

    def __init__(self, robot: FreeFloatingRobot):
        model = robot.model
        self.robot = robot
        self.model = model
        self.data = model.createData()
        ids = [model.getJointId(name) for name in robot.arm_joint_names]
        if len(ids) < 3:
            raise ValueError(f"section 4.3 needs an arm of at least 3 joints; {robot.name} has {len(ids)}")
        self.arm_joint_ids = tuple(ids)
        self.n_arm = len(ids)
        self.configuration = robot.full_configuration(np.zeros(robot.n), IDENTITY_POSE)
        self.arm_q_index = [model.idx_qs[j] for j in ids]
        velocity_index = [model.idx_vs[j] for j in ids]
        contiguous = velocity_index == list(range(velocity_index[0], velocity_index[0] + len(ids)))
        self.arm_v_index = (
            slice(velocity_index[0], velocity_index[-1] + 1) if contiguous else np.array(velocity_index)
        )
        self.total_mass = float(robot.total_mass)
        self.arm_continuous = np.array([model.nqs[j] == 2 for j in ids])
        first = self.arm_q_index[0]
        direct = not self.arm_continuous.any() and self.arm_q_index == list(range(first, first + len(ids)))
        self.arm_q_slice = slice(first, first + len(ids)) if direct else None
        self.local_axes = np.array([_revolute_axis(robot, j) for j in ids])
        self.frame = self._paper_frame()
        for name in robot.wheel_joint_names:
            self._check_wheel(model.getJointId(name))
        self.xz = self.frame.axes[[0, 2]]
        reach = self.frame.offset + sum(np.linalg.norm(model.jointPlacements[j].translation) for j in ids[1:])
        self.column_scale = self.total_mass * reach
        """m_TOT times a length of the arm: the size of a column, for relative tolerances (kg m)."""
        self.axis_point = _AxisPoint(robot)
        self.point_in_joint_frame = self.axis_point.point_in_joint_frame

    def _configure(self, arm_q: np.ndarray) -> np.ndarray:
        """The Pinocchio configuration of an arm configuration (base at the world origin, wheels at 0);
        ``arm_q`` may be shorter than the arm (the rest keeps its previous values)."""
        configuration = self.configuration
        if self.arm_q_slice is not None:
            configuration[self.arm_q_slice.start : self.arm_q_slice.start + len(arm_q)] = arm_q
            return configuration
        for index, continuous, angle in zip(self.arm_q_index, self.arm_continuous, arm_q, strict=False):
            if continuous:
                configuration[index : index + 2] = (math.cos(angle), math.sin(angle))
            else:
                configuration[index] = angle
        return configuration

    def _evaluate(self, arm_q: np.ndarray):
        """Kinematics and subtree centres of mass of one arm configuration."""
        pin.centerOfMass(self.model, self.data, self._configure(arm_q), True)
        return self.data

    def fast_columns(self, arm_q: np.ndarray) -> np.ndarray:
        """L (N, 3, n_arm) in base_link axes for a batch (N, n_arm), from Pinocchio's Jacobians, 20 times
        faster than :meth:`columns`: column j = m_TOT (z_j x (C_M - P_j) - dC_M/dq_j), which is eq. (10)
        because the fixed-base centre-of-mass Jacobian column is dC_M/dq_j = (m_sub / m_TOT) z_j x
        (C_sub - P_j), m_sub and C_sub those of the bodies beyond joint j (and z_j x -P_j is the linear
        part of the world-frame joint Jacobian column)."""
        count = len(arm_q)
        jacobians = np.empty((count, 6, self.n_arm))
        com_jacobians = np.empty((count, 3, self.n_arm))
        coms = np.empty((count, 3, 1))
        model, data = self.model, self.data
        for i, row in enumerate(arm_q):
            configuration = self._configure(row)
            com_jacobians[i] = pin.jacobianCenterOfMass(model, data, configuration, False)[
                :, self.arm_v_index
            ]
            pin.computeJointJacobians(model, data, configuration)
            jacobians[i] = data.J[:, self.arm_v_index]
            coms[i, :, 0] = data.com[0]
        x, y, z = jacobians[:, 3], jacobians[:, 4], jacobians[:, 5]
        cx, cy, cz = coms[:, 0], coms[:, 1], coms[:, 2]
        moment_arm = np.stack((y * cz - z * cy, z * cx - x * cz, x * cy - y * cx), axis=1)
        return self.total_mass * (moment_arm + jacobians[:, :3] - com_jacobians)

    def _kinematics(self, data, count: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """For arm joints 0..count-1 (0-based), in base_link: axes z_k, points P_k, and the first moment
        m*_{k-1} C*_{k-1} and mass m*_{k-1} of the bodies before each (everything minus its subtree)."""
        axes, points, moments, masses = (
            np.empty((count, 3)),
            np.empty((count, 3)),
            np.empty((count, 3)),
            np.empty(count),
        )
        total_mass = data.mass[0]
        total_moment = total_mass * data.com[0]
        for k in range(count):
            joint_id = self.arm_joint_ids[k]
            placement = data.oMi[joint_id]
            rotation, point = placement.rotation, placement.translation
            subtree_mass = data.mass[joint_id]
            axes[k] = rotation @ self.local_axes[k]
            points[k] = point
            moments[k] = total_moment - subtree_mass * (rotation @ data.com[joint_id] + point)
            masses[k] = total_mass - subtree_mass
        return axes, points, moments, masses

    @staticmethod
    def _columns_from(axes, points, moments, masses) -> np.ndarray:
        """Eq. (10) for each joint k: m*_{k-1} z_k x (C*_{k-1} - P_k) (rows, base_link axes)."""
        return _cross_rows(axes, moments - masses[:, None] * points)

    def columns(self, arm_q: np.ndarray) -> np.ndarray:
        """L (3, n_arm) in the paper frame's axes, eq. (10)."""
        data = self._evaluate(arm_q)
        return self.frame.axes @ self._columns_from(*self._kinematics(data, self.n_arm)).T

    def chain_terms(self, nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For prefixes q_0..q_{k-1} (N, k): the (L_1j, L_3j) of columns 1..k (N, k, 2) and the (L_1, L_3)
        parts of A, B, C (N, 3, 2) with column k+1 = A + B cos q_k + C sin q_k. Rows with a NaN prefix
        give NaN.

        Joint k turns the bodies beyond it rigidly by R(q_k) about its axis, so with F and G the moments
        about a point of that axis of the bodies before and beyond it, column k+1 = (R z) x F + R (z x G)
        (z the next axis at q_k = 0): first-degree trigonometric in q_k, hence exactly the discrete
        Fourier transform of three samples.
        """
        count, k = nodes.shape
        pairs = np.full((count, k, 2), np.nan)
        terms = np.full((count, 3, 2), np.nan)
        valid = np.flatnonzero(~np.isnan(nodes).any(axis=1))
        batch = np.zeros((len(valid), 3, self.n_arm))
        batch[:, :, :k] = nodes[valid, None, :]
        batch[:, :, k] = _DFT_ANGLES
        columns = self.fast_columns(batch.reshape(-1, self.n_arm)).reshape(len(valid), 3, 3, self.n_arm)
        projected = np.einsum("ij,msjn->msin", self.xz, columns[..., : k + 2])
        pairs[valid] = projected[:, 0, :, 1 : k + 1].transpose(0, 2, 1)  # independent of q_k
        terms[valid] = np.einsum("ts,msc->mtc", _DFT, projected[:, :, :, k + 1])
        return pairs, terms

    def axis_points(self, joints: np.ndarray) -> np.ndarray:
        """:func:`axis_point` in base_link for each (q_1..q_{n-1}) row, (K, 3)."""
        q = np.zeros(self.robot.n)
        points = np.empty((len(joints), 3))
        for i, row in enumerate(joints):
            q[: self.n_arm - 1] = row
            points[i] = self.axis_point(q)
        return points

    def joint_ranges(self, joint_limits: bool) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) of q_1..q_{n-1}: the robot's limits, or [-pi, pi] where unlimited / not applied."""
        n = self.n_arm
        lower = np.full(n, -math.pi)
        upper = np.full(n, math.pi)
        if joint_limits:
            bounded = ~self.arm_continuous
            lower[bounded] = np.maximum(self.robot.lower[:n][bounded], -math.pi)
            upper[bounded] = np.minimum(self.robot.upper[:n][bounded], math.pi)
        return lower[:-1], upper[:-1]

    def _paper_frame(self) -> PaperFrame:
        axes, points, moments, masses = self._kinematics(self._evaluate(np.zeros(self.n_arm)), 1)
        base_mass = float(masses[0])
        base_com = moments[0] / base_mass
        z0, point = axes[0], points[0]
        origin = point + z0 * float(z0 @ (base_com - point))
        offset = float(np.linalg.norm(base_com - origin))
        if offset < A0_TOLERANCE:
            raise ValueError(
                f"{self.robot.name}: the centre of mass of base plus wheels lies on the first joint axis "
                f"(a_0 = {offset:.3g} m < {A0_TOLERANCE:g} m), so the frame of section 4.3 (x0 along the "
                "perpendicular from B to that axis) does not exist and L's first column vanishes"
            )
        x0 = (base_com - origin) / offset
        axes = np.array([x0, _cross(z0, x0), z0])
        return PaperFrame(origin, axes, base_com, float(base_mass), offset)

    def _check_wheel(self, joint_id: int) -> None:
        """Section 4.2's assumption that L needs (B fixed in the base): each wheel's centre of mass on its
        axis."""
        axis = _revolute_axis(self.robot, joint_id)
        com = self.model.inertias[joint_id].lever
        off_axis = float(np.linalg.norm(com - axis * (axis @ com)))
        if off_axis > WHEEL_AXIS_TOLERANCE:
            raise ValueError(
                f"wheel {self.model.names[joint_id]!r} has its centre of mass {off_axis:.3g} m off its axis; "
                "section 4.2 (and the fixed B of section 4.3) assume it on the axis"
            )


# ------------------------------------------------------------------------------ one step of the chain
@dataclass(frozen=True)
class _Level:
    """Eqs. (11)-(12) for joint k over a batch of prefixes q_0..q_{k-1}."""

    pairs: np.ndarray  # (N, k, 2): columns 1..k, the candidates for the reference
    coefficients: np.ndarray  # (N, 3): a, b, c of a + b cos q_k + c sin q_k = 0 (unit reference, / scale)
    roots: np.ndarray  # (N, 2): the roots labelled +arccos and -arccos, within the range, else NaN
    free: np.ndarray  # (N,): q_k unconstrained
    measure: np.ndarray  # (N,): zero exactly where free (for finding such points), NaN for a NaN prefix
    kind: np.ndarray  # (N,): which of _REFERENCE_VANISHES / _EQUATION_VANISHES the measure follows


def _solve_level(model: _ColumnModel, nodes: np.ndarray, lower: float, upper: float) -> _Level:
    pairs, terms = model.chain_terms(nodes)
    scale = model.column_scale
    rows = np.arange(len(nodes))
    norms = np.sqrt(np.einsum("ijk,ijk->ij", pairs, pairs))
    largest = norms.argmax(axis=1)
    reference, reference_norm = pairs[rows, largest], norms[rows, largest]
    valid = ~np.isnan(reference_norm)
    has_reference = reference_norm > FREE_TOLERANCE * scale
    # Orient the reference like the latest non-zero column, which varies continuously along a branch: a
    # flipped reference flips (a, b, c) and so swaps the root labels.
    latest = norms.shape[1] - 1 - np.argmax((norms > FREE_TOLERANCE * scale)[:, ::-1], axis=1)
    orientation = np.where(np.einsum("ij,ij->i", reference, pairs[rows, latest]) < 0.0, -1.0, 1.0)
    unit = orientation[:, None] * reference / np.where(has_reference, reference_norm, 1.0)[:, None]
    coefficients = (unit[:, None, 0] * terms[:, :, 1] - unit[:, None, 1] * terms[:, :, 0]) / scale
    reference_measure = np.sqrt(np.einsum("ij,ij->i", norms, norms)) / scale
    equation_measure = np.where(has_reference, np.abs(coefficients).max(axis=1), np.inf)
    free = valid & (~has_reference | (equation_measure <= FREE_TOLERANCE))
    a, b, c = coefficients.T
    radius = np.hypot(b, c)
    real = ~free & (np.abs(a) <= radius) & (radius > 0.0)
    spread = np.arccos(np.clip(-a / np.where(radius > 0.0, radius, 1.0), -1.0, 1.0))
    centre = np.arctan2(c, b)
    roots = np.stack([_wrap(centre + spread), _wrap(centre - spread)], axis=1)
    inside = real[:, None] & (roots >= lower) & (roots <= upper)
    return _Level(
        pairs=pairs,
        coefficients=coefficients,
        roots=np.where(inside, roots, np.nan),
        free=free,
        measure=np.minimum(reference_measure, equation_measure),
        kind=np.where(reference_measure <= equation_measure, _REFERENCE_VANISHES, _EQUATION_VANISHES),
    )


def _wrap(angles: np.ndarray) -> np.ndarray:
    return np.pi - np.mod(np.pi - angles, 2.0 * np.pi)


# ------------------------------------------------------------------------------------ the iteration
_Spec = tuple  # ("free", value, variable) or ("root", label)


@dataclass(frozen=True)
class _Family:
    """Joints 0..k-1 fixed by ``specs`` (a free value, ``variable`` if the piece extends along it, or a
    labelled root), joint k swept, every deeper joint a labelled root."""

    specs: tuple[_Spec, ...]

    @property
    def level(self) -> int:
        return len(self.specs)

    @property
    def variables(self) -> list[int]:
        return [k for k, spec in enumerate(self.specs) if spec[0] == "free" and spec[2]]

    @property
    def pinned(self) -> tuple[tuple[int, float], ...]:
        """(joint, value) of the free values not extended along: the special point the family starts at."""
        return tuple((k, spec[1]) for k, spec in enumerate(self.specs) if spec[0] == "free" and not spec[2])


@dataclass
class _Sweep:
    """A family's samples: parameter values (T,), configurations (T, P, depth) per label path (NaN where
    none), the free tail's first joint per (T, P) (depth if none), and per deeper chain node
    (T, nodes): measure, kind and free (node i of deeper level l, path prefix j: index 2^l - 1 + j)."""

    t: np.ndarray
    configurations: np.ndarray
    tails: np.ndarray
    measure: np.ndarray
    kind: np.ndarray
    free: np.ndarray
    wire: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))


class _StratifiedChain:
    """Section 4.3's iteration, over all pieces of the singular set (see the module docstring)."""

    def __init__(
        self, model: _ColumnModel, lower: np.ndarray, upper: np.ndarray, max_step: float, wire: float
    ):
        self.model = model
        self.lower = lower
        self.upper = upper
        self.max_step = max_step
        self.wire_spacing = wire
        self.depth = model.n_arm - 1  # q_1..q_{n-1}
        self.middle = (lower + upper) / 2
        self.periodic = upper - lower >= 2.0 * np.pi - 1e-9
        """Joints spanning the whole circle, whose differences wrap."""
        self.known: dict[tuple, list[np.ndarray]] = {}
        """Prefixes of the points found where a joint becomes free, per (family level, level, labels)."""

    def solve(self) -> list[tuple]:
        """(joints (k, depth), swept joint, first free-tail joint (depth if none), dimension, pinned) per
        curve.

        Families are swept generation by generation; the candidate zeros of a generation are refined in
        increasing order of their measure, each skipped if a zero already found lies about as near as
        the candidate's measure over its slope (one isolated point is met by several wires).
        """
        generation = [_Family(())]
        seen: set = set()
        curves: list[tuple] = []
        tails: list[tuple[tuple, np.ndarray]] = []
        while generation:
            spawned: list[_Family] = []
            candidates = []
            for family in generation:
                anchor = self._prefix(family.specs)
                key = None if anchor is None else (family.level, *np.round(anchor, 7).tolist())
                if key is None or key in seen:
                    continue
                seen.add(key)
                sweep = self._sweep(family, anchor)
                curves += self._curves(family, sweep)
                self._free_runs(family, sweep, spawned, tails)
                candidates += self._candidates(family, sweep)
            # Shallower joints first: a zero there also shows up as near-zeros of the deeper ones.
            candidates.sort(key=lambda candidate: (candidate.level, candidate.measure))
            for candidate in candidates:
                known = self.known.setdefault(candidate.group, [])
                if self._already_found(candidate):
                    continue
                specs = self._refine(candidate)
                if specs is not None:
                    known.append(self._prefix(specs))
                    self._new_piece(candidate.family, specs, candidate.level, 0, spawned, tails)
            generation = spawned
        grouped: dict[tuple, list[np.ndarray]] = {}
        for group, joints in tails:
            grouped.setdefault(group, []).append(joints)
        for (tail, dimension, parameter, pinned), points in grouped.items():
            for chain in _chain_points(np.array(points), 2.0 * self.wire_spacing, self.periodic):
                curves.append((chain, parameter, tail, dimension, pinned))
        return curves

    # -- evaluating the chain
    def _level(self, nodes: np.ndarray) -> _Level:
        k = nodes.shape[1]
        return _solve_level(self.model, nodes, self.lower[k], self.upper[k])

    def _prefix(self, specs: tuple[_Spec, ...]) -> np.ndarray | None:
        """Joint values fixed by ``specs`` (roots computed), or None if a root does not exist."""
        values = np.zeros((1, 0))
        for spec in specs:
            value = spec[1] if spec[0] == "free" else self._level(values).roots[0, spec[1]]
            if not math.isfinite(value):
                return None
            values = np.append(values, [[value]], axis=1)
        return values[0]

    def _tail_start(self, prefix: np.ndarray) -> int:
        """The joint from which all remaining ones are free at ``prefix`` (whose next joint is free), else
        depth. Tested at three values of each (``_TAIL_TEST_FRACTIONS`` of its range)."""
        k = len(prefix)
        if k + 1 == self.depth:
            return k
        trials = self.lower[k] + np.array(_TAIL_TEST_FRACTIONS) * (self.upper[k] - self.lower[k])
        for value in trials:
            following = np.append(prefix, value)
            if not self._level(following[None, :]).free[0] or self._tail_start(following) != k + 1:
                return self.depth
        return k

    def _solve_at(self, family: _Family, anchor: np.ndarray, t: np.ndarray) -> _Sweep:
        """The family's configurations at parameter values ``t``, every label path of the deeper joints."""
        count = len(t)
        nodes = np.column_stack([np.tile(anchor, (count, 1)), t])
        tails = np.full(count, self.depth)
        measures, kinds, frees = [], [], []
        for k in range(family.level + 1, self.depth):
            in_tail = tails < self.depth
            level = self._level(np.where(in_tail[:, None], np.nan, nodes))
            starts = np.zeros(len(nodes), dtype=bool)
            for i in np.flatnonzero(level.free):
                starts[i] = self._tail_start(nodes[i]) == k
            filled = in_tail | starts
            # A free tail goes on along label 0 with mid-range values; it is reported, not searched further.
            measures.append(np.where(filled, np.nan, level.measure))
            kinds.append(level.kind)
            frees.append(level.free & ~filled)
            roots = level.roots.copy()
            roots[filled] = (self.middle[k], np.nan)
            tails = np.where(starts, k, tails)
            nodes = np.column_stack([np.repeat(nodes, 2, axis=0), roots.ravel()])
            tails = np.repeat(tails, 2)
            tails[1::2] = self.depth

        def per_sample(arrays, dtype):
            if not arrays:
                return np.zeros((count, 0), dtype=dtype)
            return np.concatenate([array.reshape(count, -1) for array in arrays], axis=1).astype(dtype)

        return _Sweep(
            t=np.asarray(t, dtype=float),
            configurations=nodes.reshape(count, -1, self.depth),
            tails=tails.reshape(count, -1),
            measure=per_sample(measures, float),
            kind=per_sample(kinds, int),
            free=per_sample(frees, bool),
        )

    # -- sweeping a family
    def _sweep(self, family: _Family, anchor: np.ndarray) -> _Sweep:
        k = family.level
        lower, upper = self.lower[k], self.upper[k]
        per_wire = max(1, math.ceil(self.wire_spacing / self.max_step))
        step = self.wire_spacing / per_wire
        count = max(2, math.floor((upper - lower) / step + 1e-9) + 1)
        t = lower + step * np.arange(count)
        wire = np.arange(count) % per_wire == 0
        if upper - t[-1] > 1e-12:
            t, wire = np.append(t, upper), np.append(wire, False)
        sweep = self._solve_at(family, anchor, t)
        sweep.wire = wire
        while True:
            order = np.argsort(sweep.t)
            sweep = _take(sweep, order)
            middles = self._splits(sweep, family.level)
            if not len(middles):
                return sweep
            extra = self._solve_at(family, anchor, middles)
            extra.wire = np.zeros(len(middles), dtype=bool)
            sweep = _concatenate(sweep, extra)

    def _splits(self, sweep: _Sweep, level: int) -> np.ndarray:
        """Midpoints of the intervals to halve: a branch moves more than ``max_step`` in joint space, or,
        at any depth of the chain, a partial solution (a node) at one end has none within ``max_step``
        at the other end while it is neither at a joint limit (a branch leaving the range) nor next to
        another one (a fold). Checking every depth catches a deeper root that exists only between two
        samples."""
        configurations = sweep.configurations
        first, second = configurations[:-1], configurations[1:]
        with np.errstate(invalid="ignore"):
            moved = np.linalg.norm(_difference(second, first, self.periodic), axis=2)
            split = np.nan_to_num(moved, nan=0.0).max(axis=1, initial=0.0) > self.max_step
            paths = configurations.shape[1]
            for depth in range(self.depth - level - 1):
                # The nodes at this depth: one path in every 2^(levels below), cut after the node's joint.
                nodes = configurations[:, :: paths >> (depth + 1), : level + 2 + depth]
                valid = ~np.isnan(nodes).any(axis=2)
                changed = np.flatnonzero((valid[1:] != valid[:-1]).any(axis=1) & ~split)
                across = self._close(nodes[:-1][changed, :, None], nodes[1:][changed, None, :])
                split[changed] |= self._orphans(nodes[:-1][changed], across.any(axis=2))
                split[changed] |= self._orphans(nodes[1:][changed], across.any(axis=1))
        split &= np.diff(sweep.t) > MIN_PARAMETER_STEP
        return (sweep.t[:-1][split] + sweep.t[1:][split]) / 2

    def _close(self, first: np.ndarray, second: np.ndarray) -> np.ndarray:
        """Whether (partial) solutions are within ``max_step`` of each other (False where one is missing)."""
        distance = np.linalg.norm(_difference(first, second, self.periodic[: first.shape[-1]]), axis=-1)
        return np.nan_to_num(distance, nan=np.inf) <= self.max_step

    def _orphans(self, solutions: np.ndarray, matched: np.ndarray) -> np.ndarray:
        """Per interval end (I, P, d): whether a (partial) solution is unmatched, not at a limit and alone."""
        valid = ~np.isnan(solutions).any(axis=2)
        lower, upper = self.lower[: solutions.shape[2]], self.upper[: solutions.shape[2]]
        at_limit = ((solutions - lower < self.max_step) | (upper - solutions < self.max_step)).any(axis=2)
        neighbours = self._close(solutions[:, :, None], solutions[:, None, :])
        alone = neighbours.sum(axis=2) <= 1  # itself only
        return (valid & ~matched & ~at_limit & alone).any(axis=1)

    def _curves(self, family: _Family, sweep: _Sweep) -> list[tuple]:
        """Each label path's runs of consecutive solutions, fold partners (paths differing in one label)
        joined where their ends meet."""
        base = 1 + len(family.variables)
        runs = []
        for path in range(sweep.configurations.shape[1]):
            points = sweep.configurations[:, path]
            tails = sweep.tails[:, path]
            valid = ~np.isnan(points).any(axis=1)
            with np.errstate(invalid="ignore"):
                jump = (
                    np.linalg.norm(_difference(points[1:], points[:-1], self.periodic), axis=1)
                    > self.max_step
                )
            breaks = np.flatnonzero(~valid[1:] | ~valid[:-1] | (tails[1:] != tails[:-1]) | jump)
            for start, end in zip(np.r_[0, breaks + 1], np.r_[breaks + 1, len(points)], strict=True):
                if valid[start]:
                    tail = int(tails[start])
                    runs.append((points[start:end], path, tail, base + self.depth - tail))

        def fold_partners(first, second) -> bool:
            differ = first[1] ^ second[1]
            return first[2:] == second[2:] and differ != 0 and differ & (differ - 1) == 0

        return [
            (points, family.level, tail, dimension, family.pinned)
            for points, _, tail, dimension in _join_ends(runs, self.max_step, fold_partners, self.periodic)
        ]

    def _already_found(self, candidate: _Candidate) -> bool:
        """Whether a found zero of this node, or of a shallower node on its path, lies within about the
        candidate's measure over its slope (plus most of a wire spacing)."""
        reach = 1.5 * candidate.distance + 0.75 * self.wire_spacing
        family = candidate.family
        for level in range(family.level + 1, candidate.level + 1):
            group = (family.level, level, candidate.labels[: level - family.level - 1])
            for point in self.known.get(group, ()):
                if (
                    np.linalg.norm(_difference(candidate.prefix[:level], point, self.periodic[:level]))
                    <= reach
                ):
                    return True
        return False

    # -- where deeper joints become free: new families and free tails
    def _node_labels(self, family: _Family, node: int) -> tuple[int, tuple[_Spec, ...], int]:
        """(level, root specs of the path to it, index of its first full path) of a deeper chain node."""
        depth_index = int(math.log2(node + 1))
        index = node - (2**depth_index - 1)
        level = family.level + 1 + depth_index
        labels = tuple(("root", label) for label in _labels(index, depth_index))
        return level, labels, index << (self.depth - level)

    def _free_runs(self, family: _Family, sweep: _Sweep, spawned: list, tails: list) -> None:
        """Samples where a deeper joint is free: all along the sweep (a wider piece, a new family at every
        wire sample) or at isolated samples (a special point hit exactly)."""
        for node in range(sweep.free.shape[1]):
            level, labels, _ = self._node_labels(family, node)
            for start, end in _runs(sweep.free[:, node]):
                along = end - start >= 3
                for i in range(start, end):
                    if along and not sweep.wire[i]:
                        continue
                    specs = (*family.specs, ("free", float(sweep.t[i]), along), *labels)
                    self._new_piece(family, specs if along else _pinned(specs), level, along, spawned, tails)

    def _new_piece(self, family: _Family, specs, level: int, along: bool, spawned: list, tails: list) -> None:
        """A point of ``family`` where joint ``level`` is free (all along the sweep if ``along``): a free
        tail to report, or a new family to sweep. A free tail point found in a family extends along the
        family's free coordinates (and the sweep too if ``along``)."""
        prefix = self._prefix(specs)
        if prefix is None:
            return
        if self._tail_start(prefix) == level:
            joints = np.concatenate([prefix, self.middle[level:]])
            extent = len(family.variables) + along
            parameter = family.variables[-1] if family.variables else family.level
            tails.append(((level, extent + self.depth - level, parameter, family.pinned), joints))
        else:
            spawned.append(_Family(specs))

    def _candidates(self, family: _Family, sweep: _Sweep) -> list[_Candidate]:
        """Interior local minima of each node's measure low enough to hide a zero nearby: below its slope
        (over one and two ``max_step`` either side) times the distance to the next wire (families with
        free coordinates) or ``max_step`` (curves)."""
        found = []
        reach = self.wire_spacing if family.variables else self.max_step
        for node in range(sweep.measure.shape[1]):
            measure = np.where(sweep.free[:, node], np.nan, sweep.measure[:, node])
            if self.periodic[family.level]:  # the sweep's two ends are one configuration
                padded = np.concatenate([measure[-2:-1], measure, measure[1:2]])
            else:
                padded = np.pad(measure, 1, constant_values=np.nan)
            with np.errstate(invalid="ignore"):
                minimum = (measure <= padded[:-2]) & (measure <= padded[2:])  # False next to a gap or an end
            if not minimum.any():
                continue
            finite = np.isfinite(measure)
            slope = np.zeros(len(measure))
            for offset in (-2.0, -1.0, 1.0, 2.0):
                shifted = np.interp(sweep.t + offset * self.max_step, sweep.t[finite], measure[finite])
                slope = np.maximum(
                    slope, np.abs(shifted - np.nan_to_num(measure)) / (abs(offset) * self.max_step)
                )
            level, labels, path = self._node_labels(family, node)
            for i in np.flatnonzero(minimum & (measure <= slope * reach)):
                found.append(
                    _Candidate(
                        family=family,
                        t=float(sweep.t[i]),
                        kind=int(sweep.kind[i, node]),
                        level=level,
                        labels=labels,
                        measure=float(measure[i]),
                        distance=float(measure[i] / slope[i]) if slope[i] > 0 else 0.0,
                        prefix=sweep.configurations[i, path, :level].copy(),
                    )
                )
        return found

    def _refine(self, candidate: _Candidate) -> tuple[_Spec, ...] | None:
        """Least squares for a point near a candidate where joint ``level`` is free: the unknowns are the
        family's free coordinates, its swept joint and the roots between it and ``level``; the residuals
        are the chain's equations (12) for those roots and the vanishing measure at ``level`` (the
        reference columns, or a, b, c). Solving for the roots too, rather than following their labels,
        keeps it well conditioned where the curve is steep in the swept joint. The pinned specs of the
        point found, or None."""
        family, level = candidate.family, candidate.level
        variables = family.variables
        k = family.level
        indices = [*variables, *range(k, level)]
        lower, upper = self.lower[indices], self.upper[indices]
        margin = 1e-9 * (upper - lower)
        start = np.clip(
            np.concatenate([[family.specs[i][1] for i in variables], candidate.prefix[k:level]]),
            lower + margin,
            upper - margin,
        )
        size = (level - k - 1) + (2 * level if candidate.kind == _REFERENCE_VANISHES else 3)

        def point_at(x: np.ndarray) -> np.ndarray | None:
            specs = list(family.specs)
            for i, value in zip(variables, x, strict=False):
                specs[i] = ("free", float(value), False)
            anchor = self._prefix(tuple(specs))
            return None if anchor is None else np.concatenate([anchor, x[len(variables) :]])

        def residual(x: np.ndarray) -> np.ndarray:
            prefix = point_at(x)
            if prefix is None:
                return np.ones(size)
            equations = []
            for j in range(k + 1, level):  # eq. (12) for the roots between the swept joint and ``level``
                a, b, c = self._level(prefix[None, :j]).coefficients[0]
                equations.append(a + b * math.cos(prefix[j]) + c * math.sin(prefix[j]))
            result = self._level(prefix[None, :level])
            if candidate.kind == _REFERENCE_VANISHES:
                vanishing = result.pairs[0].ravel() / self.model.column_scale
            else:
                vanishing = result.coefficients[0]
            return np.concatenate([equations, vanishing])

        solution = least_squares(
            residual, start, bounds=(lower, upper), xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=60
        )
        prefix = point_at(solution.x)
        if prefix is None or not self._level(prefix[None, :]).free[0]:
            return None
        if np.abs(residual(solution.x)[: level - k - 1]).max(initial=0.0) > FREE_TOLERANCE:
            return None  # not on the singular set of the joints before ``level``
        return tuple(("free", float(value), False) for value in prefix)


@dataclass(frozen=True)
class _Candidate:
    """A sample of a family where a deeper node's measure has a promising local minimum."""

    family: _Family
    t: float
    kind: int
    level: int
    labels: tuple[_Spec, ...]
    measure: float
    distance: float  # measure / slope: roughly how far the zero may be
    prefix: np.ndarray  # joint values up to the node

    @property
    def group(self) -> tuple:
        return (self.family.level, self.level, self.labels)


def _pinned(specs: tuple[_Spec, ...]) -> tuple[_Spec, ...]:
    return tuple(("free", spec[1], False) if spec[0] == "free" else spec for spec in specs)


def _labels(index: int, length: int) -> list[int]:
    """Root labels (0 or 1) of a path prefix, first deeper joint first."""
    return [(index >> (length - 1 - i)) & 1 for i in range(length)]


def _runs(flags: np.ndarray) -> list[tuple[int, int]]:
    """(start, end) of each run of True."""
    padded = np.concatenate([[False], flags, [False]])
    edges = np.flatnonzero(padded[1:] != padded[:-1])
    return list(zip(edges[::2].tolist(), edges[1::2].tolist(), strict=True))


def _take(sweep: _Sweep, order: np.ndarray) -> _Sweep:
    return _Sweep(
        sweep.t[order],
        sweep.configurations[order],
        sweep.tails[order],
        sweep.measure[order],
        sweep.kind[order],
        sweep.free[order],
        sweep.wire[order],
    )


def _concatenate(first: _Sweep, second: _Sweep) -> _Sweep:
    return _Sweep(
        *(
            np.concatenate([getattr(first, name), getattr(second, name)])
            for name in ("t", "configurations", "tails", "measure", "kind", "free", "wire")
        )
    )


def _difference(a: np.ndarray, b: np.ndarray, periodic: np.ndarray) -> np.ndarray:
    """a - b in joint space, wrapped into [-pi, pi) along the joints that span the whole circle."""
    return np.where(periodic, np.mod(a - b + np.pi, 2.0 * np.pi) - np.pi, a - b)


def _join_ends(curves: list[tuple], reach: float, joinable, periodic: np.ndarray) -> list[tuple]:
    """Join curves (tuples whose first item is the (k, d) points) whose ends are closer than ``reach`` and
    for which ``joinable(first, second)`` holds, nearest ends first."""
    curves = list(curves)
    while len(curves) > 1:
        ends = np.array([curve[0][side] for curve in curves for side in (0, -1)])
        owner = np.repeat(np.arange(len(curves)), 2)
        distance = np.linalg.norm(_difference(ends[:, None], ends[None, :], periodic), axis=2)
        distance[owner[:, None] == owner[None, :]] = np.inf
        while True:
            a, b = np.unravel_index(np.argmin(distance), distance.shape)
            if distance[a, b] > reach:
                return curves
            if joinable(curves[owner[a]], curves[owner[b]]):
                break
            distance[a, b] = distance[b, a] = np.inf
        i, j = owner[a], owner[b]
        first = curves[i][0] if a % 2 == 1 else curves[i][0][::-1]
        second = curves[j][0] if b % 2 == 0 else curves[j][0][::-1]
        curves[i] = (np.concatenate([first, second]), *curves[i][1:])
        del curves[j]
    return curves


def _chain_points(points: np.ndarray, reach: float, periodic: np.ndarray) -> list[np.ndarray]:
    """Order isolated points into polylines by joining nearest ends closer than ``reach``."""
    curves = [(point[None, :],) for point in points]
    return [curve[0] for curve in _join_ends(curves, reach, lambda first, second: True, periodic)]
