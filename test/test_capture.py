"""The grasp in the MuJoCo plant (ff_physics.capture): latch, miss, force limit, conservation, refusals.

Each against an independent computation: the conservation of the total momentum of chaser + target (MuJoCo's
subtree sums, which know nothing of contacts or the latch), MuJoCo's own per-contact forces
(``mj_contactForce``) for the contact wrench, and the rigid body's single angular velocity after the latch.
"""

import math

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from ff_kinematics import FreeFloatingRobot, TargetSatellite, TumblingTarget
from ff_physics import CaptureState, CaptureTolerance, MujocoSimulation

DT = 0.01
START = np.array((0.392, -0.475, -0.45, 1.43, -1.133, 0.497, -1.728))  # the demo's naive start
BASE = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
MOMENTUM_TOLERANCE = 1e-3  # relative to the momentum's scale: MuJoCo's step drifts 1e-4 in 20 s (physics.md)
RATE_TOLERANCE = math.radians(0.05)  # rad/s, the issue's


@pytest.fixture(scope="module")
def robot():
    return FreeFloatingRobot.reference("tecsas")


@pytest.fixture(scope="module")
def satellite():
    return TargetSatellite.reference()


def scene(robot, satellite, tool_in_grasp, closing_speed=0.0, rate=0.0, **kwargs):
    """The plant with the tool at ``tool_in_grasp`` (an SE3 in the target's grasp frame) and the target
    approaching the tool at ``closing_speed`` m/s along the grasp axis, spinning at ``rate`` rad/s about
    its z axis; the chaser at rest, its joints held."""
    ee = pin.XYZQUATToSE3(robot.ee_pose(START, BASE))
    grasp = ee * tool_in_grasp.inverse()
    target = grasp * satellite.grasp_placement.inverse()
    velocity = -closing_speed * grasp.rotation[:, 2]  # the grasp axis z points into the target
    tumbling = TumblingTarget(
        satellite, pin.SE3ToXYZQUAT(target), target.rotation @ [0.0, 0.0, rate], velocity
    )
    return MujocoSimulation(robot, tumbling, START, BASE, **kwargs)


def run(plant, duration, until=None):
    for _ in range(round(duration / DT)):
        plant.step(DT)
        if until is not None and until(plant):
            return


def offset(x=0.0, y=0.0, z=0.0):
    return pin.SE3(np.eye(3), np.array([x, y, z]))


@pytest.fixture(scope="module")
def captured(robot, satellite):
    """A grasp commanded in tolerance (3 mm off, 5 mm short, closing at 5 mm/s, 0.9 deg/s): the palm
    meets the post, the fingers close, the latch; momentum sampled before and 2 s after the latch."""
    plant = scene(robot, satellite, offset(x=0.003, z=-0.005), 0.005, math.radians(0.9))
    status = plant.capture_status()
    before = plant.total_momentum()
    plant.command_grasp()
    closing = plant.capture_status().state
    run(plant, 3.0, lambda p: p.capture_status().state is not CaptureState.CLOSING)
    latched_at = plant.time
    run(plant, 2.0)
    return plant, status, closing, before, latched_at


def test_a_grasp_in_tolerance_captures(captured):
    plant, status, closing, _, latched_at = captured
    assert status.in_tolerance and status.state is CaptureState.IN_TOLERANCE
    assert closing is CaptureState.CLOSING
    final = plant.capture_status()
    assert final.state is CaptureState.CAPTURED, final.reason
    assert plant.data.eq_active[plant._tool.weld] == 1
    assert plant.contact_record.first_time is not None and plant.contact_record.first_time < latched_at
    # the fingers stopped on the post, not on their closed stops
    assert np.all(plant.data.qpos[plant._tool.finger_qpos] < plant.tool.travel - 0.05)


def test_momentum_is_conserved_across_contact_and_latching(captured):
    plant, _, _, (linear0, angular0), _ = captured
    linear, angular = plant.total_momentum()
    record = plant.contact_record
    assert record.peak_force > 0.0  # there was contact to conserve the momentum across
    # the scale: the target's momentum (m v, and I w + r x m v about the origin)
    scale_linear, scale_angular = np.linalg.norm(linear0), np.linalg.norm(angular0)
    print(
        f"momentum change {np.linalg.norm(linear - linear0):.2e} N s of {scale_linear:.2e}, "
        f"{np.linalg.norm(angular - angular0):.2e} N m s of {scale_angular:.2e}; peak {record.peak_force:.1f} N"
    )
    assert np.linalg.norm(linear - linear0) < MOMENTUM_TOLERANCE * scale_linear
    assert np.linalg.norm(angular - angular0) < MOMENTUM_TOLERANCE * scale_angular


