"""ff_teleop.controller without ROS: the safety precedence, the stop ramp, bad state that halts instead of
crashing, and the tracking step's reference (checked against Pinocchio placements and the resolver alone)."""

import math

import numpy as np
import pinocchio as pin
import pytest

import ff_kinematics
from ff_kinematics import FreeFloatingRobot, TargetSatellite
from ff_teleop import Controller, ControllerConfig, Mode, Resolver, Status

ROBOT = FreeFloatingRobot.reference("tecsas")
SATELLITE = TargetSatellite.reference()
Q = np.array([0.392, -0.475, -0.45, 1.43, -1.133, 0.497, -1.728])
BASE = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
TWIST = np.array([0.01, -0.004, 0.003, 0.0, 0.01, -0.006])
TARGET = np.array([3.5, 0.8, 0.0, *pin.Quaternion(pin.exp3(np.array([0.1, -0.2, 0.4]))).coeffs()])
TARGET_TWIST = np.array([0.0, 0.0, 0.0, 0.01, -0.02, 0.07])


def controller(**config) -> Controller:
    return Controller(Resolver(ROBOT, target=SATELLITE), ControllerConfig(**config))


def fed(now: float = 0.0, **config) -> Controller:
    """A controller with a fresh state and command at ``now``."""
    c = controller(**config)
    c.update_joint_positions(Q, now)
    c.update_base_pose(BASE, now)
    c.update_command(TWIST, "world", now)
    return c


def test_jog_is_the_resolvers_answer_in_world_and_in_tool_axes():
    c = fed()
    np.testing.assert_array_equal(
        c.step(0.01).joint_rates, Resolver(ROBOT, target=SATELLITE).resolve(Q, BASE, TWIST).joint_rates
    )
    c.update_command(TWIST, "ee", 0.02)
    tool = pin.XYZQUATToSE3(ROBOT.ee_pose(Q, BASE)).rotation  # the tool's axes, from the pose alone
    in_world = np.concatenate((tool @ TWIST[:3], tool @ TWIST[3:]))
    expected = Resolver(ROBOT, target=SATELLITE).resolve(Q, BASE, in_world).joint_rates
    np.testing.assert_allclose(c.step(0.03).joint_rates, expected, atol=1e-12)


def test_precedence_paused_then_state_then_invalid_command_then_stale_command():
    c = fed()
    c.reject_command("unknown frame 'base'", 0.0)
    c.set_paused(True)
    assert c.step(0.2).status is Status.PAUSED  # paused beats the stale state and the invalid command
    c.set_paused(False)
    assert c.step(0.2).status is Status.COMMAND_STALE  # the state is 0.2 s old
    c.update_joint_positions(Q, 0.2)
    c.update_base_pose(BASE, 0.2)
    result = c.step(0.2)
    assert result.status is Status.INVALID_COMMAND and "unknown frame" in result.detail
    c.update_command(TWIST, "world", 0.2)
    assert c.step(0.2).status is Status.NO_WARNING
    result = c.step(0.31)  # the command is now 0.11 s old, the state 0.11 s: the state halts first
    assert result.status is Status.COMMAND_STALE and result.detail.startswith("joint_states stale")


def test_a_stale_command_ramps_the_last_rates_to_zero_over_stop_time():
    c = fed(stop_time=0.2)
    moving = c.step(0.05).joint_rates
    assert np.abs(moving).max() > 1e-4
    # Noticed at 0.2, but the command (arrived at 0) went stale at 0.1: the ramp runs from there.
    for now in (0.2, 0.25, 0.3, 0.4, 0.5):  # the state stays fresh
        c.update_joint_positions(Q, now)
        c.update_base_pose(BASE, now)
        result = c.step(now)
        assert result.status is Status.COMMAND_STALE
        np.testing.assert_allclose(result.joint_rates, moving * max(0.0, 1.0 - (now - 0.1) / 0.2), atol=1e-12)


