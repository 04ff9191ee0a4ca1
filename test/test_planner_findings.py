"""The paper's qualitative findings of section 5.3, tested on our model whichever way they fall.

Three starts at the node's default budget (five SLSQP iterations) and 128 Sobol points tracked from
themselves; docs/planner.md has the larger sample (bench/bench_planner.py --findings). On our robot:

- results depend strongly on the start: holds;
- tracking stops mostly at the joint-rate limit: holds for starts tracked from themselves, not for
  optimised ones, which all run the wrist roll (joint 7) into its limit — the optimiser trades the
  rate stops away (at two iterations Figure-4 set 5 still stops at joint 4's rate, at five at joint
  7's limit) until the tool's turn about the target's axis exhausts joint 7's range;
- the best solution's base attitude changes little: it changes less per degree of arc than from a
  typical start (about half), but not "approximately constant": several degrees over the arc.
"""

import collections

import numpy as np
import pytest

from ff_planner.cost import StopReason, TrackingCost
from ff_planner.optimize import OptimizerSettings, Start, best_candidates, optimize_start, sobol_candidates
from ff_planner.problem import FIGURE_4_SETS, PlanningProblem

# The paper's problem and its pure scheme (PAPER_SCHEME: pseudo-inverse (2), no guards), the node's dt.
PROBLEM = PlanningProblem.paper_scheme(dt=0.5, integration_method="midpoint")
SETTINGS = OptimizerSettings()


@pytest.fixture(scope="module")
def measured():
    """Everything the three findings need, computed once."""
    cost = TrackingCost(PROBLEM)
    candidates = sobol_candidates(PROBLEM, 128, seed=1)
    feasible = [q for q in candidates if (cost.initial_margins(q) > 0.0).all()]
    raw = [cost.trajectory(q) for q in feasible]
    arcs = [t.result.arc_deg for t in raw]
    (screened,) = best_candidates(feasible, arcs, 1)
    starts = [Start("figure4_set2", FIGURE_4_SETS[1]), Start("figure4_set5", FIGURE_4_SETS[4]),
              Start("sample1", tuple(screened))]  # fmt: skip
    optimised = [optimize_start(cost, start, SETTINGS) for start in starts]
    best = max(optimised, key=lambda o: o.arc_deg)
    return {"raw": raw, "optimised": optimised, "best": cost.trajectory(best.q)}


def per_100_deg(trajectory) -> float:
    return np.degrees(trajectory.base_attitude_change.max()) / trajectory.result.arc_deg * 100.0


def test_results_depend_strongly_on_the_start(measured):
    arcs = [o.arc_deg for o in measured["optimised"]]
    assert max(arcs) - min(arcs) > 100.0  # deg, between starts of the same problem and budget
    assert max(arcs) > 1.5 * min(arcs)


def test_raw_starts_stop_mostly_at_the_rate_limit_optimised_ones_at_joint7s_limit(measured):
    reasons = collections.Counter(t.result.stop_reason for t in measured["raw"])
    assert len(measured["raw"]) >= 20
    assert reasons.most_common(1)[0][0] is StopReason.JOINT_RATE
    assert reasons[StopReason.JOINT_RATE] > 0.5 * len(measured["raw"])
    stopped = [o.result for o in measured["optimised"] if o.result.stop_reason is not StopReason.ARC_CAP]
    assert stopped, "every optimised start reached the cap"
    assert all(r.stop_reason is StopReason.JOINT_LIMIT and r.detail.startswith("joint7") for r in stopped)


def test_best_solution_turns_the_base_less_than_a_typical_start_but_not_negligibly(measured):
    best = measured["best"]
    typical = np.median([per_100_deg(t) for t in measured["raw"] if t.result.arc_deg >= 20.0])
    assert per_100_deg(best) < 0.75 * typical
    assert np.degrees(best.base_attitude_change.max()) > 3.0  # deg over the arc: not constant
