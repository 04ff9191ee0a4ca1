"""Rewrite the build machine's absolute paths baked into the ROS wheels' CMake exports.

The ros-jazzy-* wheels export CMake targets whose include directories point at the
interpreter and numpy of the machine that built them (/opt/python/cp311-cp311/...).
Building our own interfaces against them fails until those paths name this venv's
real Python include directory and numpy include directory. Idempotent.
"""

import pathlib
import re
import sys
import sysconfig

import numpy

BUILD_PYTHON_INCLUDE = re.compile(r"/opt/python/cp3\d+-cp3\d+/include/python3\.\d+")
BUILD_NUMPY_INCLUDE = re.compile(
    r"/opt/python/cp3\d+-cp3\d+/lib/python3\.\d+/site-packages/numpy/(?:_core|core)/include"
)


def main(prefix: pathlib.Path) -> int:
    replacements = (
        (BUILD_NUMPY_INCLUDE, numpy.get_include()),
        (BUILD_PYTHON_INCLUDE, sysconfig.get_paths()["include"]),
    )
    rewritten = 0
    for cmake_file in sorted(prefix.glob("share/*/cmake/*.cmake")):
        text = cmake_file.read_text()
        fixed = text
        for pattern, real_path in replacements:
            fixed = pattern.sub(real_path, fixed)
        if fixed != text:
            cmake_file.write_text(fixed)
            rewritten += 1
    print(f"fix_ros_cmake_paths: rewrote {rewritten} CMake files under {prefix}")
    return 0


if __name__ == "__main__":
    sys.exit(main(pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else sys.prefix)))
