"""Optimal initial configuration of a free-floating chaser (paper section 5), ROS-free.

- :mod:`ff_planner.problem`: the problem of section 5.2 (:class:`PlanningProblem`, the paper's defaults).
- :mod:`ff_planner.cost`: Figure 3's cost, the arc tracked from q0 (:class:`TrackingCost`).
- :mod:`ff_planner.optimize`: multi-start SQP over a worker pool (:class:`Planner`, :func:`optimize`), the
  names of :mod:`ff_planner.settings`, :mod:`ff_planner.starts`, :mod:`ff_planner.search`,
  :mod:`ff_planner.planner` and :mod:`ff_planner.worker` in one place (its workers: :mod:`ff_planner.pool`).

>>> from ff_planner import PlanningProblem, TrackingCost
>>> TrackingCost(PlanningProblem(max_arc_deg=5.0)).evaluate([0.74, -1.47, -1.09, 1.68, 1.13, 2.61, -0.17]).arc_deg
5.0

Names are loaded on first use, so ``ff --help`` (which imports :mod:`ff_planner.nodes.optimize_cli`) stays light.
The function :func:`ff_planner.optimize.optimize` is not among them: the package's attribute ``optimize``
is its submodule (Python binds it there on import), so ``from ff_planner.optimize import optimize``.
"""

import importlib

_EXPORTS = {
    "FIGURE_4_SETS": "ff_planner.problem",
    "PlanningProblem": "ff_planner.problem",
    "StopReason": "ff_planner.cost",
    "TrackingCost": "ff_planner.cost",
    "TrackingResult": "ff_planner.cost",
    "TrackingTrajectory": "ff_planner.cost",
    "METHODS": "ff_planner.optimize",
    "Optimization": "ff_planner.optimize",
    "OptimizerSettings": "ff_planner.optimize",
    "Planner": "ff_planner.optimize",
    "Start": "ff_planner.optimize",
    "StartOutcome": "ff_planner.optimize",
    "build_starts": "ff_planner.optimize",
    "optimize_start": "ff_planner.optimize",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name not in _EXPORTS:
        raise AttributeError(f"module 'ff_planner' has no attribute {name!r}")
    return getattr(importlib.import_module(_EXPORTS[name]), name)
