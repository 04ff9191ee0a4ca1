"""What a planner process computes with: its cached cost of a problem and the task functions that use it
(a worker's, or the caller's own process when it screens in-process).

>>> from ff_planner.problem import FIGURE_4_SETS
>>> screening_arc(FIGURE_4_SETS[0], PlanningProblem(max_arc_deg=10.0))  # infeasible at t = 0: not simulated
0.0
"""

from __future__ import annotations

import os

import numpy as np

from ff_planner.cost import TrackingCost
from ff_planner.problem import PlanningProblem

_costs: dict[PlanningProblem, TrackingCost] = {}


def worker_cost(problem: PlanningProblem) -> TrackingCost:
    """This process's TrackingCost of ``problem``, made on first use (the eight most recent are kept)."""
    if problem not in _costs:
        if len(_costs) >= 8:  # a long-running node sees many problems; keep the recent ones
            _costs.pop(next(iter(_costs)))
        _costs[problem] = TrackingCost(problem)
    return _costs[problem]


def screening_arc(q, problem: PlanningProblem) -> float:
    """Arc (deg) tracked from q, 0 without simulating if the constraints fail at t = 0."""
    cost = worker_cost(problem)
    if not (cost.initial_margins(q) > 0.0).all():
        return 0.0
    return cost.evaluate(q).arc_deg


def negative_arc(q, problem: PlanningProblem) -> float:
    """-arc (deg) from q, computed with the calling process's cached cost: for map-based global
    optimisers, e.g. ``differential_evolution(negative_arc, ..., args=(problem,), workers=planner.map)``."""
    return -worker_cost(problem).evaluate(np.clip(q, problem.lower, problem.upper)).arc_deg


def worker_thread_count() -> tuple[int, str | None]:
    """(threads of this process, OPENBLAS_NUM_THREADS): run in a worker to check BLAS is pinned.

    A pool worker runs tasks in its main thread, so anything above 1 is a BLAS thread pool."""
    return len(os.listdir("/proc/self/task")), os.environ.get("OPENBLAS_NUM_THREADS")
