"""How the planner searches, and what one optimisation may cost (bounds checked before any work).

>>> settings = OptimizerSettings(sample_starts=3)
>>> settings.start_count(7), settings.screening_points, settings.evaluation_limit(7)
(8, 256, 92)
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ff_kinematics.parameters import check_fields, parameter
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