def test_a_valid_target_twist_does_not_clear_an_invalid_target_pose():
    """The target's pose and twist come in separate messages: a good twist after a bad pose leaves the
    target unknown, so jogging stays halted (the distance barrier needs the pose) until a good pose."""
    c = fed()
    c.update_target(TARGET, TARGET_TWIST)
    c.update_command(TWIST, "world", 0.0)
    with pytest.raises(ValueError, match="norm 0"):
        c.update_target(pose=[3.5, 0.8, 0.0, 0.0, 0.0, 0.0, 0.0])
    c.update_target(twist=TARGET_TWIST)
    result = c.step(0.01)
    assert result.status is Status.COMMAND_STALE and "target invalid" in result.detail
    assert not np.any(result.joint_rates)
    c.update_target(pose=TARGET)
    c.update_command(TWIST, "world", 0.01)
    assert c.step(0.02).status is not Status.COMMAND_STALE


@pytest.mark.parametrize(
    ("feed", "reason"),
    [
        (lambda c: c.update_base_pose([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], 0.0), "base_pose invalid"),
        (lambda c: c.update_base_pose([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 2.0], 0.0), "base_pose invalid"),
        (lambda c: c.update_base_pose([1e20, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0], 0.0), "farther than 10000 m"),
        (lambda c: c.update_joint_positions([math.nan] * 7, 0.0), "joint_states invalid"),
        (lambda c: c.update_target([3.5, 0.8, 0.0, 0.0, 0.0, 0.0, 0.0], TARGET_TWIST), "target invalid"),
    ],
)
@pytest.mark.parametrize("mode", [Mode.JOG, Mode.TRACK])
def test_bad_state_halts_with_the_reason_and_a_good_one_resumes(feed, reason, mode):
    c = fed()
    c.update_target(TARGET, TARGET_TWIST)
    c.set_mode(mode)
    c.update_command(TWIST, "ee", 0.0)  # tool axes: the base pose's quaternion is used
    try:
        feed(c)
    except ValueError:
        pass  # refused at the door; the controller forgot the previous value
    result = c.step(0.01)
    assert np.all(np.isfinite(result.joint_rates))
    assert result.status is Status.COMMAND_STALE and reason in result.detail
    assert not np.any(result.joint_rates)
    fed_again = (Q, BASE, (TARGET, TARGET_TWIST))
    c.update_joint_positions(fed_again[0], 0.01)
    c.update_base_pose(fed_again[1], 0.01)
    c.update_target(*fed_again[2])
    c.update_command(TWIST, "ee", 0.01)
    assert c.step(0.02).status in (
        Status.NO_WARNING,
        Status.DECELERATE_FOR_SINGULARITY,
        Status.JOINT_RATE_SCALED,
    )


def test_tracking_holds_the_tool_where_it_was_on_the_moving_target():
    c = fed()
    c.update_target(TARGET, TARGET_TWIST)
    c.set_mode(Mode.TRACK)
    c.update_command(np.zeros(6), "world", 0.0)
    c.step(0.0)  # entering tracking: the reference is the tool relative to the target now
    held = pin.XYZQUATToSE3(TARGET).actInv(pin.XYZQUATToSE3(ROBOT.ee_pose(Q, BASE)))
    moved = pin.XYZQUATToSE3(TARGET) * pin.SE3(pin.exp3(np.array([0.0, 0.0, 0.3])), np.array([0.1, 0.0, 0.0]))
    pose, twist = c.desired(pin.SE3ToXYZQUAT(moved), TARGET_TWIST)
    np.testing.assert_allclose(pose, pin.SE3ToXYZQUAT(moved * held), atol=1e-12)
    lever = (moved * held).translation - moved.translation  # rigid motion carried to the tool, eq. (7)
    np.testing.assert_allclose(twist[:3], np.cross(TARGET_TWIST[3:], lever), atol=1e-12)
    np.testing.assert_allclose(twist[3:], TARGET_TWIST[3:], atol=1e-12)


