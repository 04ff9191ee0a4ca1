"""The Cartesian singular regions of a free-floating robot with reaction wheels, paper section 4.

With three non-coplanar wheels the generalized Jacobian at the point of the last link that coincides with
the system centre of mass is block triangular, ``J* = [[J_lin, 0], [J_ang, J_wheel]]`` with ``J_wheel``
invertible (section 4.2), so ``rank J* = 3 + rank J_lin``: J* is singular exactly where
``L = m_TOT J_lin`` (3 x n, column formula (10)) is. In the frame of section 4.3 (:class:`PaperFrame`) the
first column of L is ``(0, m_0 a_0, 0)``, so L is singular exactly where the 2-vectors ``x_j = (L_1j, L_3j)``,
j = 2..n, are all parallel, eq. (11). Column j depends on q_1..q_{j-1} only, so the condition splits into
the chain (12): q_j solves ``det(r, x_{j+1}(q_j)) = 0`` given q_1..q_{j-1}, r the previous column.

How :func:`singular_regions` solves the chain (section 4.3's iterative method):

- ``x_{j+1}`` as a function of q_j alone is a rigid rotation of the bodies beyond joint j about joint j's
  axis, so ``det(r, x_{j+1}(q_j))`` is a trigonometric polynomial of degree 2 in q_j. Its five coefficients
  come exactly from eq. (10) sampled at 8 angles (a discrete Fourier transform), and *all* its roots from
  the eigenvalues of a 4 x 4 companion matrix (unit-circle roots of a quartic in exp(i q_j)) polished by
  Newton steps — no grid, so no root is lost where two branches cross or a pair of roots merges.
- The reference r is the largest of the previous columns, not only the one just before: at a solution
  all non-zero columns are parallel, so this is (12) when every column is non-zero and stays (11) when some
  vanish (a zero column makes (12) hold trivially for both its pairs). Where *all* previous columns
  vanish q_j is unconstrained: a "free family" of singular configurations parametrised by q_j. The root
  of the recursion is the family parametrised by q_1 (j = 2 of the paper: the curves in (q_1, q_2)); the
  points of a family where the next column vanishes too are found exactly (common roots of its two
  trigonometric components) and start families of their own.
- A family is swept along its parameter at steps of ``max_step``, halving a step (down to
  ``MIN_PARAMETER_STEP``) wherever the number of solutions changes (a fold, a root leaving the joint
  limits) or a solution moves by more than ``max_step`` in joint space; consecutive solutions are linked
  by a minimum-distance assignment into curves, and curve ends meeting at a fold are joined.

Every configuration is then checked against (11) directly: ``sigma_min(L) / sigma_max(L)`` must be below
``SINGULARITY_TOLERANCE``. Each curve point carries q_1..q_{n-1}; q_n is free (section 3), and the
Cartesian region is traced by the origin of joint n (a point of the n-th joint axis) in ``base_link``.

Without wheels (``tecsas``) the same L describes only the linear part of J* at that point: an L-singular
configuration is J*-singular (``rank J* <= rank J_lin + 3``), but J* is also singular wherever its angular
part or the coupling loses rank, a set of dimension n - 3 that fills the workspace (section 4.1); the
curves are then a one-dimensional subset of the singular set, as the paper's use on Tecsas implies.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.optimize import linear_sum_assignment

from ff_kinematics.conventions import as_vector
from ff_kinematics.robot import FreeFloatingRobot

BASE_FRAME = "base_link"
IDENTITY_POSE = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
"""Base pose used throughout: with ``base_link`` at the world origin, world coordinates are base_link's."""

