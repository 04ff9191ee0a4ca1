"""The multi-start optimiser (ff_planner.optimize): never below its initial guesses, reproducible for a
seed, BLAS pinned in its workers, cancellable. Small problems (short arcs, coarse dt, few iterations)."""

import dataclasses
import os
import signal
import threading
import time

import numpy as np
import pytest

from ff_planner.cost import TrackingCost
from ff_planner.optimize import OptimizerSettings, Planner, Start, build_starts, optimize_start
from ff_planner.problem import FIGURE_4_SETS, PlanningProblem

PROBLEM = PlanningProblem(dt=0.5, integration_method="midpoint", max_arc_deg=120.0)
SETTINGS = OptimizerSettings(
    max_iterations=2,
    figure4_sets=False,
    initial_guesses=(FIGURE_4_SETS[1], (1.6717, -1.7119, -1.0112, 1.0933, 2.7623, -0.4261, 1.8256)),
    sample_starts=2,
    screening_factor=8,
    seed=3,
)


@pytest.fixture(scope="module")
def planner():
    with Planner(workers=2) as pool:
        yield pool


def table(answer):
    return [(s.origin, s.initial_q.tolist(), s.q.tolist(), s.arc_deg, s.result.stop_reason, s.evaluations)
            for s in answer.starts]  # fmt: skip


def test_workers_run_blas_single_threaded(planner):
    """A pool worker runs tasks in its main thread: a second thread would be OpenBLAS's pool."""
    assert planner.worker_thread_counts() == [(1, "1"), (1, "1")]


def test_no_start_ends_below_its_initial_guess(planner):
    answer = planner.optimize(PROBLEM, SETTINGS)
    cost = TrackingCost(PROBLEM)
    initial_arcs = [cost.evaluate(s.initial_q).arc_deg for s in answer.starts]
    assert len(answer.starts) == 4
    for start, initial in zip(answer.starts, initial_arcs, strict=True):
        assert start.initial_arc_deg == pytest.approx(initial, abs=1e-9)
        assert start.arc_deg >= initial
        # The reported arc is the arc of the reported configuration.
        assert cost.evaluate(start.q).arc_deg == pytest.approx(start.arc_deg, abs=1e-9)
    assert answer.best.arc_deg >= max(initial_arcs)
    assert answer.best.arc_deg > max(initial_arcs) + 1.0  # and it does optimise
    assert np.allclose(answer.base_pose, PROBLEM.base_pose(answer.best.q))


def test_same_seed_same_table_other_seed_other_samples(planner):
    first, second = planner.optimize(PROBLEM, SETTINGS), planner.optimize(PROBLEM, SETTINGS)
    assert table(first) == table(second)
    other = build_starts(PROBLEM, dataclasses.replace(SETTINGS, seed=4), planner.starmap)
    samples = [
        s.q0 for s in build_starts(PROBLEM, SETTINGS, planner.starmap) if s.origin.startswith("sample")
    ]
    assert samples and samples != [s.q0 for s in other if s.origin.startswith("sample")]


def test_screened_samples_are_the_longest_tracking_sobol_points(planner):
    starts = build_starts(PROBLEM, SETTINGS, planner.starmap)
    samples = [s for s in starts if s.origin.startswith("sample")]
    in_process = [s for s in build_starts(PROBLEM, SETTINGS) if s.origin.startswith("sample")]
    assert samples == in_process  # the pool's screening is the in-process one
    cost = TrackingCost(PROBLEM)
    arcs = [cost.evaluate(s.q0).arc_deg for s in samples]
    assert arcs == sorted(arcs, reverse=True) and arcs[-1] > 0.0


def test_figure4_sets_are_infeasible_at_t0_on_our_robot_and_are_restored():
    """Our zero positions and axis signs differ from the paper's: its sets put our base inside the target."""
    cost = TrackingCost(PROBLEM)
    for q in FIGURE_4_SETS:
        assert cost.initial_margins(q)[2] < 0.0  # distance margin
    outcome = optimize_start(
        cost, Start("figure4_set2", FIGURE_4_SETS[1]), OptimizerSettings(max_iterations=1)
    )
    assert outcome.initial_arc_deg == 0.0
    assert outcome.arc_deg > 10.0
    assert (cost.initial_margins(outcome.q)[1:] > 0.0).all()


