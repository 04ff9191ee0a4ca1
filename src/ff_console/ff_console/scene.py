"""What the console's 3D scene shows besides the URDF bodies, computed from the live state (ROS-free).

The page draws the chaser and the target from their URDFs at the poses and joint positions it is sent;
this module adds what needs the kinematics: the end-effector pose, the docking frame and the desired
end-effector frame of section 5.2 (the docking point with the grasp orientation, constant in the target
frame), the docking circle (the docking point's path about the target's spin axis through its centre of
mass), the chaser-target distance, and section 4's traced point with the nearest point of the singular regions and its distance.

Poses are 7-vectors ``[x, y, z, qx, qy, qz, qw]`` in ``world``; region points are in the root link
(``base_link``), as :func:`ff_kinematics.singular_regions` gives them.
"""

from __future__ import annotations

import math

import numpy as np

from ff_kinematics import FreeFloatingRobot, SingularRegionDistance, TargetSatellite, satellite_distance
from ff_kinematics.conventions import as_pose, as_vector, pose_to_se3, se3_to_pose

SPIN_AXIS_FLOOR = 1e-9
"""rad/s below which the target is taken as not spinning: its circle is drawn about its z axis."""


def docking_circle(
    satellite: TargetSatellite, target_pose: np.ndarray, angular_velocity: np.ndarray
) -> dict[str, list[float] | float]:
    """Centre, unit axis (world) and radius (m) of the circle the docking point runs on as the target spins.

    The docking point turns about the spin axis through the centre of mass: the circle's centre is its
    projection on that axis. (The paper's 0.4 m circle, for the reference target spinning about z.)

    >>> circle = docking_circle(TargetSatellite.reference(), np.array([3.5, 0.8, 0, 0, 0, 0, 1.0]), np.array([0, 0, 0.07]))
    >>> np.round(circle["centre"], 6).tolist(), np.round(circle["axis"], 6).tolist(), round(circle["radius"], 6)
    ([3.5, 0.8, 0.65], [0.0, 0.0, 1.0], 0.4)
    """
    placement = pose_to_se3(target_pose, "target_pose")
    rate = float(np.linalg.norm(angular_velocity))
    axis = angular_velocity / rate if rate > SPIN_AXIS_FLOOR else placement.rotation[:, 2]
    centre_of_mass = placement.act(satellite.com)
    offset = placement.act(satellite.docking_placement.translation) - centre_of_mass
    along = float(offset @ axis)
    return {
        "centre": (centre_of_mass + along * axis).tolist(),
        "axis": axis.tolist(),
        "radius": float(np.linalg.norm(offset - along * axis)),
    }


def carried(pose, frame_before, frame_after) -> np.ndarray:
    """``pose`` (world) fixed to a frame that moved from ``frame_before`` to ``frame_after`` (world): where
    it is now, e.g. ff_teleop's tracking reference (fixed to the target) at the target's predicted pose.

    >>> (carried([1, 0, 0, 0, 0, 0, 1], [0, 0, 0, 0, 0, 0, 1], [0, 2, 0, 0, 0, 0.7071068, 0.7071068]).round(6) + 0.0).tolist()
    [0.0, 3.0, 0.0, 0.0, 0.0, 0.707107, 0.707107]
    """
    before, after = pose_to_se3(frame_before, "frame before"), pose_to_se3(frame_after, "frame after")
    return se3_to_pose(after * before.actInv(pose_to_se3(pose, "pose")))


class SceneModel:
    """The computed part of the scene for one chaser and one target."""

    def __init__(self, robot: FreeFloatingRobot, satellite: TargetSatellite):
        self.robot = robot
        self.satellite = satellite
        self.grasp_in_target = satellite.grasp_placement  # the target model's one definition of the grasp
        self.regions: SingularRegionDistance | None = None

    def set_regions(self, polylines: list[np.ndarray]) -> None:
        self.regions = SingularRegionDistance.from_polylines(self.robot, polylines)

    def nearest_region_point(self, q: np.ndarray) -> tuple[np.ndarray, float] | tuple[None, float]:
        """The region point nearest to the traced point at ``q`` (base_link) and its distance (NaN: no regions)."""
        if self.regions is None:
            return None, math.nan
        distance = self.regions(q)
        if not math.isfinite(distance):
            return None, distance
        point = self.regions.axis_point(q)
        segments = self.regions.segments
        candidates = segments.ends[
            segments.tree.query_ball_point(point, distance + segments.half_length + 1e-9)
        ]
        start, direction = candidates[:, 0], candidates[:, 1] - candidates[:, 0]
        squared = np.einsum("ij,ij->i", direction, direction)
        along = np.clip(
            np.einsum("ij,ij->i", point - start, direction) / np.where(squared > 0, squared, 1.0), 0, 1
        )
        nearest = start + along[:, None] * direction
        return nearest[np.argmin(np.linalg.norm(nearest - point, axis=1))], distance

    def compute(self, q, base_pose, target_pose=None, target_angular_velocity=None) -> dict:
        """The scene's computed items at a state; the target's are omitted until its pose is known."""
        q = as_vector("q", q, self.robot.n)
        base_pose = as_pose("base_pose", base_pose)
        wrist = self.regions.axis_point(q) if self.regions is not None else None
        nearest, distance = self.nearest_region_point(q)
        scene = {
            "ee": self.robot.ee_pose(q, base_pose).tolist(),
            "wrist": None if wrist is None else wrist.tolist(),
            "nearest_region_point": None if nearest is None else nearest.tolist(),
            "region_distance": distance if math.isfinite(distance) else None,
            "target_distance": None,
        }
        if target_pose is not None:
            target = pose_to_se3(target_pose, "target_pose")
            scene["docking"] = se3_to_pose(target * self.satellite.docking_placement).tolist()
            scene["desired_ee"] = se3_to_pose(target * self.grasp_in_target).tolist()
            spin = (
                np.zeros(3)
                if target_angular_velocity is None
                else as_vector("target angular velocity", target_angular_velocity, 3)
            )
            scene["docking_circle"] = docking_circle(self.satellite, target_pose, spin)
            # between the chaser's bodies and the target's, as ff_teleop's barrier measures it
            scene["target_distance"] = satellite_distance(
                self.robot, q, base_pose, self.satellite, target_pose
            )
        return scene
