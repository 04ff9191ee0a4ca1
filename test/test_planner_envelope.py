"""The capture envelope (issue 14): the tumbling target in the planner, and `ff envelope` — its points
against `optimize`, the cap at rest, the same table locally and on a Dask cluster of real scheduler and
worker processes, a killed sweep resumed from its cache, monotonicity or its reason.

Sweeps are tiny (one start, short arcs, two SLSQP iterations): the physics is the planner's, tested
elsewhere; here the sweep must reproduce it point by point.
"""

import itertools
import json
import math
import os
import pathlib
import signal
import socket
import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp

from ff_kinematics import TumblingTarget
from ff_planner.cost import TargetMotion, TrackingCost
from ff_planner.envelope import Curve, monotonicity_notes, point_problem, sweep_points
from ff_planner.optimize import OptimizerSettings, optimize
from ff_planner.problem import PlanningProblem
from ros_helpers import wait_until

LONG_ARC = (0.73966948, -1.47346347, -1.08545492, 1.67901817, 1.132811, 2.60860607, -0.16862161)
PROBLEM = PlanningProblem(dt=0.5, integration_method="midpoint", max_arc_deg=60.0)
SETTINGS = OptimizerSettings(
    figure4_sets=False, initial_guesses=(LONG_ARC,), sample_starts=1, seed=5, max_iterations=2
)
TUMBLE = (0.5, 0.0, 1.0)  # off the reference target's principal axes (inertia diag(82.3, 82.3, 98))
SWEEP_ARGS = [
    "--spin-rates", "0,2,4",
    "--spin-axis", "0,0,1",
    "--tumble", ",".join(map(str, TUMBLE)),
    "--no-figure4",
    "--guess", ",".join(map(str, LONG_ARC)),
    "--max-arc", "60",
    "--max-iterations", "2",
    "--samples", "1", "--seed", "5",  # a screened space-filling start: the seed matters
]  # fmt: skip
TOOL = [sys.executable, "-m", "ff_bringup.cli", "envelope"]


def envelope(tmp_path, name, *extra, cache=None, timeout=300):
    """Run `ff envelope` on the test sweep; its JSON (the CSV and PNG are written next to it)."""
    out = tmp_path / name
    out.mkdir()
    command = [*TOOL, *SWEEP_ARGS, "--json", str(out / "e.json"), "--csv", str(out / "e.csv")]
    command += ["--png", str(out / "e.png"), "--cache", str(cache or out / "cache"), *extra]
    done = subprocess.run(command, capture_output=True, text=True, timeout=timeout)
    assert done.returncode == 0, done.stderr
    return json.loads((out / "e.json").read_text()), done


@pytest.fixture(scope="module")
def local_sweep(tmp_path_factory):
    return envelope(tmp_path_factory.mktemp("local"), "run", "--workers", "2")


# ------------------------------------------------------------------------------ tumbling target
def test_principal_axis_tumble_is_the_uniform_spin():
    """Torque-free about a principal axis, the body rate stays constant: the same target motion (to
    the integrator's rounding) and the same tracking as the uniform spin, about z and about x."""
    for axis in ((0.0, 0.0, 1.0), (1.0, 0.0, 0.0)):
        spin = PROBLEM.replace(spin_axis=axis, spin_rate=math.radians(4.0))
        tumble = spin.replace(initial_angular_velocity=tuple(math.radians(4.0) * np.array(axis)))
        assert tumble.tumbling and not spin.tumbling
        a, b = TargetMotion.of(spin), TargetMotion.of(tumble)
        assert b.duration == pytest.approx(a.duration, rel=1e-9)
        n = min(len(a.time), len(b.time))
        np.testing.assert_allclose(b.pose[:n], a.pose[:n], atol=1e-9)
        np.testing.assert_allclose(b.twist[:n], a.twist[:n], atol=1e-12)
        ra, rb = TrackingCost(spin).evaluate(LONG_ARC), TrackingCost(tumble).evaluate(LONG_ARC)
        assert rb.stop_reason == ra.stop_reason
        assert rb.arc_deg == pytest.approx(ra.arc_deg, abs=1e-6)
        assert rb.stop_time == pytest.approx(ra.stop_time, abs=1e-6)


