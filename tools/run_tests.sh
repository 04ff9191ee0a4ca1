#!/usr/bin/env bash
# make test's two phases, one after the other (in the environment make sets up: venv, ROS, ROS_DOMAIN_ID).
#
# CPU: the suite minus the files that bound latencies of node processes, on two pytest-xdist workers.
# timing: those files (TIMING_FILES in test/conftest.py), alone on the machine, in a DDS domain 49 above.
#   Run beside the CPU phase, even at nice 19 there, 1-2 of them missed their bounds by 2-30 ms in each
#   fresh-clone run measured (the CPU phase's DDS traffic and kernel work are not subject to its niceness).
#   A timing test that misses a bound is run once more, and the rerun is listed (-rR): a second miss fails.
#   Measured: each fresh-clone run missed 1-3 bounds, each time in other tests (a 2 ms late halt, a stalled
#   process), none twice; the bounds are not widened for it.
# Both phases always run; each lists its 20 slowest tests.
set -uo pipefail
cd "$(dirname "$0")/.."
domain=${ROS_DOMAIN_ID:?run through make test}
python -m pytest -q --durations=20 -n 2 --dist loadfile -m "not timing and not link_timing" test
cpu=$?
ROS_DOMAIN_ID=$(( (domain - 1 + 50) % 232 + 1 )) python -m pytest -q --durations=20 --reruns 1 -rR -m "timing and not link_timing" test
timing=$?
if (( timing != 0 || cpu != 0 )); then
  echo "make test: FAILED (CPU phase exit $cpu, timing phase exit $timing)"
  exit 1
fi