DEFAULT_MAX_STEP = 0.02
"""Largest joint-space distance (rad, Euclidean over q_1..q_{n-1}) between consecutive curve points."""
MIN_PARAMETER_STEP = 1e-7
"""A family's parameter step is halved no further than this (rad): the gap left at a fold or limit."""
A0_TOLERANCE = 1e-6
"""Distance (m) between B and the first joint axis below which a_0 counts as zero (no paper frame)."""
ZERO_COLUMN_TOLERANCE = 1e-9
"""A column 2-vector (L_1j, L_3j) shorter than this times m_TOT * reach counts as zero."""
UNIT_CIRCLE_TOLERANCE = 1e-6
"""A companion-matrix root z is a real angle when | |z| - 1 | is below this."""
SINGULARITY_TOLERANCE = 1e-6
"""Every reported configuration has sigma_min(L) / sigma_max(L) below this (checked)."""
WHEEL_AXIS_TOLERANCE = 1e-9
"""A wheel's centre of mass must lie within this distance (m) of its axis (section 4.2)."""

_SAMPLES = 8  # angles per trigonometric polynomial of degree 2 (exact DFT up to harmonic 3)
_ANGLES = 2.0 * np.pi * np.arange(_SAMPLES) / _SAMPLES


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
    matching positions of the n-th joint's origin in ``base_link`` (the Cartesian singular region).
    """

    joints: np.ndarray
    points: np.ndarray


@dataclass(frozen=True)
class SingularRegions:
    """The singular set of section 4.3 as curves in joint space and in ``base_link``."""

    robot: str
    joint_names: tuple[str, ...]
    """Names of the columns of every ``curve.joints`` (the arm joints but the last)."""
    free_joint: str
    """The last arm joint, whose coordinate does not affect singularity (section 3)."""
    point_link: str
    """Link whose frame origin (on the ``free_joint`` axis) traces ``curve.points``."""
    joint_limits: bool
    """Whether the robot's joint limits bounded the search (else every revolute joint spans (-pi, pi])."""
    max_step: float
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
            "point_link": self.point_link,
            "joint_limits": self.joint_limits,
            "max_step": self.max_step,
            "paper_frame": {
                "origin": frame.origin.tolist(),
                "axes": frame.axes.tolist(),
                "base_com": frame.base_com.tolist(),
                "base_mass": frame.base_mass,
                "offset": frame.offset,
            },
            "curves": [{"joints": c.joints.tolist(), "points": c.points.tolist()} for c in self.curves],
        }

    @classmethod
    def from_json(cls, data: dict) -> SingularRegions:
        """Inverse of :meth:`to_json`."""
        try:
            frame = data["paper_frame"]
            width = len(data["joint_names"])
            curves = tuple(
                SingularCurve(
                    np.asarray(c["joints"], dtype=float).reshape(-1, width),
                    np.asarray(c["points"], dtype=float).reshape(-1, 3),
                )
                for c in data["curves"]
            )
            return cls(
                robot=str(data["robot"]),
                joint_names=tuple(data["joint_names"]),
                free_joint=str(data["free_joint"]),
                point_link=str(data["point_link"]),
                joint_limits=bool(data["joint_limits"]),
                max_step=float(data["max_step"]),
                curves=curves,
                paper_frame=PaperFrame(
                    np.asarray(frame["origin"], dtype=float),
                    np.asarray(frame["axes"], dtype=float),
                    np.asarray(frame["base_com"], dtype=float),
                    float(frame["base_mass"]),
                    float(frame["offset"]),
                ),
                frame=str(data["frame"]),
            )
        except (KeyError, TypeError, ValueError) as error:
            raise ValueError(f"not a singular-regions JSON document: {error!r}") from None


def _stack(arrays: list[np.ndarray], width: int) -> np.ndarray:
    return np.concatenate(arrays) if arrays else np.zeros((0, width))


# --------------------------------------------------------------------------------- public functions
def paper_frame(robot: FreeFloatingRobot) -> PaperFrame:
    """The frame of section 4.3; ValueError when a_0 = 0 (B on the first joint axis) or a wheel is off-axis."""
    return _ColumnModel(robot).frame


