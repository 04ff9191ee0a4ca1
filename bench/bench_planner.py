"""Planner: the 5-start optimisation of the reference problem against the paper's one minute, and
against a high-budget global search in the same run.

Rows:
- pool start: worker processes up (ff_planner.pool), paid once per node;
- SLSQP, 5 starts: the five Figure-4 sets on the reference problem (the paper's; the node's defaults:
  dt, iterations), wall time on all cores (the paper: about one minute; aim <= 6 s), the CPU time the
  starts took (what the wall time would be on idle cores, times the number of workers, if the starts
  balanced), evaluations (tracking simulations), the arc per start and the best;
- the node's default request: the same plus three space-filling starts, the longest-tracking of
  256 Sobol points (3 x 64, rounded up to a power of two; their screening simulations count as evaluations);
- a derivative-free method on the same starts and budget, for comparison;
- differential evolution (scipy, Sobol initial population, the t = 0 constraints as constraints, up to
  DE_GENERATIONS x 56 evaluations, three times the 5-start budget; it stops earlier once its population
  has converged), in the same run: best arc / DE's, aim >= 0.95;
- the cost of one tracking step (CPU µs, in this process, over the 5 starts' best tracks);
- the best start re-tracked at dt = 0.01 s (the node suite's 100 Hz): the arc ff_sim + ff_teleop
  would achieve, next to the prediction.

Every run solves the paper's pure scheme (``PlanningProblem.paper_scheme``, ff_planner.problem.PAPER_SCHEME)
with the node's dt and integrator. The machine is shared: the load average is printed with each run.
Run with the workspace sourced: ``python bench/bench_planner.py``.
"""

import os
import sys
import time

import numpy as np
from scipy.optimize import NonlinearConstraint, differential_evolution

from ff_planner.cost import TrackingCost
from ff_planner.optimize import OptimizerSettings, Planner, negative_arc
from ff_planner.problem import FIGURE_4_ARCS_DEG, PlanningProblem

NODE_DEFAULTS = {"dt": 0.5, "integration_method": "midpoint"}  # config/planner.yaml
# Against the paper's Figure 4: its pure scheme (pseudo-inverse (2), K = 1, none of ff_teleop's guards),
# not the suite's defaults (ff_teleop's damped resolver, K = 2, joint margin and barriers).
DE_POPULATION = 8  # x 7 parameters = 56 per generation
DE_GENERATIONS = 14


def _row(name: str, answer, load: float) -> dict:
    return {
        "run": name,
        "wall (s)": answer.compute_time,
        "cpu (s)": sum(s.cpu_time for s in answer.starts),
        "evaluations": answer.evaluations,
        "arcs (deg)": " ".join(f"{s.arc_deg:.0f}" for s in answer.starts),
        "best (deg)": answer.best.arc_deg,
        "stops": " ".join(s.result.stop_reason.value for s in answer.starts),
        "load": load,
    }


def run() -> list[dict]:
    problem = PlanningProblem.paper_scheme(**NODE_DEFAULTS)
    settings = OptimizerSettings(sample_starts=0)
    rows = []
    began = time.perf_counter()
    with Planner() as planner:
        threads = planner.worker_thread_counts()
        rows.append(
            {
                "run": f"pool start ({planner.workers} workers, threads {[t for t, _ in threads]})",
                "wall (s)": time.perf_counter() - began,
                "load": os.getloadavg()[0],
            }
        )
        slsqp = planner.optimize(problem, settings)
        rows.append(_row("SLSQP, 5 Figure-4 starts", slsqp, os.getloadavg()[0]))
        cobyqa = planner.optimize(problem, OptimizerSettings(sample_starts=0, method="COBYQA"))
        rows.append(_row("COBYQA, same starts and budget", cobyqa, os.getloadavg()[0]))
        default = planner.optimize(problem, OptimizerSettings(sample_starts=3))
        rows.append(
            _row("SLSQP, node default (5 Figure-4 + 3 screened samples)", default, os.getloadavg()[0])
        )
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
        rows.append(
            {
                "run": "differential evolution",
                "wall (s)": time.perf_counter() - began,
                "evaluations": search.nfev,
                "best (deg)": best_de,
                "ratio": f"5 starts {slsqp.best.arc_deg / best_de:.3f}, default {default.best.arc_deg / best_de:.3f}",
                "load": os.getloadavg()[0],
            }
        )
    rows.append(_tracking_step_row(cost, [s.q for s in slsqp.starts]))
    node_suite = TrackingCost(problem.replace(dt=0.01, integration_method="rk4"))
    for name, answer in (("5 starts", slsqp), ("default", default)):
        fine = node_suite.evaluate(answer.best.q)
        rows.append(
            {
                "run": f"best of {name} re-tracked at dt = 0.01 s (node suite)",
                "best (deg)": fine.arc_deg,
                "stops": fine.stop_reason.value,
                "ratio": f"predicted - this: {answer.best.arc_deg - fine.arc_deg:+.2f} deg",
            }
        )
    rows.append(
        {
            "run": "paper, Figure 4",
            "wall (s)": 60.0,
            "arcs (deg)": " ".join(f"{a:.0f}" for a in FIGURE_4_ARCS_DEG),
            "best (deg)": max(FIGURE_4_ARCS_DEG),
        }
    )
    return rows


