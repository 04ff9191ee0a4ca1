"""Test-session isolation: every run gets its own DDS domain (discovery stays on localhost) and cache.

Set before any test imports rclpy, and inherited by every node process a test starts, so two
test runs on one machine (or a test run beside `make demo`) never exchange messages.
"""

import os
import random

import pytest

if "ROS_DOMAIN_ID" not in os.environ:
    os.environ["ROS_DOMAIN_ID"] = str(random.SystemRandom().randint(1, 200))
# pytest-xdist's workers (gw0, gw1, ...) inherit the run's domain: each takes its own, 101 apart, within
# the 1-232 that Fast DDS's default port mapping allows, so two workers' nodes never hear each other.
if worker := os.environ.get("PYTEST_XDIST_WORKER"):
    index = int(worker.removeprefix("gw"))
    os.environ["ROS_DOMAIN_ID"] = str((int(os.environ["ROS_DOMAIN_ID"]) - 1 + 101 * index) % 232 + 1)
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

# The singular-regions cache (ff_kinematics.singular_regions.cache) of this run: never the user's.
if "FF_CACHE_DIR" not in os.environ:
    import atexit
    import shutil
    import tempfile

    os.environ["FF_CACHE_DIR"] = tempfile.mkdtemp(prefix="ff_test_cache_")
    atexit.register(shutil.rmtree, os.environ["FF_CACHE_DIR"], True)


# Files whose tests bound latencies of node processes (stop within 310 ms, playback spacing within 8 ms,
# tracking within 2 mm of a moving point, a replay on the bag's clock matching its recording): `make test`
# runs them after the rest, alone on the 2 cores, so that a second pytest-xdist worker's load is not what
# they measure.
TIMING_FILES = {
    "test_faults_two_hosts.py",
    "test_teleop_node.py",
    "test_any_robot.py",
    "test_bag_play.py",
    "test_console.py",
    "test_console_skeleton.py",
    "test_console_grasp.py",
    "test_console_prediction.py",
    "test_kinematics_node.py",
    "test_sim_node.py",
    "test_teleop_command_age.py",
    "test_planner_crosscheck.py",
    "test_bag_reference.py",
    "test_link.py",
    "test_teleop_link_delay.py",
    "test_teleop_predictor_node.py",
    "test_hostile_planner.py",  # planner_node answers, cancels and stops within bounds
    "test_stabilise_nodes.py",  # MuJoCo plants near real time: the wheels slew on the plant's clock
}


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.path.name in TIMING_FILES:
            item.add_marker(pytest.mark.timing)


@pytest.fixture(scope="module", autouse=True)
def no_process_left():
    """After each module: a node process its fixtures left running (a teardown that raised before it
    stopped them) is stopped, and named, so that it never drives the next module's arm in this domain."""
    yield
    from ros_helpers import NodeProcess

    if left := NodeProcess.stop_leftovers():
        import warnings

        warnings.warn(f"stopped node processes this module left running: {left}", stacklevel=1)
