"""The planner: multi-start optimisation over a pool of worker processes (:class:`Planner`), and its answer.

Starts run in parallel over the cores (:mod:`ff_planner.pool`: workers that never import the caller's
``__main__``, BLAS single-threaded); the table is in start order, so the same seed gives the same table.

Its example is :class:`Planner`'s.
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import os
import queue
import threading
import time
from collections.abc import Callable

import numpy as np

from ff_planner import pool
from ff_planner.cost import Cancelled
from ff_planner.problem import PlanningProblem
from ff_planner.search import StartOutcome, optimize_start
from ff_planner.settings import NO_STARTS, OptimizerSettings, check_request_cost
from ff_planner.starts import Start, chosen_samples, given_starts, notes, sobol_candidates
from ff_planner.worker import screening_arc, worker_cost, worker_thread_count

_POLL_PERIOD = 0.05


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


def _run_start(
    problem: PlanningProblem, start: Start, settings: OptimizerSettings, slot: int
) -> StartOutcome | None:
    """A start in a worker; None when its optimisation was cancelled before its own point was tracked."""
    if pool.flag(slot):
        return None
    try:
        return optimize_start(worker_cost(problem), start, settings, lambda: pool.flag(slot))
    except Cancelled:
        return None


def _screen_in_slot(q, problem: PlanningProblem, slot: int) -> float:
    """:func:`screening_arc` in a worker; 0 once the optimisation of ``slot`` is cancelled."""
    if pool.flag(slot):
        return 0.0
    cost = worker_cost(problem)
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
        self._pool = pool.WorkerPool(self.workers, preload=("ff_planner.planner",))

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