def l_matrix(robot: FreeFloatingRobot, q) -> np.ndarray:
    """L = m_TOT J_CM^LIN, (3, n_arm), columns by eq. (10), in the :class:`PaperFrame` axes.

    Column j = m*_{j-1} z_j x (C*_{j-1} - P_j): z_j and P_j the axis and a point of arm joint j, m*_{j-1}
    and C*_{j-1} the mass and centre of mass of the base, the wheels and links 1..j-1 (the paper writes
    the axis of joint j as z_{j-1}). ``q`` in ``robot.joint_names`` order; wheel angles do not matter.
    J*'s linear rows at the point of the last link coinciding with the system centre of mass equal
    ``frame.axes.T @ L / m_TOT`` (base at the world origin) and its wheel columns are zero there.
    """
    q = as_vector("q", q, robot.n)
    return _ColumnModel(robot).columns(q[: len(robot.arm_joint_names)])


def singularity_ratio(robot: FreeFloatingRobot, q) -> float:
    """sigma_min(L) / sigma_max(L): zero exactly on the singular set of (11)."""
    values = np.linalg.svd(l_matrix(robot, q), compute_uv=False)
    return float(values[-1] / values[0])


def singular_regions(
    robot: FreeFloatingRobot, *, joint_limits: bool = True, max_step: float = DEFAULT_MAX_STEP
) -> SingularRegions:
    """The singular configurations of section 4.3 as curves in joint space and in ``base_link``.

    ``joint_limits`` bounds every joint by the robot's limits (section 4.3's "joint limits control"),
    otherwise revolute joints span (-pi, pi]. ``max_step`` (rad) is the largest joint-space distance
    between consecutive points of a curve. Raises ValueError when the paper's frame does not exist
    (a_0 = 0), an arm joint is not revolute, a wheel's centre of mass is off its axis, or the arm has
    fewer than 3 joints.

    >>> regions = singular_regions(FreeFloatingRobot.reference("tecsas_rw"))  # doctest: +SKIP
    >>> regions.curves[0].joints.shape[1], regions.free_joint  # doctest: +SKIP
    (6, 'joint7')
    """
    if not (isinstance(max_step, int | float) and math.isfinite(max_step) and 0.0 < max_step <= 0.5):
        raise ValueError(f"max_step must be in (0, 0.5] rad, got {max_step!r}")
    model = _ColumnModel(robot)
    lower, upper = model.joint_ranges(joint_limits)
    solver = _ChainSolver(model, lower, upper, float(max_step))
    chains = solver.solve()
    curves = tuple(SingularCurve(joints, model.last_joint_points(joints)) for joints in chains)
    _check_singular(model, curves)
    names = robot.arm_joint_names
    return SingularRegions(
        robot=robot.name,
        joint_names=tuple(names[:-1]),
        free_joint=names[-1],
        point_link=robot.model.names[model.arm_joint_ids[-1]],
        joint_limits=bool(joint_limits),
        max_step=float(max_step),
        curves=curves,
        paper_frame=model.frame,
    )


def distance_to_singular_regions(regions: SingularRegions, point_in_base_link) -> float:
    """Distance (m) from a point (``base_link``) to the nearest Cartesian singular curve, piecewise-linear.

    Meant for the current origin of the n-th joint; ``inf`` when there is no singular curve.

    >>> curve = SingularCurve(np.zeros((2, 1)), np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]))
    >>> frame = PaperFrame(np.zeros(3), np.eye(3), np.zeros(3), 1.0, 1.0)
    >>> regions = SingularRegions("r", ("j1",), "j2", "l2", True, 0.02, (curve,), frame)
    >>> distance_to_singular_regions(regions, [0.5, 3.0, 4.0])
    5.0
    """
    point = as_vector("point_in_base_link", point_in_base_link, 3)
    best = math.inf
    for curve in regions.curves:
        best = min(best, _distance_to_polyline(curve.points, point))
    return best


