"""Where a robot and a target come from: the settings every node and tool that loads them shares.

>>> RobotSource().load().name, TargetSource().load().name
('tecsas', 'target')
"""

from __future__ import annotations

import dataclasses

from ff_kinematics.description import read_description
from ff_kinematics.parameters import check_fields, default_of, parameter
from ff_kinematics.robot import REFERENCE_ROBOTS, FreeFloatingRobot, reference_urdf
from ff_kinematics.target import TargetSatellite


@dataclasses.dataclass(frozen=True)
class RobotSource:
    """The chaser: a reference robot by name, or any URDF whose root link is the spacecraft base."""

    robot: str = parameter(
        "tecsas", "reference robot; ignored when urdf_path is set", choices=REFERENCE_ROBOTS
    )
    urdf_path: str = parameter("", "URDF whose root link is the spacecraft base; empty = the reference robot")
    ee_frame: str = parameter("ee", "tool frame of the last link")

    def __post_init__(self):
        check_fields(self)

    def urdf(self) -> str:
        """The URDF text (what ``/robot_description`` carries)."""
        return read_description("urdf_path", self.urdf_path) if self.urdf_path else reference_urdf(self.robot)

    def load(self) -> FreeFloatingRobot:
        if self.urdf_path:
            return FreeFloatingRobot.from_urdf_string(self.urdf(), ee_frame=self.ee_frame)
        return FreeFloatingRobot.reference(self.robot)


@dataclasses.dataclass(frozen=True)
class TargetSource:
    """The target satellite: a URDF (geometry, docking frame) and the tool's orientation at the grasp."""

    target_urdf: str = parameter(
        "", "URDF of the target satellite (geometry, docking frame); empty = the reference target"
    )
    grasp_orientation: tuple[float, ...] = parameter(
        default_of(TargetSatellite, "grasp_orientation"),
        "tool orientation relative to the docking frame at the grasp, (x, y, z, w); default a half turn about x",
    )

    def __post_init__(self):
        check_fields(self)

    def urdf(self) -> str:
        """The URDF text."""
        return (
            read_description("target_urdf", self.target_urdf)
            if self.target_urdf
            else reference_urdf("target")
        )

    def load(self) -> TargetSatellite:
        fields = {"grasp_orientation": self.grasp_orientation}
        if self.target_urdf:
            return TargetSatellite.from_urdf_string(self.urdf(), **fields)
        return TargetSatellite.reference(**fields)
