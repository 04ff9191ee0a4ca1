"""The prediction's drift under model error (issue 20): ``ff_teleop.prediction.model_error_drift``, the
target's predicted present against the truth when the predictor's inertia or spin rate is wrong — zero
with no model error, the closed form for a spin-rate error on a uniform spin, zero for a uniform inertia
scale (Euler's equations are homogeneous in the inertia), and the ``--model-error`` table of ``ff
delay-trials`` (which ``make delay`` puts in docs/delay.md)."""

import json
import math

import numpy as np
import pinocchio as pin
import pytest

from ff_bringup.cli import main
from ff_kinematics import TargetSatellite
from ff_teleop.prediction import model_error_drift

SATELLITE = TargetSatellite.reference()
POSE = pin.SE3ToXYZQUAT(pin.SE3(pin.exp3(np.array([0.3, -0.2, 0.5])), np.array([3.5, 0.8, -0.2])))
ROTATION = pin.XYZQUATToSE3(POSE).rotation
RATE = math.radians(4.0)
SPIN = ROTATION @ np.array([0.0, 0.0, RATE])  # about the target's major axis z: a uniform spin
TUMBLE = ROTATION @ (RATE * np.array([math.sin(0.35), 0.0, math.cos(0.35)]))  # 20 deg off it: nutation
HORIZONS = [0.3, 1.25, 3.5]  # the downlink delays of 0.6, 2.5 and 7 s round trips


def test_no_model_error_no_drift():
    for omega in (SPIN, TUMBLE):
        for position, angle in model_error_drift(
            SATELLITE, POSE, omega, HORIZONS, linear_velocity=[0.01, 0, 0]
        ):
            assert position < 1e-9 and angle < 1e-9


def test_a_spin_rate_error_on_a_uniform_spin_drifts_by_the_closed_form():
    # The docking point's distance from the spin axis through the centre of mass, from the geometry.
    placement = pin.XYZQUATToSE3(POSE)
    lever = placement.act(SATELLITE.docking_placement.translation) - placement.act(SATELLITE.com)
    axis = SPIN / np.linalg.norm(SPIN)
    radius = float(np.linalg.norm(lever - (lever @ axis) * axis))
    assert radius == pytest.approx(0.4, abs=1e-9)  # the reference docking point, 0.4 m off z
    for error in (-0.05, 0.05):
        drift = model_error_drift(SATELLITE, POSE, SPIN, HORIZONS, spin_scale=1.0 + error)
        for horizon, (position, angle) in zip(HORIZONS, drift, strict=True):
            turned = abs(error) * RATE * horizon  # the angle the model turns too far or too short
            assert angle == pytest.approx(turned, rel=1e-6)
            assert position == pytest.approx(2.0 * radius * math.sin(turned / 2.0), rel=1e-6)
            assert position == pytest.approx(radius * turned, rel=1e-3)  # the small-angle form r Δω T


def test_inertia_error_moves_a_tumble_but_not_a_principal_spin_nor_a_uniform_scale():
    lopsided = dict(inertia_scale=(0.9, 0.9, 1.1))  # z stays principal
    ((spin_position, spin_angle),) = model_error_drift(SATELLITE, POSE, SPIN, [3.5], **lopsided)
    assert spin_position < 1e-9 and spin_angle < 1e-9  # a principal-axis spin is uniform whatever the moments
    ((uniform_position, uniform_angle),) = model_error_drift(
        SATELLITE, POSE, TUMBLE, [3.5], inertia_scale=(1.1,) * 3
    )
    assert uniform_position < 1e-9 and uniform_angle < 1e-9
    ((position, angle),) = model_error_drift(SATELLITE, POSE, TUMBLE, [3.5], **lopsided)
    assert position > 1e-3 and angle > 1e-3  # the test can fail: a nutating tumble does depend on them


def test_the_model_error_table(tmp_path):
    path = tmp_path / "drift.json"
    assert main(["delay-trials", "--round-trip", "2.5", "--model-error", "--json", str(path)]) == 0
    table = json.loads(path.read_text())["model_error"]
    rows = {(row["motion"], row["horizon"]): row for row in table["rows"]}
    assert set(rows) == {(m, h) for m in ("spin", "tumble") for h in ("downlink", "arrival")}
    spin = rows[("spin", "downlink")]
    assert spin["horizon_s"] == 1.25 and spin["inertia_position_mm"] < 1e-6
    expected = 2.0 * 0.4 * math.sin(0.05 * RATE * 1.25 / 2.0) * 1e3  # the demo's spin, the closed form
    assert spin["spin_rate_position_mm"] == pytest.approx(expected, abs=2e-4)
    assert main(["delay-trials", "--round-trip", "2.5", "--json", str(path)]) == 2  # no --runs, no study
