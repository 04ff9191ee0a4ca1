"""One start's optimisation in this process (paper section 5.2-5.3): SQP (scipy's SLSQP) maximising the
tracked arc over the joint limits, the constraints at t = 0 as explicit inequalities; derivative-free
methods for comparison. A start infeasible at t = 0 is first moved to a nearby configuration with some
margin. Every evaluated configuration is remembered and the start reports the best one, so no start
returns less than its initial guess (test_planner_optimize.py).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable

import numpy as np
from scipy.optimize import least_squares, minimize

from ff_planner.cost import Cancelled, TrackingCost, TrackingResult
from ff_planner.settings import OptimizerSettings
from ff_planner.starts import Start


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


class BudgetExhausted(Exception):
    """Raised inside a start's objective when it reached its :attr:`~OptimizerSettings.evaluation_limit`."""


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
