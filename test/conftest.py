"""Test-session isolation: every run gets its own DDS domain (discovery stays on localhost) and cache.

Set before any test imports rclpy, and inherited by every node process a test starts, so two
test runs on one machine (or a test run beside `make demo`) never exchange messages.
"""

import os
import random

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
