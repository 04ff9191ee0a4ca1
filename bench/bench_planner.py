"""Planner: the 5-start optimisation of the reference problem against the paper's one minute, and
against a high-budget global search in the same run.

Rows:
- pool start: worker processes up (forkserver, imports), paid once per node;
- SLSQP, 5 starts: the five Figure-4 sets on the reference problem (the paper's; the node's defaults:
  dt, iterations), wall time on all cores (the paper: about one minute; aim <= 6 s), evaluations (tracking
  simulations), the arc per start and the best;
- a derivative-free method on the same starts and budget, for comparison;
- differential evolution (scipy, Sobol initial population, the t = 0 constraints as constraints),
  a budget about ten times the 5-start one, in the same run: best arc / DE's, aim >= 0.95;
- the best start re-tracked at dt = 0.01 s (the node suite's 100 Hz): the arc ff_sim + ff_teleop
  would achieve, next to the prediction.

The machine is shared: the load average is printed with each run.
Run with the workspace sourced: ``python bench/bench_planner.py``.
"""

import os
import time

import numpy as np
from scipy.optimize import NonlinearConstraint, differential_evolution

from ff_planner.cost import TrackingCost
from ff_planner.optimize import OptimizerSettings, Planner, negative_arc
from ff_planner.problem import FIGURE_4_ARCS_DEG, PlanningProblem

NODE_DEFAULTS = {"dt": 0.5, "integration_method": "midpoint"}  # config/planner.yaml
DE_POPULATION = 8  # x 7 parameters = 56 per generation
DE_GENERATIONS = 14


def _row(name: str, answer, load: float) -> dict:
    return {
        "run": name,
        "wall (s)": answer.compute_time,
        "evaluations": answer.evaluations,
        "arcs (deg)": " ".join(f"{s.arc_deg:.0f}" for s in answer.starts),
        "best (deg)": answer.best.arc_deg,
        "stops": " ".join(s.result.stop_reason.value for s in answer.starts),
        "load": load,
    }


def run() -> list[dict]:
    problem = PlanningProblem(**NODE_DEFAULTS)
    settings = OptimizerSettings(sample_starts=0)
    rows = []
    began = time.perf_counter()
    with Planner() as planner:
        threads = planner.worker_thread_counts()
        rows.append({"run": f"pool start ({planner.workers} workers, threads {[t for t, _ in threads]})",
                     "wall (s)": time.perf_counter() - began, "load": os.getloadavg()[0]})
        slsqp = planner.optimize(problem, settings)
        rows.append(_row("SLSQP, 5 Figure-4 starts", slsqp, os.getloadavg()[0]))
        cobyqa = planner.optimize(problem, OptimizerSettings(sample_starts=0, method="COBYQA"))
        rows.append(_row("COBYQA, same starts and budget", cobyqa, os.getloadavg()[0]))
        default = planner.optimize(problem, OptimizerSettings(sample_starts=3))
        rows.append(_row("SLSQP, node default (5 Figure-4 + 3 screened samples)", default, os.getloadavg()[0]))
        cost = TrackingCost(problem)
        began = time.perf_counter()
        search = differential_evolution(
            negative_arc,
            list(zip(problem.lower, problem.upper, strict=True)),
            args=(problem,),
            constraints=NonlinearConstraint(lambda q: cost.initial_margins(q)[1:], 0.0, np.inf),
            popsize=DE_POPULATION,
            maxiter=DE_GENERATIONS,
            init="sobol",
            seed=0,
            polish=False,
            updating="deferred",
            workers=planner.map,
        )
        best_de = -search.fun
        rows.append({
            "run": "differential evolution",
            "wall (s)": time.perf_counter() - began,
            "evaluations": search.nfev,
            "best (deg)": best_de,
            "ratio": f"5 starts {slsqp.best.arc_deg / best_de:.3f}, default {default.best.arc_deg / best_de:.3f}",
            "load": os.getloadavg()[0],
        })
    node_suite = TrackingCost(problem.replace(dt=0.01, integration_method="rk4"))
    for name, answer in (("5 starts", slsqp), ("default", default)):
        fine = node_suite.evaluate(answer.best.q)
        rows.append({
            "run": f"best of {name} re-tracked at dt = 0.01 s (node suite)",
            "best (deg)": fine.arc_deg,
            "stops": fine.stop_reason.value,
            "ratio": f"predicted - this: {answer.best.arc_deg - fine.arc_deg:+.2f} deg",
        })
    rows.append({"run": "paper, Figure 4", "wall (s)": 60.0,
                 "arcs (deg)": " ".join(f"{a:.0f}" for a in FIGURE_4_ARCS_DEG), "best (deg)": max(FIGURE_4_ARCS_DEG)})
    return rows


if __name__ == "__main__":
    from run_all import format_table

    print(format_table(run()))
