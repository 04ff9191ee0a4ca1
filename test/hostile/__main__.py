"""``make hostile``: the hostile-input suite exhaustively (``FF_HOSTILE=exhaustive``: random seeds and
many more generated cases per property than ``make test`` runs), then the measurements of
docs/hostile_input.md that are not pass/fail: ff_teleop's command rate and ff_kinematics' answers under
a flood of 100,000-name joint states, a burst of 2,000 ``~/pause`` calls, and the load time and memory of
the largest robot description the bounds accept.

    cd test && python -m hostile            (or `make hostile` from the repository)
"""

import os
import pathlib
import subprocess
import sys

HERE = pathlib.Path(__file__).resolve().parent


def main() -> int:
    tests = sorted(str(path) for path in HERE.parent.glob("test_hostile_*.py"))
    suite = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", *tests], env={**os.environ, "FF_HOSTILE": "exhaustive"}
    )
    sys.path.insert(0, str(HERE.parent))
    from hostile import flood, service_burst

    print("\nJoint states of 100,000 names at 20 Hz (hostile/flood.py):")
    for row in flood.measure():
        row.pop("commands")
        print(" ", row)
    print("\n2,000 ~/pause calls at once (hostile/service_burst.py):")
    for row in service_burst.measure():
        print(" ", row)
    print("\nThe largest robot description the bounds accept (hostile/descriptions.py):")
    print(" ", subprocess.run([sys.executable, "-m", "hostile.descriptions"], capture_output=True, text=True,
                              cwd=HERE.parent).stdout.strip())  # fmt: skip
    return suite.returncode


if __name__ == "__main__":
    sys.exit(main())
