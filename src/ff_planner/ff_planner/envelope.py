"""The capture envelope: section 5's optimisation swept over the target's motion (issue 14).

A sweep is a grid of points, each a :class:`PlanningProblem` that differs from a base problem only in
the target's motion: a curve (a uniform spin about a principal axis, or a torque-free tumble from an
initial angular velocity along a direction of the target frame) times a spin rate (deg/s; 0: the target
at rest). Every point is solved as the planner solves one request — the same starts, the same
:func:`ff_planner.search.optimize_start` — with one task per start, so the work spreads over local
worker processes (:class:`LocalEngine`, the default) or a Dask distributed cluster
(:class:`DaskEngine`), results gathered as they finish. A point with space-filling starts has one more
task first: its screening.

Resumable: each task's result is kept in a :class:`ResultCache` under the SHA-256 of its content (the
problem with every default filled in — robot and target URDF text included —, the settings with their
seed, the start), so an interrupted or extended sweep computes only what is missing. Each task is a
deterministic computation run with single-threaded BLAS (the local pool pins it; a Dask nanny does by
default), so the same seed gives the same table locally and on a cluster.

>>> points = sweep_points([Curve("tumble", (0.0, 0.6, 0.8))], [5.0])
>>> [round(w, 6) for w in point_problem(PlanningProblem(), points[0]).initial_angular_velocity]
[0.0, 0.05236, 0.069813]
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import os
import pathlib
import queue
import time
from collections.abc import Callable, Sequence

import numpy as np

from ff_planner.cost import attitude_change
from ff_planner.planner import Planner
from ff_planner.problem import PlanningProblem
from ff_planner.search import optimize_start
from ff_planner.settings import NO_STARTS, OptimizerSettings
from ff_planner.starts import Start, given_starts, sample_starts
from ff_planner.worker import worker_cost

CACHE_VERSION = 1
"""Part of every cache key: bumped when a task's computation changes, so old results are not reused."""
RISE_TOLERANCE_DEG = 0.5
"""An arc higher at a faster rate by more than this (deg, SLSQP's tolerance is 0.36) is reported."""
KINDS = ("spin", "tumble")


@dataclasses.dataclass(frozen=True)
class Curve:
    """One curve of the envelope: the direction of the target's angular velocity (target frame).

    ``spin``: a uniform spin about ``axis`` (a principal axis; the docking point's circle is about it).
    ``tumble``: a torque-free tumble from the initial angular velocity rate * ``axis`` (Euler's
    equations with the target's inertia), the docking point's circle about the base problem's spin axis.
    """

    kind: str
    axis: tuple[float, ...]

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"curve kind must be one of {KINDS}, got {self.kind!r}")
        axis = np.asarray(self.axis, dtype=float)
        if axis.shape != (3,) or not np.isfinite(axis).all() or np.linalg.norm(axis) < 1e-9:
            raise ValueError(f"{self.kind} axis must be 3 finite numbers, not all zero, got {self.axis!r}")
        object.__setattr__(self, "axis", tuple((axis / np.linalg.norm(axis)).tolist()))

    @property
    def label(self) -> str:
        return f"{self.kind} ({', '.join(f'{v:.3g}' for v in self.axis)})"


@dataclasses.dataclass(frozen=True)
class SweepPoint:
    curve: Curve
    spin_rate_deg_s: float


def sweep_points(curves: Sequence[Curve], spin_rates_deg_s: Sequence[float]) -> list[SweepPoint]:
    """The grid in table order: curve by curve, rates as given."""
    for rate in spin_rates_deg_s:
        if not (math.isfinite(rate) and rate >= 0.0):
            raise ValueError(f"spin rates must be finite and >= 0 deg/s, got {rate!r}")
    return [SweepPoint(curve, float(rate)) for curve in curves for rate in spin_rates_deg_s]


def point_problem(base: PlanningProblem, point: SweepPoint) -> PlanningProblem:
    """The base problem with the point's target motion (ValueError e.g. for a spin off the principal axes)."""
    rate = math.radians(point.spin_rate_deg_s)
    if point.curve.kind == "spin":
        return base.replace(spin_rate=rate, spin_axis=point.curve.axis, initial_angular_velocity=None)
    return base.replace(initial_angular_velocity=tuple(rate * np.array(point.curve.axis)))


def problem_dict(problem: PlanningProblem, settings: OptimizerSettings) -> dict:
    """The problem as solved, every default filled in, as the planner node's ``problem`` field: rebuild
    it with ``PlanningProblem(**d["problem"])`` and ``OptimizerSettings(**d["settings"])``."""
    return {"problem": dataclasses.asdict(problem), "settings": dataclasses.asdict(settings)}


