"""The free-floating robot model: reference robots, momentum constraint (8)-(9), Jacobians, inputs.

Each test checks the library against a computation it does not use itself: the generator's parameter
table, sums over Pinocchio's bodies, Pinocchio's own momentum, or a limit case.
"""

import importlib.util
import os
import pathlib
import pickle
import subprocess
import sys
import threading

import numpy as np
import pinocchio as pin
import pytest

import ff_kinematics
from ff_kinematics import FreeFloatingRobot, TargetSatellite, reference_urdf
from ff_kinematics.conventions import se3_to_pose, skew

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
ROBOTS = ("tecsas", "tecsas_rw")


def load_generator():
    # From the checkout (the generator is a script, not installed package data).
    path = pathlib.Path(__file__).resolve().parents[1] / "tools/generate_urdf.py"
    spec = importlib.util.spec_from_file_location("ff_urdf_generate", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


GENERATOR = load_generator()


@pytest.fixture(scope="module", params=ROBOTS)
def robot(request):
    return FreeFloatingRobot.reference(request.param)


def random_state(robot, rng):
    q = rng.uniform(0.8 * robot.lower[:7], 0.8 * robot.upper[:7])
    q = np.concatenate([q, rng.uniform(-np.pi, np.pi, robot.n - 7)])
    return q, se3_to_pose(pin.exp6(rng.normal(size=6)))


def body_sums(robot, q, base_pose):
    """Mass, CoM, base CoM and rotational inertia about the CoM, summed body by body (world axes)."""
    model = robot.model
    data = model.createData()
    pin.forwardKinematics(model, data, robot.full_configuration(q, base_pose))
    masses, centres, inertias = [], [], []
    for joint in range(1, model.njoints):
        body, placement = model.inertias[joint], data.oMi[joint]
        masses.append(body.mass)
        centres.append(placement.act(body.lever))
        inertias.append(placement.rotation @ body.inertia @ placement.rotation.T)
    masses, centres = np.array(masses), np.array(centres)
    com = masses @ centres / masses.sum()
    total = np.zeros((3, 3))
    for mass, centre, inertia in zip(masses, centres, inertias, strict=True):
        offset = centre - com
        total += inertia + mass * (offset @ offset * np.eye(3) - np.outer(offset, offset))
    return masses.sum(), com, centres[0], total


# ------------------------------------------------------------------------------------------ robots
def test_committed_and_installed_urdfs_and_robots_md_are_what_the_generator_writes():
    for name, text in (
        ("tecsas", GENERATOR.tecsas_urdf()),
        ("tecsas_rw", GENERATOR.tecsas_rw_urdf()),
        ("target", GENERATOR.target_urdf()),
    ):
        assert (GENERATOR.URDF_DIR / f"{name}.urdf").read_text() == text
        assert reference_urdf(name) == text  # what the imported package ships
    assert GENERATOR.ROBOTS_MD.read_text() == GENERATOR.robots_md()


def test_reference_robots_carry_the_parameter_table(robot):
    arm_mass = sum(link[4] for link in GENERATOR.ARM_LINKS)
    base_mass = GENERATOR.BASE["mass"].value
    assert robot.total_mass == pytest.approx(base_mass + arm_mass, rel=1e-12)
    assert arm_mass / base_mass == pytest.approx(1 / 7, rel=1e-12)  # paper, section 1
    assert robot.arm_joint_names == tuple(f"joint{i}" for i in range(1, 8))
    assert robot.joint_names == robot.arm_joint_names + robot.wheel_joint_names
    degrees = np.array([link[5:7] for link in GENERATOR.ARM_LINKS])
    np.testing.assert_allclose(robot.lower[:7], np.radians(degrees[:, 0]), rtol=1e-12)
    np.testing.assert_allclose(robot.upper[:7], np.radians(degrees[:, 1]), rtol=1e-12)
    assert not np.allclose(np.abs(robot.lower[:7]), np.pi)  # realistic limits, not all ±π
    np.testing.assert_allclose(robot.velocity_limits[:7], np.radians(5.0), rtol=1e-12)
    assert np.isinf(robot.lower[7:]).all() and np.isinf(robot.upper[7:]).all()
    for body in robot.model.inertias[1:]:
        moments = np.sort(np.linalg.eigvalsh(body.inertia))
        assert body.mass > 0 and moments[0] > 0 and moments[0] + moments[1] >= moments[2]
    reach = sum(link[2] for link in GENERATOR.ARM_LINKS)
    stretched = robot.ee_pose(np.zeros(robot.n), [0, 0, 0, 0, 0, 0, 1])[:3]
    mount = np.array(GENERATOR.ARM_MOUNT["xyz"].value)
    assert np.linalg.norm(stretched - mount) == pytest.approx(reach, rel=1e-12)
    assert 1.5 < reach < 4.0


def test_reaction_wheels_follow_section_4_2():
    robot = FreeFloatingRobot.reference("tecsas_rw")
    model = robot.model
    assert robot.wheel_joint_names == ("wheel1", "wheel2", "wheel3")
    axes = []
    for name in robot.wheel_joint_names:
        joint = model.getJointId(name)
        assert model.parents[joint] == 1
        body, placement = model.inertias[joint], model.jointPlacements[joint]
        axes.append(placement.rotation[:, 2])  # RUBZ: the joint axis is the joint frame's z
        np.testing.assert_allclose(body.lever, 0.0, atol=1e-12)  # CoM on the axis
        np.testing.assert_allclose(body.inertia @ [0, 0, 1], [0, 0, body.inertia[2, 2]], atol=1e-12)
    assert abs(np.linalg.det(np.array(axes))) > 0.5  # not coplanar
    np.testing.assert_allclose(np.array(axes), np.array(GENERATOR.WHEELS["axes"].value), atol=1e-12)


def test_columns_follow_joint_names_whatever_pinocchio_order():
    # Pinocchio numbers sibling joints by name (urdfdom keeps them in a map): renamed so they sort before
    # joint1, the wheels come first in Pinocchio's velocity vector.
    permuted = FreeFloatingRobot.from_urdf_string(
        reference_urdf("tecsas_rw").replace('<joint name="wheel', '<joint name="aux_wheel')
    )
    assert list(permuted.model.names)[2] == "aux_wheel1"  # the precondition: Pinocchio's order differs
    reference = FreeFloatingRobot.reference("tecsas_rw")
    assert permuted.joint_names == (*reference.arm_joint_names, "aux_wheel1", "aux_wheel2", "aux_wheel3")
    rng = np.random.default_rng(3)
    q, base_pose = random_state(reference, rng)
    np.testing.assert_allclose(
        permuted.generalized_jacobian(q, base_pose), reference.generalized_jacobian(q, base_pose), atol=1e-12
    )
    qdot = rng.normal(size=reference.n)
    np.testing.assert_allclose(
        permuted.base_twist(q, base_pose, qdot), reference.base_twist(q, base_pose, qdot), atol=1e-12
    )
    np.testing.assert_allclose(permuted.lower, reference.lower)


# --------------------------------------------------------------------------- momentum constraint
def offset_base_robot():
    """tecsas with the base centre of mass moved off the base_link origin (r0 and v_B then matter)."""
    text = reference_urdf("tecsas")
    base_inertial = '<origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>'
    assert text.index(base_inertial) < text.index("<visual")  # the first origin is the base's inertial one
    return FreeFloatingRobot.from_urdf_string(
        text.replace(base_inertial, '<origin xyz="0.05 -0.03 0.02" rpy="0 0 0"/>', 1)
    )


@pytest.mark.parametrize("name", [*ROBOTS, "tecsas with offset base CoM"])
def test_F_has_the_closed_form_of_eq_9(name):
    robot = FreeFloatingRobot.reference(name) if name in ROBOTS else offset_base_robot()
    rng = np.random.default_rng(4)
    for _ in range(3):
        q, base_pose = random_state(robot, rng)
        F, G = robot.momentum_constraint(q, base_pose)
        mass, com, base_com, inertia = body_sums(robot, q, base_pose)
        expected = np.zeros((6, 6))
        expected[:3, :3] = mass * np.eye(3)
        expected[:3, 3:] = mass * skew(base_com - com)
        expected[3:, 3:] = inertia
        np.testing.assert_allclose(F, expected, atol=1e-9 * mass)
        np.testing.assert_allclose(robot.system_inertia(q, base_pose), inertia, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(robot.center_of_mass(q, base_pose), com, atol=1e-12)
        # -F^-1 G is the twist of the base CoM; base_jacobian's is that of the base_link origin.
        at_origin = robot.base_jacobian(q, base_pose)
        lever = base_com - pin.XYZQUATToSE3(base_pose).translation
        at_com = at_origin.copy()
        at_com[:3] -= skew(lever) @ at_origin[3:]
        np.testing.assert_allclose(at_com, -np.linalg.solve(F, G), atol=1e-12)


def test_base_jacobian_leaves_zero_momentum(robot):
    rng = np.random.default_rng(5)
    q, base_pose = random_state(robot, rng)
    qdot = rng.normal(size=robot.n)
    base_twist = robot.base_jacobian(q, base_pose) @ qdot
    np.testing.assert_allclose(base_twist, robot.base_twist(q, base_pose, qdot), atol=1e-12)
    rotation = pin.XYZQUATToSE3(base_pose).rotation
    velocity = np.zeros(robot.model.nv)
    velocity[:3], velocity[3:6] = rotation.T @ base_twist[:3], rotation.T @ base_twist[3:]
    velocity[6:] = qdot  # the reference robots keep Pinocchio's joint order
    data = robot.model.createData()
    momentum = pin.computeCentroidalMomentum(
        robot.model, data, robot.full_configuration(q, base_pose), velocity
    )
    scale = np.abs(robot.momentum_constraint(q, base_pose)[1] @ qdot).max()
    np.testing.assert_allclose(momentum.vector, 0.0, atol=1e-12 * scale)
    np.testing.assert_allclose(robot.momentum(q, base_pose, qdot, base_twist), 0.0, atol=1e-12 * scale)


def test_momentum_matches_a_body_by_body_sum(robot):
    rng = np.random.default_rng(6)
    q, base_pose = random_state(robot, rng)
    qdot, base_twist = rng.normal(size=robot.n), rng.normal(size=6)
    model = robot.model
    data = model.createData()
    velocity = robot.full_velocity(q, base_pose, qdot, base_twist)
    pin.forwardKinematics(model, data, robot.full_configuration(q, base_pose), velocity)
    _, com, _, _ = body_sums(robot, q, base_pose)
    linear, angular = np.zeros(3), np.zeros(3)
    for joint in range(1, model.njoints):
        body, placement = model.inertias[joint], data.oMi[joint]
        spatial = data.v[joint]  # body-frame twist of the joint frame
        omega = placement.rotation @ spatial.angular
        centre_velocity = placement.rotation @ (spatial.linear + np.cross(spatial.angular, body.lever))
        centre = placement.act(body.lever)
        linear += body.mass * centre_velocity
        world_inertia = placement.rotation @ body.inertia @ placement.rotation.T
        angular += world_inertia @ omega + body.mass * np.cross(centre - com, centre_velocity)
    np.testing.assert_allclose(
        robot.momentum(q, base_pose, qdot, base_twist), np.r_[linear, angular], atol=1e-10
    )


def test_generalized_jacobian_tends_to_the_fixed_base_one_as_the_base_grows():
    robot = FreeFloatingRobot.reference("tecsas")
    rng = np.random.default_rng(7)
    q, base_pose = random_state(robot, rng)
    data = robot.model.createData()
    full = robot.full_configuration(q, base_pose)
    fixed = pin.computeFrameJacobian(robot.model, data, full, robot.model.getFrameId("ee"), LWA)[:, 6:]

    def error(scale):
        model = robot.model.copy()
        base = model.inertias[1]
        model.inertias[1] = pin.Inertia(base.mass * scale, base.lever, base.inertia * scale)
        heavy = FreeFloatingRobot(model, "ee")
        return np.abs(heavy.generalized_jacobian(q, base_pose) - fixed).max()

    errors = [error(scale) for scale in (1.0, 1e3, 1e6)]
    assert errors[0] > 1e-3  # the free-floating Jacobian really differs at the nominal mass
    assert 300 < errors[1] / errors[2] < 3000  # error ∝ 1 / base mass
    assert errors[0] / errors[1] > 100


def test_wheel_columns_at_the_system_centre_of_mass_are_those_of_section_4_2():
    robot = FreeFloatingRobot.reference("tecsas_rw")
    rng = np.random.default_rng(8)
    rotor = GENERATOR.cylinder_inertia(
        GENERATOR.WHEELS["mass"].value, GENERATOR.WHEELS["radius"].value, GENERATOR.WHEELS["thickness"].value
    )
    for _ in range(3):
        q, base_pose = random_state(robot, rng)
        _, com, _, total_inertia = body_sums(robot, q, base_pose)
        point = pin.XYZQUATToSE3(robot.ee_pose(q, base_pose)).actInv(com)  # the CoM in ee coordinates
        jacobian = robot.generalized_jacobian(q, base_pose, point)
        base_rotation = pin.XYZQUATToSE3(base_pose).rotation
        axes = base_rotation @ np.array(GENERATOR.WHEELS["axes"].value).T
        wheels = jacobian[:, 7:]
        np.testing.assert_allclose(wheels[:3], 0.0, atol=1e-12)
        np.testing.assert_allclose(wheels[3:], -np.linalg.solve(total_inertia, rotor[2] * axes), atol=1e-12)
        assert np.abs(wheels[3:]).max() > 1e-5


# ------------------------------------------------------------------------------------- interface
def test_point_and_frames_agree_with_pinocchio(robot):
    rng = np.random.default_rng(9)
    q, base_pose = random_state(robot, rng)
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.full_configuration(q, base_pose))
    ee = data.oMf[robot.model.getFrameId("ee")]
    np.testing.assert_allclose(robot.ee_pose(q, base_pose), se3_to_pose(ee), atol=1e-12)
    np.testing.assert_allclose(robot.frame_pose("ee", q, base_pose), se3_to_pose(ee), atol=1e-12)
    link5 = data.oMf[robot.model.getFrameId("link5")]
    np.testing.assert_allclose(robot.frame_pose("link5", q, base_pose), se3_to_pose(link5), atol=1e-12)
    # The last joint's origin lies on its axis, and the frame point is given in ee coordinates.
    joint7 = data.oMi[robot.model.getJointId("joint7")]
    np.testing.assert_allclose(ee.act(robot.last_joint_point), joint7.translation, atol=1e-12)
    back_q, back_pose = robot.split_configuration(robot.full_configuration(q, base_pose))
    np.testing.assert_allclose(np.exp(1j * back_q), np.exp(1j * q), atol=1e-12)
    np.testing.assert_allclose(back_pose, base_pose, atol=1e-12)


def shared_robot_calls(robot, data=None):
    """Calls of every kind (J*, its derivative, momentum solves, integration, kinematics, coal geometry),
    each returning one array, on ``data`` (None: the calling thread's default scratch data)."""
    target = TargetSatellite.reference()
    target_pose = np.array([2.6, 1.2, 0.9, 0.0, 0.0, 0.0, 1.0])
    qdot = np.linspace(-0.08, 0.08, robot.n)
    point = np.array([0.01, -0.02, 0.03])
    own = {} if data is None else {"data": data}
    return {
        "J*": lambda q, pose: robot.generalized_jacobian(q, pose, point, **own),
        "dJ*/dq": lambda q, pose: robot.generalized_jacobian_derivative(q, pose, **own)[1],
        "base twist": lambda q, pose: robot.base_twist(q, pose, qdot, **own),
        "F": lambda q, pose: robot.momentum_constraint(q, pose, **own)[0],
        "ee pose": lambda q, pose: robot.ee_pose(q, pose, **own),
        "integrate": lambda q, pose: np.concatenate(
            ff_kinematics.integrate(robot, q, pose, qdot, 0.05, **own)
        ),
        "distance gradient": lambda q, pose: ff_kinematics.satellite_distance_gradient(
            robot, q, pose, target, target_pose, **own
        )[1],
    }


def run_in_threads(work, count: int = 2) -> list:
    """``work(index)`` in ``count`` threads switching as often as the interpreter can (every 1 µs
    instead of 5 ms), so that two computations on shared scratch state interleave; the errors seen."""
    errors: list = []

    def guarded(index):
        try:
            work(index)
        except Exception as error:  # surfaced by the caller's assertion
            errors.append(error)

    interval = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)
    try:
        threads = [threading.Thread(target=guarded, args=(i,)) for i in range(count)]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join(timeout=120)
        assert not any(thread.is_alive() for thread in threads)
    finally:
        sys.setswitchinterval(interval)
    return errors


