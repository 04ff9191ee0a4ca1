"""Print the venv's installed distributions as pins for requirements.txt.

`pip freeze` also lists the .egg-info metadata that the ros-jazzy-* wheels carry inside them
(std_msgs, rclpy, ...): those are not installable names, so only what pip itself installed (it
writes an INSTALLER file into the .dist-info) is kept.
Usage: .venv/bin/python tools/freeze_requirements.py > requirements.txt
"""

import importlib.metadata

HEADER = """\
# Every dependency of the ff suite, pinned: the one place versions live. Installed with --no-deps.
# Regenerate after a deliberate change: .venv/bin/python tools/freeze_requirements.py > requirements.txt"""


def installed_wheels() -> list[str]:
    pins = set()
    for distribution in importlib.metadata.distributions():
        if (distribution.read_text("INSTALLER") or "").strip() == "pip":
            pins.add(f"{distribution.metadata['Name']}=={distribution.version}")
    return sorted(pins, key=str.lower)


if __name__ == "__main__":
    print(HEADER)
    print("\n".join(installed_wheels()))