def test_the_reference_advances_only_as_far_as_the_arm_follows():
    """Anti-windup: an operator twist far beyond the rate limit moves the reference by the resolver's
    scale times the twist, not by the twist."""
    c = fed()
    c.update_target(TARGET, np.zeros(6))
    c.set_mode(Mode.TRACK)
    fast = np.array([0.5, 0.0, 0.0, 0.0, 0.0, 0.0])  # m/s: far more than 5 deg/s of joint rate allows
    c.update_command(fast, "world", 0.0)
    c.step(0.0)  # resync; dt 0: no advance
    before = c.desired(TARGET, np.zeros(6))[0]
    c.update_command(fast, "world", 0.01)
    result = c.step(0.01)
    assert result.has(Status.JOINT_RATE_SCALED) and 0.0 < result.scale < 0.5
    after = c.desired(TARGET, np.zeros(6))[0]
    np.testing.assert_allclose(after[:3] - before[:3], fast[:3] * result.scale * 0.01, atol=1e-12)


def test_tracking_needs_a_target_and_unknown_frames_are_refused():
    c = fed()
    with pytest.raises(ValueError, match="no target_pose"):
        c.set_mode(Mode.TRACK)
    with pytest.raises(ValueError, match="unknown frame 'base'"):
        c.update_command(TWIST, "base", 0.0)
    result = c.step(0.01)
    assert result.status is Status.INVALID_COMMAND and not np.any(result.joint_rates)


def test_config_bounds_come_from_the_fields():
    with pytest.raises(ValueError, match=r"stop_time must be >= 0 \(s\)"):
        ControllerConfig(stop_time=-1.0)
    with pytest.raises(ValueError, match="initial_mode must be one of"):
        ControllerConfig(initial_mode="hover")
    with pytest.raises(ValueError, match="tracking_gain"):
        ControllerConfig(tracking_gain=(2.0, 2.0, 2.0, 2.0, 2.0, 0.0))


def test_a_command_sent_long_ago_never_moves_the_arm_whenever_it_arrives():
    """A twist resent by DDS after a partition arrives now but was sent seconds ago: stale by its stamp
    (moved onto this clock by command_clock_offset), as a fresh arrival with a fresh stamp is not."""
    c = fed(command_clock_offset=0.5)
    c.update_command(TWIST, "world", 10.0, sent=9.5 - 4.0)  # 4 s old on the operator's clock
    c.update_joint_positions(Q, 10.0)
    c.update_base_pose(BASE, 10.0)
    result = c.step(10.01)
    assert result.status is Status.COMMAND_STALE and "stamped 4.010 s ago" in result.detail
    assert not np.any(result.joint_rates)
    c.update_command(TWIST, "world", 10.02, sent=9.52)  # fresh: 10.02 on this clock
    assert c.step(10.02).status is Status.NO_WARNING


def test_the_next_deadline_is_the_earliest_timeout_to_expire():
    """What a node stepping on a clock waits for: the oldest state's timeout, the command's by arrival
    and by stamp, and the end of a stop ramp, whichever comes first; each one then changes the step."""
    c = controller(state_timeout=0.1, incoming_command_timeout=0.1, stop_time=0.2)

    def fresh_state(now):
        c.update_joint_positions(Q, now)
        c.update_base_pose(BASE, now)

    fresh_state(0.0)
    c.update_command(TWIST, "world", 0.06, sent=0.03)
    assert c.next_deadline(0.06) == pytest.approx(0.1)  # the state is the oldest input
    assert c.step(0.1).status is Status.NO_WARNING and c.step(0.1001).status is Status.COMMAND_STALE
    fresh_state(0.11)
    assert c.step(0.12).status is Status.NO_WARNING
    assert c.next_deadline(0.12) == pytest.approx(0.13)  # the command's stamp: sent at 0.03
    assert c.step(0.1301).detail.startswith("command stamped")  # stale since 0.13: the ramp ends at 0.33
    assert c.next_deadline(0.1301) == pytest.approx(0.16)  # its arrival's timeout (the reason changes)
    assert c.next_deadline(0.1601) == pytest.approx(0.21)  # then the state's
    fresh_state(0.3)
    assert c.next_deadline(0.3) == pytest.approx(0.33)
    assert np.any(c.step(0.3299).joint_rates) and not np.any(c.step(0.3301).joint_rates)
    assert c.next_deadline(0.3301) == pytest.approx(0.4)  # the state's again


# The tool on the docking frame, pointing into the target (as in test_teleop_node).
TOOL_IN_TARGET = SATELLITE.docking_placement * pin.SE3(pin.exp3(np.array([math.pi, 0.0, 0.0])), np.zeros(3))