def _euler_reference(problem, times):
    """The target's attitude and body rate from scipy's adaptive integrator of Euler's equations and the
    quaternion kinematics (independent of ff_kinematics' RKMK4), at ``times``."""
    inertia = problem.satellite.inertia
    inverse = np.linalg.inv(inertia)
    q0 = pin.Quaternion(np.array(problem.target_orientation))  # (x, y, z, w)

    def rates(_t, state):
        w, x, y, z, qw = state[:3], *state[3:]
        wx, wy, wz = w
        quaternion_rate = 0.5 * np.array(
            [qw * wx + y * wz - z * wy, qw * wy + z * wx - x * wz, qw * wz + x * wy - y * wx,
             -x * wx - y * wy - z * wz]
        )  # fmt: skip
        return np.concatenate((inverse @ -np.cross(w, inertia @ w), quaternion_rate))

    state0 = np.concatenate((problem.initial_body_rate, q0.coeffs()))
    solution = solve_ivp(
        rates, (0.0, times[-1]), state0, t_eval=times, rtol=1e-11, atol=1e-13, method="DOP853"
    )
    return solution.y[3:].T, solution.y[:3].T


def test_non_principal_tumble_desired_trajectory_is_the_integrated_motion():
    """Off the principal axes the target nutates: the planner's sampled target motion (what its desired
    trajectory follows: the grasp frame on the target) equals ff_kinematics' integration at a fine step
    and an independent adaptive integration; the docking point's path is not a circle; the arc is the
    angle turned, the integral of |w| dt."""
    rate = math.radians(8.0)
    problem = PROBLEM.replace(
        initial_angular_velocity=tuple(rate * np.array(TUMBLE) / np.linalg.norm(TUMBLE))
    )
    motion = TargetMotion.of(problem)
    fine = TumblingTarget(
        problem.satellite, problem.target_pose(), problem.target_angular_velocity(), max_step=1e-3
    )
    for k, t in enumerate(motion.time):
        if k:
            fine.step(t - motion.time[k - 1])
        np.testing.assert_allclose(motion.pose[k], fine.pose(), atol=1e-9)
        np.testing.assert_allclose(motion.twist[k], fine.twist(), atol=1e-10)
    quaternions, body_rates = _euler_reference(problem, motion.time)
    for k in range(len(motion.time)):
        ours = pin.Quaternion(motion.pose[k, 3:])
        theirs = pin.Quaternion(quaternions[k] / np.linalg.norm(quaternions[k]))
        assert ours.angularDistance(theirs) < 1e-8
        rotation = ours.toRotationMatrix()
        np.testing.assert_allclose(rotation.T @ motion.twist[k, 3:], body_rates[k], atol=1e-10)
    # The desired trajectory: the grasp frame carried by the target, reached by tracking from q0.
    cost = TrackingCost(problem)
    trajectory = cost.trajectory(LONG_ARC)
    grasp = pin.XYZQUATToSE3(problem.grasp_pose_in_target())
    steps = len(trajectory.time)
    docking = np.array(
        [(pin.XYZQUATToSE3(motion.pose[k]) * grasp).translation for k in range(len(motion.time))]
    )
    tool = np.array([cost.robot.ee_pose(trajectory.q[k], trajectory.base_pose[k])[:3] for k in range(steps)])
    assert np.abs(tool - docking[:steps]).max() < 0.02  # tracked with the controller's lag
    # Not a circle about any fixed axis through the centre of mass: its distance to the initial spin
    # axis varies by centimetres.
    com = pin.XYZQUATToSE3(motion.pose[0]).act(problem.satellite.com)
    axis = motion.twist[0, 3:] / np.linalg.norm(motion.twist[0, 3:])
    radial = docking - com - np.outer((docking - com) @ axis, axis)
    assert np.ptp(np.linalg.norm(radial, axis=1)) > 0.02
    # The arc: the angle turned, integral of |w| dt (trapezoid on the independent rates, 0.5 s steps).
    speed = np.linalg.norm(body_rates, axis=1)
    turned = np.concatenate(([0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(motion.time))))
    np.testing.assert_allclose(motion.turned, turned, rtol=1e-6)
    assert math.radians(PROBLEM.max_arc_deg) <= motion.turned[-1]
    assert motion.duration == pytest.approx(
        float(np.interp(math.radians(60.0), turned, motion.time)), rel=1e-6
    )


