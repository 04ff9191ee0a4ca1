"""The resolver (3) with objectives, damping, barriers and limits, on the reference tecsas arm.

Checks are against independent computations: the momentum-conserving integrator's motion measured by
finite differences, the objectives themselves, closed-form bounds of damped least squares, and
property-based sweeps (hypothesis) including constructed singular configurations.
"""

import functools
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize
from scipy.spatial.transform import Rotation

from ff_kinematics import (
    FreeFloatingRobot,
    TargetSatellite,
    integrate,
    joint_limit_gradient,
    joint_limit_objective,
    manipulability,
    manipulability_gradient,
    satellite_distance,
    satellite_distance_gradient,
    smallest_singular_value_gradient,
)
from ff_kinematics.fast_linalg import RANK_TOLERANCE
from ff_teleop import (
    SEVERITY,
    Resolver,
    ResolverConfig,
    Status,
    damping_factor,
    project_onto_half_spaces,
    redundant_joint_rates,
    tracking_gain,
)

BASE = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
SET1 = np.array([1.119, -1.421, -0.873, 2.307, 0.511, 2.714, -0.466])  # Figure 4, set 1
NO_OBJECTIVES = {"manipulability_gain": 0.0, "joint_limit_gain": 0.0, "distance_gain": 0.0}
TARGET_NEAR_BASE = np.array([2.12, 0.0, -1.2, 0.0, 0.0, 0.0, 1.0])  # 0.52 m from the chaser body at SET1


@pytest.fixture(scope="module")
def robot():
    return FreeFloatingRobot.reference("tecsas")


@pytest.fixture(scope="module")
def target():
    return TargetSatellite.reference()


@functools.cache
def _robot():
    return FreeFloatingRobot.reference("tecsas")


@functools.cache
def regular_configurations(count=6):
    """Random configurations away from singularities (m > 0.1) and from the position margins."""
    robot, rng, found = _robot(), np.random.default_rng(7), []
    while len(found) < count:
        q = rng.uniform(0.75 * robot.lower, 0.75 * robot.upper)
        if manipulability(robot.generalized_jacobian(q, BASE)) > 0.1:
            found.append(q)
    return tuple(found)


@functools.cache
def singular_configurations():
    """Singular by construction: σ_min of J* minimised to ~1e-15 from random starts, plus the straight
    arm (q = 0, rank 3) and an elbow-and-wrist-straight one (q4 = q6 = 0)."""
    robot, rng = _robot(), np.random.default_rng(11)
    bounds = list(zip(0.9 * robot.lower, 0.9 * robot.upper, strict=True))
    found = [np.zeros(robot.n), np.array([0.4, -0.6, 0.3, 0.0, -0.2, 0.0, 0.5])]
    for _ in range(4):
        start = rng.uniform(0.7 * robot.lower, 0.7 * robot.upper)
        result = minimize(
            lambda q: smallest_singular_value_gradient(robot, q, BASE),
            start,
            jac=True,
            method="L-BFGS-B",
            bounds=bounds,
        )
        found.append(result.x)
    return tuple(found)


def end_effector_twist_by_finite_differences(robot, q, base, rates, h=1e-3):
    """Tool twist (world axes) from the integrator's motion over ±h, central differences."""
    q_before, base_before = integrate(robot, q, base, rates, -h)
    q_after, base_after = integrate(robot, q, base, rates, h)
    before, after = robot.ee_pose(q_before, base_before), robot.ee_pose(q_after, base_after)
    rotation = Rotation.from_quat(after[3:]) * Rotation.from_quat(before[3:]).inv()
    return np.concatenate(((after[:3] - before[:3]) / (2 * h), rotation.as_rotvec() / (2 * h)))


def random_twist(rng, linear, angular):
    direction = rng.normal(size=6)
    return np.concatenate(
        (
            linear * direction[:3] / np.linalg.norm(direction[:3]),
            angular * direction[3:] / np.linalg.norm(direction[3:]),
        )
    )


# --------------------------------------------------------------------------- unconstrained motion
@pytest.mark.parametrize("objectives", [{}, NO_OBJECTIVES], ids=["objectives", "no-objectives"])
def test_unconstrained_twist_is_achieved(robot, objectives):
    rng = np.random.default_rng(1)
    resolver = Resolver(robot, ResolverConfig(**objectives))
    for q in regular_configurations():
        twist = random_twist(rng, 0.01, 0.01)
        result = resolver.resolve(q, BASE, twist)
        assert result.status == Status.NO_WARNING, result.text
        achieved = robot.generalized_jacobian(q, BASE) @ result.joint_rates
        assert np.linalg.norm(achieved - twist) <= 0.01 * np.linalg.norm(twist)
        # The arm's actual motion (integrator, momentum conserved) carries the commanded twist.
        measured = end_effector_twist_by_finite_differences(robot, q, BASE, result.joint_rates)
        assert np.linalg.norm(measured - twist) <= 0.01 * np.linalg.norm(twist)