def content_key(*parts) -> str:
    """SHA-256 of the parts' canonical JSON (and :data:`CACHE_VERSION`)."""
    text = json.dumps([CACHE_VERSION, *parts], sort_keys=True, separators=(",", ":"), default=list)
    return hashlib.sha256(text.encode()).hexdigest()


# ------------------------------------------------------------------------------------------ tasks
def screening_task(problem: PlanningProblem, settings: OptimizerSettings) -> dict:
    """A point's space-filling starts (run in a worker): their joint values and the simulations spent."""
    starts, evaluations = sample_starts(problem, settings)
    return {"starts": [[s.origin, list(s.q0)] for s in starts], "evaluations": evaluations}


def start_task(problem: PlanningProblem, start: Start, settings: OptimizerSettings) -> dict:
    """One optimisation start (run in a worker), as plain data: its row of the point's table, and the
    base attitude change along the tracked arc from its best configuration."""
    cost = worker_cost(problem)
    outcome = optimize_start(cost, start, settings)
    trajectory = cost.trajectory(outcome.q)
    result = outcome.result
    return {
        "origin": outcome.origin,
        "initial_joint_positions": outcome.initial_q.tolist(),
        "initial_arc_deg": outcome.initial_arc_deg,
        "joint_positions": outcome.q.tolist(),
        "arc_deg": result.arc_deg,
        "stop_reason": result.stop_reason.value,
        "stop_detail": result.detail,
        "stop_time": result.stop_time,
        "base_attitude_change_deg": math.degrees(float(attitude_change(trajectory.base_pose).max())),
        "evaluations": outcome.evaluations + 1,  # and the trajectory's
        "iterations": outcome.iterations,
        "message": outcome.message,
        "cpu_time": outcome.cpu_time,
    }


# ------------------------------------------------------------------------------------------ cache
class ResultCache:
    """Task results as JSON files named by their content key; written atomically (a sweep killed while
    writing leaves no partial entry). ``directory`` None: nothing kept."""

    def __init__(self, directory: str | os.PathLike | None):
        self.directory = None if directory is None else pathlib.Path(directory)

    def _path(self, key: str) -> pathlib.Path:
        return self.directory / key[:2] / f"{key}.json"

    def get(self, key: str) -> dict | None:
        if self.directory is None:
            return None
        try:
            return json.loads(self._path(key).read_text())
        except (FileNotFoundError, json.JSONDecodeError):
            return None

    def put(self, key: str, value: dict) -> None:
        if self.directory is None:
            return
        path = self._path(key)
        path.parent.mkdir(parents=True, exist_ok=True)
        partial = path.with_suffix(f".{os.getpid()}.partial")
        partial.write_text(json.dumps(value))
        os.replace(partial, path)

    def __len__(self) -> int:
        return 0 if self.directory is None else sum(1 for _ in self.directory.glob("*/*.json"))


# ---------------------------------------------------------------------------------------- engines
class LocalEngine:
    """Worker processes on this machine: the planner's pool (:mod:`ff_planner.pool`, single-threaded BLAS)."""

    def __init__(self, workers: int | None = None):
        self._planner = Planner(workers)
        self.workers = self._planner.workers

    @property
    def description(self) -> str:
        return f"{self.workers} local worker processes"

    def submit(self, function: Callable, *args):
        return self._planner.submit(function, *args)

    def close(self) -> None:
        self._planner.close()


class DaskEngine:
    """A Dask distributed cluster: ``address`` of its scheduler (``tcp://HOST:PORT``), or a
    ``distributed.Client``/``LocalCluster`` address. Workers need ff installed (the same versions)."""

    def __init__(self, address: str, timeout: float = 60.0):
        from distributed import Client

        self._client = Client(address, timeout=timeout)
        self._client.wait_for_workers(1, timeout=timeout)
        self.address = address
        self.workers = sum(w["nthreads"] for w in self._client.scheduler_info()["workers"].values())
        self.description = f"Dask scheduler {address}, {self.workers} worker threads at the start"

    def submit(self, function: Callable, *args):
        return self._client.submit(function, *args, pure=False)

    def close(self) -> None:
        self._client.close()


# ------------------------------------------------------------------------------------------ sweep
@dataclasses.dataclass
class Progress:
    """What a progress callback sees after each finished task."""

    done: int
    total: int
    computed: int
    cached: int
    elapsed: float

    @property
    def eta(self) -> float | None:
        """Seconds left at the rate of the tasks computed so far (None before the first)."""
        if not self.computed:
            return None
        return self.elapsed / self.computed * (self.total - self.done)


@dataclasses.dataclass
class _PointState:
    point: SweepPoint
    problem: PlanningProblem
    starts: list[Start]
    rows: dict[int, dict] = dataclasses.field(default_factory=dict)
    screening_evaluations: int = 0


