"""The README's library examples run as a user runs them (each saved as a script), and what they print
is what an independent computation says: a README example that no longer works fails here."""

import pathlib
import re
import subprocess
import sys

import numpy as np
import pytest

from ff_kinematics import FreeFloatingRobot

README = pathlib.Path(__file__).resolve().parents[1] / "README.md"
EXAMPLES = re.findall(r"```python\n(.*?)```", README.read_text(), re.DOTALL)


def run_example(source: str, directory: pathlib.Path) -> list[str]:
    script = directory / "example.py"
    script.write_text(source)
    done = subprocess.run(
        [sys.executable, str(script)], cwd=directory, capture_output=True, text=True, timeout=600
    )
    assert done.returncode == 0, done.stderr
    return done.stdout.splitlines()


def numbers(line: str) -> np.ndarray:
    return np.array([float(x) for x in re.findall(r"-?\d+(?:\.\d+)?(?:e-?\d+)?", line)])


def test_the_readme_has_the_two_examples():
    assert len(EXAMPLES) == 2
    assert "generalized_jacobian" in EXAMPLES[0] and "Planner" in EXAMPLES[1]


def test_kinematics_and_resolver_example(tmp_path):
    jacobian_line, resolver_line = run_example(EXAMPLES[0], tmp_path)
    # Recomputed here: the example's q and base pose, m = sqrt(det(J J^T)) of eq. (5) by numpy's own det.
    q = np.array([0.3, -0.6, 0.2, 1.4, -0.3, 0.8, 0.1])
    jacobian = FreeFloatingRobot.reference("tecsas").generalized_jacobian(
        q, np.array([0, 0, 0, 0, 0, 0, 1.0])
    )
    shape_and_m = numbers(jacobian_line)
    assert tuple(shape_and_m[:2]) == jacobian.shape == (6, 7)
    assert shape_and_m[2] == pytest.approx(np.sqrt(np.linalg.det(jacobian @ jacobian.T)), rel=1e-9)
    # The printed rates (deg/s, 3 decimals) realise the commanded twist through J*: J q̇ = v, to the
    # printing's resolution (5e-4 deg/s per joint, times J's entries of at most a few metres).
    status, rates_text = resolver_line.split(" ", 1)
    assert status == "NO_WARNING"
    rates = np.radians(numbers(rates_text))
    np.testing.assert_allclose(jacobian @ rates, [0.01, 0, 0, 0, 0, 0], atol=2e-4)


def test_planner_example(tmp_path):
    arc_line, base_line = run_example(EXAMPLES[1], tmp_path)
    arc_text, q_text = arc_line.split("=")
    assert 0.0 < numbers(arc_text)[0] <= 360.0 and numbers(q_text).shape == (7,)
    base_pose = numbers(base_line)
    assert base_pose.shape == (7,)
    assert np.linalg.norm(base_pose[3:]) == pytest.approx(1.0, abs=5e-3)  # printed to 3 decimals
