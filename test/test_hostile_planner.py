"""Hostile requests to planner_node (issue 15 item 1), from this process to the node in its own: the
issue's cases and generated ones on the service and the action. Every case is answered within
ANSWER_BOUND with ``success=false`` and a reason naming the field or the bound, the node's memory (with
its workers) stays within MEMORY_BOUND of where it started, and a good request is served after it. A
running goal is cancelled within CANCEL_BOUND and SIGTERM ends a node running a goal within STOP_BOUND.

The bounds themselves are checked without ROS too: any request the node accepts costs at most
MAX_REQUEST_STEPS simulated steps, counted here independently of ``request_cost`` (steps of the arc cap
times every simulation the starts and the screening may run)."""

import dataclasses
import math
import signal
import time

import numpy as np
import pytest
import rclpy
from action_msgs.msg import GoalStatus
from hypothesis import given
from hypothesis import strategies as st
from rclpy.action import ActionClient

from ff_kinematics.parameters import spec as parameter_spec
from ff_msgs.action import Optimize
from ff_msgs.srv import OptimizeInitialConfiguration
from ff_planner.nodes.planner_node import _SCALAR_FIELDS as _SCALARS  # every field the node maps
from ff_planner.nodes.planner_node import _VECTOR_FIELDS, problem_and_settings
from ff_planner.optimize import MAX_REQUEST_STEPS, METHODS, OptimizerSettings
from ff_planner.problem import FIGURE_4_SETS, TARGET_INERTIA_BOUNDS, PlanningProblem
from hostile import generated, one_line_refusal, tree_rss
from ros_helpers import NodeProcess, spin_until

SERVICE = "/ff_planner/optimize_initial_configuration"
ACTION = "/ff_planner/optimize"
FEASIBLE = [1.6717, -1.7119, -1.0112, 1.0933, 2.7623, -0.4261, 1.8256]
NODE_PARAMS = {"dt": 0.5, "max_iterations": 2, "sample_starts": 0, "workers": 2}
ANSWER_BOUND = 5.0  # s: a refusal is checked before any work (it takes milliseconds)
CANCEL_BOUND = 5.0  # s: a running simulation polls its cancel every 128 steps
STOP_BOUND = 10.0  # s
MEMORY_BOUND = 200e6  # bytes of growth of the node and its workers over every case

# The issue's cases: each made the node compute without bound (or allocate gigabytes) before.
ISSUE_CASES = [
    {"dt": [1e-6]},
    {"dt": [1e-9]},
    {"max_arc_deg": [1e9]},
    {"spin_rate": [1e-9]},
    {"sample_starts": [100_000]},
    {"sample_starts": [1_000_000]},
    {"initial_guesses": FEASIBLE * 1000},
    {"method": "COBYLA", "max_iterations": 2**32 - 1},
    {"method": "Nelder-Mead", "max_iterations": 2**32 - 1},
    {"method": "COBYQA", "max_iterations": 2**32 - 1},
    {"max_iterations": 2**32 - 1},
    # issue 23: answered wrongly rather than refused before
    {"target_inertia": [1e300, 0, 0, 0, 1e300, 0, 0, 0, 1e300]},  # success, 2 deg "arc_cap"
    {
        "target_inertia": [1e300, 0, 0, 0, 2e300, 0, 0, 0, 2.5e300],
        "initial_angular_velocity": [0.01, 0.02, 0.07],
    },
    {"initial_angular_velocity": [1e-300, 0.0, 0.0]},  # a target at rest before
    {"spin_rate": [0.05], "initial_angular_velocity": [0.0, 0.0, 0.07]},  # spin_rate ignored before
    {"spin_axis": [1e308, 1e308, 1e308]},  # normalised to (0, 0, 0) before
]

# Every vector field the node maps, with its size for the reference robot (joint limits: one per joint).
_VECTORS = {name: 7 if size is None else size for name, size in _VECTOR_FIELDS.items()}
_HOSTILE_FLOATS = [math.nan, math.inf, -math.inf, 1e300, -1e300, 1e-300, -1e-300, 0.0, -1.0, 1e9, -1e9]


def _refused_value(name: str, value: float) -> bool:
    """Whether ``value`` in field ``name`` lies outside its domain by the field's documented bounds (read
    from the dataclass field here; the node must refuse it)."""
    if not math.isfinite(value):
        return True
    field = next(f for f in dataclasses.fields(PlanningProblem) if f.name == name)
    spec = parameter_spec(field)
    low = -math.inf if spec.minimum is None else spec.minimum
    high = math.inf if spec.maximum is None else spec.maximum
    return not low <= value <= high or (spec.exclusive_minimum and value == low)


