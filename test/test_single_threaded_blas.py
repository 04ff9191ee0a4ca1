"""ff_kinematics.fast_linalg.single_threaded_blas, which every node calls at start (run_node): BLAS and
LAPACK on the calling thread in the process, and in the processes it starts; a user's own setting kept.
Each case in a fresh interpreter (BLAS reads its environment when it loads), read back with threadpoolctl's
report of what each loaded BLAS library says its thread count is."""

import json
import os
import subprocess
import sys

from ff_kinematics.fast_linalg import SINGLE_THREAD_BLAS

PROBE = """
import json, os, subprocess, sys
import numpy  # loaded before the call, as in a node (its imports load numpy and scipy first)
from threadpoolctl import threadpool_info
from ff_kinematics.fast_linalg import single_threaded_blas
before = [pool["num_threads"] for pool in threadpool_info() if pool["user_api"] == "blas"]
limited = single_threaded_blas()
after = [pool["num_threads"] for pool in threadpool_info() if pool["user_api"] == "blas"]
child = subprocess.run([sys.executable, "-c", "import os; print(os.environ.get('OPENBLAS_NUM_THREADS'))"],
                       capture_output=True, text=True, check=True).stdout.strip()
print(json.dumps({"before": before, "limited": limited, "after": after, "child": child}))
"""


def run(env_update: dict) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in SINGLE_THREAD_BLAS}
    env.update(env_update)
    done = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, env=env, timeout=120)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.splitlines()[-1])


def test_a_node_process_runs_blas_on_one_thread_and_so_do_its_children():
    result = run({})
    assert result["before"], "no BLAS library loaded"  # numpy's and scipy's OpenBLAS: one thread per core
    assert result["limited"] and result["after"] == [1] * len(result["after"]), result
    assert result["child"] == "1", result


def test_a_users_own_blas_setting_is_kept():
    result = run({"OPENBLAS_NUM_THREADS": "2"})
    assert not result["limited"] and result["after"] == result["before"], result
    assert result["child"] == "2", result
