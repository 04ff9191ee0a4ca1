"""Multi-start optimisation of the initial configuration q0 (paper section 5.2-5.3): the names users
import, from the modules that hold them, one concern each.

Each start maximises the tracked arc (:class:`ff_planner.cost.TrackingCost`) over the joint limits
with SQP (scipy's SLSQP), the constraints at t = 0 given to it as explicit inequalities
(:mod:`ff_planner.search`). Starts are the paper's five Figure-4 sets (on our robot just five diverse
guesses), the user's guesses and a space-filling sample (:mod:`ff_planner.starts`), run in parallel over
the cores by a :class:`Planner` (:mod:`ff_planner.planner`, on the workers of :mod:`ff_planner.pool`);
what a request may cost is bounded before any work (:mod:`ff_planner.settings`), and each process keeps
its cost of a problem (:mod:`ff_planner.worker`).

Reproducibility: each start is a deterministic computation, starts are independent and the table is in
start order, so the same seed gives the same table — provided BLAS runs single-threaded (a threaded
OpenBLAS reduces in a scheduling-dependent order): the workers start with OPENBLAS_NUM_THREADS=1
(:func:`worker_thread_count` checks it).

>>> from ff_planner.optimize import OptimizerSettings, Planner, optimize
>>> OptimizerSettings().method
'SLSQP'
"""

from ff_planner.planner import Optimization, Planner, optimize
from ff_planner.search import BudgetExhausted, StartOutcome, optimize_start
from ff_planner.settings import (
    MAX_GUESSES,
    MAX_ITERATIONS,
    MAX_REQUEST_STEPS,
    MAX_SAMPLE_STARTS,
    MAX_SCREENING_POINTS,
    METHODS,
    NO_STARTS,
    OptimizerSettings,
    check_request_cost,
    request_cost,
)
from ff_planner.starts import (
    FIGURE_4_SKIPPED,
    Start,
    best_candidates,
    build_starts,
    chosen_samples,
    given_starts,
    notes,
    sample_starts,
    sobol_candidates,
)
from ff_planner.worker import negative_arc, screening_arc, worker_cost, worker_thread_count

__all__ = [
    "FIGURE_4_SKIPPED",
    "MAX_GUESSES",
    "MAX_ITERATIONS",
    "MAX_REQUEST_STEPS",
    "MAX_SAMPLE_STARTS",
    "MAX_SCREENING_POINTS",
    "METHODS",
    "NO_STARTS",
    "BudgetExhausted",
    "Optimization",
    "OptimizerSettings",
    "Planner",
    "Start",
    "StartOutcome",
    "best_candidates",
    "build_starts",
    "check_request_cost",
    "chosen_samples",
    "given_starts",
    "negative_arc",
    "notes",
    "optimize",
    "optimize_start",
    "request_cost",
    "sample_starts",
    "screening_arc",
    "sobol_candidates",
    "worker_cost",
    "worker_thread_count",
]
