"""The demo's summary of a run: its tracked span (ff_planner.tracked, the planner's definition) and every row over
it — on constructed runs whose answers are known in closed form (a target turning at a constant rate from the
instant tracking begins; stale cycles with zeroed fields), and on the demo itself, run short for the reference
robot and for a user's robot, against the arc read independently off the bag's /target_pose messages."""

import json
import math
import sys

import numpy as np
import pytest

from ff_bringup.teleop_demo import Constraints, RunSeries
from ff_teleop.resolver import Status

RATE = math.radians(4.0)  # rad/s of the target
STEP = 0.01  # s
CONSTRAINTS = Constraints(
    lower=np.full(2, -1.0), upper=np.full(2, 1.0), min_distance=0.5, min_manipulability=0.01
)


def constructed_run(codes: list[Status], motion_start: float = 0.0, scale=None) -> RunSeries:
    count = len(codes)
    time = STEP * np.arange(count)
    resolved = np.array([code not in (Status.COMMAND_STALE, Status.PAUSED) for code in codes])
    manipulability = np.where(resolved, 0.2 + 0.01 * np.arange(count), 0.0)  # stale cycles: not computed
    region_distance = np.where(np.arange(count) < 6, math.nan, 0.5 - 0.001 * np.arange(count))
    return RunSeries(
        time=time,
        code=np.array([code.value for code in codes]),
        text=[code.name for code in codes],
        scale=np.ones(count) if scale is None else np.asarray(scale, dtype=float),
        position_error=np.where(resolved, 1e-3, 0.0),
        orientation_error=np.where(resolved, 2e-3, 0.0),
        manipulability=manipulability,
        min_distance=np.full(count, 0.9),
        singular_region_distance=region_distance,
        state_time=time,
        joint_positions=np.zeros((count, 2)),
        docking_distance=0.02 + 0.001 * np.arange(count),
        max_joint_rate=np.full(count, 0.05),
        base_attitude=np.tile([0.0, 0.0, 0.0, 1.0], (count, 1)),
        target_angle=RATE * np.clip(time - motion_start, 0.0, None),
        motion_start=motion_start,
    )


def test_span_runs_from_the_targets_first_motion_to_the_first_rate_scaled_cycle():
    stale, ok, scaled = Status.COMMAND_STALE, Status.NO_WARNING, Status.JOINT_RATE_SCALED
    codes = [stale] * 3 + [ok] * 2 + [stale] + [ok] * 4 + [scaled] + [ok] * 5
    scale = np.where(np.array(codes) == scaled, 0.98, 1.0)
    # The target turns from cycle 4 on: the cycles before are not tracking (the plan's t = 0 is cycle 4).
    summary = constructed_run(codes, motion_start=4 * STEP, scale=scale).summary(CONSTRAINTS)
    assert summary["tracking began at (s)"] == pytest.approx(4 * STEP)
    assert summary["arc tracked (deg)"] == pytest.approx(math.degrees(RATE * 6 * STEP))  # cycles 4 to 10
    assert summary["tracked for (s)"] == pytest.approx(6 * STEP)
    assert summary["stopped because"].startswith("joint_rate: JOINT_RATE_SCALED")
    # The stale cycle inside the span (manipulability 0: not computed) does not count; cycle 10 is outside.
    assert summary["min manipulability"] == pytest.approx(0.2 + 0.01 * 4)
    assert summary["min distance to a singular region (m)"] == pytest.approx(0.5 - 0.001 * 9)
    assert summary["ee to docking point then (mm)"] == pytest.approx(20.0 + 4.0)
    assert summary["max ee to docking point (mm)"] == pytest.approx(20.0 + 10.0)
    assert summary["position error RMS (mm)"] == pytest.approx(1.0)