def _tracking_step_row(cost: TrackingCost, configurations, repeats: int = 5) -> dict:
    """CPU time per tracking step (resolver, plant, integrator, constraint checks) in this process: the
    fastest of ``repeats`` passes over the tracks from ``configurations``."""
    fastest, steps = float("inf"), 0
    for _ in range(repeats):
        began = time.process_time()
        steps = sum(cost.evaluate(q).steps for q in configurations)
        fastest = min(fastest, time.process_time() - began)
    return {
        "run": f"one tracking step, in this process (the 5 starts' best tracks, {steps} steps)",
        "µs/step (CPU)": fastest / steps * 1e6,
        "load": os.getloadavg()[0],
    }


def attitude_per_100_deg(trajectory) -> float:
    """Largest base attitude change along a tracked arc (deg) per 100 deg of that arc."""
    return (
        float(np.degrees(trajectory.base_attitude_change.max()))
        / max(trajectory.result.arc_deg, 1e-9)
        * 100.0
    )


def findings(samples: int = 512, dt_starts: int = 16) -> dict[str, list[dict]]:
    """The paper's qualitative findings measured on our model (the numbers of docs/planner.md).

    In this process, sequentially (slow, ~2 min): the default request's starts optimised, the stop
    reasons of ``samples`` Sobol points tracked from themselves, the base attitude along the tracked
    arcs, and the arc's dependence on the tracking step.
    """
    import collections

    from ff_planner.optimize import build_starts, optimize_start, sobol_candidates

    problem = PlanningProblem.paper_scheme(**NODE_DEFAULTS)
    cost = TrackingCost(problem)
    tables: dict[str, list[dict]] = {}
    outcomes = [
        optimize_start(cost, start, OptimizerSettings())
        for start in build_starts(problem, OptimizerSettings(sample_starts=8))
    ]
    rows = []
    for outcome in outcomes:
        trajectory = cost.trajectory(outcome.q)
        rows.append(
            {
                "start": outcome.origin,
                "from guess (deg)": outcome.initial_arc_deg,
                "optimised (deg)": outcome.arc_deg,
                "stop": f"{outcome.result.stop_reason.value} {outcome.result.detail}".strip(),
                "max base attitude change (deg)": float(np.degrees(trajectory.base_attitude_change.max())),
                "per 100 deg of arc": attitude_per_100_deg(trajectory),
                "initial distance margin (m)": float(cost.initial_margins(outcome.initial_q)[2]),
            }
        )
    tables["starts (default request, optimised)"] = rows
    candidates = sobol_candidates(problem, samples, seed=1)
    feasible = [q for q in candidates if (cost.initial_margins(q) > 0.0).all()]
    trajectories = [cost.trajectory(q) for q in feasible]
    results = [t.result for t in trajectories]
    reasons = collections.Counter(r.stop_reason.value for r in results)
    joints = collections.Counter(r.detail for r in results if r.detail)
    arcs = np.array([r.arc_deg for r in results])
    drift = [attitude_per_100_deg(t) for t in trajectories if t.result.arc_deg >= 20.0]
    tables["stop reasons, Sobol starts tracked from themselves"] = [
        {
            "sample": f"{len(feasible)} of {len(candidates)} feasible at t = 0",
            **dict(reasons.most_common()),
            "arc median (deg)": float(np.median(arcs)),
            "arc 90th pct (deg)": float(np.percentile(arcs, 90)),
            "at the cap": int((arcs >= problem.max_arc_deg - 1e-9).sum()),
        },
        {"sample": "joint behind the stop", **dict(joints.most_common(6))},
        {
            "sample": f"base attitude change per 100 deg of arc, {len(drift)} starts tracking >= 20 deg",
            "median": float(np.median(drift)),
            "10th pct": float(np.percentile(drift, 10)),
            "90th pct": float(np.percentile(drift, 90)),
        },
    ]
    fine = TrackingCost(problem.replace(dt=0.01, integration_method="rk4"))
    chosen = feasible[:dt_starts]
    reference = np.array([fine.evaluate(q).arc_deg for q in chosen])
    rows = []
    for dt in (0.1, 0.25, 0.5):
        for method in ("rk4", "midpoint"):
            coarse = TrackingCost(problem.replace(dt=dt, integration_method=method))
            difference = np.abs(np.array([coarse.evaluate(q).arc_deg for q in chosen]) - reference)
            rows.append(
                {
                    "dt (s)": dt,
                    "integrator": method,
                    "max |arc - arc(dt 0.01)| (deg)": float(difference.max()),
                    "median (deg)": float(np.median(difference)),
                    "starts": len(chosen),
                }
            )
    tables["tracking step vs the node suite's 0.01 s"] = rows
    return tables


if __name__ == "__main__":
    from run_all import format_table

    if "--findings" in sys.argv:
        for title, rows in findings().items():
            print(f"\n### {title}\n")
            print(format_table(rows), flush=True)
    else:
        print(format_table(run()))
