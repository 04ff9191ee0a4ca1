"""`ff delay-trials`: the approach flown over a ground–orbit link by a scripted operator, with and without
the predictive display (issue 20), without ROS so that many seeded runs take seconds.

Each run is the demo's approach (``make demo``'s scenario: ``tecsas`` from the hand-chosen start, the
target spinning at 4 deg/s about its major axis, ff_teleop in tracking mode) started off the docking point
(:data:`START_OFFSET`). Every piece is the suite's own, wired as over a real link:

- the robot: ff_teleop's on-board :class:`~ff_teleop.controller.Controller` (default configuration, its
  ``expected_link_delay`` the uplink's largest delay, so every jittered command takes effect at its stamp
  plus that delay) stepping every :data:`STEP` s, and the suite's plant
  (:class:`ff_kinematics.simulation.Simulation`: joint-rate saturation and limits, the momentum-conserving
  integrator, the target by Euler's equations);
- the link: two :class:`ff_teleop.link.DelayLine` (uplink: the operator's twists; downlink: telemetry every
  :data:`TELEMETRY_PERIOD` s), each ``round_trip / 2`` with the jitter and loss given, seeded per run;
- the operator: :class:`ff_teleop.operator_model.OperatorModel` (``approach``: a twist relative to the
  docking frame proportional to the error he sees, after his reaction time, saturated, with tremor)
  acting on what the console shows: without prediction the newest telemetry as it comes (the tool and the
  docking point a downlink delay ago); with prediction, refreshed every ``display_period`` s,
  :class:`ff_teleop.prediction.Predictor`'s forecast of both for when a command sent now arrives (the
  predicted present carried over the uplink delay, with the commands already sent).

A run *reaches* the docking point when the tool comes within 1 cm and 3 deg of the grasp pose on the
docking frame (the capture tolerance until the grasp issue sets one) and stays within it for 2 s; its
time to tolerance is when that hold began. A run that has not by ``duration`` s has not reached.

``--model-error`` runs no approach: it writes the prediction's drift under model error
(:func:`model_error_table`), the target's predicted present against the truth when the predictor's
target inertia is off by :data:`INERTIA_ERROR` and the spin it was told by :data:`SPIN_RATE_ERROR`.

    ff delay-trials --round-trip 0.6,2.5 --runs 10 --json trials.json [--no-prediction] [--seed K]
    ff delay-trials --round-trip 0.6,2.5 --model-error --json drift.json
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
import pathlib
import sys
import time

import numpy as np
import pinocchio as pin

from ff_kinematics import FreeFloatingRobot, TargetSatellite
from ff_kinematics.parameters import check_fields, parameter
from ff_kinematics.simulation import Simulation
from ff_kinematics.target import TumblingTarget
from ff_teleop.controller import Controller, ControllerConfig, Mode
from ff_teleop.link import DelayLine, delay_summary
from ff_teleop.operator_model import OperatorConfig, OperatorModel
from ff_teleop.prediction import Predictor, SentCommand, Telemetry, model_error_drift
from ff_teleop.resolver import Resolver, Status
from ff_teleop.tracking import docking_frame, orientation_error_angle, quaternion_error

STEP = 0.05
"""s: the on-board loop's and the plant's step (ff_teleop's ``max_reference_step``: the reference advances
by the full step; ff_teleop runs at 100 Hz, 20 Hz keeps a run of a minute at a second or two of CPU)."""
TELEMETRY_PERIOD = 0.1
"""s between two telemetry samples sent down (10 Hz)."""
HALTS = {Status.COMMAND_STALE, Status.INVALID_COMMAND, Status.PAUSED}
"""The statuses of a halt (zero rates, or a ramp to them)."""
START_OFFSET = pin.SE3(pin.exp3(np.array([math.radians(6.0), 0.0, 0.0])), np.array([0.02, 0.0, -0.04]))
"""The tool's start relative to its grasp pose, tool axes: 4 cm back along the approach axis, 2 cm to the
side, turned 6 deg — 4.5 cm and 6 deg to close, twice the tolerance in both."""
BASE_POSE = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
START_Q = np.array([0.392, -0.475, -0.45, 1.43, -1.133, 0.497, -1.728])
"""The demo's hand-chosen start (ff_bringup.teleop_demo.NAIVE_START)."""
SPIN_RATE = math.radians(4.0)
"""rad/s about the target's major principal axis, as in the demo."""
INERTIA_ERROR = 0.1
"""The issue's target inertia error: each principal moment of the predictor's model off by ±10 %."""
SPIN_RATE_ERROR = 0.05
"""The issue's spin rate error: the spin the predictor is told off by ±5 %."""
TUMBLE_TILT = math.radians(20.0)
"""rad: the tumble of the drift table, the demo's 4 deg/s turned this far off the major axis (towards x),
so that the target nutates and its inertia matters (a spin about a principal axis does not depend on it)."""
MAX_EXPECTED_DELAY = 10.0
"""s: ff_teleop's bound on ``expected_link_delay``, which the uplink's largest delay must keep within."""