def test_null_space_motion_leaves_the_end_effector_still(robot):
    resolver = Resolver(robot)
    moved = 0
    for q in regular_configurations():
        rates = resolver.resolve(q, BASE, np.zeros(6)).joint_rates
        speed = np.linalg.norm(rates)
        moved += speed > 1e-4
        # Same joint speed in a generic direction would move the tool by ~σ·speed ≥ 0.3·speed.
        measured = end_effector_twist_by_finite_differences(robot, q, BASE, rates)
        assert np.linalg.norm(measured) <= 1e-5 * speed + 1e-12
    assert moved >= len(regular_configurations()) // 2, "the objectives should move most configurations"


def test_objectives_change_the_joint_rates_but_not_the_twist(robot):
    rng = np.random.default_rng(2)
    with_objectives, without = Resolver(robot), Resolver(robot, ResolverConfig(**NO_OBJECTIVES))
    for q in regular_configurations():
        twist = random_twist(rng, 0.005, 0.005)
        a, b = with_objectives.resolve(q, BASE, twist), without.resolve(q, BASE, twist)
        assert a.status == b.status == Status.NO_WARNING
        jacobian = robot.generalized_jacobian(q, BASE)
        np.testing.assert_allclose(jacobian @ a.joint_rates, jacobian @ b.joint_rates, atol=1e-10)
        # b is the minimum-norm solution: anything else achieving the twist is longer.
        assert np.linalg.norm(b.joint_rates) <= np.linalg.norm(a.joint_rates) * (1 + 1e-12)


def _strong_null_space_start(robot, gradient_of, count=60):
    """Among random configurations, the one whose objective gradient has the largest null-space part."""
    rng, best, best_share = np.random.default_rng(5), None, -1.0
    for _ in range(count):
        q = rng.uniform(0.8 * robot.lower, 0.8 * robot.upper)
        jacobian = robot.generalized_jacobian(q, BASE)
        if manipulability(jacobian) < 0.03:
            continue
        gradient = gradient_of(q)
        null_part = gradient - np.linalg.pinv(jacobian) @ (jacobian @ gradient)
        share = np.linalg.norm(null_part) / np.linalg.norm(gradient)
        if share > best_share:
            best, best_share = q, share
    return best


@pytest.mark.parametrize("objective", ["manipulability", "joint_limit", "distance"])
def test_each_objective_improves_under_its_own_gain(robot, target, objective):
    """Zero command, one gain on: integrate 4 s and measure the objective itself."""
    measures = {
        "manipulability": lambda q, b: manipulability(robot.generalized_jacobian(q, b)),
        "joint_limit": lambda q, b: joint_limit_objective(q, robot.lower, robot.upper),
        "distance": lambda q, b: satellite_distance(robot, q, b, target, TARGET_NEAR_BASE),
    }
    gradients = {
        "manipulability": lambda q: manipulability_gradient(robot, q, BASE)[1],
        "joint_limit": lambda q: joint_limit_gradient(q, robot.lower, robot.upper)[1],
        "distance": lambda q: satellite_distance_gradient(robot, q, BASE, target, TARGET_NEAR_BASE)[1],
    }
    q = SET1.copy() if objective == "distance" else _strong_null_space_start(robot, gradients[objective])
    gains = {
        **NO_OBJECTIVES,
        f"{objective}_gain": ResolverConfig.__dataclass_fields__[f"{objective}_gain"].default,
    }
    resolver = Resolver(robot, ResolverConfig(**gains, min_target_distance=0.0), target)
    measure, base = measures[objective], BASE.copy()
    values = [measure(q, base)]
    for _ in range(40):
        result = resolver.resolve(q, base, np.zeros(6), TARGET_NEAR_BASE)
        q, base = integrate(robot, q, base, result.joint_rates, 0.1)
        values.append(measure(q, base))
    steps = np.diff(values)
    assert (steps > -1e-12).all(), f"{objective} decreased: {steps.min()}"
    assert values[-1] - values[0] > 1e-3 * abs(values[0]) + 1e-9, f"{objective}: {values[0]} -> {values[-1]}"


def test_null_space_share_keeps_strong_objectives_from_slowing_the_operator(robot):
    strong = {**NO_OBJECTIVES, "joint_limit_gain": 500.0}
    q = regular_configurations()[0]
    jacobian = robot.generalized_jacobian(q, BASE)
    capped = Resolver(robot, ResolverConfig(**strong))
    idle = capped.resolve(q, BASE, np.zeros(6)).joint_rates
    assert np.max(np.abs(idle) / capped.rate_limits) == pytest.approx(capped.config.null_space_share)
    # A command using under half the rate budget is executed in full beside the capped objective ...
    twist = jacobian @ np.ones(7)
    task_share = np.max(np.abs(redundant_joint_rates(jacobian, twist, np.zeros(7))[0]) / capped.rate_limits)
    twist *= 0.4 / task_share  # the task alone needs 40 % of the budget
    result = capped.resolve(q, BASE, twist)
    assert result.scale == 1.0
    np.testing.assert_allclose(jacobian @ result.joint_rates, twist, atol=1e-12)
    # ... whereas uncapped the objective eats the budget and the operator's twist is scaled down.
    uncapped = Resolver(robot, ResolverConfig(**strong, null_space_share=math.inf)).resolve(q, BASE, twist)
    assert uncapped.scale < 0.5