def _distance_to_polyline(vertices: np.ndarray, point: np.ndarray) -> float:
    if len(vertices) == 1:
        return float(np.linalg.norm(vertices[0] - point))
    start, segment = vertices[:-1], np.diff(vertices, axis=0)
    length_squared = np.einsum("ij,ij->i", segment, segment)
    along = np.einsum("ij,ij->i", point - start, segment) / np.where(length_squared > 0.0, length_squared, 1.0)
    nearest = start + np.clip(along, 0.0, 1.0)[:, None] * segment
    return float(np.sqrt(np.einsum("ij,ij->i", nearest - point, nearest - point).min()))


def _check_singular(model: _ColumnModel, curves: tuple[SingularCurve, ...]) -> None:
    """Eq. (11) directly on every reported configuration: a failure here is a bug, not bad input."""
    for curve in curves:
        for joints in curve.joints:
            values = np.linalg.svd(model.columns(np.append(joints, 0.0)), compute_uv=False)
            if values[-1] > SINGULARITY_TOLERANCE * values[0]:
                raise RuntimeError(
                    f"internal error: configuration {joints.tolist()} has sigma_min/sigma_max = "
                    f"{values[-1] / values[0]:.3g} > {SINGULARITY_TOLERANCE:g}"
                )


# ------------------------------------------------------------------------------- eq. (10) on a model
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
        self.arm_continuous = np.array([model.nqs[j] == 2 for j in ids])
        self.local_axes = self._revolute_axes(ids)
        self.total_mass = float(robot.total_mass)
        self.frame = self._paper_frame()
        self._check_wheels()
        reach = self.frame.offset + sum(np.linalg.norm(model.jointPlacements[j].translation) for j in ids[1:])
        self.column_scale = self.total_mass * reach
        """m_TOT times a length of the arm: the size of a column, for relative tolerances (kg m)."""

    def _revolute_axes(self, ids: list[int]) -> np.ndarray:
        """Each arm joint's axis in its own frame, from its Pinocchio Jacobian column; revolute only."""
        model, data = self.model, self.data
        pin.computeJointJacobians(model, data, self.configuration)
        axes = []
        for joint_id in ids:
            column = pin.getJointJacobian(model, data, joint_id, pin.ReferenceFrame.LOCAL)[:, model.idx_vs[joint_id]]
            if np.linalg.norm(column[:3]) > 1e-12 or abs(np.linalg.norm(column[3:]) - 1.0) > 1e-9:
                raise ValueError(
                    f"joint {model.names[joint_id]!r} is not revolute about an axis through its origin; "
                    "eq. (10) and section 4.3 cover revolute arms"
                )
            axes.append(column[3:])
        return np.array(axes)

    def _evaluate(self, arm_q: np.ndarray):
        """Kinematics and subtree centres of mass of one arm configuration (base at the world origin)."""
        configuration = self.configuration
        for index, continuous, angle in zip(self.arm_q_index, self.arm_continuous, arm_q, strict=True):
            if continuous:
                configuration[index : index + 2] = (math.cos(angle), math.sin(angle))
            else:
                configuration[index] = angle
        pin.centerOfMass(self.model, self.data, configuration, True)
        return self.data

    def _column(self, data, k: int) -> np.ndarray:
        """Column k (0-based) of L in base_link axes: m*_{k-1} z_k x (C*_{k-1} - P_k), eq. (10)."""
        joint_id = self.arm_joint_ids[k]
        placement = data.oMi[joint_id]
        subtree_mass = data.mass[joint_id]
        subtree_moment = subtree_mass * placement.act(data.com[joint_id])
        # Bodies before joint k: everything minus the subtree beyond it (m*_{k-1} C*_{k-1}, m*_{k-1}).
        moment_before = data.mass[0] * data.com[0] - subtree_moment
        mass_before = data.mass[0] - subtree_mass
        axis = placement.rotation @ self.local_axes[k]
        return np.cross(axis, moment_before - mass_before * placement.translation)

    def columns(self, arm_q: np.ndarray) -> np.ndarray:
        """L (3, n_arm) in the paper frame's axes, eq. (10)."""
        data = self._evaluate(arm_q)
        return self.frame.axes @ np.array([self._column(data, k) for k in range(self.n_arm)]).T

    def column_pairs(self, arm_q_batch: np.ndarray, k: int) -> np.ndarray:
        """(L_1k, L_3k) of column k (0-based) for each configuration of a batch, (N, 2)."""
        axes = self.frame.axes[[0, 2]]
        out = np.empty((len(arm_q_batch), 2))
        for i, arm_q in enumerate(arm_q_batch):
            out[i] = axes @ self._column(self._evaluate(arm_q), k)
        return out

    def leading_pairs(self, arm_q_batch: np.ndarray, count: int) -> np.ndarray:
        """(L_1j, L_3j) of columns 1..count (0-based) for each configuration, (N, count, 2)."""
        axes = self.frame.axes[[0, 2]]
        out = np.empty((len(arm_q_batch), count, 2))
        for i, arm_q in enumerate(arm_q_batch):
            data = self._evaluate(arm_q)
            for j in range(count):
                out[i, j] = axes @ self._column(data, j + 1)
        return out

    def last_joint_points(self, joints: np.ndarray) -> np.ndarray:
        """Origin of the last arm joint in base_link for each (q_1..q_{n-1}) row, (k, 3)."""
        last = self.arm_joint_ids[-1]
        points = np.empty((len(joints), 3))
        for i, row in enumerate(joints):
            self._evaluate(np.append(row, 0.0))
            points[i] = self.data.oMi[last].translation
        return points

    def joint_ranges(self, joint_limits: bool) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) of q_1..q_{n-1}: the robot's limits, or (-pi, pi] where unlimited / not applied."""
        n = self.n_arm
        lower = np.full(n, -math.pi)
        upper = np.full(n, math.pi)
        if joint_limits:
            bounded = ~self.arm_continuous
            lower[bounded] = np.maximum(self.robot.lower[:n][bounded], -math.pi)
            upper[bounded] = np.minimum(self.robot.upper[:n][bounded], math.pi)
        return lower[:-1], upper[:-1]

    def _paper_frame(self) -> PaperFrame:
        data = self._evaluate(np.zeros(self.n_arm))
        first = self.arm_joint_ids[0]
        placement = data.oMi[first]
        base_mass = data.mass[0] - data.mass[first]
        base_com = (data.mass[0] * data.com[0] - data.mass[first] * placement.act(data.com[first])) / base_mass
        z0 = placement.rotation @ self.local_axes[0]
        point = placement.translation
        origin = point + z0 * float(z0 @ (base_com - point))
        offset = float(np.linalg.norm(base_com - origin))
        if offset < A0_TOLERANCE:
            raise ValueError(
                f"{self.robot.name}: the centre of mass of base plus wheels lies on the first joint axis "
                f"(a_0 = {offset:.3g} m < {A0_TOLERANCE:g} m), so the frame of section 4.3 (x0 along the "
                "perpendicular from B to that axis) does not exist and L's first column vanishes"
            )
        x0 = (base_com - origin) / offset
        axes = np.array([x0, np.cross(z0, x0), z0])
        return PaperFrame(origin, axes, base_com, float(base_mass), offset)

    def _check_wheels(self) -> None:
        """Section 4.2's assumption that matters for L: each wheel's centre of mass is on its axis."""
        model = self.model
        for name in self.robot.wheel_joint_names:
            joint_id = model.getJointId(name)
            pin.computeJointJacobians(model, self.data, self.configuration)
            axis = pin.getJointJacobian(model, self.data, joint_id, pin.ReferenceFrame.LOCAL)[3:, model.idx_vs[joint_id]]
            com = model.inertias[joint_id].lever
            off_axis = float(np.linalg.norm(com - axis * (axis @ com)))
            if off_axis > WHEEL_AXIS_TOLERANCE:
                raise ValueError(
                    f"wheel {name!r} has its centre of mass {off_axis:.3g} m off its axis; section 4.2 (and "
                    "the fixed B of section 4.3) assume it on the axis"
                )


