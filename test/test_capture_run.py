"""`ff capture`'s library (ff_bringup.capture): the planned start's approach and grasp, scripted, checked
against independent computations: the momentum of chaser + target summed body by body from MuJoCo's state
(not the plant's subtree sums), the impulse as the trapezoidal integral of the force recorded in the bag
(the summary's is the plant's per-step sum), the common rate after the latch from the system's composite
inertia and its momentum, and the bad arguments of the CLI."""

import argparse
import math

import mujoco
import numpy as np
import pytest
from mujoco_truth import body_momentum, composite_inertia

from ff_bag.messages import decoded_messages
from ff_bringup import capture

# A short scenario (2 cm to close at 1 cm/s, 1.5 s after the latch): the same sequence as make capture's.
SCENARIO = capture.Scenario("planned", standoff=0.02, after=1.5, settle=0.5)
MOMENTUM_TOLERANCE = 1e-3  # relative to the momentum's scale (physics.md: MuJoCo's step drifts 1e-4 in 20 s)
RATE_TOLERANCE = math.radians(0.05)  # rad/s, the bound on the rates after the latch


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    summary, series, plant = capture.run(SCENARIO)
    bag = tmp_path_factory.mktemp("capture") / "planned"
    capture.write_bag(series, bag)
    return summary, series, plant, bag


def test_planned_start_captures_with_momentum_conserved(result):
    summary, series, plant, _ = result
    assert summary["captured"], series.reason
    assert summary["capture_time_s"] > series.grasp_commanded_s > summary["first_contact"]["time_s"]
    data = plant.data
    mujoco.mj_forward(plant.model, data)
    linear, angular = body_momentum(plant.model, data)
    after = summary["momentum"]
    scale = np.linalg.norm(after["angular_before"])
    assert np.linalg.norm(linear - after["linear_after"]) < 1e-9 * max(1.0, np.linalg.norm(linear))
    assert np.linalg.norm(angular - after["angular_after"]) < 1e-9 * scale
    linear_drift = np.linalg.norm(np.subtract(after["linear_after"], after["linear_before"]))
    angular_drift = np.linalg.norm(np.subtract(after["angular_after"], after["angular_before"]))
    assert linear_drift < MOMENTUM_TOLERANCE * plant.model.body_subtreemass[0] * 0.01  # of 1 cm/s of all
    assert angular_drift < MOMENTUM_TOLERANCE * scale


def test_common_rate_after_the_latch_is_the_momentums(result):
    summary, _, plant, _ = result
    data = plant.data
    mujoco.mj_forward(plant.model, data)
    linear, angular = body_momentum(plant.model, data)
    com, inertia = composite_inertia(plant.model, data)
    expected = np.linalg.solve(inertia, angular - np.cross(com, linear))  # the rigid system's rate
    base = data.xmat[plant.model.jnt_bodyid[0]].reshape(3, 3) @ data.qvel[3:6]
    target_body = plant.model.body("target").id
    target_joint = plant.model.body_jntadr[target_body]
    at = plant.model.jnt_dofadr[target_joint]
    target = data.xmat[target_body].reshape(3, 3) @ data.qvel[at + 3 : at + 6]
    assert np.linalg.norm(base - expected) < RATE_TOLERANCE
    assert np.linalg.norm(target - expected) < RATE_TOLERANCE
    assert abs(summary["after"]["base_rate_deg_s"] - math.degrees(np.linalg.norm(base))) < 1e-9
    assert abs(summary["after"]["target_rate_deg_s"] - math.degrees(np.linalg.norm(target))) < 1e-9
    assert summary["after"]["relative_rate_deg_s"] < math.degrees(RATE_TOLERANCE)


