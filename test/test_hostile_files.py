"""Hostile files, node parameters and command-line arguments (issue 15 items 4, 6, 7): every tool and node
refuses what it cannot use with one line that says what is wrong and exit code 2, never a traceback.

- Bags: generated corruptions of a small bag (truncations, flipped bytes, metadata.yaml replaced by
  generated text, YAML python tags) against ``ff bag info`` and the reader ``ff play`` checks a bag with
  before publishing (in this process: hundreds of cases), and the issue's cases against ``ff bag info``
  and ``ff play`` as processes. A bag that is accepted must read back exactly the messages written (no
  silent corruption); ``ff bag recover`` keeps every message outside a corrupted chunk.
- Launch files: generated YAML documents against ``load_description`` (a LaunchError or a description,
  nothing else), the issue's five cases, and a ``wait_for`` that never comes bounded by ``--duration``.
- Node parameters and files: every node with generated bad parameters, as processes.
- CLI arguments: every ``ff`` subcommand with generated bad arguments (argparse's one-line usage error,
  exit 2, or the tool's own refusal).
"""

import concurrent.futures
import json
import os
import pathlib
import subprocess
import sys
import time

import pytest
import yaml
from hypothesis import given
from hypothesis import strategies as st
from mcap.reader import make_reader
from test_bag_format import write_joint_states

from ff_bag.reader import BagReader
from ff_bag.recover import recover
from ff_bringup.cli import main as ff_main
from ff_bringup.launch import LaunchError, load_description
from hostile import generated, one_line_refusal

MESSAGES = 300
TOOL_BOUND = 30.0  # s: a refusal by a process (its imports take most of it)


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    """A bag of MESSAGES joint states in chunks of 4 KiB, the messages written, and the chunks' byte ranges
    with the log times of their messages."""
    from ff_bag.writer import StorageOptions

    directory = tmp_path_factory.mktemp("bag") / "good"
    written = write_joint_states(directory, MESSAGES, StorageOptions(chunk_size=4096, flush_period=None))
    mcap = directory / "good_0.mcap"
    with open(mcap, "rb") as stream:
        summary = make_reader(stream).get_summary()
    chunks = [
        (
            c.chunk_start_offset,
            c.chunk_start_offset + c.chunk_length,
            c.message_start_time,
            c.message_end_time,
        )
        for c in summary.chunk_indexes
    ]
    assert len(chunks) > 3
    return directory, written, chunks


def copy_bag(
    source: pathlib.Path, target: pathlib.Path, mcap: bytes | None = None, metadata: str | None = None
):
    target.mkdir(parents=True)
    (target / f"{target.name}_0.mcap").write_bytes(
        mcap if mcap is not None else (source / f"{source.name}_0.mcap").read_bytes()
    )
    text = (source / "metadata.yaml").read_text().replace(f"{source.name}_0.mcap", f"{target.name}_0.mcap")
    (target / "metadata.yaml").write_text(metadata if metadata is not None else text)
    return target


def info_in_process(path, capsys) -> tuple[int, str, str]:
    code = ff_main(["bag", "info", str(path)])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def assert_no_silent_corruption(path, written) -> None:
    """What ``ff play`` does before publishing: open and verify; an accepted bag reads back as written."""
    try:
        with BagReader(path) as reader:
            if not reader.verify().ok:
                return
            messages = [(m.log_time, m.data) for m in reader.messages()]
    except ValueError as error:
        assert str(error) and "\n" not in str(error)
        return
    assert messages == written, "a corrupted bag was accepted and read back different messages"


_COUNTER = iter(range(10**9))


@generated(quick=60, exhaustive=3000)
@given(data=st.data())
def test_generated_corrupted_bags_are_refused_in_one_line_or_read_back_exactly(bag, tmp_path, capsys, data):
    directory, written, _ = bag
    original = (directory / "good_0.mcap").read_bytes()
    kind = data.draw(st.sampled_from(["truncate", "flip", "garbage", "metadata", "python_tag"]))
    mcap, metadata = None, None
    if kind == "truncate":
        mcap = original[: data.draw(st.integers(0, len(original) - 1))]
    elif kind == "flip":
        offset = data.draw(st.integers(0, len(original) - 1))
        mask = data.draw(st.integers(1, 255))
        mcap = original[:offset] + bytes([original[offset] ^ mask]) + original[offset + 1 :]
    elif kind == "garbage":
        mcap = data.draw(st.binary(max_size=200))
    elif kind == "metadata":
        metadata = data.draw(
            st.one_of(st.text(max_size=300), st.just("rosbag2_bagfile_information: [1, 2"), st.just("{"))
        )
    else:
        marker = tmp_path / f"executed_{next(_COUNTER)}"
        metadata = f"rosbag2_bagfile_information: !!python/object/apply:os.system ['touch {marker}']\n"
    target = copy_bag(directory, tmp_path / f"case{next(_COUNTER)}", mcap, metadata)
    code, _, err = info_in_process(target, capsys)
    assert code in (0, 2)
    if code == 2:
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("ff bag info: error: "), err
        assert len(lines[0]) < 2000
    assert_no_silent_corruption(target, written)
    if kind == "python_tag":
        assert code == 2 and not marker.exists()