def run_sweep(
    base: PlanningProblem,
    settings: OptimizerSettings,
    points: Sequence[SweepPoint],
    engine,
    cache: ResultCache,
    on_progress: Callable[[Progress], None] | None = None,
) -> dict:
    """Solve every point; the envelope as JSON-able data (``points``, ``notes``, counts, time).

    Every point's problem is built and checked before any work (ValueError naming the point)."""
    began = time.perf_counter()
    states = []
    for point in points:
        try:
            problem = point_problem(base, point)
        except ValueError as error:
            raise ValueError(f"{point.curve.label} at {point.spin_rate_deg_s} deg/s: {error}") from None
        starts = given_starts(problem, settings)
        if not (starts or settings.sample_starts):
            raise ValueError(NO_STARTS)
        states.append(_PointState(point, problem, starts))
    finished: queue.Queue = queue.Queue()
    counts = {"total": 0, "done": 0, "computed": 0, "cached": 0}

    def schedule(key: str, index: int, what, function, *args) -> None:
        counts["total"] += 1
        value = cache.get(key)
        if value is not None:
            finished.put((key, index, what, value, False))
            return
        future = engine.submit(function, *args)
        future.add_done_callback(lambda f: finished.put((key, index, what, f, True)))

    def schedule_start(index: int, number: int) -> None:
        state = states[index]
        start = state.starts[number]
        key = content_key("start", problem_dict(state.problem, settings), dataclasses.asdict(start))
        schedule(key, index, number, start_task, state.problem, start, settings)

    for index, state in enumerate(states):
        if settings.sample_starts:
            key = content_key("screening", problem_dict(state.problem, settings))
            schedule(key, index, "screening", screening_task, state.problem, settings)
            counts["total"] += settings.sample_starts  # expected; corrected once screened
        for number in range(len(state.starts)):
            schedule_start(index, number)
    while counts["done"] < counts["total"]:
        try:
            key, index, what, value, computed = finished.get(timeout=0.2)  # Ctrl-C stays responsive
        except queue.Empty:
            continue
        if computed:
            value = value.result()  # a task's exception surfaces here
            cache.put(key, value)
        counts["done"] += 1
        counts["computed" if computed else "cached"] += 1
        state = states[index]
        if what == "screening":
            state.screening_evaluations = value["evaluations"]
            counts["total"] -= settings.sample_starts
            first = len(state.starts)
            state.starts += [Start(origin, tuple(q)) for origin, q in value["starts"]]
            if not state.starts:
                point = state.point
                raise ValueError(f"{point.curve.label} at {point.spin_rate_deg_s} deg/s: {NO_STARTS}")
            for number in range(first, len(state.starts)):
                schedule_start(index, number)
        else:
            state.rows[what] = value
        if on_progress is not None:
            on_progress(Progress(elapsed=time.perf_counter() - began, **counts))
    table = [_point_row(state, settings) for state in states]
    return {
        "points": table,
        "notes": monotonicity_notes(table),
        "max_arc_deg": base.max_arc_deg,
        "tasks": counts["total"],
        "computed": counts["computed"],
        "cached": counts["cached"],
        "compute_time": time.perf_counter() - began,
    }


def _point_row(state: _PointState, settings: OptimizerSettings) -> dict:
    """A point of the envelope: its best start (the longest arc, first in start order on ties)."""
    rows = [state.rows[number] for number in sorted(state.rows)]
    best = max(rows, key=lambda row: row["arc_deg"])  # max keeps the first of equal arcs
    point = state.point
    return {
        "curve": point.curve.label,
        "kind": point.curve.kind,
        "axis": list(point.curve.axis),
        "spin_rate_deg_s": point.spin_rate_deg_s,
        "arc_deg": best["arc_deg"],
        "stop_reason": best["stop_reason"],
        "stop_detail": best["stop_detail"],
        "stop_time": best["stop_time"],
        "base_attitude_change_deg": best["base_attitude_change_deg"],
        "best_start": best["origin"],
        "initial_joint_positions": best["initial_joint_positions"],
        "joint_positions": best["joint_positions"],
        "evaluations": state.screening_evaluations + sum(row["evaluations"] for row in rows),
        "starts": [{k: v for k, v in row.items() if k != "cpu_time"} for row in rows],
        "problem": problem_dict(state.problem, settings),
    }