# ------------------------------------------------------------------------------------ rate limit
def test_rate_limit_scales_the_whole_solution_keeping_the_direction(robot):
    resolver = Resolver(robot)
    twist = np.array([0.3, -0.2, 0.1, 0.2, 0.1, -0.3])
    result = resolver.resolve(SET1, BASE, twist)
    assert result.status == Status.JOINT_RATE_SCALED and result.rate_ratio > 1.0
    assert result.scale == pytest.approx(1.0 / result.rate_ratio)
    assert np.max(np.abs(result.joint_rates) / resolver.rate_limits) == pytest.approx(1.0)
    achieved = robot.generalized_jacobian(SET1, BASE) @ result.joint_rates
    np.testing.assert_allclose(achieved, result.scale * twist, atol=1e-12)
    assert "scale" in result.text


def test_rate_limit_per_joint_applies_and_one_above_the_robot_limit_is_refused(robot):
    per_joint = (0.05, 0.08, 0.05, 0.08, 0.05, 0.08, 0.05)
    resolver = Resolver(robot, ResolverConfig(max_joint_rate=per_joint))
    np.testing.assert_allclose(resolver.rate_limits, per_joint)
    rates = resolver.resolve(SET1, BASE, np.full(6, 0.2)).joint_rates
    assert (np.abs(rates) <= resolver.rate_limits * (1 + 1e-12)).all()
    # Above the URDF's 5 deg/s (0.0873 rad/s): refused, naming the joints (issue 15 item 7).
    with pytest.raises(ValueError, match=r"above the robot's velocity limits .*'joint2', 'joint4', 'joint6'"):
        Resolver(robot, ResolverConfig(max_joint_rate=(0.05, 0.2, 0.05, 0.2, 0.05, 0.2, 0.05)))
    with pytest.raises(ValueError, match=r"max_joint_rate \[1000000000.0(, 1000000000.0){6}\] rad/s"):
        Resolver(robot, ResolverConfig(max_joint_rate=1e9))


def test_reaction_wheels_keep_their_own_rate_limit_and_the_twist_is_achieved():
    """tecsas_rw: three continuous wheel joints (no position limits) after the arm."""
    robot = FreeFloatingRobot.reference("tecsas_rw")
    resolver = Resolver(robot)
    arm = len(robot.arm_joint_names)
    np.testing.assert_allclose(resolver.rate_limits[:arm], math.radians(5.0))
    np.testing.assert_allclose(resolver.rate_limits[arm:], robot.velocity_limits[arm:])
    q = np.concatenate((SET1, [0.3, -2.0, 10.0]))
    twist = np.array([0.01, 0.0, 0.0, 0.0, 0.02, 0.0])
    result = resolver.resolve(q, BASE, twist)
    assert result.status == Status.NO_WARNING, result.text
    measured = end_effector_twist_by_finite_differences(robot, q, BASE, result.joint_rates)
    assert np.linalg.norm(measured - twist) <= 0.01 * np.linalg.norm(twist)


# ------------------------------------------------------------------------------ position margins
def test_joint_in_its_margin_is_locked_and_the_twist_kept_by_the_others(robot):
    config = ResolverConfig()
    q = SET1.copy()
    q[1] = robot.lower[1] + 0.5 * config.joint_margin  # joint2 inside its lower margin
    jacobian = robot.generalized_jacobian(q, BASE)
    twist = -0.02 * jacobian[:, 1]  # what joint2 moving down would do: the plain solution pushes it in
    plain, _ = redundant_joint_rates(jacobian, twist, np.zeros(7))
    assert plain[1] < 0.0
    result = Resolver(robot, config).resolve(q, BASE, twist)
    assert result.has(Status.JOINT_BOUND) and result.locked_joints == ("joint2",)
    assert result.joint_rates[1] == 0.0 and result.scale == 1.0
    assert np.linalg.norm(jacobian @ result.joint_rates - twist) <= 0.01 * np.linalg.norm(twist)
    # Halting the joint without re-solving (MoveIt Servo) bends the tool path instead.
    halted = plain.copy()
    halted[1] = 0.0
    assert np.linalg.norm(jacobian @ halted - twist) > 0.5 * np.linalg.norm(twist)


