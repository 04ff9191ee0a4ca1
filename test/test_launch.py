"""`ff launch`: processes started in order, logs forwarded with prefixes, all stopped together."""

import signal
import sys
import textwrap

import pytest

from ff_bringup.launch import LaunchError, load_description
from ros_helpers import NodeProcess

# A process that announces itself, then waits for SIGINT and reports that it got it.
WAITER = textwrap.dedent(
    """
    import signal, sys, threading
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    print("up " + sys.argv[1], flush=True)
    stop.wait()
    print("stopping " + sys.argv[1], flush=True)
    """
)
STUBBORN = "import signal, threading; signal.signal(signal.SIGINT, signal.SIG_IGN); print('up', flush=True); threading.Event().wait()"


def write_description(tmp_path, body: str) -> str:
    path = tmp_path / "launch.yaml"
    path.write_text(textwrap.dedent(body))
    return str(path)


def waiter_entry(name: str, extra: str = "", ready: bool = True) -> str:
    script = WAITER.replace("\n", "\\n").replace('"', '\\"')
    ready_line = f'    ready: "up {name}"\n' if ready else ""
    return f'  - name: {name}\n    command: ["{sys.executable}", "-c", "{script}", "{name}"]\n{ready_line}{extra}'


def test_logs_are_prefixed_and_ctrl_c_stops_every_process_in_reverse_order(tmp_path):
    description = write_description(tmp_path, "processes:\n" + waiter_entry("first") + waiter_entry("second"))
    launcher = NodeProcess.ff("launch", description)
    launcher.wait_for_line(r"^\[second\] up second")
    assert any(line.startswith("[first] up first") for line in launcher.lines)
    assert launcher.stop(signal.SIGINT) == 0, "".join(launcher.lines)
    output = "".join(launcher.lines)
    assert output.index("[second] stopping second") < output.index("[first] stopping first")
    assert "stopped: received SIGINT" in output


def test_wait_for_holds_a_process_until_another_prints_a_line(tmp_path):
    # "late" may start only after "first" printed "up first", which it does only once it has started.
    late = waiter_entry("late", '    wait_for:\n      - {process: first, line: "up first"}\n')
    description = write_description(tmp_path, "processes:\n" + waiter_entry("first", ready=False) + late)
    launcher = NodeProcess.ff("launch", description)
    launcher.wait_for_line(r"^\[late\] up late")
    output = "".join(launcher.lines)
    assert output.index("[first] up first") < output.index("[late] up late")
    assert launcher.stop(signal.SIGINT) == 0


def test_a_required_process_exiting_stops_the_others(tmp_path):
    quitter = f'  - name: quitter\n    command: ["{sys.executable}", "-c", "print(\'bye\')"]\n'
    description = write_description(tmp_path, "processes:\n" + waiter_entry("stayer") + quitter)
    launcher = NodeProcess.ff("launch", description)
    launcher.wait_for_line(r"stopped: required process quitter exited with code 0")
    assert launcher.process.wait(20) == 0
    assert any(line.startswith("[stayer] stopping stayer") for line in launcher.lines)


def test_duration_and_escalation_to_sigkill(tmp_path):
    stubborn = f'  - name: stubborn\n    command: ["{sys.executable}", "-c", "{STUBBORN}"]\n    ready: "up"\n'
    description = write_description(tmp_path, "processes:\n" + stubborn)
    launcher = NodeProcess.ff("launch", description, "--duration", "0.5", "--grace", "0.5")
    launcher.wait_for_line(r"stopped: duration of 0.5 s elapsed")
    # SIGINT ignored, then SIGTERM ends it: not a clean exit, so the launch reports failure.
    assert launcher.process.wait(20) == 1
    assert f"'stubborn': -{signal.SIGTERM.value}" in "".join(launcher.lines)


def test_arguments_and_substitutions(tmp_path, monkeypatch):
    monkeypatch.setenv("FF_TEST_GREETING", "hello")
    description = write_description(
        tmp_path,
        f"""
        arguments:
          word: default
        processes:
          - name: echo
            command: ["{sys.executable}", "-c", "print('$(var word) $(env FF_TEST_GREETING) $(env FF_UNSET fallback)')"]
        """,
    )
    (process,) = load_description(description, {"word": "given"})
    assert process.command[-1] == "print('given hello fallback')"
    share = load_description(
        write_description(
            tmp_path, "processes:\n  - name: x\n    command: [echo, $(find-pkg-share ff_kinematics)]\n"
        ),
        {},
    )[0].command[-1]
    assert share.endswith("share/ff_kinematics")


@pytest.mark.parametrize(
    "body, overrides, message",
    [
        ("processes: []\n", {}, "no processes"),
        ("processes:\n  - name: a\n    package: no_such_package\n    executable: x\n", {}, "not found"),
        (
            "processes:\n  - name: a\n    package: ff_kinematics\n    executable: no_such_node\n",
            {},
            "no executable",
        ),
        ("processes:\n  - name: a\n    command: [echo, $(var nope)]\n", {}, "no argument 'nope'"),
        (
            "arguments: {a: 1}\nprocesses:\n  - name: a\n    command: [echo]\n",
            {"b": "2"},
            "unknown arguments",
        ),
        ("processes:\n  - name: a\n    command: [echo]\n  - name: a\n    command: [echo]\n", {}, "unique"),
        ("processes:\n  - name: a\n    command: [no-such-command-ff]\n", {}, "not found on PATH"),
        (
            "processes:\n  - name: a\n    command: [echo]\n    wait_for: [{process: b, line: x}]\n  - name: b\n    command: [echo]\n",
            {},
            "does not start before it",
        ),
    ],
)
def test_bad_descriptions_are_refused_with_a_reason(tmp_path, body, overrides, message):
    with pytest.raises(LaunchError, match=message):
        load_description(write_description(tmp_path, body), overrides)