@generated(quick=15, exhaustive=500)
@given(data=st.data())
def test_recover_goes_past_a_corrupted_chunk(bag, tmp_path, data):
    """A byte flipped inside one chunk's compressed records: recover keeps every other chunk's messages
    (and nothing that was not written)."""
    directory, written, chunks = bag
    original = (directory / "good_0.mcap").read_bytes()
    start, end, first, last = data.draw(st.sampled_from(chunks[:-1]))
    offset = data.draw(st.integers(start + 60, end - 1))  # past the chunk's header: inside its records
    corrupted = original[:offset] + bytes([original[offset] ^ 0xFF]) + original[offset + 1 :]
    source = tmp_path / f"corrupted{next(_COUNTER)}.mcap"
    source.write_bytes(corrupted)
    output = tmp_path / f"recovered{next(_COUNTER)}"
    recover(source, output)
    with BagReader(output) as reader:
        recovered = [(m.log_time, m.data) for m in reader.messages()]
    assert set(recovered) <= set(written)
    outside = [(t, d) for t, d in written if not first <= t <= last]
    assert set(outside) <= set(recovered), "messages of intact chunks were lost"


# The issue's bags, against the tools as processes: a traceback there before.
def ff_process(*arguments, timeout=TOOL_BOUND):
    began = time.monotonic()
    run = subprocess.run(
        [sys.executable, "-m", "ff_bringup.cli", *arguments], capture_output=True, text=True, timeout=timeout
    )
    return run, time.monotonic() - began


def issue_bags(directory: pathlib.Path, root: pathlib.Path) -> dict[str, pathlib.Path]:
    original = (directory / "good_0.mcap").read_bytes()
    with open(directory / "good_0.mcap", "rb") as stream:
        first_chunk = make_reader(stream).get_summary().chunk_indexes[0]
    payload = first_chunk.chunk_start_offset + first_chunk.chunk_length - 100
    flipped = original[:payload] + bytes([original[payload] ^ 0x55]) + original[payload + 1 :]
    return {
        "1-byte mcap": copy_bag(directory, root / "one", original[:1]),
        "8-byte mcap": copy_bag(directory, root / "eight", original[:8]),
        "30-byte mcap": copy_bag(directory, root / "thirty", original[:30]),
        "python tag": copy_bag(
            directory, root / "tag", metadata="a: !!python/object/apply:os.system ['true']\n"
        ),
        "metadata ParserError": copy_bag(directory, root / "parser", metadata="a: [1, 2\n"),
        "metadata ReaderError": copy_bag(directory, root / "reader", metadata="a: \x07\n"),
        "corrupted payload": copy_bag(directory, root / "payload", flipped),
    }


def test_the_issues_bags_are_refused_by_ff_bag_info_and_ff_play_in_one_line(bag, tmp_path):
    directory, _, _ = bag
    cases = issue_bags(directory, tmp_path)
    jobs = [(name, tool, path) for name, path in cases.items() for tool in (("bag", "info"), ("play",))]
    with concurrent.futures.ThreadPoolExecutor(2) as pool:
        results = list(pool.map(lambda job: (job, ff_process(*job[1], str(job[2]))), jobs))
    for (name, tool, _), (run, took) in results:
        reason = one_line_refusal(
            run.returncode, run.stdout + run.stderr if tool == ("play",) else run.stderr
        )
        assert took < TOOL_BOUND
        assert reason.startswith(f"ff {' '.join(tool)}: error: "), (name, reason)
        if name == "corrupted payload":
            assert "CRC" in reason or "crc" in reason, reason


# ----------------------------------------------------------------------------- launch files
_YAML_SCALARS = st.one_of(
    st.none(), st.booleans(), st.integers(), st.floats(allow_nan=False), st.text(max_size=20)
)
_YAML_VALUES = st.recursive(
    _YAML_SCALARS,
    lambda children: (
        st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=10), children, max_size=4)
    ),
    max_leaves=20,
)
_PROCESS_KEYS = ["name", "command", "package", "executable", "parameters", "ros_arguments", "wait_for",
                 "ready", "required", "output", "env", "cwd"]  # fmt: skip