@dataclasses.dataclass(frozen=True)
class TrialSettings:
    """One setting of the trials: the link and what the operator is shown."""

    round_trip: float = parameter(
        0.0,
        "round-trip delay, half each way (0.6 s geostationary, 1 s TDRSS, 7 s ETS-VII)",
        unit="s",
        minimum=0.0,
    )
    jitter: float = parameter(
        0.1, "spread of each delay, a fraction of it (the issue's 10 %)", minimum=0.0, maximum=1.0
    )
    loss: float = parameter(
        0.01, "probability a message is lost, each way (the issue's 1 %)", minimum=0.0, maximum=1.0
    )
    prediction: bool = parameter(
        True, "the operator acts on the predicted display (else on the delayed telemetry)"
    )
    display_period: float = parameter(
        1.0,
        "s between two refreshes of the predicted display (without prediction the telemetry is shown as it "
        "comes, 10 Hz; a prediction costs about 2 ms of CPU per 0.05 s "
        "propagated: at 7 s round trip 1 Hz keeps a run at seconds; the operator's own reaction time is 0.3 s)",
        unit="s",
        minimum=STEP,
    )
    duration: float = parameter(
        60.0, "longest a run lasts before it counts as not reached", unit="s", minimum=1.0
    )
    position_tolerance: float = parameter(0.01, "capture tolerance, position", unit="m", minimum=0.0)
    orientation_tolerance: float = parameter(
        math.radians(3.0), "capture tolerance, orientation", unit="rad", minimum=0.0
    )
    hold_time: float = parameter(2.0, "time the tool must stay within tolerance", unit="s", minimum=0.0)

    def __post_init__(self):
        check_fields(self)
        worst = self.round_trip / 2.0 * (1.0 + self.jitter)
        if worst > MAX_EXPECTED_DELAY:
            raise ValueError(
                f"round_trip {self.round_trip:g} s: its one-way delay with jitter, {worst:g} s, is above "
                f"ff_teleop's expected_link_delay bound of {MAX_EXPECTED_DELAY:g} s (round trip at most "
                f"{2.0 * MAX_EXPECTED_DELAY / (1.0 + self.jitter):g} s at jitter {self.jitter:g})"
            )

    @property
    def one_way(self) -> float:
        return self.round_trip / 2.0

    @property
    def expected_link_delay(self) -> float:
        """The uplink's largest delay: every command takes effect at its stamp plus this."""
        return self.one_way * (1.0 + self.jitter)


@dataclasses.dataclass
class RunResult:
    reached: bool
    time_to_tolerance: float | None
    halts: int
    max_joint_rate: float  # rad/s
    uplink_delays: list[float]
    downlink_delays: list[float]


class Scenario:
    """The robot, the target and the start shared by every run (loaded once)."""

    def __init__(self):
        self.robot = FreeFloatingRobot.reference("tecsas")
        self.satellite = TargetSatellite.reference()
        self.resolver = Resolver(self.robot, target=self.satellite)
        grasp = self.satellite.grasp_placement
        self.grasp = pin.SE3ToXYZQUAT(grasp)
        tool = pin.XYZQUATToSE3(self.robot.ee_pose(START_Q, BASE_POSE))
        target = tool * (grasp * START_OFFSET).inverse()  # the tool START_OFFSET off its grasp pose
        self.target_pose = pin.SE3ToXYZQUAT(target)
        self.spin = target.rotation @ np.array([0.0, 0.0, SPIN_RATE])

    def target(self) -> TumblingTarget:
        return TumblingTarget(self.satellite, self.target_pose, self.spin)

    def docking(self, target_pose, target_twist) -> np.ndarray:
        """The tool's pose at the grasp on the docking frame (world)."""
        return docking_frame(target_pose, target_twist, self.grasp[:3], self.grasp[3:])[0]

    def errors(self, ee_pose, target_pose, target_twist) -> tuple[float, float]:
        """The tool's distance (m) and angle (rad) to its grasp pose."""
        docking = self.docking(target_pose, target_twist)
        return (
            float(np.linalg.norm(docking[:3] - ee_pose[:3])),
            orientation_error_angle(quaternion_error(docking[3:], ee_pose[3:])),
        )