@st.composite
def bad_inertias(draw) -> list[float]:
    """A diagonal target inertia that breaks a rule by construction: a moment outside
    TARGET_INERTIA_BOUNDS, a moment <= 0, or I3 > I1 + I2."""
    low, high = TARGET_INERTIA_BOUNDS
    rule = draw(st.sampled_from(["too large", "too small", "not positive", "triangle"]))
    moments = [draw(st.floats(10.0, 1000.0)) for _ in range(3)]
    if rule == "too large":
        moments = [m * high * draw(st.sampled_from([10.0, 1e10, 1e100, 1e200, 1e290])) for m in moments]
    elif rule == "too small":
        moments = [m * low * draw(st.sampled_from([1e-9, 1e-100, 1e-300])) for m in moments]
    elif rule == "not positive":
        moments[draw(st.integers(0, 2))] = draw(st.sampled_from([0.0, -1.0, -1e300]))
    else:
        moments[2] = (moments[0] + moments[1]) * draw(st.sampled_from([1.01, 2.0, 1e6]))
    return [moments[0], 0.0, 0.0, 0.0, moments[1], 0.0, 0.0, 0.0, moments[2]]


@st.composite
def hostile_fields(draw) -> dict:
    """One request made hostile in one field (the rest as a cheap good request): a non-finite, huge,
    tiny or negative scalar, a vector of the wrong size or with a non-finite entry, a wrong method, bad
    guesses."""
    kind = draw(
        st.sampled_from(["scalar", "vector_size", "vector_value", "method", "guesses", "samples", "inertia"])
    )
    if kind == "inertia":
        return {"target_inertia": draw(bad_inertias())}
    if kind == "scalar":
        name = draw(st.sampled_from(_SCALARS))
        value = draw(st.sampled_from(_HOSTILE_FLOATS).filter(lambda v: _refused_value(name, v)))
        return {name: [value]}
    if kind == "vector_size":
        name = draw(st.sampled_from(sorted(_VECTORS)))
        size = draw(st.integers(1, 64).filter(lambda n: n != _VECTORS[name]))
        return {name: [0.1] * size}
    if kind == "vector_value":
        name = draw(st.sampled_from(sorted(_VECTORS)))
        values = [0.0] * _VECTORS[name]
        values[draw(st.integers(0, _VECTORS[name] - 1))] = draw(
            st.sampled_from([math.nan, math.inf, -math.inf])
        )
        return {name: values}
    if kind == "method":
        return {
            "method": draw(
                st.text(min_size=1, max_size=40).filter(lambda m: "\x00" not in m and m not in METHODS)
            )
        }
    if kind == "guesses":
        count = draw(st.integers(1, 20))
        values = FEASIBLE * count + [0.1] * draw(st.integers(1, 6))  # not a multiple of 7
        return {"initial_guesses": values}
    return {"sample_starts": [draw(st.sampled_from([-1, 65, 2**31 - 1, -(2**31)]))]}


@pytest.fixture(scope="module")
def planner():
    arguments = [item for name, value in NODE_PARAMS.items() for item in ("-p", f"{name}:={value}")]
    process = NodeProcess.ros_node("ff_planner", "planner_node", *arguments)
    process.wait_for_line("ready", timeout=60.0)
    rclpy.init()
    node = rclpy.create_node("hostile_planner_client")
    service = node.create_client(OptimizeInitialConfiguration, SERVICE)
    action = ActionClient(node, Optimize, ACTION)
    spin_until(node, service.service_is_ready, what=SERVICE)
    spin_until(node, action.server_is_ready, what=ACTION)
    state = {"node": node, "service": service, "action": action, "process": process}
    state["rss0"] = tree_rss(process.process.pid)
    yield state
    action.destroy()
    node.destroy_node()
    rclpy.shutdown()
    assert process.stop() == 0, "".join(process.lines)


def good(message, max_arc=5.0):
    """A cheap request that must succeed: one feasible guess, a short arc, one iteration."""
    message.skip_figure4_sets = True
    message.initial_guesses = [float(v) for v in FEASIBLE]
    message.max_arc_deg = [max_arc]
    message.max_iterations = 1
    return message


def call(state, request, timeout):
    future = state["service"].call_async(request)
    spin_until(state["node"], future.done, timeout, "the planner's response")
    return future.result()