def monotonicity_notes(table: Sequence[dict]) -> list[str]:
    """Where a curve's arc rises with the spin rate, and why.

    Without the null-space terms of eq. (3) the arm follows the same path at any rate, traversed
    proportionally faster, so the arc from a start cannot rise with the rate (test_planner_envelope.py).
    The planner's null-space motion (manipulability, joint-limit and distance gradients) runs on its own
    time scale, independent of the rate, and the optimum may move to another basin, so a rise is
    possible: each one of more than :data:`RISE_TOLERANCE_DEG` between consecutive rates of a curve gets
    a note saying whether the best starts differ or the same start stops for another reason."""
    notes = []
    curves: dict[str, list[dict]] = {}
    for row in table:
        curves.setdefault(row["curve"], []).append(row)
    for curve, rows in curves.items():
        rows = sorted(rows, key=lambda row: row["spin_rate_deg_s"])
        for slower, faster in itertools.pairwise(rows):
            if faster["arc_deg"] <= slower["arc_deg"] + RISE_TOLERANCE_DEG:
                continue
            same_start = slower["best_start"] == faster["best_start"] and slower.get(
                "initial_joint_positions"
            ) == faster.get("initial_joint_positions")
            if not same_start:
                why = (
                    f"the best start differs ({slower['best_start']} vs {faster['best_start']}; space-filling "
                    "starts are screened per point): the multi-start search found a better basin at the "
                    "faster rate, a local optimum at the slower"
                )
            else:
                why = (
                    f"the same start ({faster['best_start']}) is stopped by {slower['stop_reason']} at the "
                    f"slower rate, {faster['stop_reason']} at the faster: the null-space motion does not "
                    "scale with the rate"
                )
            notes.append(
                f"{curve}: arc rises from {slower['arc_deg']:.1f} deg at {slower['spin_rate_deg_s']:g} deg/s "
                f"to {faster['arc_deg']:.1f} deg at {faster['spin_rate_deg_s']:g} deg/s: {why}"
            )
    return notes


# ----------------------------------------------------------------------------------------- output
CSV_COLUMNS = (
    "curve",
    "spin_rate_deg_s",
    "arc_deg",
    "stop_reason",
    "stop_detail",
    "stop_time",
    "base_attitude_change_deg",
    "best_start",
    "evaluations",
)


def write_csv(envelope: dict, path: str | os.PathLike) -> None:
    """One row per point, the best start's joint values last (q1..qn, rad)."""
    import csv

    points = envelope["points"]
    joints = len(points[0]["joint_positions"]) if points else 0
    with open(path, "w", newline="") as stream:
        writer = csv.writer(stream)
        writer.writerow([*CSV_COLUMNS, *(f"q{j + 1}" for j in range(joints))])
        for point in points:
            writer.writerow([*(point[c] for c in CSV_COLUMNS), *point["joint_positions"]])


STOP_COLOURS = {
    "arc_cap": "tab:green",
    "joint_limit": "tab:orange",
    "joint_rate": "tab:red",
    "distance": "tab:purple",
    "manipulability": "tab:blue",
    "resolver": "tab:gray",
}


def write_png(envelope: dict, path: str | os.PathLike) -> None:
    """Arc against spin rate, one curve per axis/tumble, each point coloured by what stopped it, the cap
    marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axis = plt.subplots(figsize=(8.0, 5.0))
    curves: dict[str, list[dict]] = {}
    for point in envelope["points"]:
        curves.setdefault(point["curve"], []).append(point)
    markers = "osD^vP*X"
    for k, (curve, points) in enumerate(curves.items()):
        points = sorted(points, key=lambda p: p["spin_rate_deg_s"])
        rates = [p["spin_rate_deg_s"] for p in points]
        arcs = [p["arc_deg"] for p in points]
        axis.plot(rates, arcs, color="0.6", linewidth=1.0, zorder=1)
        axis.scatter(
            rates,
            arcs,
            c=[STOP_COLOURS.get(p["stop_reason"], "k") for p in points],
            marker=markers[k % len(markers)],
            s=45,
            zorder=2,
            edgecolors="k",
            linewidths=0.5,
        )
        axis.plot([], [], color="0.4", marker=markers[k % len(markers)], linestyle="-", label=curve)
    cap = envelope["max_arc_deg"]
    axis.axhline(cap, color="k", linestyle="--", linewidth=0.8)
    axis.annotate(f"{cap:g}° cap", (0.01, cap), xycoords=("axes fraction", "data"), va="bottom", fontsize=8)
    seen = {p["stop_reason"] for p in envelope["points"]}
    for reason, colour in STOP_COLOURS.items():
        if reason in seen:
            axis.scatter([], [], color=colour, edgecolors="k", linewidths=0.5, label=f"stopped by {reason}")
    axis.set_xlabel("target spin rate (deg/s)")
    axis.set_ylabel("arc tracked from the best start (deg)")
    axis.set_ylim(0.0, cap * 1.08)
    axis.set_title("Capture envelope")
    axis.legend(fontsize=8, loc="best")
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
