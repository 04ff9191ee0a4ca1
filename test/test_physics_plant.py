"""The MuJoCo plant (ff_physics) against the kinematic plant, conservation laws and Euler's equations.

Each check is against an independent computation: the kinematic plant (momentum-conserving RK4 on the
Pinocchio model), Pinocchio's centroidal momentum of the chaser's state mapped back from MuJoCo, and a
scipy solve_ivp integration of Euler's equations.
"""

import mujoco
import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp

from ff_kinematics import FreeFloatingRobot, TargetSatellite, TumblingTarget
from ff_kinematics.simulation import Simulation, sinusoidal_joint_rates
from ff_physics import MujocoSimulation

DT = 0.01
DURATION = 20.0
START = np.array([0.3, -0.4, 0.2, 0.8, -0.3, 0.5, 0.1])
BASE = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
# A 20 s approach-like motion: each joint at 1-4.5 deg/s, periods 7-20 s (as ff_sim's scripted motion).
AMPLITUDES = np.radians([4.5, 3.0, 4.0, 2.5, 3.5, 2.0, 1.0])
PERIODS = np.array([20.0, 15.0, 17.0, 11.0, 13.0, 7.0, 9.0])
PHASES = np.linspace(0.0, 2.0, 7)
# Tolerances (stated in docs/physics.md): what MuJoCo's first-order step of 0.002 s and the actuators'
# lag leave over the approach, with a margin of about ten over what is measured.
BASE_POSITION_TOLERANCE = 5e-5  # m
BASE_ANGLE_TOLERANCE = 3e-4  # rad
JOINT_TOLERANCE = 1e-5  # rad
MOMENTUM_TOLERANCE = 1e-3  # relative to the total momentum


@pytest.fixture(scope="module")
def satellite():
    return TargetSatellite.reference()


def tumbling(satellite, x=2.0):
    """A target tumbling about no principal axis, drifting, its frame ``x`` m along world x."""
    return TumblingTarget(
        satellite, [x, 0.5, 0.3, 0.1, 0.2, 0.3, np.sqrt(0.86)], [0.05, -0.03, 0.06], [0.01, -0.02, 0.0]
    )


WHEEL_AMPLITUDE = 30.0  # rad/s, a tenth of the wheels' 628 rad/s limit: the base turns by them too


def command_rates(robot, t):
    rates = np.full(robot.n, WHEEL_AMPLITUDE * np.sin(2.0 * np.pi * t / 25.0))
    rates[:7] = sinusoidal_joint_rates(t, AMPLITUDES, PERIODS, PHASES)
    return rates


def run_both(robot, satellite, duration, sample=None):
    q0 = np.concatenate([START, np.zeros(robot.n - 7)])
    kinematic = Simulation(robot, tumbling(satellite), q0, BASE)
    physical = MujocoSimulation(robot, tumbling(satellite), q0, BASE)
    samples = []
    for k in range(round(duration / DT)):
        rates = command_rates(robot, k * DT)
        for plant in (kinematic, physical):
            plant.command(rates)
            plant.step(DT)
        if sample is not None:
            samples.append(sample(physical))
    return kinematic, physical, samples


def angle_between(pose_a, pose_b):
    rotation_a = pin.Quaternion(pose_a[6], *pose_a[3:6]).toRotationMatrix()
    rotation_b = pin.Quaternion(pose_b[6], *pose_b[3:6]).toRotationMatrix()
    return float(np.linalg.norm(pin.log3(rotation_a.T @ rotation_b)))


def total_momentum(robot, plant):
    """Linear and angular momentum (about the world origin, world axes) of chaser + target, from
    Pinocchio's centroidal momentum of the chaser's state and the target's m v and I w."""
    state = plant.state
    configuration = robot.full_configuration(state.q, state.base_pose)
    rotation = pin.Quaternion(state.base_pose[6], *state.base_pose[3:6]).toRotationMatrix()
    velocity = np.zeros(robot.model.nv)
    velocity[:3], velocity[3:6] = rotation.T @ state.base_twist[:3], rotation.T @ state.base_twist[3:]
    velocity[robot.velocity_columns] = state.joint_rates
    data = robot.model.createData()
    centroidal = pin.computeCentroidalMomentum(robot.model, data, configuration, velocity)
    com = data.com[0]
    linear = centroidal.linear.copy()
    angular = centroidal.angular + np.cross(com, linear)
    target = plant.target
    target_linear = target.satellite.mass * target.linear_velocity
    linear += target_linear
    angular += target.angular_momentum() + np.cross(target.center_of_mass(), target_linear)
    return linear, angular