@pytest.mark.parametrize("explicit_data", [False, True], ids=["thread default data", "own data"])
def test_threads_sharing_one_robot_get_what_one_thread_gets(robot, explicit_data):
    """One robot shared by two threads (each with its own data, or none given): every answer is bitwise
    what a single thread computes on an independent instance (unpickled, so with nothing shared)."""
    rng = np.random.default_rng(10)
    states = [random_state(robot, rng) for _ in range(10)]
    alone = pickle.loads(pickle.dumps(robot))
    assert alone.joint_names == robot.joint_names and alone.model is not robot.model
    expected = {name: [call(*state) for state in states] for name, call in shared_robot_calls(alone).items()}
    mismatches: list = []

    def work(index):
        calls = shared_robot_calls(robot, robot.create_data() if explicit_data else None)
        order = list(range(len(states)))[:: 1 if index == 0 else -1]  # the threads in different states
        for _ in range(15):
            for k in order:
                for name, call in calls.items():
                    if not np.array_equal(call(*states[k]), expected[name][k]):
                        mismatches.append((index, name, k))

    errors = run_in_threads(work)
    assert not errors and not mismatches, (errors, mismatches[:10])


def test_data_of_another_robot_is_refused(robot):
    other = FreeFloatingRobot.reference(robot.name)
    with pytest.raises(ValueError, match="another robot's create_data"):
        robot.generalized_jacobian(np.zeros(robot.n), [0, 0, 0, 0, 0, 0, 1], data=other.create_data())


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda r: r.generalized_jacobian(np.zeros(3), [0, 0, 0, 0, 0, 0, 1]), "q must have shape"),
        (lambda r: r.generalized_jacobian(np.full(r.n, np.nan), [0, 0, 0, 0, 0, 0, 1]), "q must be finite"),
        (lambda r: r.generalized_jacobian(np.r_[np.inf, np.zeros(r.n - 1)], [0, 0, 0, 0, 0, 0, 1]), "finite"),
        (lambda r: r.generalized_jacobian(np.zeros(r.n), [0, 0, 0, 0, 0, 1]), "base_pose must have shape"),
        (lambda r: r.generalized_jacobian(np.zeros(r.n), [0, 0, 0, 0, 0, 0, 1.1]), "norm 1.1"),
        (lambda r: r.generalized_jacobian(np.zeros(r.n), [0, 0, 0, 0, 0, 0, 0]), "norm 0"),
        (
            lambda r: r.generalized_jacobian(np.zeros(r.n), [0, np.nan, 0, 0, 0, 0, 1]),
            "base_pose must be finite",
        ),
        (lambda r: r.generalized_jacobian(np.zeros(r.n), [0, 0, 0, 0, 0, 0, 1], [0, 0]), "point must have"),
        (
            lambda r: r.generalized_jacobian(np.zeros(r.n), [0, 0, 0, 0, 0, 0, 1], [0, 0, np.nan]),
            "point must",
        ),
        (lambda r: r.drift_twist(np.zeros(r.n), [0, 0, 0, 0, 0, 0, 1], [0, 0, 0, 0, 0, "x"]), "momentum"),
        (lambda r: r.base_twist(np.zeros(r.n), [0, 0, 0, 0, 0, 0, 1], np.zeros(r.n + 1)), "qdot must have"),
        (lambda r: r.frame_pose("nowhere", np.zeros(r.n), [0, 0, 0, 0, 0, 0, 1]), "no frame 'nowhere'"),
        (
            lambda r: ff_kinematics.integrate(r, np.zeros(r.n), [0, 0, 0, 0, 0, 0, 1], np.zeros(r.n), np.nan),
            "dt",
        ),
        (
            lambda r: ff_kinematics.integrate(
                r, np.zeros(r.n), [0, 0, 0, 0, 0, 0, 1], np.zeros(r.n), 0.1, None, "rk9"
            ),
            "unknown integration method",
        ),
        (lambda r: FreeFloatingRobot.reference("hubble"), "unknown reference robot"),
        (
            lambda r: FreeFloatingRobot.from_urdf_string(reference_urdf("tecsas"), ee_frame="tool"),
            "no frame 'tool'",
        ),
        (lambda r: FreeFloatingRobot.from_urdf_string("<robot"), "not well-formed XML"),
        (lambda r: ff_kinematics.attach_payload(r, -1.0, np.zeros(3), np.eye(3)), "mass must be a positive"),
        (lambda r: ff_kinematics.attach_payload(r, 1.0, np.zeros(3), np.diag([1.0, 1.0, 3.0])), "triangle"),
        (
            lambda r: ff_kinematics.attach_payload(r, 1.0, np.zeros(3), [[1, 0.5, 0], [0, 1, 0], [0, 0, 1]]),
            "symmetric",
        ),
    ],
)
def test_bad_input_raises_a_clear_value_error_and_changes_nothing(robot, call, message):
    q, pose = np.full(robot.n, 0.3), [0.1, 0.2, 0.3, 0.0, 0.0, 0.0, 1.0]
    before = robot.generalized_jacobian(q, pose)
    with pytest.raises(ValueError, match=message):
        call(robot)
    np.testing.assert_array_equal(robot.generalized_jacobian(q, pose), before)


