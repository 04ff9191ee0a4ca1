"""What the capture tests compare the plant with, computed body by body from MuJoCo's own state (not from
ff_physics' bookkeeping): the total momentum and the composite rigid body of every body together."""

import mujoco
import numpy as np


def body_momentum(model, data) -> tuple[np.ndarray, np.ndarray]:
    """Total (linear, angular about the world origin) momentum, body by body: m v_c and R I R^T w + c x m v_c."""
    linear, angular, velocity = np.zeros(3), np.zeros(3), np.zeros(6)
    for body in range(1, model.nbody):
        mujoco.mj_objectVelocity(model, data, mujoco.mjtObj.mjOBJ_BODY, body, velocity, 0)  # at xipos
        rotation, p = data.ximat[body].reshape(3, 3), model.body_mass[body] * velocity[3:]
        linear += p
        angular += rotation @ (model.body_inertia[body] * (rotation.T @ velocity[:3])) + np.cross(
            data.xipos[body], p
        )
    return linear, angular


def composite_inertia(model, data) -> tuple[np.ndarray, np.ndarray]:
    """(centre of mass, inertia about it, world axes) of every body together."""
    mass = model.body_mass[1:]
    com = (mass[:, None] * data.xipos[1:]).sum(axis=0) / mass.sum()
    inertia = np.zeros((3, 3))
    for body in range(1, model.nbody):
        rotation, r = data.ximat[body].reshape(3, 3), data.xipos[body] - com
        inertia += rotation @ np.diag(model.body_inertia[body]) @ rotation.T
        inertia += model.body_mass[body] * (r @ r * np.eye(3) - np.outer(r, r))
    return com, inertia


def rigid_rate(model, data) -> np.ndarray:
    """I^-1 (h - c x p): the rate of all bodies as one, h about the world origin, I about the CoM c."""
    linear, angular = body_momentum(model, data)
    com, inertia = composite_inertia(model, data)
    return np.linalg.solve(inertia, angular - np.cross(com, linear))
