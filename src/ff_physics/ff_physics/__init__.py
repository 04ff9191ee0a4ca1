"""ff_physics: a MuJoCo physics plant of the chaser and the target, ROS-free, built from the suite's URDFs,
with the capture tool and the grasp fixture (issue 19)."""

from ff_physics.capture import CaptureState, CaptureStatus, CaptureTolerance, CaptureTool
from ff_physics.plant import MujocoSimulation, MujocoTarget, build_model

__all__ = [
    "CaptureState",
    "CaptureStatus",
    "CaptureTolerance",
    "CaptureTool",
    "MujocoSimulation",
    "MujocoTarget",
    "build_model",
]