def spinning_target(spin_deg_s: float = 4.0):
    """(pose at t, twist): a target whose docking frame is on the tool at Q, spinning about its own z
    axis through its origin at ``spin_deg_s`` — propagated here in closed form, not by the library."""
    start = pin.XYZQUATToSE3(ROBOT.ee_pose(Q, BASE)) * TOOL_IN_TARGET.inverse()
    spin = start.rotation @ np.array([0.0, 0.0, math.radians(spin_deg_s)])  # world axes

    def pose(t: float) -> pin.SE3:
        return pin.SE3(pin.exp3(spin * t) @ start.rotation, start.translation)

    return pose, np.concatenate((np.zeros(3), spin))


def test_tracking_with_no_command_ever_follows_the_moving_target():
    """Issue 20: a silent link in tracking mode holds the docking point — the on-board loop with a zero
    relative twist, not a halt. No command is ever given; the chaser is integrated by the library's
    momentum-conserving integrator from the controller's rates, the target propagated in closed form;
    the tool stays on the target's docking frame as it moves 14 cm in 5 s."""
    from ff_kinematics.integrator import integrate

    pose, twist = spinning_target()
    c = controller()
    q, base, dt, errors = Q.copy(), BASE.copy(), 0.01, []
    for k in range(501):
        t = k * dt
        c.update_joint_positions(q, t)
        c.update_base_pose(base, t)
        c.update_target(pin.SE3ToXYZQUAT(pose(t)), twist)
        if k == 0:
            c.set_mode(Mode.TRACK)
        result = c.step(t)
        assert result.status is Status.NO_WARNING, result.text
        assert result.text.startswith("no operator correction") and "no command received" in result.text
        docking = (pose(t) * TOOL_IN_TARGET).translation
        errors.append(np.linalg.norm(pin.XYZQUATToSE3(ROBOT.ee_pose(q, base)).translation - docking))
        q, base = integrate(ROBOT, q, base, result.joint_rates, dt)
    travelled = np.linalg.norm(
        (pose(5.0) * TOOL_IN_TARGET).translation - (pose(0.0) * TOOL_IN_TARGET).translation
    )
    assert travelled > 0.1  # a halted arm would be 10 cm off
    assert max(errors) < 2e-3, f"max distance to the docking point {max(errors):.4f} m"


def test_jog_with_no_command_ever_halts():
    c = controller()
    c.update_joint_positions(Q, 0.0)
    c.update_base_pose(BASE, 0.0)
    result = c.step(0.01)
    assert result.status is Status.COMMAND_STALE and result.detail == "no command received"
    assert not np.any(result.joint_rates)


@pytest.mark.parametrize(
    ("arrival", "sent", "reason"),
    [(9.99, 6.0, "command stamped 4.000 s ago"), (9.5, None, "no command for 0.500 s")],
)
def test_tracking_drops_a_stale_command_it_never_moves_the_arm(arrival, sent, reason):
    """A command stale by its stamp (resent after a partition) or by its arrival, in tracking mode: the
    rates are those of a twin controller that never had a command — the correction is dropped, not
    applied, and the tool goes on tracking."""
    pose, twist = spinning_target()
    commanded, silent = controller(), controller()
    for c in (commanded, silent):
        c.update_target(pin.SE3ToXYZQUAT(pose(0.0)), twist)
        c.update_joint_positions(Q, 10.0)
        c.update_base_pose(BASE, 10.0)
        c.set_mode(Mode.TRACK)
    commanded.update_command([0.05, 0.0, 0.0, 0.0, 0.0, 0.05], "world", arrival, sent)
    result, expected = commanded.step(10.0), silent.step(10.0)
    assert result.status is Status.NO_WARNING and reason in result.text
    np.testing.assert_array_equal(result.joint_rates, expected.joint_rates)
    assert np.abs(expected.joint_rates).max() > 1e-3  # tracking the spinning target, not at rest
    with pytest.raises(ValueError, match="NaN"):  # a malformed command halts, in tracking too
        commanded.update_command([0.0, 0.0, math.nan, 0.0, 0.0, 0.0], "world", 10.0)
    result = commanded.step(10.0)
    assert result.status is Status.INVALID_COMMAND and not np.any(result.joint_rates)


