"""Resolver cost per cycle: ff_teleop on the free-floating tecsas, next to a MoveIt-Servo-like peer.

Rows (µs per cycle: for each of 60 random regular configurations the fastest of REPEATS batches of
BATCH calls — the least disturbed by whatever else the machine runs — averaged over configurations).
Every case and the peer are measured interleaved, batch by batch, in one pass over the configurations,
so a change of the machine's load hits them alike; the 1-minute load average is printed with each row:

- ff_teleop ``Resolver.resolve`` with all three objectives of section 2 (manipulability (5), joint
  limits (6), chaser-target distance) and a target pose; the same with objectives off; and
  ``Resolver.track`` (closed loop (13) + resolve), the planner's tracking step.
- "library" is the time of the ff_kinematics calls a cycle needed before the resolver computed its
  gradients from one Cholesky factor (J*, its derivative, m and its gradient, the distance gradient):
  what the cycle would cost done call by call, next to what it costs now.
- The peer does per cycle what moveit_servo does for a twist (``utils/common.cpp``): the fixed-base
  Jacobian (Pinocchio, same URDF without the free flyer), its SVD pseudo-inverse, the singularity
  velocity scale with its extra Jacobian + SVD at a probe step along the least singular vector, the
  joint velocity-limit scale and the joints-to-halt check. Same language and libraries, so the ratio
  compares the algorithms, not C++ with Python.

Run with the workspace sourced: ``python bench/bench_teleop.py``.
"""

import math
import os
import time

import numpy as np
import pinocchio as pin

from ff_kinematics import (
    FreeFloatingRobot,
    TargetSatellite,
    manipulability,
    reference_urdf,
    satellite_distance_gradient,
)
from ff_kinematics.objectives import manipulability_gradient_from_derivative
from ff_teleop import Resolver, ResolverConfig, tracking_gain

CONFIGURATIONS = 60
REPEATS = 5
BATCH = 20
BASE = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
TARGET_POSE = np.array([2.12, 0.0, -1.2, 0.0, 0.0, 0.0, 1.0])
TWIST = np.array([0.01, -0.005, 0.004, 0.01, 0.0, -0.01])


class MoveItServoLikePeer:
    """moveit_servo's twist → joint-velocity step, on a fixed base (defaults of servo_parameters.yaml)."""

    lower_singularity_threshold = 17.0
    hard_stop_singularity_threshold = 30.0
    leaving_singularity_threshold_multiplier = 2.0
    joint_limit_margin = 0.1

    def __init__(self, robot: FreeFloatingRobot):
        self.model = pin.buildModelFromXML(reference_urdf(robot.name))
        self.data = self.model.createData()
        self.frame = self.model.getFrameId(robot.ee_frame)
        self.velocity_limits = self.model.velocityLimit.copy()
        self.lower, self.upper = self.model.lowerPositionLimit, self.model.upperPositionLimit

    def jacobian(self, q):
        return pin.computeFrameJacobian(self.model, self.data, q, self.frame, pin.LOCAL_WORLD_ALIGNED)

    def step(self, q, twist):
        left, values, right_t = np.linalg.svd(self.jacobian(q), full_matrices=False)
        pseudo_inverse = right_t.T @ np.diag(1.0 / values) @ left.T
        rates = pseudo_inverse @ twist
        rates *= self.singularity_scale(q, twist, left, values, pseudo_inverse)
        bounded = np.clip(rates, -self.velocity_limits, self.velocity_limits)
        moving = rates != 0.0
        if moving.any():
            rates *= float(np.min(bounded[moving] / rates[moving]))
        halt = ((rates < 0) & (q < self.lower + self.joint_limit_margin)) | (
            (rates > 0) & (q > self.upper - self.joint_limit_margin)
        )
        rates[halt] = 0.0
        return rates

    def singularity_scale(self, q, twist, left, values, pseudo_inverse):
        towards = left[:, -1].copy()
        condition = values[0] / values[-1]
        probe = q + pseudo_inverse @ (towards / 100.0)
        probe_values = np.linalg.svd(self.jacobian(probe), compute_uv=False)
        if probe_values[0] / probe_values[-1] <= condition:
            towards *= -1.0
        moving_towards = float(towards @ twist) > 0.0
        lower, hard = self.lower_singularity_threshold, self.hard_stop_singularity_threshold
        upper = (
            hard if moving_towards else lower + (hard - lower) * self.leaving_singularity_threshold_multiplier
        )
        if lower < condition < hard:
            return 1.0 - (condition - lower) / (upper - lower)
        return 0.0 if condition >= hard else 1.0