def _eq3_from_scratch(robot, target, config, q, base_pose, twist, target_pose, locked=()):
    """Eq. (3) with the objectives, the null-space share cap and the rate scale, computed from the
    library's objective functions, ∇m by central differences and numpy's pseudo-inverse: independent
    of the resolver's shortcuts (the Cholesky factor, ∇m's null-space part only, the reused state)."""
    free = np.ones(robot.n)
    free[list(locked)] = 0.0
    jacobian = robot.generalized_jacobian(q, base_pose) * free
    steps = np.eye(robot.n) * 1e-6
    m_gradient = (
        np.array(
            [
                manipulability(robot.generalized_jacobian(q + e, base_pose))
                - manipulability(robot.generalized_jacobian(q - e, base_pose))
                for e in steps
            ]
        )
        / 2e-6
    )
    _, limit_gradient = joint_limit_gradient(q, robot.lower, robot.upper)
    _, distance_gradient = satellite_distance_gradient(robot, q, base_pose, target, target_pose)
    phi = (
        config.joint_limit_gain * limit_gradient
        + config.manipulability_gain * m_gradient
        + config.distance_gain * distance_gradient
    ) * free
    inverse = np.linalg.pinv(jacobian)
    null = phi - inverse @ (jacobian @ phi)
    limits = Resolver(robot, config).rate_limits  # wheels keep their own (a test of its own checks it)
    share = np.abs(null / limits).max()
    if share > config.null_space_share:
        null *= config.null_space_share / share
    rates = inverse @ twist + null
    ratio = np.abs(rates / limits).max()
    return rates / max(ratio, 1.0)


@pytest.mark.parametrize("case", ["free", "locked"])
def test_rates_are_eq_3_computed_from_scratch(target, case):
    """The planner's resolver (pure pseudo-inverse, no barriers), which computes only ∇m's part in J's
    null space: the rates of the whole ∇m, also with a joint locked at its margin (on the arm with
    reaction wheels, where the locked task keeps a null space of three directions)."""
    robot = FreeFloatingRobot.reference("tecsas" if case == "free" else "tecsas_rw")
    config = ResolverConfig(
        inverse="pseudo_inverse",
        singularity_barrier=0.0,
        min_target_distance=0.0,
        joint_margin=0.0 if case == "free" else math.radians(5.0),
    )
    rng = np.random.default_rng(39)
    resolver = Resolver(robot, config, target)
    for _ in range(4):
        q = np.concatenate((SET1 + rng.normal(scale=0.05, size=7), rng.uniform(-3, 3, robot.n - 7)))
        twist = rng.normal(scale=0.01, size=6)
        locked = ()
        if case == "locked":  # joint2 inside its margin, the twist driving it further in
            q[1] = robot.lower[1] + 0.5 * config.joint_margin
            twist = -0.06 * robot.generalized_jacobian(q, BASE)[:, 1]
            locked = (1,)
        result = resolver.resolve(q, BASE, twist, TARGET_NEAR_BASE)
        active = tuple(robot.joint_names.index(name) for name in result.locked_joints)
        assert set(locked) <= set(active) and bool(active) == bool(locked)
        locked = active  # the active set is the resolver's; the rates for it are checked here
        expected = _eq3_from_scratch(robot, target, config, q, BASE, twist, TARGET_NEAR_BASE, locked)
        np.testing.assert_allclose(result.joint_rates, expected, rtol=0.0, atol=1e-8 * np.abs(expected).max())


def test_default_cycle_away_from_damping_and_barriers_is_eq_3_computed_from_scratch(target):
    """ff_teleop's and the planner's default cycle (damped inverse, both barriers on, the distance objective
    0.52 m from the target), where neither the damping nor a barrier acts: the rates of eq. (3) computed
    from scratch, in jog and in tracking (13) with a position error (the desired attitude the tool's own,
    so e is the position difference alone). Guards the cycle's shared computations (one Cholesky factor,
    ∇m's null-space part, the distance from coal's reused solvers) against the whole ∇m and numpy's pinv."""
    robot = FreeFloatingRobot.reference("tecsas")
    config = ResolverConfig()
    resolver = Resolver(robot, config, target)
    rng = np.random.default_rng(40)
    for _ in range(4):
        q = SET1 + rng.normal(scale=0.05, size=7)
        twist = rng.normal(scale=0.01, size=6)
        offset = rng.normal(scale=0.005, size=3)
        desired = robot.ee_pose(q, BASE) + np.concatenate((offset, np.zeros(4)))
        for result, commanded in (
            (resolver.resolve(q, BASE, twist, TARGET_NEAR_BASE), twist),
            (
                resolver.track(q, BASE, desired, twist, tracking_gain(2.0), TARGET_NEAR_BASE),
                twist + 2.0 * np.concatenate((offset, np.zeros(3))),
            ),
        ):
            assert result.damping == 0.0 and not result.locked_joints
            assert not result.has(Status.TOO_CLOSE_TO_TARGET) and not result.has(
                Status.DECELERATE_FOR_SINGULARITY
            )
            expected = _eq3_from_scratch(robot, target, config, q, BASE, commanded, TARGET_NEAR_BASE)
            np.testing.assert_allclose(
                result.joint_rates, expected, rtol=0.0, atol=1e-8 * np.abs(expected).max()
            )


