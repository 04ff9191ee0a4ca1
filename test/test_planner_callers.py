"""The planner works the way a user calls it (issue 18, section 6): from a script with top-level code (no
``if __name__ == "__main__":``), from ``python - <<EOF``, from ``python -c`` and from a notebook.

multiprocessing's forkserver workers re-ran a script's top-level code (or looked for a file ``<stdin>``),
every worker start failed and the planner gave up after 120 s; the workers of ff_planner.pool never
import the caller's ``__main__``. A notebook is emulated without Jupyter as IPython runs a cell: the
cell's code exec'd in a fresh module named ``__main__`` that has no ``__file__`` and no ``__spec__``,
installed as ``sys.modules["__main__"]``. Each caller optimises one start of a short problem in a
worker; the test re-evaluates the answer in this process with TrackingCost (an independent computation):
the best arc is the arc of the best configuration, and no less than the start's.
"""

import json
import subprocess
import sys
import textwrap

import pytest

from ff_planner.cost import TrackingCost
from ff_planner.problem import PlanningProblem

GUESS = (1.6717, -1.7119, -1.0112, 1.0933, 2.7623, -0.4261, 1.8256)
PROBLEM = PlanningProblem(max_arc_deg=40.0)
DEADLINE = 60.0  # s for the whole child on a loaded 2-core machine (the old failure took 120 s)

USER_CODE = textwrap.dedent(
    f"""\
    import json
    from ff_planner.optimize import OptimizerSettings, Planner
    from ff_planner.problem import PlanningProblem

    problem = PlanningProblem(max_arc_deg=40.0)
    settings = OptimizerSettings(figure4_sets=False, initial_guesses=({GUESS!r},), sample_starts=0, max_iterations=1)
    with Planner(workers=1) as planner:
        best = planner.optimize(problem, settings).best
    print("RESULT " + json.dumps({{"q": best.q.tolist(), "arc": best.arc_deg, "initial": best.initial_arc_deg}}))
    """
)
NOTEBOOK = textwrap.dedent(
    """\
    import sys, types
    cell = sys.stdin.read()
    main = types.ModuleType("__main__")  # IPython's user module: no __file__, no __spec__
    sys.modules["__main__"] = main
    exec(compile(cell, "<ipython-input-1>", "exec"), main.__dict__)
    """
)


def run(arguments, tmp_path, stdin=None):
    finished = subprocess.run(
        [sys.executable, *arguments],
        input=stdin,
        capture_output=True,
        text=True,
        timeout=DEADLINE,
        cwd=tmp_path,
        check=False,
    )
    assert finished.returncode == 0, finished.stderr
    assert "Traceback" not in finished.stderr, finished.stderr
    return finished.stdout


def check_answer(stdout):
    line = next(line for line in stdout.splitlines() if line.startswith("RESULT "))
    answer = json.loads(line.removeprefix("RESULT "))
    cost = TrackingCost(PROBLEM)
    assert cost.evaluate(GUESS).arc_deg == pytest.approx(answer["initial"], abs=1e-6)
    assert cost.evaluate(answer["q"]).arc_deg == pytest.approx(answer["arc"], abs=1e-6)
    assert answer["arc"] >= answer["initial"] > 0.0


def test_a_script_with_top_level_code(tmp_path):
    script = tmp_path / "user_script.py"
    script.write_text(USER_CODE)
    check_answer(run([str(script)], tmp_path))


def test_a_heredoc(tmp_path):
    check_answer(run(["-"], tmp_path, stdin=USER_CODE))


def test_python_c(tmp_path):
    check_answer(run(["-c", USER_CODE], tmp_path))


def test_a_notebook_cell(tmp_path):
    check_answer(run(["-c", NOTEBOOK], tmp_path, stdin=USER_CODE))


def test_a_function_of_main_is_refused_at_once_saying_what_to_write(tmp_path):
    """What Python makes impossible: the workers cannot run a function they cannot import."""
    code = textwrap.dedent(
        """\
        import time
        from ff_planner.optimize import Planner

        def square(x):
            return x * x

        with Planner(workers=1) as planner:
            began = time.monotonic()
            try:
                planner.map(square, [1, 2])
            except ValueError as error:
                print(f"REFUSED {time.monotonic() - began:.3f} {error}")
        """
    )
    line = next(line for line in run(["-c", code], tmp_path).splitlines() if line.startswith("REFUSED "))
    _, seconds, message = line.split(" ", 2)
    assert float(seconds) < 1.0
    assert "square is defined in __main__" in message and "define it in a module of your own" in message