def test_request_fields_keep_the_uniform_spin_meaning():
    """spin_rate/spin_axis unchanged without a tumble; a tumble sets spin_rate to |w|; a target inertia
    makes a new principal axis (a uniform spin about a non-principal axis is refused)."""
    assert PlanningProblem().initial_body_rate.tolist() == pytest.approx([0.0, 0.0, math.radians(4.0)])
    tumble = PlanningProblem(initial_angular_velocity=(0.03, 0.0, 0.04))
    assert tumble.spin_rate == pytest.approx(0.05)
    with pytest.raises(ValueError, match="principal axis"):
        PlanningProblem(spin_axis=(1.0, 0.0, 1.0))
    tilted = np.array([[90.0, 0.0, 5.0], [0.0, 80.0, 0.0], [5.0, 0.0, 100.0]])
    with pytest.raises(ValueError, match="principal axis"):
        PlanningProblem(target_inertia=tuple(tilted.ravel()))
    _values, vectors = np.linalg.eigh(tilted)
    problem = PlanningProblem(target_inertia=tuple(tilted.ravel()), spin_axis=tuple(vectors[:, 2]))
    np.testing.assert_allclose(problem.satellite.inertia, tilted)
    with pytest.raises(ValueError, match="target_inertia"):
        PlanningProblem(target_inertia=(1.0, 0, 0, 0, 1.0, 0, 0, 0, -1.0))


# ------------------------------------------------------------------------------------ the sweep
def test_sweep_point_equals_optimize_and_rest_gives_the_cap(local_sweep):
    """The 4 deg/s point is the planner's answer for the same problem (what `ff optimize` returns from
    the node); at rest the arc reaches the cap; the outputs are written."""
    answer, done = local_sweep
    points = {(p["curve"], p["spin_rate_deg_s"]): p for p in answer["points"]}
    assert len(points) == 6
    point = points[("spin (0, 0, 1)", 4.0)]
    direct = optimize(PROBLEM.replace(spin_rate=math.radians(4.0)), SETTINGS, workers=1)
    assert point["joint_positions"] == direct.best.q.tolist()
    assert point["arc_deg"] == direct.best.arc_deg
    assert point["stop_reason"] == direct.best.result.stop_reason.value
    assert [s["origin"] for s in point["starts"]] == [s.origin for s in direct.starts] == ["user1", "sample1"]
    for row, outcome in zip(point["starts"], direct.starts, strict=True):
        assert (row["joint_positions"], row["arc_deg"]) == (outcome.q.tolist(), outcome.arc_deg)
    # The sweep re-tracks each start's best once more for the base attitude change.
    assert point["evaluations"] == direct.evaluations + len(direct.starts)
    assert PlanningProblem(**point["problem"]["problem"]) == PROBLEM.replace(spin_rate=math.radians(4.0))
    for curve in ("spin (0, 0, 1)", "tumble (0.447, 0, 0.894)"):
        rest = points[(curve, 0.0)]
        assert (rest["arc_deg"], rest["stop_reason"]) == (60.0, "arc_cap")
    assert answer["computed"] == answer["tasks"] == 18 and answer["cached"] == 0  # screening + 2 starts
    csv = (pathlib.Path(answer_dir(done)) / "e.csv").read_text().splitlines()
    assert len(csv) == 7 and csv[0].startswith("curve,spin_rate_deg_s,arc_deg,stop_reason")
    assert (pathlib.Path(answer_dir(done)) / "e.png").read_bytes()[:4] == b"\x89PNG"
    assert "ETA" in done.stderr