def run_once(scenario: Scenario, settings: TrialSettings, operator: OperatorConfig, seed: int) -> RunResult:
    """One seeded approach over the delayed link."""
    seeds = np.random.SeedSequence(seed).generate_state(3)
    robot = scenario.robot
    config = ControllerConfig(expected_link_delay=settings.expected_link_delay)
    controller = Controller(scenario.resolver, config)
    plant = Simulation(robot, scenario.target(), START_Q.copy(), BASE_POSE.copy())
    predictor = Predictor(scenario.resolver, scenario.satellite, config, step=STEP)
    model = OperatorModel(dataclasses.replace(operator, behaviour="approach", seed=int(seeds[0])))
    uplink = DelayLine(settings.one_way, settings.jitter, settings.loss, seed=int(seeds[1]))
    downlink = DelayLine(settings.one_way, settings.jitter, settings.loss, seed=int(seeds[2]))
    sent: list[SentCommand] = []
    up_delays, down_delays = [], []
    newest = None  # the newest telemetry the ground has: (Telemetry, relative reference)
    shown = None  # what the console shows: (tool pose, target pose, target twist)
    next_telemetry = next_display = 0.0
    halts, halted, max_rate = 0, False, 0.0
    inside_since = None
    steps = round(settings.duration / STEP)
    for k in range(steps + 1):
        t = k * STEP
        # The robot: commands that arrived, its state, one on-board step, the plant.
        for command in uplink.due(t):
            controller.update_command(command.twist, command.frame, t, command.sent)
        state, target = plant.state, plant.target
        target_pose, target_twist = target.pose(), target.twist()
        controller.update_joint_positions(state.q, t)
        controller.update_base_pose(state.base_pose, t)
        controller.update_target(target_pose, target_twist)
        if k == 0:
            controller.set_mode(Mode.TRACK)
        result = controller.step(t)
        halts += result.status in HALTS and not halted
        halted = result.status in HALTS
        if t >= next_telemetry - 1e-9:
            next_telemetry += TELEMETRY_PERIOD
            desired = controller.desired_pose  # what ff_teleop publishes as ~/desired_pose (None: halted)
            reference = None
            if desired is not None:
                reference = pin.SE3ToXYZQUAT(pin.XYZQUATToSE3(target_pose).actInv(pin.XYZQUATToSE3(desired)))
            sample = (Telemetry(t, state.q, state.base_pose, target_pose, target_twist), reference)
            release = downlink.push(sample, t)
            if release is not None:
                down_delays.append(release - t)
        # Judged on the truth: within tolerance, and for how long.
        ee_pose = robot.ee_pose(state.q, state.base_pose)
        distance, angle = scenario.errors(ee_pose, target_pose, target_twist)
        if distance <= settings.position_tolerance and angle <= settings.orientation_tolerance:
            inside_since = t if inside_since is None else inside_since
            if t - inside_since >= settings.hold_time - 1e-9:
                return RunResult(True, inside_since, halts, max_rate, up_delays, down_delays)
        else:
            inside_since = None
        # The ground: telemetry that arrived, the display, the operator.
        for sample in downlink.due(t):
            if newest is None or sample[0].time > newest[0].time:
                newest = sample
        # The delayed picture is redrawn as telemetry comes; a prediction every display_period (its CPU).
        if newest is not None and (not settings.prediction or t >= next_display - 1e-9):
            next_display = t + settings.display_period
            shown = show(scenario, predictor, config, newest, sent, t, settings)
        if shown is not None:
            twist = model.command(t, shown[0], scenario.docking(shown[1], shown[2]), shown[2])
            if twist is not None:
                command = SentCommand(t, twist)
                sent.append(command)
                release = uplink.push(command, t)
                if release is not None:
                    up_delays.append(release - t)
        plant.command(result.joint_rates)
        plant.step(STEP)
        max_rate = max(max_rate, float(np.abs(plant.state.joint_rates).max()))
    return RunResult(False, None, halts, max_rate, up_delays, down_delays)