def assert_refused_then_serving(state, fields: dict) -> None:
    request = good(OptimizeInitialConfiguration.Request())
    for name, value in fields.items():
        setattr(request, name, value)
    began = time.monotonic()
    response = call(state, request, ANSWER_BOUND)
    assert time.monotonic() - began < ANSWER_BOUND
    assert not response.success, f"{fields} accepted"
    assert response.message.startswith("invalid request: ") and len(response.message) > 30, response.message
    assert len(response.message) < 1000, "the reason echoes the input"
    assert state["process"].process.poll() is None
    assert tree_rss(state["process"].process.pid) - state["rss0"] < MEMORY_BOUND
    answer = call(state, good(OptimizeInitialConfiguration.Request()), 60.0)
    assert answer.success, answer.message
    assert all(math.isfinite(v) for v in [*answer.joint_positions, *answer.base_pose, answer.arc_deg])


@pytest.mark.parametrize(
    "fields", ISSUE_CASES, ids=lambda f: ",".join(f"{k}={str(v)[:12]}" for k, v in f.items())
)
def test_the_issues_requests_are_refused_at_once_with_their_bound(planner, fields):
    assert_refused_then_serving(planner, fields)


@generated(quick=25, exhaustive=400)
@given(fields=hostile_fields())
def test_generated_hostile_requests_are_refused_at_once(planner, fields):
    assert_refused_then_serving(planner, fields)


def test_hostile_goals_are_refused_and_a_running_goal_cancels_at_once(planner):
    node, action = planner["node"], planner["action"]
    for fields in ({"dt": [1e-9]}, {"sample_starts": [1_000_000]}, {"spin_axis": [math.nan, 0.0, 1.0]}):
        goal = good(Optimize.Goal())
        for name, value in fields.items():
            setattr(goal, name, value)
        began = time.monotonic()
        sent = action.send_goal_async(goal)
        spin_until(node, sent.done, ANSWER_BOUND, "goal acceptance")
        result = sent.result().get_result_async()
        spin_until(node, result.done, ANSWER_BOUND, "the refused goal's result")
        assert time.monotonic() - began < ANSWER_BOUND
        assert not result.result().result.success and "invalid request" in result.result().result.message
    # A costly goal within the bounds (the default problem at the finest dt the bound allows) cancels.
    goal = Optimize.Goal(dt=[0.1], max_iterations=5)
    began = time.monotonic()
    sent = action.send_goal_async(goal)
    spin_until(node, sent.done, ANSWER_BOUND, "goal acceptance")
    handle = sent.result()
    assert handle.accepted
    spin_until(
        node, lambda: False if time.monotonic() - began < 1.0 else True, 2.0, "1 s of the goal running"
    )
    cancel = handle.cancel_goal_async()
    cancelled_at = time.monotonic()
    result = handle.get_result_async()
    spin_until(node, result.done, CANCEL_BOUND, "the cancelled goal's result")
    assert time.monotonic() - cancelled_at < CANCEL_BOUND
    assert cancel.done() and result.result().status == GoalStatus.STATUS_CANCELED


def test_sigterm_ends_a_node_running_a_costly_goal_promptly():
    process = NodeProcess.ros_node(
        "ff_planner", "planner_node", "-p", "workers:=2", "-r", "__ns:=/hostile_stop"
    )
    process.wait_for_line("ready", timeout=60.0)
    node = rclpy.create_node("hostile_planner_stopper") if rclpy.ok() else None
    own_context = node is None
    if own_context:
        rclpy.init()
        node = rclpy.create_node("hostile_planner_stopper")
    try:
        client = node.create_client(
            OptimizeInitialConfiguration, "/hostile_stop/ff_planner/optimize_initial_configuration"
        )
        spin_until(node, client.service_is_ready, what="the second planner")
        client.call_async(OptimizeInitialConfiguration.Request(dt=[0.1], max_iterations=5))
        began = time.monotonic()
        spin_until(node, lambda: time.monotonic() - began > 1.0, 2.0, "1 s of the request running")
        began = time.monotonic()
        code = process.stop(signal.SIGTERM, timeout=STOP_BOUND)
        assert time.monotonic() - began < STOP_BOUND
        assert code == 0, "".join(process.lines)
    finally:
        node.destroy_node()
        if own_context:
            rclpy.shutdown()