def test_joints_never_go_further_into_their_margins_in_closed_loop(robot):
    """Drive the tool one way for 20 s: joints reach their margins, stop there and never pass."""
    dt = 0.1
    resolver = Resolver(robot)
    margin = resolver.config.joint_margin
    q, base = SET1.copy(), BASE.copy()
    twist = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.05])
    depth = np.zeros(robot.n)
    locked_seen = False
    for _ in range(200):
        result = resolver.resolve(q, base, twist)
        locked_seen |= result.has(Status.JOINT_BOUND)
        q, base = integrate(robot, q, base, result.joint_rates, dt)
        new_depth = np.maximum(q - resolver.margin_upper, resolver.margin_lower - q).clip(min=0.0)
        entering = depth == 0.0
        # Once inside, never deeper; entering, at most one step at the rate limit.
        assert (new_depth[~entering] <= depth[~entering] + 1e-12).all()
        assert (new_depth[entering] <= resolver.rate_limits[entering] * dt + 1e-12).all()
        assert (new_depth < margin).all()
        depth = new_depth
    assert locked_seen, "the scenario should reach a margin"


def test_joints_inside_all_their_upper_margins_never_move_further_up(robot):
    resolver = Resolver(robot)
    q = resolver.margin_upper + 0.01
    result = resolver.resolve(q, BASE, robot.generalized_jacobian(q, BASE) @ np.full(7, 0.05))
    assert result.has(Status.JOINT_BOUND)
    assert (result.joint_rates <= 0.0).all()


# ------------------------------------------------------------------------------- singularities
def test_damped_rates_stay_bounded_and_continuous_into_a_singularity(robot):
    """Along a straight joint-space path into a constructed singular configuration (m → 0)."""
    singular = singular_configurations()[2]
    _, _, right = np.linalg.svd(robot.generalized_jacobian(singular, BASE))
    start = singular + 0.3 * right[-1]
    config = ResolverConfig()
    left, _, _ = np.linalg.svd(robot.generalized_jacobian(singular, BASE))
    twist = 0.01 * left[:, -1]  # the direction lost at the singularity

    def rates_along(count, inverse):
        rates, lambdas, values = [], [], []
        for s in np.linspace(0.0, 1.0, count + 1):
            jacobian = robot.generalized_jacobian(start + s * (singular - start), BASE)
            m = manipulability(jacobian)
            damping = (
                damping_factor(m, config.damping_threshold, config.max_damping)
                if inverse == "damped"
                else 0.0
            )
            task, _ = redundant_joint_rates(jacobian, twist, np.zeros(7), damping)
            rates.append(task)
            lambdas.append(damping)
            values.append(m)
        return np.array(rates), np.array(lambdas), np.array(values)

    coarse, lambdas, values = rates_along(200, "damped")
    fine, _, _ = rates_along(800, "damped")
    assert values[-1] < 1e-6 and values[0] > config.damping_threshold / 10
    norms = np.linalg.norm(coarse, axis=1)
    # Closed-form bound of damped least squares: |J# v| ≤ |v| / (2λ) wherever λ > 0.
    damped = lambdas > 0
    assert (norms[damped] <= np.linalg.norm(twist) / (2 * lambdas[damped]) * (1 + 1e-9)).all()
    # Continuity: a 4x finer step gives a 4x smaller largest jump (a discontinuity would not shrink),
    # and the largest jump is a small part of the rates (no sharp turn where the damping starts).
    jump_coarse = np.linalg.norm(np.diff(coarse, axis=0), axis=1).max()
    jump_fine = np.linalg.norm(np.diff(fine, axis=0), axis=1).max()
    assert jump_fine <= 0.3 * jump_coarse
    assert jump_coarse <= 0.1 * norms.max()  # 0.3 with λ² = λ_max² (1 − (m/m₀)²)
    # The pure pseudo-inverse (2) blows up on the same path, as |v| / sigma_min (numpy's SVD pseudo-inverse,
    # a second method, agrees wherever J has full rank) ...
    pure, _, _ = rates_along(200, "pure")
    path = [
        robot.generalized_jacobian(start + s * (singular - start), BASE) for s in np.linspace(0.0, 1.0, 201)
    ]
    for jacobian, rates in zip(path[:-1], pure[:-1], strict=True):
        np.testing.assert_allclose(rates, np.linalg.pinv(jacobian) @ twist, rtol=1e-6, atol=1e-12)
    left_last, values_last, _ = np.linalg.svd(path[-2])
    assert np.linalg.norm(pure[-2]) >= abs(left_last[:, -1] @ twist) / values_last[-1] * (1 - 1e-9)
    assert np.linalg.norm(pure[-2]) > 30 * norms.max()
    # ... and at the singularity, where (2) does not exist, it is the minimum-norm least-squares solution
    # on every machine (singular values below RANK_TOLERANCE dropped), never an exception or a blow-up.
    expected = np.linalg.lstsq(path[-1], twist, rcond=RANK_TOLERANCE)[0]
    np.testing.assert_allclose(pure[-1], expected, atol=1e-9)
    assert np.linalg.norm(pure[-1]) < np.linalg.norm(pure[-2])


