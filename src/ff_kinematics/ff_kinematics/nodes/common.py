"""Parameters and loading shared by the ff_kinematics nodes (and the other packages' nodes)."""

from ff_kinematics import FreeFloatingRobot
from ff_msgs_py.node_tools import Param

ROBOT_PARAMS = (
    Param("robot", "tecsas", "reference robot (tecsas | tecsas_rw); ignored when urdf_path is set"),
    Param("urdf_path", "", "URDF whose root link is the spacecraft base; empty = the reference robot"),
    Param("ee_frame", "ee", "tool frame of the last link"),
)


def load_robot(params: dict) -> FreeFloatingRobot:
    """The robot the ROBOT_PARAMS values name."""
    if params["urdf_path"]:
        return FreeFloatingRobot.from_urdf(params["urdf_path"], ee_frame=params["ee_frame"])
    return FreeFloatingRobot.reference(params["robot"])
