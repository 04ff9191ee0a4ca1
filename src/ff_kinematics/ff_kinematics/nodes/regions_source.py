"""Section 4's singular regions for a node, as data: read from a file, or computed once in a child process.

``kinematics_node`` (which publishes them for RViz and the console) and ``teleop_node`` (which reports the
distance to them) declare the same parameters (:class:`RegionsSettings`) and call :func:`start_regions`. The regions come
from ``singular_regions_file`` (``ff regions --json``) or from the library's entry point, ``python -m
ff_kinematics.singular_regions ... --cache``, in a child process at lower CPU priority, so the node serves
meanwhile; through the library's cache (:mod:`ff_kinematics.singular_regions.cache`) two nodes starting
together compute them once, the second waiting for the first.
"""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
import tempfile
import threading
from collections.abc import Callable
from pathlib import Path

from ff_kinematics.parameters import check_fields, parameter
from ff_kinematics.robot import FreeFloatingRobot
from ff_kinematics.singular_regions import DEFAULT_MAX_STEP, DEFAULT_WIRE_SPACING, SingularRegions
from ff_kinematics.sources import RobotSource


@dataclasses.dataclass(frozen=True)
class RegionsSettings:
    """Where a node gets section 4's singular regions: a file, or computed at start with these settings
    (those of :func:`ff_kinematics.singular_regions.singular_regions`)."""

    singular_regions: bool = parameter(True, "use section 4's singular regions (read or computed at start)")
    singular_regions_file: str = parameter(
        "", "JSON of the regions written by `ff regions --json` for this robot; empty = compute them at start"
    )
    singular_regions_joint_limits: bool = parameter(
        True, "computed regions: bound the search by the joint limits"
    )
    singular_regions_max_step: float = parameter(
        DEFAULT_MAX_STEP,
        "computed regions: largest joint-space step between curve points",
        unit="rad",
        minimum=1e-6,
        maximum=0.5,
    )
    singular_regions_wire_spacing: float = parameter(
        DEFAULT_WIRE_SPACING,
        "computed regions: spacing of the curves drawing a surface",
        unit="rad",
        minimum=1e-6,
        maximum=1.0,
    )

    def __post_init__(self):
        check_fields(self)


REGIONS_NICENESS = 19
"""The regions' child process yields the CPU to the nodes (real-time plant, teleop): it runs under the
SCHED_IDLE policy (only on CPU time nothing else wants) where available, else at this niceness."""


MAX_REGIONS_FILE_BYTES = 256 * 2**20
"""The largest regions file read (``ff regions --json`` of tecsas: 17 MB)."""


def regions_from_file(path: Path, robot: FreeFloatingRobot) -> SingularRegions:
    """The regions of ``path``; ValueError unless they are readable and ``robot``'s."""
    try:
        if path.stat().st_size > MAX_REGIONS_FILE_BYTES:
            raise ValueError(f"larger than {MAX_REGIONS_FILE_BYTES // 2**20} MiB")
        regions = SingularRegions.from_json(json.loads(path.read_bytes()))
    except RecursionError:
        raise ValueError(f"singular_regions_file {str(path)!r}: nested too deeply to be regions") from None
    except (OSError, ValueError) as error:  # UnicodeDecodeError and json's errors are ValueErrors
        raise ValueError(f"singular_regions_file {str(path)!r}: {error}") from None
    if regions.robot != robot.name or regions.joint_names != robot.arm_joint_names[:-1]:
        raise ValueError(
            f"singular_regions_file {str(path)!r} holds the regions of {regions.robot!r} (joints "
            f"{list(regions.joint_names)}), not of {robot.name!r}"
        )
    return regions


def regions_command(settings: RegionsSettings, source: RobotSource) -> list[str]:
    """The library's entry point computing the regions of ``source``'s robot with ``settings``, through
    the cache (the output path is to be appended)."""
    robot = (
        ["--urdf", source.urdf_path, "--ee-frame", source.ee_frame]
        if source.urdf_path
        else ["--robot", source.robot]
    )
    options = [
        "--max-step",
        repr(settings.singular_regions_max_step),
        "--wire-spacing",
        repr(settings.singular_regions_wire_spacing),
        "--cache",
    ]
    if not settings.singular_regions_joint_limits:
        options.append("--no-joint-limits")
    return [sys.executable, "-m", "ff_kinematics.singular_regions", *robot, *options, "--json"]