def answer_dir(done):
    return pathlib.Path(done.args[done.args.index("--json") + 1]).parent


def test_monotone_in_the_rate_without_null_space_motion():
    """Physics: with the null-space terms of eq. (3) off, the arm follows the same path at any spin rate,
    traversed proportionally faster (joint rates scale with the rate), so the arc from a start never
    rises with the rate, and at rest nothing moves: the cap. (With them on it may rise: reported.)"""
    still = PROBLEM.replace(manipulability_gain=0.0, joint_limit_gain=0.0, distance_gain=0.0)
    arcs, first_rates = [], []
    for rate in (0.0, 1.0, 2.0, 4.0, 8.0):
        trajectory = TrackingCost(still.replace(spin_rate=math.radians(rate))).trajectory(LONG_ARC)
        arcs.append(trajectory.result.arc_deg)
        first_rates.append(trajectory.joint_rates[0])
    assert arcs[0] == still.max_arc_deg
    assert np.abs(first_rates[0]).max() < 1e-12
    assert all(faster <= slower + 1e-9 for slower, faster in itertools.pairwise(arcs))
    np.testing.assert_allclose(first_rates[2], 2.0 * first_rates[1], rtol=1e-6, atol=1e-12)
    # 4 and 8 deg/s would need more than the rate limit: scaled, stopped at once.
    assert 4.0 * np.abs(first_rates[1]).max() > still.max_joint_rate and arcs[3] == arcs[4] == 0.0
    # With the planner's defaults the null-space motion drifts the chaser 1.5 mm onto the distance
    # bound at rest, while the spinning target draws the docking point away: the rest is worse.
    rest = TrackingCost(PROBLEM.replace(spin_rate=0.0)).evaluate(LONG_ARC)
    spin = TrackingCost(PROBLEM.replace(spin_rate=math.radians(4.0))).evaluate(LONG_ARC)
    assert rest.stop_reason.value == "distance" and rest.arc_deg < spin.arc_deg