def _configurations(robot, count):
    rng, found = np.random.default_rng(42), []
    while len(found) < count:
        q = rng.uniform(0.8 * robot.lower, 0.8 * robot.upper)
        if manipulability(robot.generalized_jacobian(q, BASE)) > ResolverConfig().damping_threshold:
            found.append(q)
    return found


def _microseconds(calls: dict, configurations) -> dict[str, float]:
    """Mean over configurations of the fastest batch's time per call, of every call in ``calls`` (name →
    function of q), their batches interleaved: at each configuration and repeat, one batch of each."""
    for call in calls.values():
        call(configurations[0])  # warm-up
    per_configuration = {name: [] for name in calls}
    for q in configurations:
        fastest = dict.fromkeys(calls, math.inf)
        for _ in range(REPEATS):
            for name, call in calls.items():
                start = time.perf_counter()
                for _ in range(BATCH):
                    call(q)
                fastest[name] = min(fastest[name], (time.perf_counter() - start) / BATCH)
        for name in calls:
            per_configuration[name].append(fastest[name] * 1e6)
    return {name: float(np.mean(values)) for name, values in per_configuration.items()}


def run() -> list[dict]:
    robot = FreeFloatingRobot.reference("tecsas")
    target = TargetSatellite.reference()
    configurations = _configurations(robot, CONFIGURATIONS)
    peer = MoveItServoLikePeer(robot)

    with_objectives = Resolver(robot, ResolverConfig(), target)
    without = Resolver(
        robot, ResolverConfig(manipulability_gain=0.0, joint_limit_gain=0.0, distance_gain=0.0)
    )
    gain = tracking_gain(1.0)
    desired = {
        q.tobytes(): robot.ee_pose(q, BASE) + np.array([0.01, 0, 0, 0, 0, 0, 0]) for q in configurations
    }

    def library_all(q):
        jacobian, derivative = robot.generalized_jacobian_derivative(q, BASE)
        manipulability(jacobian)
        manipulability_gradient_from_derivative(jacobian, derivative)
        satellite_distance_gradient(robot, q, BASE, target, TARGET_POSE)

    def library_plain(q):
        manipulability(robot.generalized_jacobian(q, BASE))

    def library_track(q):
        library_all(q)
        robot.ee_pose(q, BASE)

    cases = [
        (
            "resolve, 3 objectives + target",
            lambda q: with_objectives.resolve(q, BASE, TWIST, TARGET_POSE),
            library_all,
        ),
        ("resolve, objectives off", lambda q: without.resolve(q, BASE, TWIST), library_plain),
        (
            "track (13) + resolve, 3 objectives + target",
            lambda q: with_objectives.track(q, BASE, desired[q.tobytes()], TWIST, gain, TARGET_POSE),
            library_track,
        ),
    ]
    calls = {"peer": lambda q: peer.step(q, TWIST)}
    for name, call, library in cases:
        calls[name], calls[f"{name}, library"] = call, library
    load_before = os.getloadavg()[0]
    measured = _microseconds(calls, configurations)
    load = f"{load_before:.1f} → {os.getloadavg()[0]:.1f}"
    peer_us = measured["peer"]
    return [
        {
            "case (tecsas, free-floating)": name,
            "µs/cycle": measured[name],
            "library µs": measured[f"{name}, library"],
            "MoveIt-like fixed-base µs": peer_us,
            "ratio to peer": measured[name] / peer_us,
            "load": load,
        }
        for name, _, _ in cases
    ]


def main() -> None:
    rows = run()
    columns = list(rows[0])
    widths = [max(len(c), *(len(_cell(r[c])) for r in rows)) for c in columns]
    print(" | ".join(c.ljust(w) for c, w in zip(columns, widths, strict=True)))
    print("-|-".join("-" * w for w in widths))
    for row in rows:
        print(" | ".join(_cell(row[c]).ljust(w) for c, w in zip(columns, widths, strict=True)))


def _cell(value) -> str:
    return f"{value:.4g}" if isinstance(value, float) and math.isfinite(value) else str(value)


if __name__ == "__main__":
    main()