def start_regions(
    node,
    settings: RegionsSettings,
    source: RobotSource,
    robot: FreeFloatingRobot,
    prepare: Callable[[SingularRegions], object],
    deliver: Callable[[SingularRegions, object], None],
) -> RegionsJob | None:
    """Get ``node`` the regions of ``robot`` (loaded from ``source``) as ``settings`` say:
    ``deliver(regions, prepare(regions))`` is called in the node's executor, now for
    ``singular_regions_file`` (ValueError if unreadable or another robot's), or once the child process is
    done (``prepare`` then runs in a waiting thread, sparing the executor). Returns the job to
    :meth:`RegionsJob.cancel` when the node is destroyed, if one was started."""
    if not settings.singular_regions:
        return None
    if settings.singular_regions_file:
        regions = regions_from_file(Path(settings.singular_regions_file), robot)
        deliver(regions, prepare(regions))
        return None
    return RegionsJob(node, regions_command(settings, source), prepare, deliver)


POLL_PERIOD = 0.2
"""s between two looks of the node at whether the regions' computation is done."""


class RegionsJob:
    """``command FILE`` (the library's entry point writing the regions' JSON to FILE) in a child process.
    A waiting thread reads the result and runs ``prepare`` on it (markers, a search tree: up to a second
    for 90 000 points); a timer of the node's notices the thread is done, so that ``deliver`` runs in the
    node's executor (a timer, not a guard condition, which rclpy's EventsExecutor lacks); a failure is logged
    as an error instead."""

    def __init__(self, node, command: list[str], prepare, deliver):
        self.node, self.prepare, self.deliver = node, prepare, deliver
        self.poll = node.create_timer(POLL_PERIOD, self._on_poll)
        self.directory = tempfile.TemporaryDirectory(prefix="ff_regions_")
        self.path = Path(self.directory.name) / "regions.json"
        # Its own process group: a terminal's Ctrl-C stops the node, which then stops the child (cancel).
        # Not its own session: autogroup scheduling would give that an equal CPU share despite the idle
        # policy below.
        self.process = subprocess.Popen(
            [*command, str(self.path)],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            process_group=0,
        )
        try:
            os.setpriority(os.PRIO_PROCESS, self.process.pid, REGIONS_NICENESS)
            os.sched_setscheduler(self.process.pid, os.SCHED_IDLE, os.sched_param(0))
        except OSError:
            pass  # already gone, or not permitted: it then runs at the lowest niceness, or the node's
        self.regions: SingularRegions | None = None
        self.prepared = None
        self.error = ""
        self.cancelled = False
        self.thread = threading.Thread(target=self._wait, name="singular_regions", daemon=True)
        self.thread.start()

    def _wait(self) -> None:
        output, _ = self.process.communicate()
        try:
            if self.process.returncode != 0:
                raise RuntimeError(
                    f"the regions' process exited with {self.process.returncode}: {output.strip()}"
                )
            self.regions = SingularRegions.from_json(json.loads(self.path.read_text()))
            self.prepared = self.prepare(self.regions)
        except (OSError, ValueError) as error:
            self.error = f"the regions' process wrote no readable result: {error}"
        except RuntimeError as error:
            self.error = str(error)
        finally:
            self.directory.cleanup()

    def _on_poll(self) -> None:
        if self.thread.is_alive():
            return
        self.node.destroy_timer(self.poll)
        if self.cancelled:
            return
        if self.error:
            self.node.get_logger().error(f"singular regions unavailable: {self.error}")
        else:
            self.deliver(self.regions, self.prepared)

    def cancel(self) -> None:
        """Stop the child process (if still running) and the waiting thread; nothing is delivered."""
        self.cancelled = True
        if self.process.poll() is None:
            self.process.kill()
        self.thread.join()
