"""Capture envelope (issue 14): a 10-point sweep on local worker processes and on a Dask LocalCluster of
the same size (real scheduler and worker processes), their overhead ratio, tasks per second per worker,
and the wall time of a 1,000-point sweep on N machines projected from it; the tracking step against one
J* + manipulability call in the same run (aim <= 6x).

The sweep: the reference problem with the suite's defaults (ff_teleop's resolver and gain; dt 0.5 s), 2 deg/s to 10 deg/s in 5 rates, uniform spin and one
torque-free tumble (10 points), one start per point (the test's long-tracking guess, 5 SLSQP
iterations), no cache. Both engines get the same tasks; the tables must agree (asserted).

The projection assumes tasks cost what these do (``make envelope``'s points are 4 tasks: a screening
and three starts; the planner's default request would be 9) and machines of this one's speed with
``W`` = 2 workers each: ``wall(1000 points) = 1000 * 4 / (N * W * tasks_per_s_per_worker)``, the
cluster's per-task overhead included in the Dask figure. The machine is shared: the load is printed.
Run with the workspace sourced: ``python bench/bench_envelope.py``.
"""

import os
import time

import numpy as np

import ff_kinematics as ff
from ff_planner.cost import TrackingCost
from ff_planner.envelope import Curve, DaskEngine, LocalEngine, ResultCache, run_sweep, sweep_points
from ff_planner.optimize import OptimizerSettings
from ff_planner.problem import PlanningProblem

WORKERS = 2
START = (0.73966948, -1.47346347, -1.08545492, 1.67901817, 1.132811, 2.60860607, -0.16862161)
RATES = (2.0, 4.0, 6.0, 8.0, 10.0)
CURVES = (Curve("spin", (0.0, 0.0, 1.0)), Curve("tumble", (0.5, 0.0, 1.0)))
TASKS_PER_POINT = 4  # make envelope's points: one screening task and three space-filling starts


def _sweep(engine, problem, settings, points):
    began = time.perf_counter()
    envelope = run_sweep(problem, settings, points, engine, ResultCache(None))
    return envelope, time.perf_counter() - began


def run() -> list[dict]:
    problem = PlanningProblem(dt=0.5, integration_method="midpoint")
    settings = OptimizerSettings(figure4_sets=False, initial_guesses=(START,), sample_starts=0)
    points = sweep_points(CURVES, RATES)
    rows = []
    local = LocalEngine(WORKERS)
    try:
        rows.append(local.submit(_step_ratio_row, problem).result())  # in a worker: BLAS single-threaded
        _sweep(local, problem, settings, points[:2])  # warm the workers (imports, robot loads)
        local_envelope, local_wall = _sweep(local, problem, settings, points)
    finally:
        local.close()
    from distributed import LocalCluster

    with LocalCluster(
        n_workers=WORKERS, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        dask = DaskEngine(cluster.scheduler_address)
        try:
            _sweep(dask, problem, settings, points[:2])
            dask_envelope, dask_wall = _sweep(dask, problem, settings, points)
        finally:
            dask.close()
    assert dask_envelope["points"] == local_envelope["points"], "the engines disagree"
    tasks = local_envelope["tasks"]
    for name, wall in (("local processes", local_wall), ("Dask LocalCluster (processes)", dask_wall)):
        rate = tasks / wall / WORKERS
        rows.append(
            {
                "run": f"10-point sweep, {name}, {WORKERS} workers",
                "wall (s)": wall,
                "tasks": tasks,
                "tasks/s/worker": rate,
                "ratio": f"{wall / local_wall:.3f} of local",
                "1000 points, 1 machine (h)": 1000 * TASKS_PER_POINT / (WORKERS * rate) / 3600,
                "on 10 machines (min)": 1000 * TASKS_PER_POINT / (10 * WORKERS * rate) / 60,
                "load": os.getloadavg()[0],
            }
        )
    rows.append(
        {
            "run": "arcs (deg), spin then tumble",
            "wall (s)": "",
            "tasks": " ".join(f"{p['arc_deg']:.0f}" for p in local_envelope["points"]),
        }
    )
    return rows


def _step_ratio_row(problem: PlanningProblem, repeats: int = 5) -> dict:
    """CPU µs of one tracking step (tracks from the start at 4 deg/s) and of one J* + manipulability
    call on the states of that track, in the same process and run: the ratio the issue bounds (<= 6).
    Top-level, so a worker process can run it."""
    cost = TrackingCost(problem)
    trajectory = cost.trajectory(START)
    robot = cost.robot
    states = list(zip(trajectory.q, trajectory.base_pose, strict=True))
    step, call = float("inf"), float("inf")
    for _ in range(repeats):
        began = time.process_time()
        steps = cost.evaluate(START).steps
        step = min(step, (time.process_time() - began) / steps)
        began = time.process_time()
        for q, pose in states:
            ff.manipulability(robot.generalized_jacobian(q, pose))
        call = min(call, (time.process_time() - began) / len(states))
    return {
        "run": f"tracking step vs J* + manipulability ({len(states)} states)",
        "wall (s)": "",
        "µs/step": step * 1e6,
        "µs J*+m": call * 1e6,
        "ratio": f"{step / call:.2f}x (aim <= 6)",
        "load": os.getloadavg()[0],
        "arc (deg)": float(np.round(trajectory.result.arc_deg, 3)),
    }


if __name__ == "__main__":
    from run_all import format_table

    print(format_table(run()))
