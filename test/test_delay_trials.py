"""`ff delay-trials` (issue 20): at 2.5 s round trip with the predictive display the scripted operator
brings the tool within 1 cm / 3 deg of the docking point, and holds it 2 s, in at least 9 of 10 seeded
runs (seeds 1-10 measured: 10 of 10, median 11.6 s, 10-14 s for the ten; without prediction the same
seeds also reach, 10 of 10, median 8.8 s, and at 7 s none of 20 do: docs/delay.md); the link's measured
delays are the ones asked for; bad delay parameters exit 2 saying why."""

import json
import os
import subprocess
import sys

import pytest

from ff_bringup.cli import main
from ff_kinematics.fast_linalg import SINGLE_THREAD_BLAS


def test_at_2_5_s_round_trip_with_prediction_9_of_10_runs_reach_the_docking_point(tmp_path):
    path = tmp_path / "trials.json"
    trials = ("delay-trials", "--round-trip", "2.5", "--runs", "10", "--json", str(path), "--seed", "1")
    subprocess.run(
        [sys.executable, "-m", "ff_bringup.cli", *trials],
        check=True,
        env={**os.environ, **SINGLE_THREAD_BLAS},
        timeout=600,
    )
    (row,) = json.loads(path.read_text())["results"]
    assert row["round_trip_s"] == 2.5 and row["prediction"] is True and row["runs"] == 10
    assert row["reached"] >= 9, row
    assert row["reached_fraction"] == row["reached"] / 10
    # Each way 1.25 s with 10 % jitter: uniform on [1.125, 1.375] s, median 1.25 s.
    for way in ("uplink_delay", "downlink_delay"):
        delays = row[way]
        assert 1.125 - 1e-9 <= delays["min_s"] and delays["max_s"] <= 1.375 + 1e-9, delays
        assert abs(delays["median_s"] - 1.25) < 0.02, delays
    # Not before the link and the operator's reaction allow: the first command acts after a round trip.
    assert row["median_time_to_tolerance_s"] > 2.5
    assert 0.0 < row["max_joint_rate_deg_s"] <= 5.0 + 1e-6  # ff_teleop's limit (the paper's 5 deg/s)


@pytest.mark.parametrize(
    "round_trip, reason",
    [
        ("-0.6", "must be a finite number of seconds >= 0"),
        ("nan", "must be a finite number of seconds >= 0"),
        ("0.6,inf", "must be a finite number of seconds >= 0"),
        ("19", "above ff_teleop's expected_link_delay bound of 10 s"),
        ("fast", "is not a number"),
    ],
)
def test_bad_delay_parameters_exit_2_with_the_reason(round_trip, reason, tmp_path, capsys):
    path = tmp_path / "trials.json"
    code = main(["delay-trials", "--round-trip", round_trip, "--runs", "1", "--json", str(path)])
    assert code == 2 and reason in capsys.readouterr().err and not path.exists()


@pytest.mark.parametrize("option, value", [("--jitter", "-0.1"), ("--loss", "nan"), ("--jitter", "1.5")])
def test_bad_jitter_or_loss_exit_2_with_the_reason(option, value, tmp_path, capsys):
    code = main(
        [
            "delay-trials",
            "--round-trip",
            "1",
            "--runs",
            "1",
            "--json",
            str(tmp_path / "t.json"),
            option,
            value,
        ]
    )
    err = capsys.readouterr().err
    assert code == 2 and option.strip("-") in err, err