def test_rises_of_the_arc_are_reported_with_their_reason(local_sweep):
    def row(curve, rate, arc, start, reason):
        return {
            "curve": curve,
            "spin_rate_deg_s": rate,
            "arc_deg": arc,
            "best_start": start,
            "stop_reason": reason,
        }

    rows = [
        row("a", 4.0, 100.0, "s2", "joint_rate"),
        row("a", 8.0, 110.0, "s2", "distance"),
        row("a", 0.0, 50.0, "s1", "distance"),
        row("a", 2.0, 120.0, "s2", "joint_limit"),
        row("b", 1.0, 10.0, "s1", "distance"),
        row("b", 2.0, 10.3, "s1", "distance"),  # within the tolerance
    ]
    notes = monotonicity_notes(rows)
    assert len(notes) == 2
    assert notes[0].startswith("a: arc rises from 50.0 deg at 0 deg/s to 120.0 deg at 2 deg/s")
    assert "best start differs (s1 vs s2;" in notes[0]
    assert "same start (s2) is stopped by joint_rate at the slower rate, distance at the faster" in notes[1]
    answer = local_sweep[0]
    assert answer["notes"] == monotonicity_notes(answer["points"])


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def test_same_table_on_a_dask_cluster(local_sweep, tmp_path):
    """A real `dask scheduler` and a `dask worker` (nanny + worker process) on localhost: the same table
    as the local processes, cache off on both sides."""
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    bin_dir = pathlib.Path(sys.executable).parent
    logs = open(tmp_path / "dask.log", "w")
    scheduler = subprocess.Popen(
        [bin_dir / "dask", "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
        stdout=logs, stderr=logs, process_group=0,
    )  # fmt: skip
    worker = subprocess.Popen(
        [bin_dir / "dask", "worker", address, "--nworkers", "2", "--nthreads", "1", "--no-dashboard"],
        stdout=logs, stderr=logs, process_group=0,
    )  # fmt: skip
    try:
        answer, _ = envelope(tmp_path, "dask", "--scheduler", address, cache=tmp_path / "dask-cache")
    finally:
        for process in (worker, scheduler):
            os.killpg(process.pid, signal.SIGTERM)
            process.wait(30)
        logs.close()
    assert answer["engine"].startswith(f"Dask scheduler {address}")
    assert answer["computed"] == 18
    assert answer["points"] == local_sweep[0]["points"]


def test_killed_sweep_recomputes_only_the_missing_points(local_sweep, tmp_path):
    """SIGKILL to the whole sweep (its workers included) once a result is cached: the restart computes
    exactly the rest, and its table equals an uninterrupted run's."""
    cache = tmp_path / "cache"
    out = tmp_path / "killed"
    out.mkdir()
    command = [*TOOL, *SWEEP_ARGS, "--workers", "1", "--json", str(out / "e.json"), "--cache", str(cache)]
    sweep = subprocess.Popen(
        [*command, "--no-progress"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, process_group=0
    )
    wait_until(
        lambda: sweep.poll() is not None or list(cache.glob("*/*.json")),
        120,
        "a first cached result",
        poll=0.005,
    )
    os.killpg(sweep.pid, signal.SIGKILL)
    sweep.wait(30)
    kept = len(list(cache.glob("*/*.json")))
    assert 1 <= kept < 18, sweep.stderr.read()
    assert not list(cache.glob("*/*.partial"))  # written atomically
    resumed, _ = envelope(tmp_path, "resumed", "--workers", "2", cache=cache)
    assert (resumed["cached"], resumed["computed"]) == (kept, 18 - kept)
    assert resumed["points"] == local_sweep[0]["points"]
    again, _ = envelope(tmp_path, "again", "--workers", "1", cache=cache)
    assert (again["cached"], again["computed"]) == (18, 0)
    assert again["points"] == local_sweep[0]["points"]


def test_sweep_grid_and_bad_input():
    points = sweep_points([Curve("spin", (0, 0, 2)), Curve("tumble", TUMBLE)], [1.0, 4.0])
    assert [(p.curve.kind, p.spin_rate_deg_s) for p in points] == [
        ("spin", 1.0), ("spin", 4.0), ("tumble", 1.0), ("tumble", 4.0)
    ]  # fmt: skip
    assert points[0].curve.axis == (0.0, 0.0, 1.0)
    assert point_problem(PROBLEM, points[3]).initial_body_rate == pytest.approx(
        math.radians(4.0) * np.array(TUMBLE) / np.linalg.norm(TUMBLE)
    )
    with pytest.raises(ValueError):
        sweep_points([Curve("spin", (0, 0, 1))], [-1.0])
    with pytest.raises(ValueError):
        Curve("wobble", (0, 0, 1))
    bad = subprocess.run([*TOOL, "--spin-rates", "4", "--spin-axis", "1,0,1", "--json", "/dev/null", "--cache", ""],
                         capture_output=True, text=True, timeout=120)  # fmt: skip
    assert bad.returncode == 2 and "principal axis" in bad.stderr
    missing = subprocess.run([*TOOL, "--spin-rates", "4", "--urdf", "/nonexistent.urdf", "--json", "/dev/null"],
                             capture_output=True, text=True, timeout=120)  # fmt: skip
    assert missing.returncode == 2 and "/nonexistent.urdf" in missing.stderr
