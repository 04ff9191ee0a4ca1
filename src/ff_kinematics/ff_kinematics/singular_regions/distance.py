"""Distance from a point to the Cartesian singular regions: the curves as segments in a k-d tree.

What the operator is shown (``TeleopStatus.singular_region_distance``): how far the traced point of section
4.3 (:func:`ff_kinematics.singular_regions.axis_point`) is from the nearest singular curve.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from ff_kinematics.conventions import as_vector
from ff_kinematics.robot import FreeFloatingRobot, RobotData
from ff_kinematics.singular_regions.columns import AxisPoint

if TYPE_CHECKING:
    from ff_kinematics.singular_regions.data import SingularRegions


def distance_to_singular_regions(regions: SingularRegions, point_in_base_link) -> float:
    """Distance (m) from a point (``base_link``) to the nearest Cartesian singular curve, piecewise-linear.

    Meant for the current :func:`~ff_kinematics.singular_regions.axis_point`; ``inf`` when there is no
    singular curve. A surface drawn by wires ``wire_spacing`` apart is over-estimated by at most half that
    spacing's Cartesian image. Exact for the polylines and fast (a k-d tree of segment midpoints, built
    once per regions object).

    >>> from ff_kinematics.singular_regions import PaperFrame, SingularCurve, SingularRegions
    >>> curve = SingularCurve(np.zeros((2, 1)), np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]), "j1")
    >>> frame = PaperFrame(np.zeros(3), np.eye(3), np.zeros(3), 1.0, 1.0)
    >>> regions = SingularRegions("r", ("j1",), "j2", "j1", np.zeros(3), True, 0.02, 0.05, (curve,), frame)
    >>> distance_to_singular_regions(regions, [0.5, 3.0, 4.0])
    5.0
    """
    point = as_vector("point_in_base_link", point_in_base_link, 3)
    return regions.segments.distance(point)


class SingularRegionDistance:
    """Distance (m) from a robot's traced point (:func:`~ff_kinematics.singular_regions.axis_point`) to
    the nearest curve of its singular regions, per configuration ``q`` (robot.n); ``inf`` without curves.

    The same value as ``distance_to_singular_regions(regions, axis_point(robot, q))``, with the search
    tree built once. Constant once built, so threads may share it (each call uses the robot's scratch
    data, the thread's own by default). ValueError if ``regions`` are not those of ``robot``.
    """

    def __init__(self, robot: FreeFloatingRobot, regions: SingularRegions):
        if regions.robot != robot.name or tuple(regions.joint_names) != robot.arm_joint_names[:-1]:
            raise ValueError(
                f"the regions of {regions.robot!r} (joints {list(regions.joint_names)}) are not those of "
                f"{robot.name!r} (joints {list(robot.arm_joint_names[:-1])})"
            )
        self._set(robot, regions.segments)

    @classmethod
    def from_polylines(cls, robot: FreeFloatingRobot, polylines) -> SingularRegionDistance:
        """The same for curves given as polylines only (each (k, 3) in ``base_link``, k >= 1), e.g. those
        a display client decodes from the markers it draws; ValueError for a malformed one."""
        distance = cls.__new__(cls)
        distance._set(robot, Segments([_polyline(points) for points in polylines]))
        return distance

    def _set(self, robot: FreeFloatingRobot, segments: Segments) -> None:
        self.robot = robot
        self.axis_point = AxisPoint(robot)
        """The traced point in base_link at a configuration: ``axis_point(q, data=None)``."""
        self.segments = segments

    def __call__(self, q, *, data: RobotData | None = None) -> float:
        return self.segments.distance(self.axis_point(q, data))


def _polyline(points) -> np.ndarray:
    points = np.asarray(points, dtype=float)
    if points.ndim != 2 or points.shape[1] != 3 or len(points) == 0 or not np.isfinite(points).all():
        raise ValueError(f"a polyline must be a non-empty finite (k, 3) array, got shape {points.shape}")
    return points


class Segments:
    """Polylines as segments (single points as zero-length ones), with a k-d tree of their midpoints:
    a segment's distance is at least its midpoint's distance minus its half-length."""

    def __init__(self, polylines: list[np.ndarray]):
        pieces = [
            np.stack([points[:-1], points[1:]], axis=1) if len(points) > 1 else points[None, [0, 0]]
            for points in polylines
        ]
        self.ends = np.concatenate(pieces) if pieces else np.zeros((0, 2, 3))
        # Imported here: scipy.spatial costs ~0.2 s of CPU that every node process would pay at start.
        from scipy.spatial import cKDTree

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
