"""House rules that code review alone would let slip: the cores never import ROS."""

import pathlib
import subprocess
import sys

import pytest

SRC = pathlib.Path(__file__).resolve().parents[1] / "src"
CORE_PACKAGES = ("ff_kinematics", "ff_teleop", "ff_planner")


def core_modules(package: str) -> list[str]:
    root = SRC / package / package
    return sorted(
        ".".join(path.relative_to(root.parent).with_suffix("").parts)
        for path in root.rglob("*.py")
        if "nodes" not in path.relative_to(root).parts
        and not path.name.endswith("_cli.py")
        and path.stem != "demo"
    )


@pytest.mark.parametrize("package", CORE_PACKAGES)
def test_core_modules_import_without_rclpy(package):
    modules = [m.removesuffix(".__init__") for m in core_modules(package) if not m.endswith("urdf.generate")]
    script = (
        "import importlib, sys\n"
        f"for name in {modules!r}:\n"
        "    importlib.import_module(name)\n"
        "loaded = sorted(m for m in sys.modules if m.split('.')[0] in ('rclpy', 'rosidl_runtime_py', 'rcl_interfaces'))\n"
        "print(loaded)\n"
        "sys.exit(1 if loaded else 0)\n"
    )
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, f"{package} core pulls in ROS: {result.stdout}{result.stderr}"
