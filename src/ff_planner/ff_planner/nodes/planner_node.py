"""planner_node (node ``ff_planner``): the optimal initial configuration of section 5, as a service and an action.

- ``~/optimize_initial_configuration`` (ff_msgs/srv/OptimizeInitialConfiguration)
- ``~/optimize`` (ff_msgs/action/Optimize): the same goal and result, feedback as each start finishes,
  cancellable (the running starts stop at their next tracking simulation and the result carries what
  was found).

Requests are independent: each callback runs in its own executor thread (a MultiThreadedExecutor with
a reentrant callback group) and hands its starts to one shared pool of worker processes
(:class:`ff_planner.optimize.Planner`), so two concurrent requests are served together, their starts
interleaved on the cores, and a cancel request is handled while a goal runs. At most
:data:`MAX_CONCURRENT_OPTIMIZATIONS` run at once, so threads stay free for cancels and refusals; a
request beyond them is refused as busy. A malformed request gets ``success=false`` and the reason,
before any work: every field has a bound (the dataclasses' fields, :data:`ff_planner.optimize.MAX_GUESSES`,
and the worst-case cost of the whole request, :func:`ff_planner.optimize.check_request_cost`), so no
request can make the node compute without bound; nothing a client sends can stop the node, and SIGINT or
SIGTERM stops it within a tracking simulation's 128 steps of whatever runs.

The request's empty fields take the node's parameters (config/planner.yaml) and the paper's values.
"""

from __future__ import annotations

import dataclasses
import json
import math
import threading

from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node

from ff_kinematics.nodes.common import SERVICE_QOS
from ff_kinematics.nodes.node_tools import declare_configs, run_node
from ff_kinematics.parameters import check_fields, parameter
from ff_kinematics.sources import RobotSource, TargetSource
from ff_msgs.action import Optimize
from ff_msgs.msg import StartResult
from ff_msgs.srv import OptimizeInitialConfiguration
from ff_planner.optimize import (
    MAX_GUESSES,
    NO_STARTS,
    Optimization,
    OptimizerSettings,
    Planner,
    StartOutcome,
    check_request_cost,
    given_starts,
    notes,
)
from ff_planner.problem import PlanningProblem


@dataclasses.dataclass(frozen=True)
class PlannerNodeSettings:
    workers: int = parameter(0, "worker processes for the starts (0: one per core)", minimum=0, maximum=64)

    def __post_init__(self):
        check_fields(self)


CONFIGS = (RobotSource, TargetSource, PlanningProblem, OptimizerSettings, PlannerNodeSettings)
"""The dataclasses planner_node's parameters are derived from: a request's empty fields take these."""

# Request fields that map one-to-one onto PlanningProblem fields, with their expected sizes (None: one
# entry per joint of the node's robot).
_VECTOR_FIELDS = {
    "docking_position": 3,
    "target_orientation": 4,
    "spin_axis": 3,
    "relative_orientation": 4,
    "initial_angular_velocity": 3,
    "target_inertia": 9,
    "joint_lower": None,
    "joint_upper": None,
}
_SCALAR_FIELDS = (
    "spin_rate",
    "radius",
    "docking_height",
    "max_joint_rate",
    "min_distance",
    "min_manipulability",
    "dt",
    "max_arc_deg",
    "tracking_gain",
)
_EXECUTOR_THREADS = 8
"""Callbacks mostly wait on the worker pool, so more threads than cores: concurrent requests and a
cancel during a goal each need one."""
MAX_CONCURRENT_OPTIMIZATIONS = 4
"""Optimisations running at once (their starts share the worker pool); the other executor threads stay
free to answer cancels, feedback and refusals."""


def _optional_vector(request, name: str, size: int) -> tuple[float, ...] | None:
    values = list(getattr(request, name))
    if not values:
        return None
    if len(values) != size:
        raise ValueError(f"{name} must have {size} entries (or none for the default), got {len(values)}")
    return tuple(float(v) for v in values)


