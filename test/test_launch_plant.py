"""Every launch description starting ff_sim takes the ``plant`` argument and hands it to ff_sim, `make demo`
and `make console` pass ``PLANT`` on, and each recorder records the capture topics (issue 19)."""

import os
import pathlib
import re
import subprocess

import pytest

from ff_bag.topics import TopicSelection
from ff_bringup.cli import build_parser
from ff_bringup.launch import load_description

ROOT = pathlib.Path(__file__).resolve().parents[1]
DESCRIPTIONS = sorted(ROOT.glob("src/*/launch/*.yaml"))
CAPTURE_TOPICS = ("/ff_sim/contact_wrench", "/ff_sim/capture_status", "/tool_command")


def recorded_selection(command: list[str]) -> TopicSelection:
    """The topics `ff record` selects with ``command``'s arguments, parsed by ff's own parser."""
    args = build_parser(command[1:]).parse_args(command[1:])
    return TopicSelection(tuple(args.topics), args.regex, args.all, args.exclude)


def test_there_are_descriptions_to_check():
    assert {path.name for path in DESCRIPTIONS} >= {
        "teleop_demo.yaml",
        "kinematics_demo.yaml",
        "console_demo.yaml",
    }


@pytest.mark.parametrize("path", DESCRIPTIONS, ids=lambda path: path.name)
def test_the_plant_argument_reaches_ff_sim_and_the_bag_records_the_capture(path):
    processes = {process.name: process for process in load_description(str(path), {"plant": "mujoco"})}
    sim = processes["ff_sim"].command
    plants = [
        sim[i + 1] for i, word in enumerate(sim[:-1]) if word == "-p" and sim[i + 1].startswith("plant:=")
    ]
    assert plants == ["plant:=mujoco"], f"{path.name}: ff_sim's plant arguments {plants}"
    recorder = processes.get("recorder")
    if recorder is not None:
        selection = recorded_selection(recorder.command)
        missing = [topic for topic in CAPTURE_TOPICS if not selection.matches(topic)]
        assert not missing, f"{path.name}: the recorder leaves out {missing}"


@pytest.mark.parametrize("target, passed", [("demo", r'--plant "mujoco"'), ("console", r'plant:="mujoco"')])
def test_make_passes_plant_on(target, passed):
    dry = subprocess.run(
        ["make", "-n", "-C", str(ROOT), target, "PLANT=mujoco"],
        capture_output=True,
        text=True,
        check=True,
        env={**os.environ, "MAKEFLAGS": ""},
    ).stdout.replace("\\\n", " ")
    (line,) = [
        line for line in dry.splitlines() if "ff_bringup.teleop_demo" in line or "console_demo.yaml" in line
    ]
    assert re.search(re.escape(passed), line), line