# ------------------------------------------------------------------------------ without ROS
_BASE_PROBLEM = PlanningProblem(dt=0.5)
_ANY_FLOAT = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(min_value=1e-12, max_value=1e4),
    st.sampled_from(_HOSTILE_FLOATS),
)


@generated(quick=150, exhaustive=5000)
@given(
    scalars=st.dictionaries(st.sampled_from(_SCALARS), _ANY_FLOAT, max_size=4),
    sample_starts=st.one_of(st.none(), st.integers(-(2**31), 2**31 - 1), st.integers(0, 80)),
    guesses=st.integers(0, 80),
    iterations=st.one_of(st.integers(0, 2**32 - 1), st.integers(0, 600)),
    method=st.sampled_from(["", *METHODS]),
    skip=st.booleans(),
)
def test_every_accepted_request_costs_at_most_the_bound(
    scalars, sample_starts, guesses, iterations, method, skip
):
    """Either a ValueError (at once, no allocation of the request's size), or a request whose worst case,
    counted here, is within MAX_REQUEST_STEPS."""
    request = OptimizeInitialConfiguration.Request(
        skip_figure4_sets=skip, method=method, max_iterations=iterations, initial_guesses=FEASIBLE * guesses
    )
    for name, value in scalars.items():
        setattr(request, name, [value])
    if sample_starts is not None:
        request.sample_starts = [sample_starts]
    began = time.perf_counter()
    try:
        problem, settings = problem_and_settings(request, _BASE_PROBLEM, OptimizerSettings())
    except ValueError as error:
        assert str(error)
        assert time.perf_counter() - began < 0.5
        return
    # t = 0 and N steps with N dt >= the duration (to rounding: a duration within 1e-9 dt of N dt is N dt)
    steps_per_simulation = max(0, math.ceil(problem.duration / problem.dt - 1e-9)) + 1
    joints = 7
    per_start = 2 * settings.max_iterations * (joints + 2) + 2
    starts = (
        (len(FIGURE_4_SETS) if settings.figure4_sets else 0)
        + len(settings.initial_guesses)
        + settings.sample_starts
    )
    screened = (
        2 ** math.ceil(math.log2(max(2, settings.sample_starts * settings.screening_factor)))
        if settings.sample_starts
        else 0
    )
    assert (starts * per_start + screened) * steps_per_simulation <= MAX_REQUEST_STEPS * 1.01


@pytest.mark.parametrize("rate", [1e-9, 1e-150])
def test_a_slow_tumble_is_refused_before_its_motion_is_integrated(rate):
    """A tumble's duration is its integrated motion: bounded from |L| / I_max first (else 1e-9 rad/s
    would integrate for days)."""
    began = time.perf_counter()
    with pytest.raises(ValueError, match="at most 50000"):
        PlanningProblem(dt=0.5, initial_angular_velocity=(rate, 0.0, rate))
    assert time.perf_counter() - began < 0.5


# ------------------------------------------------- issue 23: answers that must be true, or refusals
@generated(quick=60, exhaustive=2000)
@given(
    moments=st.lists(
        st.one_of(st.floats(1e-300, 1e300), st.floats(1e-7, 1e10), st.sampled_from([0.0, -1.0])),
        min_size=3,
        max_size=3,
    )
)
def test_a_target_inertia_is_accepted_only_within_the_bounds_and_rules(moments):
    """Diagonal inertias (their moments known without a solver): accepted iff every moment lies within
    TARGET_INERTIA_BOUNDS and each is at most the sum of the other two."""
    low, high = TARGET_INERTIA_BOUNDS
    a, b, c = moments
    valid = all(low <= m <= high for m in moments) and all(
        x <= y + z + 1e-9 * max(moments) for x, y, z in ((a, b, c), (b, c, a), (c, a, b))
    )
    inertia = (a, 0.0, 0.0, 0.0, b, 0.0, 0.0, 0.0, c)
    for velocity in (None, (0.01, 0.02, 0.07)):
        try:
            PlanningProblem(
                dt=0.5, target_inertia=inertia, initial_angular_velocity=velocity, max_arc_deg=5.0
            )
        except ValueError as error:
            assert not valid or "at most 50000" in str(error), (moments, error)
            continue
        assert valid, f"{moments} accepted"