# ----------------------------------------------------------------------- degree-2 trigonometric roots
def _trig_coefficients(samples: np.ndarray) -> np.ndarray:
    """(N, 5) coefficients [c0, c1, s1, c2, s2] of c0 + c1 cos t + s1 sin t + c2 cos 2t + s2 sin 2t
    from its values at the 8 angles ``_ANGLES`` (N, 8), by the discrete Fourier transform."""
    spectrum = np.fft.rfft(samples, axis=1) / _SAMPLES
    return np.stack(
        [
            spectrum[:, 0].real,
            2.0 * spectrum[:, 1].real,
            -2.0 * spectrum[:, 1].imag,
            2.0 * spectrum[:, 2].real,
            -2.0 * spectrum[:, 2].imag,
        ],
        axis=1,
    )


def _trig_value(coefficients: np.ndarray, angles: np.ndarray) -> np.ndarray:
    c0, c1, s1, c2, s2 = coefficients
    return c0 + c1 * np.cos(angles) + s1 * np.sin(angles) + c2 * np.cos(2 * angles) + s2 * np.sin(2 * angles)


def _trig_slope(coefficients: np.ndarray, angles: np.ndarray) -> np.ndarray:
    _, c1, s1, c2, s2 = coefficients
    return -c1 * np.sin(angles) + s1 * np.cos(angles) - 2 * c2 * np.sin(2 * angles) + 2 * s2 * np.cos(2 * angles)