def show(scenario, predictor, config, newest, sent, now, settings) -> tuple:
    """What the console shows at ``now``: the tool, target pose and twist of the newest telemetry, or with
    prediction their forecast for when a command sent now arrives (``now`` + the uplink delay)."""
    telemetry, reference = newest
    if not settings.prediction:
        tool = scenario.robot.ee_pose(telemetry.q, telemetry.base_pose)
        return tool, telemetry.target_pose, telemetry.target_twist
    horizon = (
        telemetry.time - predictor.uplink_delay - config.expected_link_delay - config.incoming_command_timeout
    )
    commands = [command for command in sent if command.sent >= horizon]
    arrival = predictor.predict(telemetry, commands, now + predictor.uplink_delay, Mode.TRACK, reference)
    return arrival.ee_pose, arrival.target_pose, arrival.target_twist


def trials(
    settings: TrialSettings, runs: int, seed: int, operator: OperatorConfig | None = None, scenario=None
) -> dict:
    """``runs`` seeded runs of ``settings``: the issue's fields."""
    scenario = scenario or Scenario()
    operator = operator or OperatorConfig()
    results = [run_once(scenario, settings, operator, seed + i) for i in range(runs)]
    reached = [r for r in results if r.reached]
    return {
        "round_trip_s": settings.round_trip,
        "prediction": settings.prediction,
        "runs": runs,
        "reached": len(reached),
        "reached_fraction": len(reached) / runs,
        "median_time_to_tolerance_s": (
            round(float(np.median([r.time_to_tolerance for r in reached])), 3) if reached else None
        ),
        "halts": sum(r.halts for r in results),
        "max_joint_rate_deg_s": round(math.degrees(max(r.max_joint_rate for r in results)), 4),
        "uplink_delay": delay_summary([d for r in results for d in r.uplink_delays]),
        "downlink_delay": delay_summary([d for r in results for d in r.downlink_delays]),
    }


def model_error_table(round_trips_s, scenario=None) -> dict:
    """The prediction's drift under model error, per round trip: the docking point's position error (mm)
    and the target's orientation error (deg) of the predicted present at the end of the downlink delay
    (half the round trip, ``horizon`` "downlink") and of the forecast for when a command sent now arrives
    (the full round trip, "arrival"), from the demo's target pose, for the demo's spin (``motion``
    "spin": 4 deg/s about the major axis) and a tumble (the same rate :data:`TUMBLE_TILT` off it). Each
    error is the worst over the signs: the spin rate ±5 % alone, each principal moment ±10 % alone (all
    eight combinations), and both together (sixteen)."""
    scenario = scenario or Scenario()
    rotation = pin.XYZQUATToSE3(scenario.target_pose).rotation
    tilted = rotation @ (SPIN_RATE * np.array([math.sin(TUMBLE_TILT), 0.0, math.cos(TUMBLE_TILT)]))
    spins = (1.0 - SPIN_RATE_ERROR, 1.0 + SPIN_RATE_ERROR)
    inertias = [np.array(signs) * INERTIA_ERROR + 1.0 for signs in itertools.product((-1.0, 1.0), repeat=3)]
    cases = {
        "spin_rate": [((1.0, 1.0, 1.0), s) for s in spins],
        "inertia": [(i, 1.0) for i in inertias],
        "both": [(i, s) for i in inertias for s in spins],
    }
    rows = []
    for round_trip in round_trips_s:
        horizons = (("downlink", round_trip / 2.0), ("arrival", round_trip))
        for motion, omega in (("spin", scenario.spin), ("tumble", tilted)):
            worst = {(h, c): [0.0, 0.0] for h, _ in horizons for c in cases}
            for case, settings in cases.items():
                for inertia, spin in settings:
                    errors = model_error_drift(
                        scenario.satellite,
                        scenario.target_pose,
                        omega,
                        [t for _, t in horizons],
                        inertia_scale=inertia,
                        spin_scale=spin,
                    )
                    for (horizon, _), (position, angle) in zip(horizons, errors, strict=True):
                        entry = worst[(horizon, case)]
                        entry[0], entry[1] = max(entry[0], position), max(entry[1], angle)
            for horizon, seconds in horizons:
                row = {"round_trip_s": round_trip, "motion": motion, "horizon": horizon, "horizon_s": seconds}
                for case in cases:
                    position, angle = worst[(horizon, case)]
                    row[f"{case}_position_mm"] = round(1e3 * position, 4)
                    row[f"{case}_angle_deg"] = round(math.degrees(angle), 4)
                rows.append(row)
    return {
        "spin_rate_error": SPIN_RATE_ERROR,
        "inertia_error": INERTIA_ERROR,
        "spin_rate_deg_s": math.degrees(SPIN_RATE),
        "tumble_tilt_deg": math.degrees(TUMBLE_TILT),
        "rows": rows,
    }