def straight_out_twist(robot, q, base, speed):
    """Tool velocity along the shoulder → tool line: outwards (> 0) stretches the arm straight."""
    shoulder = robot.frame_pose("link2", q, base)[:3]
    tool = robot.ee_pose(q, base)[:3]
    direction = (tool - shoulder) / np.linalg.norm(tool - shoulder)
    return np.concatenate((speed * direction, np.zeros(3)))


def stretch(robot, resolver, steps, dt=0.1):
    q, base, lowest, seen = np.array([0.3, -0.5, 0.2, 1.2, 0.1, 0.8, 0.0]), BASE.copy(), math.inf, set()
    for _ in range(steps):
        result = resolver.resolve(q, base, straight_out_twist(robot, q, base, 0.02))
        seen.update(s for s in Status if result.has(s))
        q, base = integrate(robot, q, base, result.joint_rates, dt)
        lowest = min(lowest, manipulability(robot.generalized_jacobian(q, base)))
    return lowest, seen


def test_singularity_barrier_stops_the_approach_but_only_that(robot):
    """Pushing the tool out to full stretch: with the barrier m stays above it, without it does not."""
    sharp = {"max_damping": 0.005}  # light damping approaches the singularity faster
    lowest, seen = stretch(robot, Resolver(robot, ResolverConfig(**sharp)), 400)
    barrier = ResolverConfig().singularity_barrier
    assert lowest >= 0.95 * barrier
    assert Status.DECELERATE_FOR_SINGULARITY in seen
    lowest_without, _ = stretch(robot, Resolver(robot, ResolverConfig(**sharp, singularity_barrier=0.0)), 400)
    assert lowest_without < 0.2 * barrier


@pytest.mark.parametrize("inverse", ["damped", "pseudo_inverse"])
def test_a_command_out_of_a_singularity_moves_the_arm_out(robot, inverse):
    """Arm almost straight (m below the barrier); command the tool back towards the shoulder."""
    q, base = np.array([0.3, -0.5, 0.2, 0.005, 0.1, 0.005, 0.0]), BASE.copy()
    start_m = manipulability(robot.generalized_jacobian(q, base))
    resolver = Resolver(robot, ResolverConfig(inverse=inverse))
    assert start_m < resolver.config.singularity_barrier
    start_tool = robot.ee_pose(q, base)[:3]
    inwards = -straight_out_twist(robot, q, base, 1.0)[:3]
    for _ in range(60):
        result = resolver.resolve(q, base, straight_out_twist(robot, q, base, -0.02))
        q, base = integrate(robot, q, base, result.joint_rates, 0.05)
    assert manipulability(robot.generalized_jacobian(q, base)) > 30 * start_m
    assert (robot.ee_pose(q, base)[:3] - start_tool) @ inwards > 0.01  # it went where it was told


def test_pure_pseudo_inverse_at_an_exact_singularity_halts_without_nan(robot):
    resolver = Resolver(robot, ResolverConfig(inverse="pseudo_inverse"))
    result = resolver.resolve(np.zeros(7), BASE, np.array([0.0, 0.01, 0.0, 0.0, 0.0, 0.0]))
    assert np.isfinite(result.joint_rates).all()
    assert (np.abs(result.joint_rates) <= resolver.rate_limits * (1 + 1e-12)).all()
    # Whether a Cholesky of this exactly singular J J^T succeeds depends on the CPU's rounding; the halt does not.
    assert result.has(Status.HALT_FOR_SINGULARITY) and not result.joint_rates.any()


def test_several_conditions_report_the_most_severe(robot):
    q = np.array([0.3, -0.5, 0.2, 0.02, 0.1, 0.02, 0.0])
    result = Resolver(robot).resolve(q, BASE, np.array([0.0, 0.0, 0.05, 0.0, 0.1, 0.0]))
    applied = [s for s in Status if result.has(s)]
    assert Status.DECELERATE_FOR_SINGULARITY in applied and Status.JOINT_RATE_SCALED in applied
    assert result.status == next(s for s in SEVERITY if s in applied)
    assert result.damping > 0 and "damping" in result.text


def test_node_conditions_join_the_cycle_status(robot):
    result = Resolver(robot).resolve(SET1, BASE, np.array([0.3, 0.0, 0.0, 0.0, 0.0, 0.0]))
    assert result.status == Status.JOINT_RATE_SCALED
    result.add(Status.COMMAND_STALE, "no command for 0.15 s")
    assert result.status == Status.COMMAND_STALE and result.has(Status.JOINT_RATE_SCALED)
    assert "no command for 0.15 s" in result.text and "scaled" in result.text
    paused = Resolver(robot).at_rest(Status.PAUSED)
    assert paused.status == Status.PAUSED and not paused.joint_rates.any()