def test_a_nearly_unit_quaternion_is_normalised_and_a_wrong_one_refused(robot):
    rng = np.random.default_rng(11)
    q, pose = random_state(robot, rng)
    scaled = pose.copy()
    scaled[3:] *= 1.0 + 0.8 * ff_kinematics.QUATERNION_TOLERANCE
    np.testing.assert_allclose(
        robot.generalized_jacobian(q, scaled), robot.generalized_jacobian(q, pose), atol=1e-12
    )
    assert np.linalg.norm(robot.ee_pose(q, scaled)[3:]) == pytest.approx(1.0, abs=1e-12)
    scaled[3:] *= 1.0 + 2.0 * ff_kinematics.QUATERNION_TOLERANCE
    with pytest.raises(ValueError, match="unit within"):
        robot.generalized_jacobian(q, scaled)


def test_reference_robots_load_from_a_bare_source_checkout(tmp_path):
    """A notebook with only PYTHONPATH=src/ff_kinematics (no colcon install) finds the packaged URDFs."""
    source = pathlib.Path(__file__).resolve().parents[1] / "src" / "ff_kinematics"
    script = (
        "import ff_kinematics as ff\n"
        "assert '/install/' not in ff.__file__ and '/build/' not in ff.__file__, ff.__file__\n"
        "robot = ff.FreeFloatingRobot.reference('tecsas_rw')\n"
        "print(robot.n, ff.TargetSatellite.reference().mass)\n"
    )
    environment = {"PATH": os.environ["PATH"], "PYTHONPATH": str(source), "HOME": str(tmp_path)}
    result = subprocess.run(
        [sys.executable, "-c", script],
        cwd=tmp_path,
        env=environment,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == ["10", "400.0"]


def test_urdfs_the_model_cannot_represent_are_refused():
    text = reference_urdf("tecsas_rw")
    # A continuous joint hanging off the arm is neither an arm joint nor a base reaction wheel.
    misplaced = text.replace(
        '<parent link="base_link"/>\n    <child link="wheel3_link"/>',
        '<parent link="link3"/>\n    <child link="wheel3_link"/>',
    )
    assert misplaced != text
    with pytest.raises(ValueError, match="neither on the chain"):
        FreeFloatingRobot.from_urdf_string(misplaced)
    with pytest.raises(ValueError, match="attached to the base"):
        FreeFloatingRobot.from_urdf_string(text, ee_frame="base_link")