@pytest.fixture(scope="module")
def approach(satellite):
    """Both plants through the same approach-like motion of tecsas_rw (arm and wheels), momentum sampled."""
    robot = FreeFloatingRobot.reference("tecsas_rw")
    kinematic, physical, samples = run_both(
        robot, satellite, DURATION, lambda plant: total_momentum(robot, plant)
    )
    return kinematic, physical, samples


def test_mujoco_plant_agrees_with_the_kinematic_plant(approach):
    kinematic, physical, _ = approach
    position = np.linalg.norm(physical.state.base_pose[:3] - kinematic.state.base_pose[:3])
    angle = angle_between(physical.state.base_pose, kinematic.state.base_pose)
    joints = np.max(np.abs(physical.state.q - kinematic.state.q))
    moved = np.linalg.norm(kinematic.state.base_pose[:3] - BASE[:3])
    turned = angle_between(kinematic.state.base_pose, BASE)
    print(
        f"base moved {moved:.2e} m, turned {turned:.2e} rad; differences {position:.2e} m, {angle:.2e} rad, joints {joints:.2e} rad"
    )
    assert (
        moved > 30 * BASE_POSITION_TOLERANCE and turned > 30 * BASE_ANGLE_TOLERANCE
    )  # a comparison that means something
    assert position < BASE_POSITION_TOLERANCE
    assert angle < BASE_ANGLE_TOLERANCE
    assert joints < JOINT_TOLERANCE
    assert np.allclose(physical.target.pose()[:3], kinematic.target.pose()[:3], atol=1e-6)


def test_total_momentum_is_conserved(approach):
    *_, samples = approach
    linear = np.array([s[0] for s in samples])
    angular = np.array([s[1] for s in samples])
    # Scales: the momentum of chaser + target at the start (the target's: the chaser starts at rest).
    linear_scale = np.linalg.norm(linear[0])
    angular_scale = np.linalg.norm(angular[0])
    linear_drift = np.max(np.linalg.norm(linear - linear[0], axis=1)) / linear_scale
    angular_drift = np.max(np.linalg.norm(angular - angular[0], axis=1)) / angular_scale
    print(
        f"relative momentum drift over {DURATION:.0f} s: linear {linear_drift:.1e}, angular {angular_drift:.1e}"
    )
    assert linear_scale > 1.0 and angular_scale > 1.0
    assert linear_drift < MOMENTUM_TOLERANCE
    assert angular_drift < MOMENTUM_TOLERANCE


def test_target_tumbles_as_eulers_equations_say(satellite):
    inertia = satellite.inertia
    target = tumbling(satellite)
    body_rate = (
        pin.Quaternion(target.pose()[6], *target.pose()[3:6]).toRotationMatrix().T @ target.angular_velocity
    )
    robot = FreeFloatingRobot.reference("tecsas")
    plant = MujocoSimulation(robot, target, START, BASE)
    duration = 20.0
    for _ in range(round(duration / DT)):
        plant.step(DT)

    def euler(_t, w):
        return np.linalg.solve(inertia, -np.cross(w, inertia @ w))

    expected = solve_ivp(euler, (0.0, duration), body_rate, rtol=1e-11, atol=1e-13).y[:, -1]
    pose = plant.target.pose()
    got = pin.Quaternion(pose[6], *pose[3:6]).toRotationMatrix().T @ plant.target.angular_velocity
    error = np.linalg.norm(got - expected) / np.linalg.norm(body_rate)
    print(f"body rate after {duration:.0f} s: {error:.1e} relative from Euler's equations (solve_ivp)")
    assert np.linalg.norm(expected - body_rate) > 1e-3  # the body rate did change: no uniform spin
    assert error < 2e-5


def test_saturation_and_position_stops_as_the_kinematic_plant(satellite):
    robot = FreeFloatingRobot.reference("tecsas")
    q0 = robot.upper - np.radians(1.0)  # one degree below the upper stops
    # The target out of reach: at 2 m the tool would be 3 cm inside its body, and the plant has contact.
    kinematic = Simulation(robot, tumbling(satellite, 10.0), q0, BASE)
    physical = MujocoSimulation(robot, tumbling(satellite, 10.0), q0, BASE)
    command = np.full(robot.n, 10.0)  # far above the velocity limits
    rates = []
    for _ in range(50):
        for plant in (kinematic, physical):
            plant.command(command)
            plant.step(DT)
        rates.append(physical.state.joint_rates.copy())
    limit = robot.velocity_limits
    assert np.max(np.abs(rates[0] - np.minimum(limit, np.radians(1.0) / DT))) < 1e-3 * limit[0]
    assert np.all(physical.state.q <= robot.upper + 1e-6)
    assert np.max(np.abs(physical.state.q - robot.upper)) < 1e-6  # on the stops
    assert np.max(np.abs(physical.state.q - kinematic.state.q)) < 1e-6
    assert np.max(np.abs(rates[-1])) < 1e-6  # halted there