def euler_arc_time(inertia: np.ndarray, omega0: np.ndarray, arc: float) -> float:
    """The time (s) a torque-free body starting at body rate omega0 takes to turn through ``arc`` rad
    (the integral of |w| dt), from Euler's equations I w' = (I w) x w integrated here by scipy (RK45,
    tight tolerances), independently of ff_kinematics' Lie-group integrator."""
    from scipy.integrate import solve_ivp

    inverse = np.linalg.inv(inertia)

    def rates(_, y):
        w = y[:3]
        return [*(inverse @ np.cross(inertia @ w, w)), float(np.linalg.norm(w))]

    reached = lambda _, y: y[3] - arc  # noqa: E731
    reached.terminal = True
    solution = solve_ivp(rates, (0.0, 1e5), [*omega0, 0.0], events=reached, rtol=1e-10, atol=1e-12)
    return float(solution.t_events[0][0])


@pytest.mark.parametrize(
    "moments,omega",
    [((1200.0, 1500.0, 2000.0), (0.02, 0.05, 0.07)), ((800.0, 800.0, 1500.0), (0.05, 0.0, 0.05))],
    ids=["asymmetric", "axisymmetric"],
)
def test_a_tumbles_arc_cap_time_matches_an_independent_euler_integration(moments, omega):
    from ff_planner.cost import TargetMotion

    problem = PlanningProblem(
        dt=0.05,
        target_inertia=tuple(np.diag(moments).ravel()),
        initial_angular_velocity=omega,
        max_arc_deg=90.0,
    )
    expected = euler_arc_time(np.diag(moments), np.array(omega), math.radians(90.0))
    motion = TargetMotion.of(problem)
    # the turned angle is linear between steps of 0.05 s: |w| changes by < 1e-3 of itself per step here
    assert motion.duration == pytest.approx(expected, rel=1e-3)
    assert math.degrees(motion.turned[-1]) >= 90.0


@pytest.mark.parametrize(
    "fields",
    [
        {"max_arc_deg": 10.0},
        {"max_arc_deg": 10.0, "initial_angular_velocity": (0.01, 0.02, 0.07)},
        {"max_arc_deg": 3.0, "spin_rate": 0.0},
        {
            "max_arc_deg": 2.0,
            "target_inertia": (1200.0, 0, 0, 0, 1500.0, 0, 0, 0, 2000.0),
            "initial_angular_velocity": (0.0, 0.05, 0.05),
        },
    ],
    ids=["spin", "tumble", "rest", "tilted tumble"],
)
def test_a_stop_reason_never_contradicts_the_arc(fields):
    """arc_cap exactly when the arc reached max_arc_deg; any other reason with an arc below it."""
    from ff_planner.cost import StopReason, TrackingCost

    problem = PlanningProblem(dt=0.25, **fields)
    cost = TrackingCost(problem)
    for q0 in (FEASIBLE, *FIGURE_4_SETS[:2]):
        result = cost.evaluate(q0)
        cap = problem.max_arc_deg
        assert result.arc_deg <= cap * (1 + 1e-9)
        if result.stop_reason is StopReason.ARC_CAP:
            assert result.arc_deg == pytest.approx(cap, rel=1e-9), result
        else:
            assert result.arc_deg < cap * (1 + 1e-9), result


@pytest.mark.parametrize("velocity", [(1e-300, 0.0, 0.0), (0.0, 5e-324, 0.0), (1e-200, 1e-200, 0.0)])
def test_a_vanishing_angular_velocity_is_a_tumble_too_slow_not_a_target_at_rest(velocity):
    """Its magnitude (math.hypot: no underflow to 0) makes it a tumble, which the steps bound refuses;
    before, w*w underflowed and the target silently stood still."""
    with pytest.raises(ValueError, match="at most 50000"):
        PlanningProblem(dt=0.5, initial_angular_velocity=velocity)


def test_spin_rate_and_an_angular_velocity_together_are_refused():
    with pytest.raises(ValueError, match="contradict"):
        PlanningProblem(dt=0.5, spin_rate=0.05, initial_angular_velocity=(0.0, 0.0, 0.07))
    request = OptimizeInitialConfiguration.Request(
        spin_rate=[0.07], initial_angular_velocity=[0.0, 0.0, 0.07]
    )
    with pytest.raises(ValueError, match="give one of them"):
        problem_and_settings(request, _BASE_PROBLEM, OptimizerSettings())
    # a tumble replacing a tumble takes its own magnitude (the old rate was derived, not given)
    tumble = _BASE_PROBLEM.replace(initial_angular_velocity=(0.0, 0.0, 0.07))
    assert tumble.replace(initial_angular_velocity=(0.0, 0.03, 0.04)).spin_rate == pytest.approx(0.05)