@st.composite
def launch_documents(draw):
    """A launch description with hostile parts: any YAML value at the top, for ``processes``, for an
    entry, for one of an entry's keys; or valid YAML nested deeply; or text that is not YAML."""
    kind = draw(st.sampled_from(["top", "processes", "entry", "key", "deep", "text"]))
    if kind == "top":
        return yaml.safe_dump(draw(_YAML_VALUES))
    if kind == "processes":
        return yaml.safe_dump({"processes": draw(_YAML_VALUES)})
    if kind == "entry":
        return yaml.safe_dump({"processes": [draw(_YAML_VALUES)]})
    if kind == "key":
        entry = {"name": "a", "command": ["true"]}
        entry[draw(st.sampled_from(_PROCESS_KEYS))] = draw(_YAML_VALUES)
        return yaml.safe_dump({"processes": [entry]})
    if kind == "deep":
        depth = draw(st.integers(100, 1000))
        return "processes: " + "[" * depth + "]" * depth
    return draw(st.text(max_size=200))


@generated(quick=60, exhaustive=5000)
@given(document=launch_documents())
def test_generated_launch_files_are_refused_with_a_reason_or_loaded(tmp_path, document):
    path = tmp_path / "hostile.yaml"
    path.write_text(document)
    try:
        load_description(str(path), {})
    except LaunchError as error:
        assert str(error) and len(str(error)) < 2000


ISSUE_LAUNCH_CASES = {
    "top-level list": "- name: a\n  command: [echo]\n",
    "integer process": "processes: [5]\n",
    "bad wait_for regex": "processes:\n  - {name: a, command: [echo]}\n  - {name: b, command: [echo], wait_for: [{process: a, line: '(']}]\n",
    "python tag": "processes: !!python/object/apply:os.system ['true']\n",
    "not YAML": "processes: [\n",
}


@pytest.mark.parametrize("body", ISSUE_LAUNCH_CASES.values(), ids=ISSUE_LAUNCH_CASES.keys())
def test_the_issues_launch_files_are_refused_by_ff_launch_in_one_line(tmp_path, body):
    path = tmp_path / "bad.yaml"
    path.write_text(body)
    run, took = ff_process("launch", str(path))
    reason = one_line_refusal(run.returncode, run.stdout + run.stderr)
    assert reason.startswith("ff launch: ") and took < TOOL_BOUND


def test_a_wait_for_that_never_comes_does_not_outlive_the_duration(tmp_path):
    path = tmp_path / "never.yaml"
    path.write_text(
        "processes:\n"
        "  - {name: quiet, command: [sh, -c, 'sleep 60; true']}\n"  # the shell's child holds the output
        "  - {name: waiter, command: [echo, waiter ran], wait_for: [{process: quiet, line: never printed}]}\n"
    )
    run, took = ff_process("launch", str(path), "--duration", "3")
    output = run.stdout + run.stderr
    assert "Traceback" not in output and "waiter ran" not in output, output
    assert 3.0 <= took < 3.0 + 10.0, output  # the duration, then the SIGINT/SIGTERM grace


# ----------------------------------------------------------------------------- node parameters and files
def deep_json(depth: int) -> str:
    return "[" * depth + "]" * depth


NODE_CASES = [
    # The issue's cases.
    ("ff_kinematics", "sim_node", ["-p", "max_step:=0.0"], "max_step"),
    # Issue 19: a plant ff_sim does not have.
    ("ff_kinematics", "sim_node", ["-p", "plant:=bullet"], "plant must be one of ('kinematic', 'mujoco')"),
    ("ff_kinematics", "kinematics_node", ["-p", "point:=[.nan, 0.0, 0.0]"], "point"),
    ("ff_teleop", "teleop_node", ["-p", "max_joint_rate:=1e9"], "max_joint_rate"),
    ("ff_planner", "planner_node", ["-p", "dt:=2"], "dt"),  # an integer for a double, above its 1 s maximum
    (
        "ff_kinematics",
        "kinematics_node",
        ["-p", "singular_regions_file:={nan_regions}"],
        "singular_regions_file",
    ),
    (
        "ff_kinematics",
        "kinematics_node",
        ["-p", "singular_regions_file:={deep_regions}"],
        "singular_regions_file",
    ),
]

_NODES = [
    ("ff_kinematics", "sim_node", ["publish_rate", "max_step", "momentum", "initial_base_pose", "plant"]),
    ("ff_kinematics", "kinematics_node", ["point", "log_throttle_period", "robot"]),
    ("ff_kinematics", "scripted_joint_motion", []),
    (
        "ff_teleop",
        "teleop_node",
        ["publish_rate", "state_timeout", "max_joint_rate", "robot", "grasp_max_distance"],
    ),
    ("ff_teleop", "operator_station", ["view_timeout"]),
    ("ff_planner", "planner_node", ["dt", "workers", "max_iterations", "method", "sample_starts"]),
]
_BAD_VALUES = ["'text'", "-1e300", "1e300", ".nan", "[1.0, 'a']", "[]", "true", "-5", "99999999999999999999"]