def test_the_stops_taken_once_per_call_away_from_them_change_nothing(satellite, monkeypatch):
    """Clear of its stops, a ``step`` call takes the stops once (ff_physics.plant.STOP_CLEARANCE); the
    same motion, into a stop and out again, with the stops taken at every MuJoCo step is the same bit for bit."""
    import ff_physics.plant

    robot = FreeFloatingRobot.reference("tecsas")
    q0 = START.copy()
    q0[1] = robot.upper[1] - np.radians(2.0)  # joint 2 reaches its stop in the first half second

    def run() -> np.ndarray:
        plant = MujocoSimulation(robot, tumbling(satellite, 10.0), q0, BASE)
        states = []
        for k in range(300):
            rates = sinusoidal_joint_rates(k * DT, AMPLITUDES, PERIODS, PHASES)
            rates[1] = robot.velocity_limits[1] * (1.0 if k < 150 else -1.0)
            plant.command(rates)
            plant.step(DT if k % 7 else 1.3 * DT)  # some calls of 7 MuJoCo steps, not 5
            states.append(np.concatenate((plant.state.q, plant.state.joint_rates, plant.state.base_pose)))
        return np.array(states)

    once = run()
    monkeypatch.setattr(ff_physics.plant, "STOP_CLEARANCE", np.inf)  # never clear: every step takes them
    every_step = run()
    assert np.max(once[:, 1]) > robot.upper[1] - 1e-6  # it did reach the stop
    np.testing.assert_array_equal(once, every_step)


def test_a_diverging_step_is_refused_and_undone(satellite, tmp_path, monkeypatch):
    """MuJoCo resets a diverging state to the model's rest; the plant refuses the step instead."""
    monkeypatch.chdir(tmp_path)  # MuJoCo appends its warning to MUJOCO_LOG.TXT in the working directory
    robot = FreeFloatingRobot.reference("tecsas")
    plant = MujocoSimulation(robot, tumbling(satellite), START, BASE)
    plant.step(DT)
    plant.data.qvel[plant._base_qvel] = 1e11  # beyond MuJoCo's bound on a velocity (1e10)
    qpos, time = plant.data.qpos.copy(), plant.time
    for _ in range(2):  # and again: MuJoCo's reset clears its warning counts, then counts this one
        with pytest.raises(RuntimeError, match="diverged"):
            plant.step(DT)
        assert np.array_equal(plant.data.qpos, qpos) and plant.time == time
    with pytest.raises(ValueError, match="dt"):
        plant.step(0.0)


@pytest.mark.parametrize("name", ["tecsas", "tecsas_rw"])
def test_mujoco_mass_matrix_is_pinocchios(name, satellite):
    """The generated model is the URDF's: MuJoCo's joint-space inertia of the chaser equals Pinocchio's
    (CRBA) at a random configuration, its free joint's linear velocity being in world axes."""
    robot = FreeFloatingRobot.reference(name)
    rng = np.random.default_rng(3)
    q = rng.uniform(np.maximum(robot.lower, -3.0), np.minimum(robot.upper, 3.0))
    base_pose = np.concatenate(
        [rng.normal(size=3), pin.Quaternion(*rng.normal(size=4)).normalized().coeffs()]
    )
    plant = MujocoSimulation(robot, tumbling(satellite), q, base_pose)
    full = np.zeros((plant.model.nv, plant.model.nv))
    mujoco.mj_fullM(plant.model, plant.data, full)
    full -= np.diag(plant.model.dof_armature)  # the drives' armature (ff_physics.plant) is no body's
    chaser = np.r_[plant._base_qvel : plant._base_qvel + 6, plant._qvel]
    mujoco_inertia = full[np.ix_(chaser, chaser)]
    pinocchio_inertia = pin.crba(
        robot.model, robot.model.createData(), robot.full_configuration(q, base_pose)
    )
    pinocchio_inertia = np.triu(pinocchio_inertia) + np.triu(pinocchio_inertia, 1).T
    order = np.r_[0:6, np.arange(robot.model.nv)[robot.velocity_columns]]
    pinocchio_inertia = pinocchio_inertia[np.ix_(order, order)]
    # MuJoCo's velocity -> Pinocchio's: the base's linear velocity from world into base axes.
    to_local = np.eye(len(chaser))
    to_local[:3, :3] = pin.Quaternion(base_pose[6], *base_pose[3:6]).toRotationMatrix().T
    expected = to_local.T @ pinocchio_inertia @ to_local
    assert np.max(np.abs(mujoco_inertia - expected)) < 1e-9 * np.max(np.abs(expected))
    target = plant.model.body(plant.model.joint("target").bodyid[0])
    assert target.mass[0] == satellite.mass