def test_a_halt_for_a_stale_state_keeps_the_tracking_reference():
    """A joint state 0.3 s late halts the arm; when states come again tracking goes on toward the same
    frame on the target (the docking point it held), not one resynced where the halt left the tool.
    Pausing does start afresh from the tool."""
    pose, twist = spinning_target()
    c = controller()
    c.update_target(pin.SE3ToXYZQUAT(pose(0.0)), twist)
    c.update_joint_positions(Q, 0.0)
    c.update_base_pose(BASE, 0.0)
    c.set_mode(Mode.TRACK)
    c.step(0.0)
    held = pin.XYZQUATToSE3(c.desired(pin.SE3ToXYZQUAT(pose(0.0)), twist)[0])
    assert c.step(0.3).status is Status.COMMAND_STALE  # the state is 0.3 s old: halted
    moved = pin.SE3ToXYZQUAT(pose(0.3))
    c.update_target(moved, twist)
    c.update_joint_positions(Q, 0.3)  # the tool where the halt left it, the target turned on
    c.update_base_pose(BASE, 0.3)
    result = c.step(0.31)
    np.testing.assert_allclose(
        c.desired_pose, pin.SE3ToXYZQUAT(pose(0.3) * pose(0.0).actInv(held)), atol=1e-12
    )
    assert result.position_error > 5e-3  # 8 mm of the docking point's travel to catch up
    c.set_paused(True)
    c.step(0.32)
    c.set_paused(False)
    c.step(0.33)
    np.testing.assert_allclose(c.desired_pose[:3], ROBOT.ee_pose(Q, BASE)[:3], atol=1e-12)


def test_tracking_aligns_the_target_to_the_joint_states_stamp():
    """A target pose measured 50 ms before the joint positions (they arrive in either order) is carried
    to their stamp by the target's twist: the step tracks the docking frame where it is when the arm was
    measured — the closed-form spin — not where it was."""
    pose, twist = spinning_target(spin_deg_s=40.0)
    stamped, unstamped = controller(), controller()
    for c, stamp in ((stamped, 0.05), (unstamped, None)):
        c.update_joint_positions(Q, 0.0, stamp)
        c.update_base_pose(BASE, 0.0)
        c.update_target(pin.SE3ToXYZQUAT(pose(0.0)), twist, stamp=None if stamp is None else 0.0)
        c.set_mode(Mode.TRACK)
        c.hold_reference(pin.SE3ToXYZQUAT(TOOL_IN_TARGET))
        c.update_command(np.zeros(6), "world", 0.0)
        c.step(0.0)
    on_target = pin.SE3ToXYZQUAT(pose(0.05) * TOOL_IN_TARGET)
    np.testing.assert_allclose(stamped.desired_pose[:3], on_target[:3], atol=1e-9)
    assert abs(stamped.desired_pose[3:] @ on_target[3:]) > 1 - 1e-12
    # unstamped, the pose is taken as measured with the joints: the docking frame 50 ms behind
    behind = pin.SE3ToXYZQUAT(pose(0.0) * TOOL_IN_TARGET)
    np.testing.assert_allclose(unstamped.desired_pose[:3], behind[:3], atol=1e-9)
    assert np.linalg.norm(on_target[:3] - behind[:3]) > 1e-3  # the test can tell the two apart


def test_a_command_from_a_clock_ahead_does_not_block_the_next_ones():
    """A twist stamped 1 s ahead (stale: from the future) is in effect; the next, stamped correctly but
    earlier than it, is no out-of-order arrival to drop: it moves the arm. A zero stamp after it is
    refused with its own reason, not dropped."""
    c = fed()
    c.update_command(TWIST, "world", 0.0, sent=1.0)
    assert c.step(0.0).status is Status.COMMAND_STALE
    c.update_command(TWIST, "world", 0.01, sent=0.01)
    moving = c.step(0.01)
    assert moving.status is Status.NO_WARNING and np.abs(moving.joint_rates).max() > 0
    c.update_command(TWIST, "world", 0.02, sent=0.0)
    assert "zero stamp" in c.step(0.02).detail