def test_after_latching_the_target_turns_with_the_base(captured):
    plant, *_ = captured
    base_rate = plant.state.base_twist[3:]
    target_rate = plant.target.angular_velocity
    assert np.linalg.norm(target_rate) > 2 * RATE_TOLERANCE  # the grasped system does turn
    assert np.linalg.norm(target_rate - base_rate) < RATE_TOLERANCE


def test_a_grasp_5_cm_off_misses_and_says_why(robot, satellite):
    """The post 5 cm off the tool's axis, between two fingers: they close onto its side, not round it."""
    azimuth = math.radians(60.0)  # the post's, in the tool frame: fingers at 0, 120 and 240 degrees
    plant = scene(robot, satellite, offset(-0.05 * math.cos(azimuth), -0.05 * math.sin(azimuth), -0.005))
    status = plant.capture_status()
    assert not status.in_tolerance and abs(status.position_error_m - math.hypot(0.05, 0.005)) < 1e-6
    plant.command_grasp()
    run(plant, 3.5, lambda p: p.capture_status().state is not CaptureState.CLOSING)
    final = plant.capture_status()
    assert final.state is CaptureState.MISSED
    assert "missed" in final.reason and "of 3" in final.reason and "outside the tolerance" in final.reason
    assert plant.data.eq_active[plant._tool.weld] == 0


def test_a_contact_force_above_the_limit_opens_the_latch(robot, satellite):
    """Latched, then the arm driven at full rate: the 400 kg target's inertia loads the latch above the
    tool's limit, which opens; the target is let go."""
    plant = scene(robot, satellite, offset(z=-0.002), tolerance=CaptureTolerance(max_contact_force_n=200.0))
    plant.command_grasp()
    run(plant, 1.5, lambda p: p.capture_status().state is CaptureState.CAPTURED)
    assert plant.capture_status().state is CaptureState.CAPTURED
    for _ in range(50):
        plant.command(np.radians([5.0, 0, 0, 0, 0, 0, 0]))
        plant.step(DT)
    status = plant.capture_status()
    assert status.state is CaptureState.RELEASED
    assert "above the tool's limit 200 N while latched" in status.reason
    assert plant.data.eq_active[plant._tool.weld] == 0
    assert plant.contact_record.peak_force > 200.0


def test_contact_wrench_is_the_sum_of_the_contact_forces(captured, robot, satellite):
    """Before the latch, the tool's wrench equals the sum of MuJoCo's per-contact forces on the tool."""
    plant = scene(robot, satellite, offset(x=0.003, z=-0.002), 0.005)
    plant.command_grasp()
    run(plant, 1.0, lambda p: p._current().ncon >= 2)
    data = plant._current()
    assert data.ncon >= 2 and plant.capture_status().state is CaptureState.CLOSING
    ee = data.site_xpos[plant._tool.ee_site]
    expected = np.zeros(6)
    for index, contact in enumerate(data.contact[: data.ncon]):
        local = np.zeros(6)
        mujoco.mj_contactForce(plant.model, data, index, local)
        frame = contact.frame.reshape(3, 3)  # rows: normal, tangents; the force of geom1 on geom2
        force = frame.T @ local[:3]
        on_tool = force if contact.geom2 in plant._tool.tool_geoms else -force
        expected += np.concatenate((on_tool, np.cross(contact.pos - ee, on_tool)))
    wrench = plant.contact_wrench()
    assert np.linalg.norm(expected[:3]) > 0.1
    assert np.allclose(wrench, expected, atol=1e-6 * np.linalg.norm(expected))


def test_refusals_leave_the_plant_as_it_was(robot, satellite):
    plant = scene(robot, satellite, offset(z=-0.005))
    plant.data.qvel[plant.target._qvel] = np.nan
    qpos = plant.data.qpos.copy()
    for call in (plant.command_grasp, plant.capture_status, plant.contact_wrench):
        with pytest.raises(ValueError, match="not finite"):
            call()
    assert plant._capture is CaptureState.APPROACHING and np.array_equal(plant.data.qpos, qpos)
    bare = TargetSatellite(satellite.mass, satellite.com, satellite.inertia, satellite.docking_placement)
    plant = MujocoSimulation(robot, TumblingTarget(bare, [3.0, 0, 0, 0, 0, 0, 1], np.zeros(3)), START, BASE)
    with pytest.raises(ValueError, match="no grapple fixture"):
        plant.command_grasp()
    assert plant._capture is CaptureState.APPROACHING
