"""The starts of one optimisation, in table order: the paper's Figure-4 sets, the user's guesses and a
space-filling sample (the longest-tracking points of a scrambled Sobol sample over the joint limits).

>>> [s.origin for s in given_starts(PlanningProblem(), OptimizerSettings())]
['figure4_set1', 'figure4_set2', 'figure4_set3', 'figure4_set4', 'figure4_set5']
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Callable, Sequence

import numpy as np
from scipy.stats import qmc

from ff_planner.problem import FIGURE_4_SETS, PlanningProblem
from ff_planner.settings import NO_STARTS, OptimizerSettings
from ff_planner.worker import screening_arc


@dataclasses.dataclass(frozen=True)
class Start:
    """An initial guess and where it came from."""

    origin: str
    q0: tuple[float, ...]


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


def best_candidates(candidates: Sequence[np.ndarray], arcs: Sequence[float], count: int) -> list[np.ndarray]:
    """The ``count`` candidates with the longest positive arcs, longest first (ties: Sobol order)."""
    order = sorted((i for i, arc in enumerate(arcs) if arc > 0.0), key=lambda i: (-arcs[i], i))
    return [candidates[i] for i in order[:count]]