# ---------------------------------------------------------------------------- distance barrier
def test_distance_barrier_keeps_the_chaser_off_the_target(robot, target):
    """Joint motion that brings the chaser body closer, commanded through its tool twist."""

    def run(config):
        q, base, lowest, seen = SET1.copy(), BASE.copy(), math.inf, set()
        resolver = Resolver(robot, config, target)
        for _ in range(100):
            _, gradient = satellite_distance_gradient(robot, q, base, target, TARGET_NEAR_BASE)
            twist = robot.generalized_jacobian(q, base) @ (-0.08 * gradient / np.abs(gradient).max())
            result = resolver.resolve(q, base, twist, TARGET_NEAR_BASE)
            seen.update(s for s in Status if result.has(s))
            q, base = integrate(robot, q, base, result.joint_rates, 0.1)
            lowest = min(lowest, satellite_distance(robot, q, base, target, TARGET_NEAR_BASE))
        return lowest, seen

    lowest, seen = run(ResolverConfig(**NO_OBJECTIVES))
    assert lowest >= 0.5 - 1e-3 and Status.TOO_CLOSE_TO_TARGET in seen
    lowest_without, _ = run(ResolverConfig(**NO_OBJECTIVES, min_target_distance=0.0))
    assert lowest_without < 0.49


def test_a_failed_distance_evaluation_leaves_the_distance_out_of_that_cycle(robot, target, monkeypatch):
    """What coal's GJK returned once here (-DBL_MAX, NaN witness points): no NaN reaches the rates."""
    import ff_teleop.resolver

    monkeypatch.setattr(
        ff_teleop.resolver,
        "distance_gradient_at",
        lambda *_: (-1.7976931348623157e308, np.full(7, np.nan)),
    )
    result = Resolver(robot, target=target).resolve(SET1, BASE, np.full(6, 0.005), TARGET_NEAR_BASE)
    assert result.status != Status.INVALID_COMMAND and np.isfinite(result.joint_rates).all()
    assert result.min_distance == math.inf and "distance" in result.detail
    assert result.joint_rates.any()


def test_half_space_projection_is_the_closest_feasible_point():
    rng = np.random.default_rng(3)
    for _ in range(200):
        x = rng.normal(size=7)
        normals = [rng.normal(size=7) for _ in range(2)]
        bounds = [-abs(rng.normal()) * 0.3, -abs(rng.normal()) * 0.3]
        projected, _ = project_onto_half_spaces(x, normals, bounds)
        assert all(n @ projected >= b - 1e-9 for n, b in zip(normals, bounds, strict=True))
        assert np.linalg.norm(projected) <= np.linalg.norm(x) + 1e-12
        # Independent: scipy's SLSQP on the same convex problem.
        reference = minimize(
            lambda y, x=x: 0.5 * np.sum((y - x) ** 2),
            np.zeros(7),
            jac=lambda y, x=x: y - x,
            constraints=[
                {"type": "ineq", "fun": lambda y, n=n, b=b: n @ y - b}
                for n, b in zip(normals, bounds, strict=True)
            ],
            method="SLSQP",
            options={"ftol": 1e-14, "maxiter": 200},
        ).x
        np.testing.assert_allclose(projected, reference, atol=1e-6)


# ------------------------------------------------------------------------------------ bad input
@pytest.mark.parametrize("where", ["q", "base_pose", "twist", "target_pose"])
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_input_gives_zero_rates_and_invalid(robot, target, where, bad):
    inputs = {
        "q": SET1.copy(),
        "base_pose": BASE.copy(),
        "twist": np.full(6, 0.01),
        "target_pose": TARGET_NEAR_BASE.copy(),
    }
    inputs[where][2] = bad
    result = Resolver(robot, target=target).resolve(
        inputs["q"], inputs["base_pose"], inputs["twist"], inputs["target_pose"]
    )
    assert result.status == Status.INVALID_COMMAND and where in result.detail
    assert not result.joint_rates.any() and np.isfinite(result.joint_rates).all()


def test_non_unit_quaternion_is_invalid(robot):
    result = Resolver(robot).resolve(SET1, [0, 0, 0, 0, 0, 0, 1.1], np.zeros(6))
    assert result.status == Status.INVALID_COMMAND and "norm" in result.text


@pytest.mark.parametrize(
    "arguments", [(np.zeros(6), BASE, np.zeros(6)), (SET1, BASE[:6], np.zeros(6)), (SET1, BASE, np.zeros(7))]
)
def test_wrong_shapes_raise(robot, arguments):
    with pytest.raises(ValueError, match="shape"):
        Resolver(robot).resolve(*arguments)


