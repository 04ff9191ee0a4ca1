"""The scripted operator (delay, gain, saturation, tremor) and the keyboard station's key bindings."""

import math

import numpy as np
import pytest

from ff_teleop.keyboard import ACTIONS, ANGULAR_KEYS, LINEAR_KEYS, twist_for_key
from ff_teleop.operator_model import OperatorConfig, OperatorModel, saturate

IDENTITY = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])


def pose(x=0.0, y=0.0, z=0.0, angle_z=0.0):
    return np.array([x, y, z, 0.0, 0.0, math.sin(angle_z / 2), math.cos(angle_z / 2)])


def quiet(**overrides):
    return OperatorConfig(**{"linear_noise": 0.0, "angular_noise": 0.0, **overrides})


def test_the_operator_reacts_to_what_he_saw_reaction_delay_ago():
    model = OperatorModel(quiet(reaction_delay=0.3, gain=0.5, max_speed=1.0))
    commands = {}
    for step in range(100):
        t = step * 0.02
        # The docking point moves away along x at 0.1 m/s; the operator sees it late.
        commands[step] = model.command(t, IDENTITY, pose(x=0.1 * t), np.zeros(6))
    assert all(commands[step] is None for step in range(15))  # nothing seen 0.3 s ago yet
    for step in range(20, 100):
        seen_at = step * 0.02 - 0.3
        np.testing.assert_allclose(
            commands[step][:3], [0.5 * 0.1 * seen_at, 0, 0], atol=0.5 * 0.1 * 0.02 + 1e-12
        )


def test_follow_adds_the_docking_points_velocity_and_approach_does_not():
    docking_twist = np.array([0.01, 0.0, 0.0, 0.0, 0.0, 0.02])
    follow = OperatorModel(
        quiet(behaviour="follow", reaction_delay=0.0, gain=0.5, max_speed=1.0, max_angular_speed=1.0)
    )
    approach = OperatorModel(quiet(behaviour="approach", reaction_delay=0.0, gain=0.5, max_speed=1.0))
    target = pose(y=0.01)
    np.testing.assert_allclose(
        follow.command(0.0, IDENTITY, target, docking_twist), [0.01, 0.005, 0, 0, 0, 0.02]
    )
    np.testing.assert_allclose(approach.command(0.0, IDENTITY, target, docking_twist), [0, 0.005, 0, 0, 0, 0])


def test_commands_are_saturated_keeping_their_direction():
    model = OperatorModel(quiet(reaction_delay=0.0, gain=1.0, max_speed=0.01, max_angular_speed=0.02))
    twist = model.command(
        0.0, IDENTITY, np.concatenate(([3.0, 4.0, 0.0], pose(angle_z=1.0)[3:])), np.zeros(6)
    )
    np.testing.assert_allclose(twist[:3], [0.006, 0.008, 0.0], atol=1e-12)
    assert np.linalg.norm(twist[3:]) == pytest.approx(0.02) and twist[5] > 0
    np.testing.assert_array_equal(saturate(np.array([0.001, 0.0]), 0.01), [0.001, 0.0])


def test_tremor_has_the_configured_spread_and_is_reproducible():
    config = OperatorConfig(reaction_delay=0.0, gain=0.0, linear_noise=0.003, angular_noise=0.001, seed=4)
    samples = np.array(
        [OperatorModel(config).command(0.0, IDENTITY, IDENTITY, np.zeros(6)) for _ in range(2)]
    )
    np.testing.assert_array_equal(samples[0], samples[1])  # same seed, same tremor
    model = OperatorModel(config)
    tremor = np.array([model.command(0.01 * i, IDENTITY, IDENTITY, np.zeros(6)) for i in range(4000)])
    np.testing.assert_allclose(tremor.std(axis=0), [0.003] * 3 + [0.001] * 3, rtol=0.06)
    np.testing.assert_allclose(tremor.mean(axis=0), 0.0, atol=3e-4)


@pytest.mark.parametrize(
    "field, value", [("behaviour", "wander"), ("gain", -1.0), ("reaction_delay", math.nan)]
)
def test_bad_operator_parameters_are_refused(field, value):
    with pytest.raises(ValueError, match=field):
        OperatorConfig(**{field: value})


def test_every_motion_key_moves_one_axis_and_opposite_keys_cancel():
    keys = {**LINEAR_KEYS, **ANGULAR_KEYS}
    assert not set(keys) & set(ACTIONS)
    total = np.zeros(6)
    for key in keys:
        twist = twist_for_key(key, 0.02, 0.05)
        assert np.count_nonzero(twist) == 1
        axis = int(np.flatnonzero(twist)[0])
        assert abs(twist[axis]) == (0.02 if axis < 3 else 0.05)
        total += twist
    np.testing.assert_array_equal(total, np.zeros(6))
    assert {int(np.flatnonzero(twist_for_key(k, 1, 1))[0]) for k in keys} == set(range(6))
    assert twist_for_key("x", 0.02, 0.05) is None