@generated(quick=60, exhaustive=2000)
@given(
    axis=st.lists(
        st.one_of(st.floats(), st.sampled_from([1e308, -1e308, 1e-300, 0.0])), min_size=3, max_size=3
    )
)
def test_an_envelope_axis_is_a_unit_vector_along_the_given_one_or_refused(axis):
    """Accepted, the axis is of norm 1 and along the given direction (compared after scaling by the
    largest component, which cannot overflow); refused with a reason otherwise (1e308 each: before,
    the direction (0, 0, 0))."""
    from ff_planner.envelope import Curve

    try:
        curve = Curve("tumble", tuple(axis))
    except ValueError as error:
        assert "axis" in str(error)
        return
    given_axis = np.array(axis) / np.abs(axis).max()
    direction = given_axis / math.sqrt(float(given_axis @ given_axis))
    assert np.linalg.norm(curve.axis) == pytest.approx(1.0, abs=1e-12)
    assert np.array(curve.axis) == pytest.approx(direction, abs=1e-12)


ENVELOPE = ("envelope", "--spin-rates", "4", "--no-progress", "--cache", "")


def ff_envelope_in_process(*arguments: str, timeout: float = 300.0) -> tuple[int, str, float]:
    """Exit code, output and the seconds ``ff envelope`` itself took (imports done first, in a process of
    its own: the Dask client's threads stay out of this one)."""
    import subprocess
    import sys

    script = (
        "import sys, time; import ff_bringup.cli as cli; import ff_planner.envelope, distributed; "
        "began = time.monotonic(); code = cli.main(sys.argv[1:]); "
        "print(f'took {time.monotonic() - began:.3f}', file=sys.stderr); sys.exit(code)"
    )
    run = subprocess.run(
        [sys.executable, "-c", script, *arguments], capture_output=True, text=True, timeout=timeout
    )
    lines = run.stderr.strip().splitlines()
    took = float(lines.pop().split()[1])
    return run.returncode, run.stdout + "\n".join(lines), took


@pytest.mark.parametrize(
    "arguments,reason,bound",
    [
        (("--workers", "1000000"), "--workers must be 1 to", 1.0),
        (("--tumble", "1e308,1e308,1e308"), "norm within a double", 5.0),
        (("--tumble", "0,0,0"), "not all zero", 5.0),
        (("--scheduler", "tcp://127.0.0.1:1"), "cannot reach the scheduler", 10.0 + 10.0),
        (("--scheduler", "no-port"), "cannot reach the scheduler", 10.0 + 10.0),
    ],
    ids=["workers", "tumble 1e308", "tumble 0", "scheduler port 1", "scheduler malformed"],
)
def test_the_envelope_refuses_what_it_cannot_answer_within_a_stated_time(tmp_path, arguments, reason, bound):
    """Exit 2 with one line, within ``bound`` s of the command's own time (SCHEDULER_TIMEOUT = 10 s to
    connect, plus the slack of a loaded 2-core machine). Before: no answer within 60 s for the workers
    and the scheduler, and 360 deg for the 1e308 tumble."""
    from ff_planner.envelope import SCHEDULER_TIMEOUT

    assert SCHEDULER_TIMEOUT == 10.0
    code, output, took = ff_envelope_in_process(*ENVELOPE, "--json", str(tmp_path / "e.json"), *arguments)
    line = one_line_refusal(code, output)
    assert line.startswith("ff envelope: ") and reason in line, output
    assert took < bound, f"{took:.1f} s"
    assert not (tmp_path / "e.json").exists()


def test_ff_optimize_refuses_a_spin_rate_with_a_tumble():
    """`ff optimize --spin-rate R --tumble WX WY WZ`: the tumble's magnitude is its rate (before, the
    node silently ignored --spin-rate)."""
    import argparse

    from ff_planner.nodes import optimize_cli

    subparsers = argparse.ArgumentParser().add_subparsers()
    optimize_cli.register(subparsers)
    parser = subparsers.choices["optimize"]
    args = parser.parse_args(["--spin-rate", "3", "--tumble", "0", "0", "4"])
    with pytest.raises(ValueError, match="contradict"):
        optimize_cli.build_request(args, OptimizeInitialConfiguration.Request())
    request = optimize_cli.build_request(
        parser.parse_args(["--tumble", "0", "0", "4"]), OptimizeInitialConfiguration.Request()
    )
    assert list(request.spin_rate) == [] and request.initial_angular_velocity[2] == pytest.approx(
        math.radians(4)
    )