@pytest.mark.parametrize(
    "parameters",
    [
        {"inverse": "svd"},
        {"manipulability_gain": -1.0},
        {"joint_limit_gain": math.nan},
        {"max_joint_rate": 0.0},
        {"damping_threshold": 0.0},
        {"max_damping": -0.1},
        {"singularity_barrier": 0.05},  # not below damping_threshold
        {"null_space_share": 0.0},
        {"barrier_rate": math.inf},
    ],
)
def test_invalid_configuration_is_rejected(parameters):
    with pytest.raises(ValueError, match=next(iter(parameters))):
        ResolverConfig(**parameters)


def test_configuration_from_parameters_and_per_robot_checks(robot):
    assert ResolverConfig.from_mapping({"inverse": "pseudo_inverse"}).inverse == "pseudo_inverse"
    with pytest.raises(ValueError, match="unknown resolver parameters"):
        ResolverConfig.from_mapping({"gain": 1.0})
    with pytest.raises(ValueError, match="joint_margin"):
        Resolver(robot, ResolverConfig(joint_margin=2.5))
    with pytest.raises(ValueError, match="max_joint_rate"):
        Resolver(robot, ResolverConfig(max_joint_rate=(0.1, 0.1)))


# ------------------------------------------------------------------------- property-based sweeps
def _unit_quaternion(values):
    quaternion = np.array(values)
    return quaternion / np.linalg.norm(quaternion)


configurations = st.one_of(
    # anywhere in the range, margins included
    st.lists(st.floats(-1.0, 1.0), min_size=7, max_size=7).map(lambda u: np.array(u) * _robot().upper),
    # at or near a constructed singular configuration
    st.tuples(
        st.integers(0, 5),
        st.floats(-14.0, -1.0),
        st.lists(st.floats(-1.0, 1.0), min_size=7, max_size=7),
    ).map(
        lambda t: np.clip(
            singular_configurations()[t[0]] + 10.0 ** t[1] * np.array(t[2]), _robot().lower, _robot().upper
        )
    ),
)
twists = st.tuples(st.floats(-5.0, 0.0), st.lists(st.floats(-1.0, 1.0), min_size=6, max_size=6)).map(
    lambda t: 10.0 ** t[0] * np.array(t[1])
)
base_poses = (
    st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4)
    .filter(lambda v: np.linalg.norm(v) > 0.1)
    .map(lambda v: np.concatenate(([0.1, -0.2, 0.3], _unit_quaternion(v))))
)
configs = st.builds(
    ResolverConfig,
    inverse=st.sampled_from(["damped", "pseudo_inverse"]),
    manipulability_gain=st.sampled_from([0.0, 0.5, 50.0]),
    joint_limit_gain=st.sampled_from([0.0, 5.0, 500.0]),
    distance_gain=st.sampled_from([0.0, 2.0]),
)


@functools.cache
def _resolver(config):
    return Resolver(_robot(), config, TargetSatellite.reference())


@settings(
    max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much]
)
@given(q=configurations, base=base_poses, twist=twists, config=configs, with_target=st.booleans())
def test_property_limits_margins_and_finiteness(q, base, twist, config, with_target):
    resolver = _resolver(config)
    target_pose = TARGET_NEAR_BASE if with_target else None
    result = resolver.resolve(q, base, twist, target_pose)
    rates = result.joint_rates
    assert np.isfinite(rates).all()
    assert all(
        math.isfinite(v) for v in (result.manipulability, result.scale, result.rate_ratio, result.damping)
    )
    assert not math.isnan(result.min_distance)
    assert (np.abs(rates) <= resolver.rate_limits * (1 + 1e-12)).all()
    # Inside a margin a joint only moves out: one step of any length goes no deeper.
    assert (rates[q > resolver.margin_upper] <= 0.0).all()
    assert (rates[q < resolver.margin_lower] >= 0.0).all()
    assert result.status in Status and isinstance(result.text, str)


@settings(
    max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much]
)
@given(
    q=configurations,
    offset=twists,
    desired_twist=twists,
    gain=st.floats(0.01, 100.0),
    inverse=st.sampled_from(["damped", "pseudo_inverse"]),
)
def test_property_tracking_keeps_limits_and_finiteness(q, offset, desired_twist, gain, inverse):
    """(13) + (3) from any configuration towards a desired pose up to ~1 m / 1 rad away."""
    robot = _robot()
    resolver = _resolver(ResolverConfig(inverse=inverse))
    actual = robot.ee_pose(q, BASE)
    desired = np.concatenate(
        (
            actual[:3] + offset[:3],
            (Rotation.from_rotvec(offset[3:]) * Rotation.from_quat(actual[3:])).as_quat(),
        )
    )
    result = resolver.track(q, BASE, desired, desired_twist, tracking_gain(gain))
    assert np.isfinite(result.joint_rates).all()
    assert (np.abs(result.joint_rates) <= resolver.rate_limits * (1 + 1e-12)).all()
    assert math.isfinite(result.position_error) and math.isfinite(result.orientation_error)
    assert (result.joint_rates[q > resolver.margin_upper] <= 0.0).all()
    assert (result.joint_rates[q < resolver.margin_lower] >= 0.0).all()