def test_stabilise_only_with_the_target_grasped_and_the_measured_motion():
    """Stabilise mode: refused until a target is held; then each step slews the measured arm rates toward
    rest by ARM_ACCELERATION * dt (from the rates measured, not the law's output), halts without the
    measured motion (saying which), and ends with the grasp (back to jog)."""
    from ff_kinematics.grasp import grasped_at
    from ff_teleop.stabilise import ARM_ACCELERATION

    c = controller()
    c.update_joint_positions(Q, 0.0)
    c.update_base_pose(BASE, 0.0)
    c.update_target(TARGET, TARGET_TWIST)
    with pytest.raises(ValueError, match="no target grasped"):
        c.set_mode(Mode.STABILISE)
    assert c.mode is Mode.JOG
    c.hold_target(grasped_at(ROBOT, SATELLITE, Q, BASE, TARGET))
    c.set_mode(Mode.STABILISE)
    assert c.step(0.0).status is Status.COMMAND_STALE  # no velocities in the joint state
    rates = np.full(7, 0.05)
    c.update_joint_positions(Q, 0.01, rates=rates)
    result = c.step(0.01)
    assert result.status is Status.COMMAND_STALE and "base_twist missing" in result.detail
    c.update_base_twist(c.robot.base_twist(Q, BASE, rates), 0.02)
    c.update_joint_positions(Q, 0.02, rates=rates)
    result = c.step(0.03)  # 0.02 s after the last step
    assert result.status is Status.NO_WARNING and result.detail.startswith("stabilising"), result.text
    np.testing.assert_allclose(result.joint_rates, rates - ARM_ACCELERATION * 0.02, atol=1e-12)
    assert c.stabilisation is not None and c.stabilisation.wheel_speed_ratio == 0.0  # no wheels
    # once per measured state: stepped again on it, the last command holds (it slews from the measurement)
    np.testing.assert_array_equal(c.step(0.035).joint_rates, result.joint_rates)
    assert result.manipulability == pytest.approx(
        ff_kinematics.manipulability(c.robot.generalized_jacobian(Q, BASE)), rel=1e-12
    )
    c.update_joint_positions(Q, 0.2, rates=rates)
    c.update_base_pose(BASE, 0.2)
    result = c.step(0.2)  # the base twist 0.18 s old: halted
    assert result.status is Status.COMMAND_STALE and not np.any(result.joint_rates), result.text
    assert "base_twist stale (0.180 s)" in result.detail
    c.release_target()
    assert c.mode is Mode.JOG and c.robot is ROBOT
    c.step(0.2)
    assert c.stabilisation is None


def test_stabilise_steps_on_the_joint_rates_and_base_twist_of_one_instant():
    """A stamped joint state waits for the base twist of its stamp: stepped with the twist of the state
    before, while the arm slews, the momentum would be that of neither instant."""
    from ff_kinematics.grasp import grasped_at
    from ff_teleop.stabilise import stabilise

    c = controller()
    c.update_base_pose(BASE, 0.0)
    c.update_target(TARGET, TARGET_TWIST)
    c.update_joint_positions(Q, 0.0, stamp=1.00, rates=np.zeros(7))
    c.update_base_twist(np.zeros(6), 0.0, stamp=1.00)
    c.hold_target(grasped_at(ROBOT, SATELLITE, Q, BASE, TARGET))
    c.set_mode(Mode.STABILISE)
    first = c.step(0.0)
    assert first.status is Status.NO_WARNING, first.text
    rates = np.full(7, 0.05)
    twist = c.robot.base_twist(Q, BASE, rates)  # the base's reaction to the arm's rates: zero momentum
    c.update_joint_positions(Q, 0.01, stamp=1.01, rates=rates)
    waiting = c.step(0.01)  # the base twist is still the one of 1.00 s: the last command holds
    np.testing.assert_array_equal(waiting.joint_rates, first.joint_rates)
    c.update_base_twist(twist, 0.011, stamp=1.01)
    paired = c.step(0.011)
    law = stabilise(c.robot, Q, BASE, rates, twist, 0.01)
    np.testing.assert_allclose(paired.joint_rates, law.joint_rates, atol=1e-12)
    assert not np.array_equal(paired.joint_rates, first.joint_rates)