@st.composite
def bad_node_parameters(draw):
    package, name, parameters = draw(st.sampled_from(_NODES))
    kind = draw(
        st.sampled_from(
            ["value", "unknown_ros_argument", "params_file"]
            if parameters
            else ["unknown_ros_argument", "params_file"]
        )
    )
    if kind == "value":
        return (
            package,
            name,
            ["-p", f"{draw(st.sampled_from(parameters))}:={draw(st.sampled_from(_BAD_VALUES))}"],
        )
    if kind == "unknown_ros_argument":
        return (
            package,
            name,
            [
                draw(st.sampled_from(["-p", "-r", "--params-file"])),
                draw(st.sampled_from(["x", "=", ":=", "a:", ""])),
            ],
        )
    return package, name, ["--params-file", "/nonexistent/params.yaml"]


def node_refusals(cases: list[tuple[str, str, list[str]]]) -> list[tuple[str, float]]:
    """Each case's node started with its arguments, each in a process of its own (forked from one that
    imported them all: hostile.node_arguments); the one-line reason of each and how long it took."""
    run = subprocess.run(
        [sys.executable, "-m", "hostile.node_arguments", "--timeout", str(TOOL_BOUND)],
        input=json.dumps([list(case) for case in cases]),
        capture_output=True,
        text=True,
        timeout=TOOL_BOUND * (len(cases) + 1),
        cwd=pathlib.Path(__file__).parent,
        env={**os.environ, "RCUTILS_COLORIZED_OUTPUT": "0"},
    )
    assert run.returncode == 0, run.stderr
    answers = []
    for case, (code, output, took) in zip(cases, json.loads(run.stdout), strict=True):
        assert code is not None, f"{case} still running after {TOOL_BOUND} s: accepted?\n{output[-2000:]}"
        try:
            answers.append((one_line_refusal(code, output), took))
        except AssertionError as error:
            raise AssertionError(f"{case}: {error}") from None
    return answers


@pytest.fixture(scope="module")
def regions_files(tmp_path_factory):
    root = tmp_path_factory.mktemp("regions")
    nan_regions = root / "nan.json"
    nan_regions.write_text('{"robot": "tecsas", "curves": [{"points": [[NaN, NaN, NaN]]}]}')
    deep_regions = root / "deep.json"
    deep_regions.write_text(deep_json(100_000))
    return {"nan_regions": str(nan_regions), "deep_regions": str(deep_regions)}


def test_the_issues_node_parameters_and_files_exit_2_with_one_line(regions_files):
    cases = [(p, n, [a.format(**regions_files) for a in args], what) for p, n, args, what in NODE_CASES]
    results = node_refusals([case[:3] for case in cases])
    for (_, name, arguments, what), (reason, took) in zip(cases, results, strict=True):
        assert what in reason, (name, arguments, reason)
        assert took < TOOL_BOUND


def test_generated_bad_node_parameters_exit_2_with_one_line():
    """The cases drawn first (derandomized in ``make test``), run in one batch of forked processes."""
    cases = []

    @generated(quick=30, exhaustive=600)
    @given(case=bad_node_parameters())
    def collect(case):
        cases.append(case)

    collect()
    for reason, took in node_refusals(cases):
        assert took < TOOL_BOUND and len(reason) < 2000


# ----------------------------------------------------------------------------- CLI arguments
# Those that refuse or finish at once on any argument (optimize would wait for a planner, regions compute).
_SUBCOMMANDS = [["bag", "info"], ["bag", "recover"], ["play"], ["record"], ["launch"], ["params"]]


@generated(quick=40, exhaustive=2000)
@given(
    command=st.sampled_from(_SUBCOMMANDS),
    arguments=st.lists(
        st.one_of(
            st.sampled_from(
                ["--rate", "-r", "--duration", "--chunk-size", "-o", "--bogus", "--", "-", "nan"]
            ),
            st.text(min_size=1, max_size=12).filter(lambda a: not a.startswith("@") and "\x00" not in a),
        ),
        min_size=1,
        max_size=4,
    ),
)
def test_generated_cli_arguments_are_refused_in_one_line(capsys, monkeypatch, tmp_path, command, arguments):
    """In this process: argparse's usage error (exit 2, its message the last line) or the tool's own
    refusal (exit 2, one line) — or, for arguments that happen to be valid and harmless, exit 0."""
    if command[0] in ("record", "launch", "play"):
        arguments = [*arguments, "--duration", "-1"]  # never starts anything that runs
    monkeypatch.chdir(tmp_path)
    try:
        code = ff_main([*command, *arguments])
    except SystemExit as exit_:
        code = exit_.code
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err
    if code != 0:
        assert code == 2, (command, arguments, code, captured.err)
        assert captured.err.strip(), "no reason"
