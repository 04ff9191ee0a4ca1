"""ff_physics: a MuJoCo physics plant of the chaser and the target, ROS-free, built from the suite's URDFs."""

from ff_physics.plant import MujocoSimulation, MujocoTarget, build_model

__all__ = ["MujocoSimulation", "MujocoTarget", "build_model"]