def _trig_roots(coefficients: np.ndarray, lower: float, upper: float) -> np.ndarray:
    """All real roots in [lower, upper] of one degree-2 trigonometric polynomial (coefficients (5,)).

    With z = exp(i t), z^2 g(t) = A2 z^4 + A1 z^3 + c0 z^2 + conj(A1) z + conj(A2), A_k = (c_k - i s_k) / 2;
    real roots are its roots on the unit circle, all found by numpy's companion-matrix eigenvalues.
    The caller handles the identically-zero polynomial.
    """
    c0, c1, s1, c2, s2 = coefficients
    a1, a2 = complex(c1, -s1) / 2, complex(c2, -s2) / 2
    polynomial = np.trim_zeros(np.array([a2, a1, c0, a1.conjugate(), a2.conjugate()]), "f")
    size = np.abs(coefficients).max()
    while len(polynomial) > 1 and abs(polynomial[0]) <= 1e-13 * size:
        polynomial = polynomial[1:]
    if len(polynomial) < 2:
        return np.zeros(0)
    roots = np.roots(polynomial)
    angles = np.angle(roots[np.abs(np.abs(roots) - 1.0) < UNIT_CIRCLE_TOLERANCE])
    for _ in range(3):  # Newton polish; near a double root the slope vanishes and the angle stays
        slope = _trig_slope(coefficients, angles)
        steep = np.abs(slope) > 1e-6 * size
        angles[steep] -= _trig_value(coefficients, angles[steep]) / slope[steep]
    # A joint range may extend past +-pi only for continuous joints, which use (-pi, pi] anyway.
    return angles[(angles >= lower) & (angles <= upper)]


# ------------------------------------------------------------------------------------ the iteration
@dataclass(frozen=True)
class _Family:
    """Configurations whose first ``len(prefix)`` joints are fixed, columns 2..len(prefix)+1 of L being
    zero, so the next joint is free: the parameter of the family."""

    prefix: tuple[float, ...]