def problem_and_settings(request, base_problem: PlanningProblem, base_settings: OptimizerSettings):
    """(PlanningProblem, OptimizerSettings) of a request or goal: empty fields keep the node's values.

    ValueError with the reason for anything malformed (the dataclasses validate the rest)."""
    changes = {}
    joints = base_problem.chaser.n
    for name, size in _VECTOR_FIELDS.items():
        value = _optional_vector(request, name, size or joints)
        if value is not None:
            changes[name] = value
    for name in _SCALAR_FIELDS:
        value = _optional_vector(request, name, 1)
        if value is not None:
            changes[name] = value[0]
    if "spin_rate" in changes and "initial_angular_velocity" in changes:
        raise ValueError(
            "spin_rate and initial_angular_velocity both given: the angular velocity sets the rate (its "
            "magnitude); give one of them"
        )
    problem = base_problem.replace(**changes)
    if len(request.initial_guesses) > joints * MAX_GUESSES:  # before anything is built from them
        raise ValueError(
            f"initial_guesses holds {len(request.initial_guesses)} values; at most {MAX_GUESSES} x {joints}"
        )
    guesses = list(request.initial_guesses)
    if len(guesses) % joints:
        raise ValueError(
            f"initial_guesses must hold k x {joints} joint values ({problem.robot}'s joints), got {len(guesses)}"
        )
    samples = list(request.sample_starts)
    if len(samples) > 1:
        raise ValueError(f"sample_starts takes one value (or none for the default), got {len(samples)}")
    settings = dataclasses.replace(
        base_settings,
        initial_guesses=tuple(tuple(guesses[i : i + joints]) for i in range(0, len(guesses), joints)),
        figure4_sets=not request.skip_figure4_sets,
        sample_starts=int(samples[0]) if samples else base_settings.sample_starts,
        seed=int(request.seed),
        method=request.method or base_settings.method,
        max_iterations=int(request.max_iterations) or base_settings.max_iterations,
    )
    for k, guess in enumerate(settings.initial_guesses):
        problem.check_configuration(f"initial guess {k + 1}", guess)
    if not (given_starts(problem, settings) or settings.sample_starts):
        raise ValueError(NO_STARTS + "".join(f" ({note})" for note in notes(problem, settings)))
    check_request_cost(problem, settings)
    return problem, settings


def start_row(outcome: StartOutcome) -> StartResult:
    return StartResult(
        origin=outcome.origin,
        initial_joint_positions=outcome.initial_q.tolist(),
        initial_arc_deg=float(outcome.initial_arc_deg),
        joint_positions=outcome.q.tolist(),
        arc_deg=float(outcome.arc_deg),
        stop_reason=outcome.result.stop_reason.value,
        stop_time=float(outcome.result.stop_time),
        evaluations=int(outcome.evaluations),
        iterations=int(outcome.iterations),
        compute_time=float(outcome.compute_time),
        cpu_time=float(outcome.cpu_time),
        message=outcome.message,
    )


def problem_json(problem: PlanningProblem, settings: OptimizerSettings) -> str:
    """The problem as solved, every default filled in (rebuild it with PlanningProblem(**d["problem"]))."""
    return json.dumps({"problem": dataclasses.asdict(problem), "settings": dataclasses.asdict(settings)})


def fill_result(result, answer: Optimization):
    """Fill a service response or an action result (same fields) from an optimisation."""
    problem = answer.problem
    result.problem = problem_json(problem, answer.settings)
    result.joint_names = list(problem.chaser.joint_names)
    result.starts = [start_row(outcome) for outcome in answer.starts]
    result.evaluations = int(answer.evaluations)
    result.compute_time = float(answer.compute_time)
    result.target_pose = problem.target_pose().tolist()
    result.target_angular_velocity = problem.target_angular_velocity().tolist()
    if not answer.starts:
        result.success, result.message = False, "cancelled before any start finished"
        return result
    best = answer.best
    result.joint_positions = best.q.tolist()
    result.base_pose = answer.base_pose.tolist()
    result.arc_deg = float(best.arc_deg)
    result.stop_reason = best.result.stop_reason.value
    result.stop_time = float(best.result.stop_time)
    result.success = True
    done = f"{len(answer.starts)} start(s)" + (" (cancelled)" if answer.cancelled else "")
    result.message = (
        f"best arc {best.arc_deg:.1f} deg from {best.origin} ({done}, {answer.compute_time:.1f} s)"
        + "".join(f"; {note}" for note in answer.notes)
    )
    return result