def test_a_start_tracks_each_configuration_once():
    """SLSQP returns to configurations it has seen (the repaired start; its constraint differences step to
    the points its objective differences tracked from): each is simulated once, its margins reused."""
    cost = TrackingCost(PROBLEM)
    events = []  # ("track" | "margins", configuration) in call order
    evaluate, initial_margins = cost.evaluate, cost.initial_margins

    def counted(kind, function):
        def call(q):
            events.append((kind, np.asarray(q, dtype=float).tobytes()))
            return function(q)

        return call

    cost.evaluate, cost.initial_margins = counted("track", evaluate), counted("margins", initial_margins)
    outcome = optimize_start(
        cost, Start("figure4_set2", FIGURE_4_SETS[1]), OptimizerSettings(max_iterations=2)
    )
    tracked = [q for kind, q in events if kind == "track"]
    assert outcome.evaluations == len(tracked) > 10
    assert len(set(tracked)) == len(tracked)
    seen = {"track": set(), "margins": set()}
    for kind, q in events:
        assert q not in seen["track"] and (kind == "track" or q not in seen["margins"])
        seen[kind].add(q)
    cost.evaluate, cost.initial_margins = evaluate, initial_margins
    assert cost.evaluate(outcome.q).arc_deg == outcome.arc_deg  # the remembered result is the point's


def test_derivative_free_method_is_selectable():
    cost = TrackingCost(PROBLEM)
    start = Start("user1", SETTINGS.initial_guesses[1])
    outcome = optimize_start(cost, start, OptimizerSettings(method="COBYQA", max_iterations=2))
    assert outcome.evaluations <= OptimizerSettings(max_iterations=2).evaluation_budget(7) + 2
    assert outcome.arc_deg >= cost.evaluate(start.q0).arc_deg


def test_cancel_stops_the_remaining_starts(planner):
    settings = OptimizerSettings(max_iterations=3, sample_starts=0)  # the five Figure-4 sets
    first_done = []
    answer = planner.optimize(
        PROBLEM.replace(max_arc_deg=360.0),
        settings,
        lambda *_: first_done.append(time.monotonic()),
        should_cancel=lambda: bool(first_done),
    )
    returned = time.monotonic()
    assert answer.cancelled
    assert 1 <= len(answer.starts) < 5
    # The start still running stops at its next tracking simulation (well under a second), the queued
    # ones do not start.
    assert returned - first_done[0] < 3.0


def ignores_sigint(pid: int) -> bool:
    with open(f"/proc/{pid}/status") as status:
        mask = next(line for line in status if line.startswith("SigIgn:")).split()[1]
    return bool(int(mask, 16) & (1 << (signal.SIGINT - 1)))


def test_ctrl_c_to_the_process_group_leaves_the_workers_to_their_owner():
    """A terminal's Ctrl-C reaches the workers too; they must neither die nor make close() hang."""
    planner = Planner(workers=2)
    try:
        pids = planner.worker_pids
        assert all(ignores_sigint(pid) for pid in pids)  # set up before the constructor returns
        for pid in pids:
            os.kill(pid, signal.SIGINT)
        answer = planner.optimize(
            PROBLEM.replace(max_arc_deg=10.0), OptimizerSettings(max_iterations=1, sample_starts=0)
        )
        assert len(answer.starts) == 5 and planner.worker_pids == pids
    finally:
        closed = threading.Thread(target=planner.close)
        closed.start()
        closed.join(20.0)
    assert not closed.is_alive(), "Planner.close hung"
    for pid in pids:
        with pytest.raises(ProcessLookupError):  # reaped by close()
            os.kill(pid, 0)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"method": "BFGS"}, "method"),
        ({"max_iterations": 0}, "max_iterations"),
        ({"sample_starts": -1}, "sample_starts"),
        ({"initial_guesses": ((),)}, "initial guess 1"),
        ({"initial_guesses": ((float("nan"),) * 7,)}, "initial guess 1"),
    ],
)
def test_malformed_settings_are_refused(changes, message):
    with pytest.raises(ValueError, match=message):
        OptimizerSettings(**changes)


def test_guess_outside_the_limits_or_of_another_arm_is_refused():
    with pytest.raises(ValueError, match="outside the joint limits"):
        build_starts(PROBLEM, OptimizerSettings(figure4_sets=False, initial_guesses=((3.0,) * 7,)))
    with pytest.raises(ValueError, match="initial guess 1 must have 7 entries"):
        build_starts(PROBLEM, OptimizerSettings(figure4_sets=False, initial_guesses=((0.0,) * 6,)))


def test_every_name_the_package_exports_is_what_it_names_not_a_module():
    """`from ff_planner import X` for each exported X, after the submodules are loaded (a submodule binds
    its own name on the package, which shadowed the function `optimize` once)."""
    import types

    import ff_planner
    import ff_planner.optimize

    for name in ff_planner.__all__:
        assert not isinstance(getattr(ff_planner, name), types.ModuleType), name
    assert callable(ff_planner.optimize.optimize) and ff_planner.Planner is ff_planner.optimize.Planner