class _ChainSolver:
    """Section 4.3's iteration over the families of the singular set (see the module docstring)."""

    def __init__(self, model: _ColumnModel, lower: np.ndarray, upper: np.ndarray, max_step: float):
        self.model = model
        self.lower = lower
        self.upper = upper
        self.max_step = max_step
        self.depth = model.n_arm - 1  # q_1..q_{n-1}
        self.zero = ZERO_COLUMN_TOLERANCE * model.column_scale

    def solve(self) -> list[np.ndarray]:
        families = [_Family(())]
        seen = set()
        chains = []
        while families:
            family = families.pop()
            key = tuple(round(value, 9) for value in family.prefix)
            if key in seen:
                continue
            seen.add(key)
            chains += self._trace(family)
            if len(family.prefix) + 1 < self.depth:
                families += self._special_points(family)
        return chains

    # -- one level of the chain, batched over nodes
    def _extend(self, nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """All singular continuations of a batch of prefixes (N, k) by one joint: (M, k + 1) and the
        index of each one's prefix.

        For a prefix q_1..q_k the next joint q_{k+1} solves det(r, x_{k+2}(q_{k+1})) = 0 within its range,
        r the largest of the columns x_2..x_{k+1} (eqs. (11)-(12)). A prefix without any non-zero column
        (a free family's own special point, hit by a sample) yields nothing here.
        """
        count, k = nodes.shape
        model = self.model
        padded = np.zeros((count, _SAMPLES, model.n_arm))
        padded[:, :, :k] = nodes[:, None, :]
        padded[:, :, k] = _ANGLES
        pairs = model.column_pairs(padded.reshape(-1, model.n_arm), k + 1).reshape(count, _SAMPLES, 2)
        leading = model.leading_pairs(padded[:, 0], k)  # columns 1..k (0-based) do not depend on q_{k+1}
        norms = np.linalg.norm(leading, axis=2)
        largest = np.argmax(norms, axis=1)
        reference = leading[np.arange(count), largest]
        reference_norm = norms[np.arange(count), largest]
        usable = reference_norm > self.zero
        unit = reference / np.where(usable, reference_norm, 1.0)[:, None]
        determinant = (unit[:, None, 0] * pairs[:, :, 1] - unit[:, None, 1] * pairs[:, :, 0]) / model.column_scale
        coefficients = _trig_coefficients(determinant)
        children, parents = [], []
        for i in np.flatnonzero(usable):
            if np.abs(coefficients[i]).max() <= ZERO_COLUMN_TOLERANCE:
                raise RuntimeError(
                    f"eq. (12) vanishes identically in joint {k + 1} at {nodes[i].tolist()}: the singular set "
                    "has a two-dimensional piece there, which this tracer does not handle"
                )
            for angle in _trig_roots(coefficients[i], self.lower[k], self.upper[k]):
                children.append((*nodes[i], angle))
                parents.append(i)
        return np.array(children).reshape(-1, k + 1), np.array(parents, dtype=int)

    def _solutions(self, family: _Family, parameters: np.ndarray) -> list[np.ndarray]:
        """Full singular configurations (q_1..q_{n-1}) of a family at each parameter value."""
        nodes = np.column_stack([np.tile(family.prefix, (len(parameters), 1)), parameters])
        owner = np.arange(len(parameters))
        for _ in range(len(family.prefix) + 1, self.depth):
            if len(nodes) == 0:
                break
            nodes, parents = self._extend(nodes)
            owner = owner[parents]
        if nodes.shape[1] != self.depth:
            nodes, owner = np.zeros((0, self.depth)), np.zeros(0, dtype=int)
        return [nodes[owner == index] for index in range(len(parameters))]

    # -- sweeping a family and linking its solutions into curves
    def _trace(self, family: _Family) -> list[np.ndarray]:
        k = len(family.prefix)
        lower, upper = self.lower[k], self.upper[k]
        count = max(2, math.ceil((upper - lower) / self.max_step) + 1)
        parameters = list(np.linspace(lower, upper, count))
        solutions = dict(zip(parameters, self._solutions(family, np.array(parameters)), strict=True))
        pending = list(zip(parameters[:-1], parameters[1:], strict=True))
        while pending:
            split = [(a, b) for a, b in pending if b - a > MIN_PARAMETER_STEP and self._needs_split(solutions[a], solutions[b])]
            middles = np.array([(a + b) / 2 for a, b in split])
            solutions.update(zip(middles.tolist(), self._solutions(family, middles), strict=True))
            pending = [pair for (a, b), m in zip(split, middles.tolist(), strict=True) for pair in ((a, m), (m, b))]
        ordered = sorted(solutions)
        return _link([solutions[t] for t in ordered], self.max_step)

    def _needs_split(self, first: np.ndarray, second: np.ndarray) -> bool:
        if len(first) != len(second):
            return True
        if len(first) == 0:
            return False
        rows, cols = linear_sum_assignment(_distances(first, second))
        return bool(np.linalg.norm(first[rows] - second[cols], axis=1).max() > self.max_step)

    # -- where the next column vanishes too: the start of a new free family
    def _special_points(self, family: _Family) -> list[_Family]:
        """Parameter values t of a family where column x_{k+2} vanishes as well (k = len(prefix))."""
        k = len(family.prefix)
        model = self.model
        padded = np.zeros((_SAMPLES, model.n_arm))
        padded[:, :k] = family.prefix
        padded[:, k] = _ANGLES
        pairs = model.column_pairs(padded, k + 1) / model.column_scale
        coefficients = _trig_coefficients(pairs.T)
        sizes = np.abs(coefficients).max(axis=1)
        if sizes.max() <= ZERO_COLUMN_TOLERANCE:
            raise RuntimeError(
                f"column {k + 2} of L vanishes for every q_{k + 1} at {list(family.prefix)}: the singular set has "
                "a two-dimensional piece there, which this tracer does not handle"
            )
        primary = int(np.argmax(sizes))
        candidates = _trig_roots(coefficients[primary], self.lower[k], self.upper[k])
        other = coefficients[1 - primary]
        zeros = [t for t in candidates if abs(_trig_value(other, np.array(t))) <= ZERO_COLUMN_TOLERANCE]
        return [_Family((*family.prefix, float(t))) for t in zeros]


def _distances(first: np.ndarray, second: np.ndarray) -> np.ndarray:
    return np.linalg.norm(first[:, None, :] - second[None, :, :], axis=2)


def _link(samples: list[np.ndarray], max_step: float) -> list[np.ndarray]:
    """Chain the solutions of consecutive parameter samples into curves (each a (k, d) array)."""
    chains: list[list[np.ndarray]] = []
    open_chains: dict[int, int] = {}  # index of a solution in the previous sample -> chain number
    previous = np.zeros((0, 0))
    for current in samples:
        links: dict[int, int] = {}
        if len(previous) and len(current):
            rows, cols = linear_sum_assignment(_distances(previous, current))
            for row, col in zip(rows, cols, strict=True):
                if np.linalg.norm(previous[row] - current[col]) <= max_step:
                    links[col] = open_chains[row]
        next_open = {}
        for index, solution in enumerate(current):
            chain = links.get(index)
            if chain is None:
                chain = len(chains)
                chains.append([])
            chains[chain].append(solution)
            next_open[index] = chain
        open_chains, previous = next_open, current
    return _join_folds([np.array(chain) for chain in chains], max_step)


def _join_folds(chains: list[np.ndarray], max_step: float) -> list[np.ndarray]:
    """Join curves whose ends meet (two branches of one curve ending together at a fold)."""
    chains = list(chains)
    while True:
        ends = [(i, side, chain[0 if side == 0 else -1]) for i, chain in enumerate(chains) for side in (0, 1)]
        best = None
        for a in range(len(ends)):
            for b in range(a + 1, len(ends)):
                if ends[a][0] == ends[b][0]:
                    continue
                distance = float(np.linalg.norm(ends[a][2] - ends[b][2]))
                if distance <= max_step and (best is None or distance < best[0]):
                    best = (distance, ends[a], ends[b])
        if best is None:
            return chains
        _, (i, side_i, _), (j, side_j, _) = best
        first = chains[i] if side_i == 1 else chains[i][::-1]
        second = chains[j] if side_j == 0 else chains[j][::-1]
        chains[i] = np.concatenate([first, second])
        del chains[j]
