#!/usr/bin/env bash
# make test's two phases, run at once (in the environment make sets up: venv, ROS, ROS_DOMAIN_ID).
#
# CPU: the suite minus the files that bound latencies of node processes, on two pytest-xdist workers,
#   at the lowest priority (nice 19) while the timing phase runs, at normal priority after it (as root);
#   its output goes to build/test-cpu.log, printed when it ends.
# timing: those files (TIMING_FILES in test/conftest.py) at normal priority, in a DDS domain 49 above.
#   They mostly wait on real time; the kernel gives their processes a core the moment they wake (a
#   nice-19 task weighs 15 against a nice-0 task's 1024), so the CPU phase only fills the idle time.
set -uo pipefail
cd "$(dirname "$0")/.."
mkdir -p build
domain=${ROS_DOMAIN_ID:?run through make test}
ROS_DOMAIN_ID=$domain nice -n 19 python -m pytest -q --durations=20 -n 2 --dist loadfile -m "not timing and not link_timing" test \
  >build/test-cpu.log 2>&1 &
cpu=$!
ROS_DOMAIN_ID=$(( (domain - 1 + 50) % 232 + 1 )) python -m pytest -q --durations=20 -m "timing and not link_timing" test
timing=$?
# The latency-bound files are done: the rest back to normal priority, or beside other busy processes
# (which get a nice-19 task's 1.5 % of a core each) it would hardly move. Lowering a niceness needs root
# (CI); elsewhere it stays at 19.
descendants() { local child; for child in $(ps -o pid= --ppid "$1"); do echo "$child"; descendants "$child"; done; }
renice -n 0 -p "$cpu" $(descendants "$cpu") >/dev/null 2>&1 || true
wait "$cpu"
cpu_status=$?
echo "---- the CPU phase (build/test-cpu.log) ----"
cat build/test-cpu.log
if (( timing != 0 || cpu_status != 0 )); then
  echo "make test: FAILED (timing phase exit $timing, CPU phase exit $cpu_status)"
  exit 1
fi