def round_trips(text: str) -> list[float]:
    values = []
    for part in text.split(","):
        try:
            value = float(part)
        except ValueError:
            raise ValueError(f"round trip {part!r} is not a number") from None
        if not math.isfinite(value) or value < 0.0:
            raise ValueError(f"round trip {part!r} must be a finite number of seconds >= 0")
        values.append(value)
    return values


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "delay-trials",
        help="the approach flown by a scripted operator over a delayed link, with or without prediction",
        description=__doc__.split("\n\n")[0],
    )
    parser.add_argument("--round-trip", required=True, help="S[,S...]: round-trip delays, s (half each way)")
    parser.add_argument("--runs", type=int, help="seeded runs per round trip (required unless --model-error)")
    parser.add_argument("--json", type=pathlib.Path, required=True, help="write the results here")
    parser.add_argument(
        "--no-prediction", action="store_true", help="the operator sees the delayed telemetry"
    )
    parser.add_argument(
        "--seed", type=int, default=0, help="seed of the first run (run i: seed + i; default 0)"
    )
    parser.add_argument(
        "--jitter", type=float, default=0.1, help="F: each delay uniform on delay*[1-F, 1+F] (0.1)"
    )
    parser.add_argument("--loss", type=float, default=0.01, help="fraction of messages lost each way (0.01)")
    parser.add_argument(
        "--duration", type=float, default=60.0, help="s before a run counts as not reached (60)"
    )
    parser.add_argument(
        "--model-error",
        action="store_true",
        help="no approach: write the prediction's drift under model error (inertia ±10 %%, spin rate ±5 %%)",
    )
    parser.set_defaults(func=run)


def run(args) -> int:
    if args.model_error:
        try:
            trips = round_trips(args.round_trip)
        except ValueError as error:
            print(f"ff delay-trials: {error}", file=sys.stderr)
            return 2
        args.json.write_text(json.dumps({"model_error": model_error_table(trips)}, indent=2) + "\n")
        return 0
    try:
        if args.runs is None:
            raise ValueError("--runs is required (unless --model-error)")
        if args.runs < 1:
            raise ValueError(f"--runs must be at least 1, got {args.runs}")
        settings = [
            TrialSettings(
                round_trip=s,
                jitter=args.jitter,
                loss=args.loss,
                prediction=not args.no_prediction,
                duration=args.duration,
            )
            for s in round_trips(args.round_trip)
        ]
    except ValueError as error:
        print(f"ff delay-trials: {error}", file=sys.stderr)
        return 2
    scenario, operator = Scenario(), OperatorConfig()
    results = []
    for setting in settings:
        began = time.perf_counter()
        results.append(trials(setting, args.runs, args.seed, operator, scenario))
        row = results[-1]
        print(
            f"round trip {setting.round_trip:g} s, prediction {setting.prediction}: reached {row['reached']}/"
            f"{row['runs']}, median {row['median_time_to_tolerance_s']} s, halts {row['halts']} "
            f"({time.perf_counter() - began:.1f} s)",
            flush=True,
        )
    document = {
        "operator": dataclasses.asdict(dataclasses.replace(operator, behaviour="approach")),
        "link": {"jitter": args.jitter, "loss": args.loss, "seed": args.seed},
        "results": results,
    }
    args.json.write_text(json.dumps(document, indent=2) + "\n")
    return 0
