"""Multi-start optimisation of the initial configuration q0 (paper section 5.2-5.3).

Each start maximises the tracked arc (:class:`ff_planner.cost.TrackingCost`) over the joint limits
with SQP (scipy's SLSQP), the constraints at t = 0 given to it as explicit inequalities: good optima sit
on that boundary, and one step past it the arc drops to zero. Starts are the paper's five Figure-4 sets
(on our robot just five diverse guesses), the user's guesses and a space-filling sample (the
longest-tracking points of a scrambled Sobol sample), run in parallel over the cores. A start
infeasible at t = 0 is first moved to a nearby configuration with some margin (the arc is zero, hence
flat, out there).

Every evaluated configuration is remembered and each start reports the best one, so no start ever
returns less than its initial guess, whatever the optimizer's last iterate. Derivative-free methods
(COBYQA, COBYLA, Nelder-Mead) are selectable for comparison.

Reproducibility: each start is a deterministic computation, starts are independent and the table is in
start order, so the same seed gives the same table — provided BLAS runs single-threaded (a threaded
OpenBLAS reduces in a scheduling-dependent order). Worker processes are started with
OPENBLAS_NUM_THREADS=OMP_NUM_THREADS=1 in their environment before numpy loads
(:func:`worker_thread_count` checks it).
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import itertools
import math
import os
import queue
import threading
import time
from collections.abc import Callable, Sequence

import numpy as np
from scipy.optimize import least_squares, minimize
from scipy.stats import qmc

from ff_kinematics.parameters import check_fields, parameter
from ff_planner import pool
from ff_planner.cost import Cancelled, TrackingCost, TrackingResult
from ff_planner.problem import FIGURE_4_SETS, PlanningProblem

METHODS = ("SLSQP", "COBYQA", "COBYLA", "Nelder-Mead")
"""SQP (the paper's) and three derivative-free methods for comparison."""
NO_STARTS = "no starts: enable the Figure-4 sets, give initial guesses or ask for samples"

# ------------------------------------------------------------------- what one optimisation may cost
MAX_GUESSES = 64
"""The most initial guesses a request may give."""
MAX_SAMPLE_STARTS = 64
"""The most space-filling starts."""
MAX_SCREENING_POINTS = 16384
"""The most Sobol points screened for them (``sample_starts * screening_factor``), checked before any is drawn."""
MAX_ITERATIONS = 500
"""The largest iteration budget per start, for every method."""
MAX_REQUEST_STEPS = 2_000_000
"""The most simulated tracking steps one optimisation may cost, counted for the worst case (every
simulation tracking to the arc cap) by :func:`request_cost` before any work: 30 min of CPU at most on this
2-core machine, and the request stays cancellable throughout. The node's default request costs at most
180,000 (992 simulations of 181 steps, dt 0.5 s; about 5 s in practice); the same at dt 0.01 s, 8.9
million, is refused (fewer starts or iterations, or a coarser dt, bring it under)."""


@dataclasses.dataclass(frozen=True)
class OptimizerSettings:
    """How to search; validated on construction."""

    method: str = parameter("SLSQP", "optimizer: SQP (the paper's) or a derivative-free one", choices=METHODS)
    max_iterations: int = parameter(
        5,
        "SLSQP iterations per start (each costs about n + 2 tracking simulations); the derivative-free "
        "methods get the same number of simulations, max_iterations * (n + 2)",
        minimum=1,
        maximum=MAX_ITERATIONS,
    )
    tolerance: float = parameter(
        1e-3, "SLSQP's ftol on arc / max_arc (1e-3 of 360 deg: 0.36 deg)", minimum=0.0, exclusive_minimum=True
    )
    finite_difference_step: float = parameter(
        1e-6, "absolute step of SLSQP's forward differences", unit="rad", minimum=0.0, exclusive_minimum=True
    )
    figure4_sets: bool = parameter(True, "start from the paper's five Figure-4 sets")
    initial_guesses: tuple[tuple[float, ...], ...] = ()
    """The user's starts (rad)."""
    sample_starts: int = parameter(
        3,
        "space-filling starts: the longest-tracking points of a scrambled Sobol sample over the joint limits",
        minimum=0,
        maximum=MAX_SAMPLE_STARTS,
    )
    seed: int = parameter(0, "seed of the space-filling sample", minimum=0, maximum=2**32 - 1)
    screening_factor: int = parameter(
        64,
        "Sobol points screened per space-filling start: each checked at t = 0 (one resolver call) and, if "
        "feasible (about a quarter on the reference problem), tracked once",
        minimum=1,
        maximum=MAX_SCREENING_POINTS,
    )

    def __post_init__(self):
        for name in ("max_iterations", "sample_starts", "seed", "screening_factor"):
            value = getattr(self, name)
            if not isinstance(value, int | np.integer) or isinstance(value, bool):
                raise ValueError(f"{name} must be an integer, got {value!r}")
            object.__setattr__(self, name, int(value))
        check_fields(self)
        if self.sample_starts * self.screening_factor > MAX_SCREENING_POINTS:
            raise ValueError(
                f"sample_starts * screening_factor = {self.sample_starts * self.screening_factor} Sobol points "
                f"to screen; at most {MAX_SCREENING_POINTS}"
            )
        if len(self.initial_guesses) > MAX_GUESSES:
            raise ValueError(f"{len(self.initial_guesses)} initial guesses; at most {MAX_GUESSES}")
        guesses = []
        for k, guess in enumerate(self.initial_guesses):
            array = np.asarray(guess, dtype=float)
            if array.ndim != 1 or not array.size or not np.isfinite(array).all():
                raise ValueError(f"initial guess {k + 1} must be finite joint values (rad), got {guess!r}")
            guesses.append(tuple(array.tolist()))  # its length is checked against the robot's joints
        object.__setattr__(self, "initial_guesses", tuple(guesses))

    def evaluation_budget(self, joints: int) -> int:
        """Tracking simulations a derivative-free start may use on an arm of ``joints`` joints."""
        return self.max_iterations * (joints + 2)

    def evaluation_limit(self, joints: int) -> int:
        """Tracking simulations any start may run on an arm of ``joints`` joints, enforced (it then returns
        its best so far): its start and restored point, and twice the derivative-free budget, SLSQP's line
        searches adding evaluations to its iterations (measured on the reference problem: 52 to 58 for 5
        iterations, 206 for 20)."""
        return 2 * self.evaluation_budget(joints) + 2

    def start_count(self, joints: int) -> int:
        """Starts of one optimisation on an arm of ``joints`` joints: Figure-4 sets (7-joint arms only),
        guesses and space-filling starts."""
        figure4 = len(FIGURE_4_SETS) if self.figure4_sets and joints == len(FIGURE_4_SETS[0]) else 0
        return figure4 + len(self.initial_guesses) + self.sample_starts

    @property
    def screening_points(self) -> int:
        """Sobol points drawn to choose the space-filling starts (a power of two), each tracked at most once."""
        return (
            2 ** math.ceil(math.log2(max(self.sample_starts * self.screening_factor, 2)))
            if self.sample_starts
            else 0
        )


def request_cost(problem: PlanningProblem, settings: OptimizerSettings) -> tuple[int, int]:
    """(tracking simulations, simulated steps) an optimisation costs at most: the screening's and every
    start's :attr:`~OptimizerSettings.evaluation_limit`, each simulation tracking to the arc cap."""
    joints = problem.chaser.n
    simulations = settings.screening_points + settings.start_count(joints) * settings.evaluation_limit(joints)
    return simulations, simulations * problem.tracking_steps


def check_request_cost(problem: PlanningProblem, settings: OptimizerSettings) -> None:
    """ValueError with the bound unless :func:`request_cost` is within :data:`MAX_REQUEST_STEPS`."""
    simulations, steps = request_cost(problem, settings)
    if steps > MAX_REQUEST_STEPS:
        raise ValueError(
            f"the optimisation would cost up to {steps:,} simulated steps ({simulations} tracking simulations "
            f"of up to {problem.tracking_steps} steps: {settings.start_count(problem.chaser.n)} starts of up to "
            f"{settings.evaluation_limit(problem.chaser.n)}, {settings.screening_points} screened); at most "
            f"{MAX_REQUEST_STEPS:,}: "
            "raise dt, lower max_arc_deg, or ask for fewer starts or iterations"
        )


@dataclasses.dataclass(frozen=True)
class Start:
    """An initial guess and where it came from."""

    origin: str
    q0: tuple[float, ...]


@dataclasses.dataclass(frozen=True)
class StartOutcome:
    """One row of the per-start table (Figure 4, plus evaluations and time)."""

    origin: str
    initial_q: np.ndarray
    initial_arc_deg: float
    q: np.ndarray
    """The best configuration evaluated from this start."""
    result: TrackingResult
    """Its tracking result (arc, stop reason, stop time)."""
    evaluations: int
    iterations: int
    compute_time: float
    """Wall time (s) of this start in its worker."""
    cpu_time: float
    """CPU time (s) of its worker process for it (what the start costs on an idle core)."""
    message: str

    @property
    def arc_deg(self) -> float:
        return self.result.arc_deg


@dataclasses.dataclass(frozen=True)
class Optimization:
    """The answer: the best start's configuration and the chaser state it implies, and the table."""

    problem: PlanningProblem
    settings: OptimizerSettings
    starts: tuple[StartOutcome, ...]
    """In start order (Figure-4 sets, user's guesses, samples); cancelled starts are missing."""
    compute_time: float
    cancelled: bool = False
    screening_evaluations: int = 0
    """Tracking simulations spent choosing the space-filling starts."""
    notes: tuple[str, ...] = ()
    """What the answer should be read with (e.g. starts that did not apply to this robot)."""

    @property
    def best(self) -> StartOutcome:
        if not self.starts:
            raise ValueError("no start finished")
        return max(self.starts, key=lambda s: s.arc_deg)

    @property
    def base_pose(self) -> np.ndarray:
        """Initial base_link pose in world for the best q0."""
        return self.problem.base_pose(self.best.q)

    @property
    def evaluations(self) -> int:
        """Tracking simulations in all: the screening's and every start's."""
        return self.screening_evaluations + sum(s.evaluations for s in self.starts)


class BudgetExhausted(Exception):
    """Raised inside a start's objective when it reached its :attr:`~OptimizerSettings.evaluation_limit`."""


# ------------------------------------------------------------------------------------------ starts
def build_starts(
    problem: PlanningProblem, settings: OptimizerSettings, map_function: Callable = map
) -> list[Start]:
    """The starts in table order: Figure-4 sets, the user's guesses, the space-filling sample.

    ``map_function`` evaluates the screening (``map``, or a pool's). ValueError if a user's guess lies
    outside the joint limits or there is no start at all.
    """
    starts = given_starts(problem, settings) + sample_starts(problem, settings, map_function)[0]
    if not starts:
        raise ValueError(NO_STARTS)
    return starts


FIGURE_4_SKIPPED = "the Figure-4 sets are 7-joint configurations: skipped for this {n}-joint arm"


def given_starts(problem: PlanningProblem, settings: OptimizerSettings) -> list[Start]:
    """The Figure-4 sets (if enabled, and the arm has 7 joints) and the user's guesses (checked against
    the joint limits)."""
    starts = []
    if settings.figure4_sets and problem.chaser.n == len(FIGURE_4_SETS[0]):
        starts += [Start(f"figure4_set{k + 1}", q) for k, q in enumerate(FIGURE_4_SETS)]
    for k, guess in enumerate(settings.initial_guesses):
        q = problem.check_configuration(f"initial guess {k + 1}", guess)
        starts.append(Start(f"user{k + 1}", tuple(q.tolist())))
    return starts


def notes(problem: PlanningProblem, settings: OptimizerSettings) -> tuple[str, ...]:
    """The remarks an answer carries about its starts."""
    n = problem.chaser.n
    return (FIGURE_4_SKIPPED.format(n=n),) if settings.figure4_sets and n != len(FIGURE_4_SETS[0]) else ()


def sample_starts(
    problem: PlanningProblem, settings: OptimizerSettings, map_function: Callable = map
) -> tuple[list[Start], int]:
    """The space-filling starts and the tracking simulations their screening took."""
    if not settings.sample_starts:
        return [], 0
    candidates = sobol_candidates(problem, settings.sample_starts * settings.screening_factor, settings.seed)
    arcs = list(map_function(screening_arc, candidates, itertools.repeat(problem)))
    return chosen_samples(candidates, arcs, settings.sample_starts)


def chosen_samples(
    candidates: Sequence[np.ndarray], arcs: Sequence[float], count: int
) -> tuple[list[Start], int]:
    """The space-filling starts among screened ``candidates`` and the tracking simulations screening took."""
    samples = best_candidates(candidates, arcs, count)
    tracked = sum(arc > 0.0 for arc in arcs)  # the feasible ones, each tracked once
    return [Start(f"sample{k + 1}", tuple(q.tolist())) for k, q in enumerate(samples)], tracked


def sobol_candidates(problem: PlanningProblem, count: int, seed: int) -> list[np.ndarray]:
    """``count`` (rounded up to a power of two) scrambled Sobol points over the joint limits."""
    draws = 2 ** math.ceil(math.log2(max(count, 2)))
    unit = qmc.Sobol(d=problem.lower.size, scramble=True, seed=seed).random(draws)
    return list(qmc.scale(unit, problem.lower, problem.upper))


def screening_arc(q, problem: PlanningProblem) -> float:
    """Arc (deg) tracked from q, 0 without simulating if the constraints fail at t = 0."""
    cost = _worker_cost(problem)
    if not (cost.initial_margins(q) > 0.0).all():
        return 0.0
    return cost.evaluate(q).arc_deg


def best_candidates(candidates: Sequence[np.ndarray], arcs: Sequence[float], count: int) -> list[np.ndarray]:
    """The ``count`` candidates with the longest positive arcs, longest first (ties: Sobol order)."""
    order = sorted((i for i, arc in enumerate(arcs) if arc > 0.0), key=lambda i: (-arcs[i], i))
    return [candidates[i] for i in order[:count]]


# ---------------------------------------------------------------------------------- one start
_RESTORE_FLOORS = (0.1, 0.05, 1e-3)
"""Margins a restored start gets at t = 0: rate 10 % below the limit, distance 5 cm above its minimum,
manipulability 1e-3 above its minimum."""


class _Objective:
    """The arc as SLSQP sees it, with memory of the best evaluated point and a cancellation check.

    Every configuration's result is kept for the start: SLSQP comes back to some (its first iterate is the
    repaired start, and its constraint differences step to the points its objective differences tracked
    from), and the t = 0 margins are part of a tracking result.
    """

    def __init__(self, cost: TrackingCost, should_stop: Callable[[], bool], limit: int):
        self.cost = cost
        self.should_stop = should_stop
        self.evaluations_left = limit
        self.best_q: np.ndarray | None = None
        self.best: TrackingResult | None = None
        self._tracked: dict[bytes, TrackingResult] = {}
        self._margins: dict[bytes, np.ndarray] = {}

    def arc(self, q: np.ndarray) -> TrackingResult:
        if self.should_stop():
            raise Cancelled
        q = np.clip(q, self.cost.lower, self.cost.upper)  # SLSQP may step 1 ulp past a bound
        result = self._tracked.get(q.tobytes())
        if result is None:
            if self.evaluations_left <= 0:
                raise BudgetExhausted
            result = self.cost.evaluate(q)
            self.remember(q, result)
        return result

    def remember(self, q: np.ndarray, result: TrackingResult) -> None:
        self.evaluations_left -= 1
        self._tracked[q.tobytes()] = result
        if self.best is None or result.arc_deg > self.best.arc_deg:
            self.best, self.best_q = result, q.copy()

    def negative_arc(self, q: np.ndarray) -> float:
        return -self.arc(q).arc_deg / self.cost.problem.max_arc_deg

    def margins(self, q: np.ndarray) -> np.ndarray:
        """Rate, distance and manipulability margins at t = 0 (joint limits are SQP's bounds)."""
        q = np.clip(q, self.cost.lower, self.cost.upper)
        key = q.tobytes()
        tracked = self._tracked.get(key)
        if tracked is not None:
            return tracked.initial_margins[1:].copy()
        if key not in self._margins:
            self._margins[key] = self.cost.initial_margins(q)[1:]
        return self._margins[key].copy()


def optimize_start(
    cost: TrackingCost,
    start: Start,
    settings: OptimizerSettings,
    should_stop: Callable[[], bool] = lambda: False,
) -> StartOutcome:
    """Optimise one start in this process; on cancellation, or once it ran
    :attr:`~OptimizerSettings.evaluation_limit` tracking simulations, the best point so far is returned.
    :class:`Cancelled` if cancelled before the start's own point was tracked."""
    began, began_cpu = time.perf_counter(), time.process_time()
    evaluations_before = cost.evaluations
    q0 = np.asarray(start.q0, dtype=float)
    limit = settings.evaluation_limit(q0.size)
    objective = _Objective(cost, should_stop, limit)
    cost.should_stop = should_stop
    try:
        initial = cost.evaluate(q0)
        objective.remember(q0, initial)
        iterations, message = 0, ""
        try:
            x = q0 if (initial.initial_margins[1:] > 0.0).all() else _restore(objective, q0)
            iterations, message = _maximise(objective, x, settings)
        except Cancelled:
            message = "cancelled"
        except BudgetExhausted:
            message = f"stopped at its limit of {limit} tracking simulations"
    finally:
        cost.should_stop = None
    return StartOutcome(
        origin=start.origin,
        initial_q=q0,
        initial_arc_deg=initial.arc_deg,
        q=objective.best_q,
        result=objective.best,
        evaluations=cost.evaluations - evaluations_before,
        iterations=iterations,
        compute_time=time.perf_counter() - began,
        cpu_time=time.process_time() - began_cpu,
        message=message,
    )


def _restore(objective: _Objective, q0: np.ndarray) -> np.ndarray:
    """A configuration near q0 with the t = 0 margins above :data:`_RESTORE_FLOORS` (cheap: no tracking
    simulation, one resolver call per constraint evaluation).

    First the nearest one (SLSQP on |q - q0|^2); when SLSQP cannot reach the feasible set from q0
    (the constraints are far from linear there), the least-squares violation instead (always feasible
    in our tests, but farther away).
    """
    cost = objective.cost
    floors = np.array(_RESTORE_FLOORS)

    def excess(q):
        return objective.margins(q) - floors

    nearest = minimize(
        lambda q: float((q - q0) @ (q - q0)),
        q0,
        jac=lambda q: 2.0 * (q - q0),
        method="SLSQP",
        bounds=list(zip(cost.lower, cost.upper, strict=True)),
        constraints=[{"type": "ineq", "fun": excess}],
        options={"maxiter": 50},
    )
    restored = np.clip(nearest.x, cost.lower, cost.upper)
    if not (excess(restored) >= -1e-9).all():
        violation = least_squares(
            lambda q: np.minimum(0.0, excess(q)), q0, bounds=(cost.lower, cost.upper), diff_step=1e-6
        )
        restored = np.clip(violation.x, cost.lower, cost.upper)
    objective.arc(restored)
    return restored


def _maximise(objective: _Objective, x0: np.ndarray, settings: OptimizerSettings) -> tuple[int, str]:
    cost = objective.cost
    bounds = list(zip(cost.lower, cost.upper, strict=True))
    constraints = [{"type": "ineq", "fun": objective.margins}]
    if settings.method == "SLSQP":
        options = {
            "maxiter": settings.max_iterations,
            "ftol": settings.tolerance,
            "eps": settings.finite_difference_step,
        }
    elif settings.method == "COBYQA":
        options = {"maxfev": settings.evaluation_budget(x0.size), "initial_tr_radius": 0.1}
    elif settings.method == "COBYLA":
        options = {"maxiter": settings.evaluation_budget(x0.size), "rhobeg": 0.1}
    else:  # Nelder-Mead: bounds only; the arc is zero where the t = 0 constraints fail
        options = {"maxfev": settings.evaluation_budget(x0.size), "initial_simplex": _simplex(x0, cost, 0.1)}
        constraints = ()
    result = minimize(
        objective.negative_arc,
        x0,
        method=settings.method,
        bounds=bounds,
        constraints=constraints,
        options=options,
    )
    return int(getattr(result, "nit", 0)), str(result.message)


def _simplex(x0: np.ndarray, cost: TrackingCost, size: float) -> np.ndarray:
    """Nelder-Mead's initial simplex: x0 and one step of ``size`` rad per joint, inward from the limits."""
    simplex = np.tile(x0, (x0.size + 1, 1))
    for i in range(x0.size):
        step = size if x0[i] + size <= cost.upper[i] else -size
        simplex[i + 1, i] += step
    return simplex


# -------------------------------------------------------------------------------- worker pool
_POLL_PERIOD = 0.05

_worker_costs: dict[PlanningProblem, TrackingCost] = {}


def _worker_cost(problem: PlanningProblem) -> TrackingCost:
    if problem not in _worker_costs:
        if len(_worker_costs) >= 8:  # a long-running node sees many problems; keep the recent ones
            _worker_costs.pop(next(iter(_worker_costs)))
        _worker_costs[problem] = TrackingCost(problem)
    return _worker_costs[problem]


def _run_start(
    problem: PlanningProblem, start: Start, settings: OptimizerSettings, slot: int
) -> StartOutcome | None:
    """A start in a worker; None when its optimisation was cancelled before its own point was tracked."""
    if pool.flag(slot):
        return None
    try:
        return optimize_start(_worker_cost(problem), start, settings, lambda: pool.flag(slot))
    except Cancelled:
        return None


def _screen_in_slot(q, problem: PlanningProblem, slot: int) -> float:
    """:func:`screening_arc` in a worker; 0 once the optimisation of ``slot`` is cancelled."""
    if pool.flag(slot):
        return 0.0
    cost = _worker_cost(problem)
    cost.should_stop = lambda: pool.flag(slot)
    try:
        return screening_arc(q, problem)
    except Cancelled:
        return 0.0
    finally:
        cost.should_stop = None


class _CancelWatch:
    """Turns a caller's ``should_cancel`` into the workers' flag of one optimisation, once."""

    def __init__(self, workers: pool.WorkerPool, slot: int, should_cancel: Callable[[], bool]):
        self.workers, self.slot, self.should_cancel = workers, slot, should_cancel
        self.cancelled = False

    def poll(self) -> None:
        if not self.cancelled and self.should_cancel():
            self.cancelled = True
            self.workers.set_flag(self.slot, True)


def negative_arc(q, problem: PlanningProblem) -> float:
    """-arc (deg) from q, computed with the calling process's cached cost: for map-based global
    optimisers, e.g. ``differential_evolution(negative_arc, ..., args=(problem,), workers=planner.map)``."""
    return -_worker_cost(problem).evaluate(np.clip(q, problem.lower, problem.upper)).arc_deg


def worker_thread_count() -> tuple[int, str | None]:
    """(threads of this process, OPENBLAS_NUM_THREADS): run in a worker to check BLAS is pinned.

    A pool worker runs tasks in its main thread, so anything above 1 is a BLAS thread pool."""
    return len(os.listdir("/proc/self/task")), os.environ.get("OPENBLAS_NUM_THREADS")


class Planner:
    """A pool of worker processes running starts; thread-safe, several optimisations may share it.

    Works from any caller — a ROS node, a script with top-level code, ``python -``, ``python -c``, a
    notebook: its workers (:mod:`ff_planner.pool`) never import the caller's ``__main__``.

    Not run as a test: it starts worker processes and optimises for seconds (test_planner_optimize.py
    runs the planner).

    >>> with Planner(workers=1) as planner:  # doctest: +SKIP
    ...     answer = planner.optimize(PlanningProblem(), OptimizerSettings())
    """

    def __init__(self, workers: int | None = None):
        self.workers = workers or len(os.sched_getaffinity(0))
        self._free_slots = list(range(pool.CANCEL_SLOTS))
        self._slots_lock = threading.Lock()
        self._closed = False
        # Ready when every worker has loaded the planner (numpy, scipy, Pinocchio).
        self._pool = pool.WorkerPool(self.workers, preload=("ff_planner.optimize",))

    def close(self) -> None:
        """Terminate the workers; a running optimisation returns what it has at once (cancelled)."""
        self._closed = True
        self._pool.close()

    def __enter__(self) -> Planner:
        return self

    def __exit__(self, *_exc) -> None:
        self.close()

    def map(self, function, iterable) -> list:
        """``function`` over ``iterable`` in the workers (a top-level function of an importable module,
        not of ``__main__``: ValueError at once)."""
        return self.starmap(function, iterable)  # one iterable: the arguments are its items

    def starmap(self, function, *iterables) -> list:
        """As the builtin ``map`` with several iterables, in the workers."""
        chunks = self._pool.starmap(function, zip(*iterables, strict=False))  # map stops at the shortest
        return [value for chunk in chunks for value in chunk.result()]

    def submit(self, function, *args) -> concurrent.futures.Future:
        """``function(*args)`` in a worker (a top-level function of an importable module), as a future."""
        return self._pool.submit(function, *args)

    @property
    def worker_pids(self) -> list[int]:
        return self._pool.pids

    def worker_thread_counts(self) -> list[tuple[int, str | None]]:
        """:func:`worker_thread_count` from as many tasks as there are workers."""
        return [self.submit(worker_thread_count).result(60) for _ in range(self.workers)]

    def optimize(
        self,
        problem: PlanningProblem,
        settings: OptimizerSettings,
        on_start_done: Callable[[StartOutcome, int, int], None] | None = None,
        should_cancel: Callable[[], bool] = lambda: False,
    ) -> Optimization:
        """Run every start; ``on_start_done(outcome, finished, total)`` as each finishes (in this thread).

        ValueError before any work if the request costs more than :data:`MAX_REQUEST_STEPS`
        (:func:`check_request_cost`). Once ``should_cancel()`` (polled every 50 ms) is true, the screening
        and the remaining starts are skipped and the running ones return their best so far within
        :data:`~ff_planner.cost.CANCEL_CHECK_STEPS` steps of their simulation."""
        began = time.perf_counter()
        check_request_cost(problem, settings)
        given = given_starts(problem, settings)
        if not (given or settings.sample_starts):
            raise ValueError(NO_STARTS + "".join(f" ({note})" for note in notes(problem, settings)))
        slot = self._take_slot()
        cancel = _CancelWatch(self._pool, slot, should_cancel)
        try:
            samples, screening = self._screen(problem, settings, slot, cancel)
            starts = given + samples
            if not starts and not cancel.cancelled:
                raise ValueError(NO_STARTS)
            outcomes, errors = self._run_starts(problem, settings, starts, slot, cancel, on_start_done)
        finally:
            self._pool.set_flag(slot, False)
            self._release_slot(slot)
        if errors:
            raise errors[0]
        table = tuple(outcomes[i] for i in sorted(outcomes) if outcomes[i] is not None)
        return Optimization(
            problem,
            settings,
            table,
            time.perf_counter() - began,
            cancel.cancelled,
            screening,
            notes(problem, settings),
        )

    def _screen(self, problem, settings, slot, cancel) -> tuple[list[Start], int]:
        """:func:`sample_starts` in the workers, cancellable."""
        if not settings.sample_starts:
            return [], 0
        candidates = sobol_candidates(
            problem, settings.sample_starts * settings.screening_factor, settings.seed
        )
        try:
            pending = self._pool.starmap(_screen_in_slot, [(q, problem, slot) for q in candidates])
            while concurrent.futures.wait(pending, _POLL_PERIOD).not_done:
                cancel.poll()
            arcs = [arc for chunk in pending for arc in chunk.result()]
        except pool.PoolClosed:  # the pool was closed under this optimisation: nothing more comes
            cancel.cancelled = True
            return [], 0
        return chosen_samples(candidates, arcs, settings.sample_starts)

    def _run_starts(self, problem, settings, starts, slot, cancel, on_start_done):
        done: queue.Queue = queue.Queue()
        try:
            for index, start in enumerate(starts):
                future = self._pool.submit(_run_start, problem, start, settings, slot)
                future.add_done_callback(lambda future, index=index: done.put((index, future)))
        except pool.PoolClosed:
            cancel.cancelled = True
            return {}, []
        outcomes: dict[int, StartOutcome | None] = {}
        errors = []
        while len(outcomes) < len(starts) and not self._closed:
            cancel.poll()
            try:
                index, future = done.get(timeout=_POLL_PERIOD)
            except queue.Empty:
                continue
            error = future.exception()
            outcome = None if error else future.result()
            if isinstance(error, pool.PoolClosed):
                break
            if error:
                errors.append(error)
                self._pool.set_flag(slot, True)  # stop this optimisation's other starts, then report
            outcomes[index] = outcome
            if outcome is not None and on_start_done is not None:
                on_start_done(outcome, sum(o is not None for o in outcomes.values()), len(starts))
        if len(outcomes) < len(starts):  # closed meanwhile
            cancel.cancelled = True
        return outcomes, errors

    def _take_slot(self) -> int:
        with self._slots_lock:
            if not self._free_slots:
                raise RuntimeError(f"more than {pool.CANCEL_SLOTS} optimisations at once")
            return self._free_slots.pop()

    def _release_slot(self, slot: int) -> None:
        with self._slots_lock:
            self._free_slots.append(slot)


def optimize(
    problem: PlanningProblem | None = None,
    settings: OptimizerSettings | None = None,
    workers: int | None = None,
    on_start_done: Callable[[StartOutcome, int, int], None] | None = None,
) -> Optimization:
    """One multi-start optimisation with a pool of its own (for notebooks and scripts)."""
    with Planner(workers) as planner:
        return planner.optimize(problem or PlanningProblem(), settings or OptimizerSettings(), on_start_done)