class PlannerNode(Node):
    default_name = "ff_planner"

    def __init__(self, **kwargs):
        super().__init__(self.default_name, **kwargs)
        source, target, problem, self.base_settings, settings = declare_configs(self, *CONFIGS)
        # The node's robot and target, as the other nodes load them; the grasp is the target model's.
        satellite = target.load()
        self.base_problem = problem.replace(
            robot=source.load(),
            target_urdf=target.urdf() if target.target_urdf else "",
            relative_orientation=tuple(satellite.grasp_pose[3:].tolist()),
            joint_lower=None,  # the robot's own limits, not the placeholder problem's
            joint_upper=None,
        )
        self.planner = Planner(settings.workers or None)
        self.stopping = threading.Event()
        self.running = threading.BoundedSemaphore(MAX_CONCURRENT_OPTIMIZATIONS)
        group = ReentrantCallbackGroup()
        self.create_service(
            OptimizeInitialConfiguration,
            "~/optimize_initial_configuration",
            self.on_request,
            qos_profile=SERVICE_QOS,
            callback_group=group,
        )
        self.action_server = ActionServer(
            self,
            Optimize,
            "~/optimize",
            execute_callback=self.on_goal,
            goal_callback=lambda _goal: GoalResponse.ACCEPT,
            cancel_callback=lambda _goal: CancelResponse.ACCEPT,
            goal_service_qos_profile=SERVICE_QOS,
            result_service_qos_profile=SERVICE_QOS,
            cancel_service_qos_profile=SERVICE_QOS,
            callback_group=group,
        )
        self.get_logger().info(
            f"ready: planning for {self.base_problem.robot} ({self.base_problem.chaser.n} joints), "
            f"{self.planner.workers} worker processes, dt {problem.dt} s, {self.base_settings.method}"
        )

    def solve(self, request, result, should_cancel, on_start_done=None):
        """Validate, optimise, fill ``result``; False if the request was refused."""
        try:
            problem, settings = problem_and_settings(request, self.base_problem, self.base_settings)
        except ValueError as error:
            result.success, result.message = False, f"invalid request: {error}"
            self.get_logger().warning(result.message)
            return False
        if not self.running.acquire(blocking=False):
            result.success = False
            result.message = (
                f"busy: {MAX_CONCURRENT_OPTIMIZATIONS} optimisations are running, the most at once; "
                "try again when one has finished"
            )
            self.get_logger().warning(result.message)
            return False
        try:
            answer = self.planner.optimize(
                problem, settings, on_start_done, lambda: should_cancel() or self.stopping.is_set()
            )
        except Exception as error:  # a bug must cost one request, not the node
            result.success, result.message = False, f"optimisation failed: {type(error).__name__}: {error}"
            self.get_logger().error(result.message)
            return False
        finally:
            self.running.release()
        fill_result(result, answer)
        self.get_logger().info(result.message)
        return True

    def on_request(self, request, response):
        self.solve(request, response, lambda: False)
        return response

    def on_goal(self, goal_handle):
        result = Optimize.Result()
        best = {"arc": -math.inf, "evaluations": 0}

        def feedback(outcome: StartOutcome, finished: int, total: int) -> None:
            best["arc"] = max(best["arc"], outcome.arc_deg)
            best["evaluations"] += outcome.evaluations
            goal_handle.publish_feedback(
                Optimize.Feedback(
                    finished_starts=finished,
                    total_starts=total,
                    best_arc_deg=float(best["arc"]),
                    evaluations=best["evaluations"],
                    last_start=start_row(outcome),
                )
            )

        solved = self.solve(goal_handle.request, result, lambda: goal_handle.is_cancel_requested, feedback)
        if goal_handle.is_cancel_requested:
            goal_handle.canceled()
        elif solved:
            goal_handle.succeed()
        else:
            goal_handle.abort()
        return result

    def before_shutdown(self) -> None:
        self.stopping.set()  # running optimisations return at their next evaluation

    def destroy_node(self):
        self.stopping.set()
        self.action_server.destroy()
        self.planner.close()
        return super().destroy_node()


def main(args=None) -> None:
    from rclpy.executors import MultiThreadedExecutor

    # Several threads: two requests are served together, and a cancel arrives while a goal runs.
    run_node(PlannerNode, args, executor_factory=lambda: MultiThreadedExecutor(num_threads=_EXECUTOR_THREADS))