def test_impact_against_the_recorded_force(result):
    summary, _, _, bag = result
    stamps, forces = [], []
    topics = set()
    for topic, _, message in decoded_messages(bag):
        topics.add(topic)
        if topic == capture.CONTACT_TOPIC:
            stamps.append(message.header.stamp.sec + 1e-9 * message.header.stamp.nanosec)
            f = message.wrench.force
            forces.append(math.hypot(f.x, f.y, f.z))
    assert topics == {capture.CONTACT_TOPIC, capture.STATE_TOPIC, capture.JOINT_TOPIC}
    time, force = np.array(stamps), np.array(forces)
    first, latch = summary["first_contact"]["time_s"], summary["capture_time_s"]
    window = (time >= first - 1e-9) & (time <= latch + 1e-9)
    impulse = np.trapezoid(force[window], time[window])
    contact = summary["contact"]
    assert contact["impulse_ns"] > 0.5  # a real impact (the tool's palm on the post at 1 cm/s)
    assert abs(impulse - contact["impulse_ns"]) < 0.05 * contact["impulse_ns"]
    assert abs(force[window].max() - contact["peak_force_n"]) < 0.05 * contact["peak_force_n"]
    assert force[time < first - 1e-9].max(initial=0.0) == 0.0  # nothing touched before the first contact
    # the relative speed at the first contact is the operator's closing speed (the tracking cancels the rest)
    assert abs(summary["first_contact"]["relative_speed_mm_s"] - 1e3 * SCENARIO.closing_speed) < 1.0


def test_the_bag_carries_the_capture_status_ff_sim_publishes(result):
    """/ff_sim/capture_state holds ff_msgs/CaptureStatus at every step (as ff_sim's ~/capture_status): the
    plant's tolerance in each, the states in the order of the sequence, captured from the plant's latch on."""
    summary, _, plant, bag = result
    statuses = [m for topic, _, m in decoded_messages(bag) if topic == capture.STATE_TOPIC]
    wrenches = [m for topic, _, m in decoded_messages(bag) if topic == capture.CONTACT_TOPIC]
    assert len(statuses) == len(wrenches) > 0
    tolerance = plant.tolerance
    expected = (tolerance.position_m, tolerance.angle_rad, tolerance.linear_speed_m_s,
                tolerance.angular_rate_rad_s, tolerance.max_contact_force_n)  # fmt: skip
    for status in (statuses[0], statuses[-1]):
        assert (status.position_tolerance, status.angle_tolerance, status.speed_tolerance,
                status.rate_tolerance, status.max_contact_force) == expected  # fmt: skip
    states = [s.state for s in statuses]
    order = [state for k, state in enumerate(states) if k == 0 or state != states[k - 1]]
    assert order[-2:] == ["closing", "captured"] and order[0] in ("approaching", "in_tolerance"), order
    first = next(s for s in statuses if s.state == "captured")
    latched_at = first.header.stamp.sec + 1e-9 * first.header.stamp.nanosec
    assert plant.latch_time <= latched_at < plant.latch_time + 2 * plant.model.opt.timestep
    assert summary["capture_time_s"] == plant.latch_time


@pytest.mark.parametrize(
    "argv, reason",
    [
        (["--start", "planned", "--json", "{tmp}/x.json", "--closing-speed", "-1"], "closing_speed"),
        (["--start", "naive", "--json", "{tmp}/x.json", "--standoff", "nan"], "standoff"),
        (["--start", "planned", "--json", "{tmp}/missing/x.json"], "no directory"),
    ],
)
def test_bad_arguments_exit_2_with_the_reason(argv, reason, tmp_path, capsys):
    parser = argparse.ArgumentParser()
    capture.register(parser.add_subparsers())
    args = parser.parse_args(["capture", *[a.format(tmp=tmp_path) for a in argv]])
    assert args.func(args) == 2
    assert reason in capsys.readouterr().err
    assert not list(tmp_path.glob("*.json"))


def test_unknown_start_exits_2(tmp_path):
    parser = argparse.ArgumentParser()
    capture.register(parser.add_subparsers())
    with pytest.raises(SystemExit) as exit_:
        parser.parse_args(["capture", "--start", "fast", "--json", str(tmp_path / "x.json")])
    assert exit_.value.code == 2