def test_a_stop_by_distance_is_interpolated_between_the_cycles():
    ok = Status.NO_WARNING
    run = constructed_run([ok] * 10)
    # Margin (min 0.5 m) 0.1 at cycle 4, -0.15 at cycle 5: the crossing 0.4 of the way between them.
    run.min_distance = np.array([0.9, 0.85, 0.8, 0.7, 0.6] + [0.35] * 5)
    summary = run.summary(CONSTRAINTS)
    assert summary["stopped because"].startswith("distance")
    assert summary["tracked for (s)"] == pytest.approx(4.4 * STEP)
    assert summary["arc tracked (deg)"] == pytest.approx(math.degrees(RATE * 4.4 * STEP))


def test_run_that_never_stops_ends_at_its_last_tracking_step():
    stale, ok = Status.COMMAND_STALE, Status.NO_WARNING
    codes = [stale] * 2 + [ok] * 3 + [stale] * 4  # the station finished: commands stale to the end
    summary = constructed_run(codes, motion_start=2 * STEP).summary(CONSTRAINTS)
    assert summary["stopped because"] == "did not stop (run ended)"
    assert summary["tracked for (s)"] == pytest.approx(2 * STEP)
    assert summary["min manipulability"] == pytest.approx(0.2 + 0.01 * 2)
    assert math.isnan(summary["min distance to a singular region (m)"])  # regions known from cycle 6 only


def attitudes_from_bag(bag: str, t0_topic: str = "/ff_teleop/status"):
    """(s on the demo's time axis: from the bag's first teleop status) and target quaternions, read with the
    bag library alone."""
    from ff_bag.messages import decoded_messages

    first_status, stamps, quaternions = None, [], []
    for topic, _, message in decoded_messages(bag, [t0_topic, "/target_pose"]):
        stamp = message.header.stamp.sec * 10**9 + message.header.stamp.nanosec
        if topic == t0_topic:
            first_status = stamp if first_status is None else min(first_status, stamp)
        else:
            o = message.pose.orientation
            stamps.append(stamp)
            quaternions.append((o.x, o.y, o.z, o.w))
    order = np.argsort(stamps)
    return (np.array(stamps)[order] - first_status) * 1e-9, np.array(quaternions)[order]


@pytest.mark.parametrize("robot", ["tecsas", "renamed"])
def test_demo_summary_arc_is_the_targets_rotation_over_the_tracked_span(robot, tmp_path):
    """`make demo` in short form (no planner, the naive start: on a user's robot the feasible configuration
    nearest the middle of the joint ranges): the target rests until tracking begins, the end-effector is on the
    docking point then, and the summary's arc is the target's rotation between the span's ends (2 acos |<q_a,
    q_b>| of the /target_pose attitudes there)."""
    sys.path.insert(0, str(__import__("pathlib").Path(__file__).parent))
    from robot_variants import variant

    from ff_bringup import teleop_demo

    arguments = [
        "--no-planner",
        "--duration",
        "6",
        "--bag-root",
        str(tmp_path),
        "--json",
        str(tmp_path / "s.json"),
    ]
    if robot != "tecsas":
        chosen = variant(robot)
        arguments += ["--urdf", str(chosen.write(tmp_path)), "--ee-frame", chosen.ee_frame]
    assert teleop_demo.main(arguments) == 0
    (run,) = json.loads((tmp_path / "s.json").read_text()).values()
    summary = run["summary"]
    time, quaternions = attitudes_from_bag(run["bag"])
    start, stop = (
        summary["tracking began at (s)"],
        summary["tracking began at (s)"] + summary["tracked for (s)"],
    )
    before = quaternions[time < start - 0.005]
    assert before.size and np.abs(before @ before[0] - 1.0).max() < 1e-12, "the target turned before tracking"
    assert summary["ee to docking point then (mm)"] < 5.0
    at_start, at_stop = (quaternions[np.argmin(np.abs(time - t))] for t in (start, stop))
    arc = 2.0 * math.degrees(math.acos(min(1.0, abs(float(at_start @ at_stop)))))
    assert arc > 10.0
    # Nearest samples at 100 Hz: at most 5 ms, 0.02 deg, from the span's ends at each end.
    assert summary["arc tracked (deg)"] == pytest.approx(arc, abs=0.05)
