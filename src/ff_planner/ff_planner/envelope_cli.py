"""`ff envelope`: up to which tumble can this chaser grasp this target, and what stops it beyond?

Sweeps section 5's optimisation over the target's spin rate, for uniform spins about principal axes
(``--spin-axis``, repeatable) and torque-free tumbles (``--tumble``: the initial angular velocity's
direction in the target frame, repeatable; Euler's equations with the target's inertia). Each point is
solved as the planner solves one request: the best start, the arc it tracks, what stopped it, the base
attitude change, the evaluations. Local worker processes by default; ``--scheduler tcp://HOST:PORT``
runs the same tasks (one per optimisation start) on a Dask distributed cluster. Results are cached by
content (``--cache``), so an interrupted or extended sweep computes only the missing points. No ROS.
"""

from __future__ import annotations

import json
import math
import pathlib
import sys
import time

from ff_planner.progress import show_progress

DEFAULT_CACHE = pathlib.Path.home() / ".cache" / "ff" / "envelope"


def _vector(text: str, size: int, name: str) -> tuple[float, ...]:
    values = [float(v) for v in text.replace(",", " ").split()]
    if len(values) != size or not all(math.isfinite(v) for v in values):
        raise ValueError(f"{name} needs {size} finite numbers, got {text!r}")
    return tuple(values)


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "envelope",
        help="capture envelope: the section-5 optimisation swept over the target's spin rate and tumble",
        description=__doc__.split("\n\n")[0],
    )
    parser.add_argument(
        "--spin-rates", required=True, metavar="R1,R2,...", help="target spin rates (deg/s; 0: at rest)"
    )
    parser.add_argument(
        "--spin-axis",
        action="append",
        default=[],
        metavar="X,Y,Z",
        help="a uniform spin about this principal axis of the target (target frame); repeatable. Default "
        "0,0,1 when no --tumble is given",
    )
    parser.add_argument(
        "--tumble",
        action="append",
        default=[],
        metavar="X,Y,Z",
        help="a torque-free tumble: initial angular velocity along this direction (target frame), of "
        "magnitude each spin rate; repeatable",
    )
    robot = parser.add_mutually_exclusive_group()
    robot.add_argument("--robot", default="tecsas", help="reference robot name (default tecsas)")
    robot.add_argument("--urdf", help="the chaser's URDF file (arm-only)")
    parser.add_argument("--ee-frame", default="ee", help="tool frame of --urdf (default ee)")
    parser.add_argument("--target-urdf", help="the target's URDF file (default: the reference target)")
    parser.add_argument(
        "--target-inertia",
        metavar="I11,...,I33",
        help="the target's inertia (9, kg m², row-major, centre of mass)",
    )
    parser.add_argument("--radius", type=float, help="docking circle radius (m), default 0.4")
    parser.add_argument("--max-arc", type=float, help="arc cap (deg), default 360")
    parser.add_argument(
        "--dt", type=float, default=0.5, help="tracking step (s), default 0.5 (the planner's)"
    )
    parser.add_argument("--max-joint-rate", type=float, help="deg/s, default 5")
    parser.add_argument("--min-distance", type=float, help="m, default 0.5")
    parser.add_argument("--min-manipulability", type=float, help="default 1e-3")
    parser.add_argument(
        "--guess", action="append", default=[], metavar="Q1,...,Qn", help="an initial guess (rad); repeatable"
    )
    parser.add_argument("--no-figure4", action="store_true", help="do not start from the Figure-4 sets")
    parser.add_argument("--samples", type=int, default=0, help="space-filling starts per point (default 0)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the space-filling sample")
    parser.add_argument(
        "--max-iterations", type=int, default=5, help="SLSQP iterations per start (default 5)"
    )
    parser.add_argument("--workers", type=int, help="local worker processes (default: one per core)")
    parser.add_argument(
        "--scheduler", metavar="tcp://HOST:PORT", help="run on this Dask distributed scheduler"
    )
    parser.add_argument(
        "--cache",
        default=str(DEFAULT_CACHE),
        help=f"result cache directory ('' for none; default {DEFAULT_CACHE})",
    )
    parser.add_argument("--json", required=True, metavar="OUT", help="write the envelope as JSON here")
    parser.add_argument("--csv", metavar="OUT", help="and as CSV")
    parser.add_argument("--png", metavar="OUT", help="and plot it (arc against spin rate)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    parser.set_defaults(func=run)


def build(args):
    """(base problem, settings, points) of the arguments; ValueError with the reason."""
    from ff_planner.envelope import Curve, sweep_points
    from ff_planner.optimize import OptimizerSettings
    from ff_planner.problem import PlanningProblem

    rates = [float(v) for v in args.spin_rates.replace(",", " ").split()]
    if not rates:
        raise ValueError("--spin-rates needs at least one rate")
    curves = [Curve("spin", _vector(t, 3, "--spin-axis")) for t in args.spin_axis]
    curves += [Curve("tumble", _vector(t, 3, "--tumble")) for t in args.tumble]
    curves = curves or [Curve("spin", (0.0, 0.0, 1.0))]
    fields = {"dt": args.dt}
    if args.urdf:
        from ff_kinematics import FreeFloatingRobot

        fields["robot"] = FreeFloatingRobot.from_urdf(args.urdf, args.ee_frame)  # kept as its name and text
    else:
        fields["robot"] = args.robot
    if args.target_urdf:
        from ff_kinematics.description import read_description

        fields["target_urdf"] = read_description("--target-urdf", args.target_urdf)
    if args.target_inertia:
        fields["target_inertia"] = _vector(args.target_inertia, 9, "--target-inertia")
    optional = {
        "radius": args.radius,
        "max_arc_deg": args.max_arc,
        "max_joint_rate": None if args.max_joint_rate is None else math.radians(args.max_joint_rate),
        "min_distance": args.min_distance,
        "min_manipulability": args.min_manipulability,
    }
    fields.update({name: value for name, value in optional.items() if value is not None})
    base = PlanningProblem(**fields)
    guesses = tuple(_vector(text, base.chaser.n, "--guess") for text in args.guess)
    settings = OptimizerSettings(
        figure4_sets=not args.no_figure4,
        initial_guesses=guesses,
        sample_starts=args.samples,
        seed=args.seed,
        max_iterations=args.max_iterations,
    )
    return base, settings, sweep_points(curves, rates)


def _format_time(seconds: float | None) -> str:
    if seconds is None:
        return "--:--"
    minutes, seconds = divmod(round(seconds), 60)
    return (
        f"{minutes // 60}:{minutes % 60:02d}:{seconds:02d}" if minutes >= 60 else f"{minutes}:{seconds:02d}"
    )


def progress_bar(progress) -> None:
    """``[#####.....] 12/50 tasks (3 cached), 0:41 elapsed, ETA 1:52`` on stderr, redrawn in place."""
    show_progress(
        progress.done,
        progress.total,
        f"{progress.done}/{progress.total} tasks ({progress.cached} cached), "
        f"{_format_time(progress.elapsed)} elapsed, ETA {_format_time(progress.eta)} ",
    )


def table(envelope: dict) -> str:
    lines = [("curve", "deg/s", "arc (deg)", "stopped by", "base att. (deg)", "best start", "evals")]
    for p in envelope["points"]:
        reason = p["stop_reason"] + (f" ({p['stop_detail']})" if p["stop_detail"] else "")
        lines.append(
            (
                p["curve"],
                f"{p['spin_rate_deg_s']:g}",
                f"{p['arc_deg']:.1f}",
                reason,
                f"{p['base_attitude_change_deg']:.1f}",
                p["best_start"],
                str(p["evaluations"]),
            )
        )
    widths = [max(len(line[i]) for line in lines) for i in range(len(lines[0]))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(line, widths, strict=True)) for line in lines)


def run(args) -> int:
    from ff_planner.envelope import DaskEngine, LocalEngine, ResultCache, run_sweep, write_csv, write_png

    try:
        base, settings, points = build(args)
        if args.workers is not None and args.workers < 1:
            raise ValueError("--workers must be >= 1")
    except (ValueError, OSError) as error:
        print(f"ff envelope: {error}", file=sys.stderr)
        return 2
    began = time.perf_counter()
    try:
        engine = DaskEngine(args.scheduler) if args.scheduler else LocalEngine(args.workers)
    except (OSError, TimeoutError) as error:
        print(f"ff envelope: cannot reach the scheduler {args.scheduler}: {error}", file=sys.stderr)
        return 2
    try:
        envelope = run_sweep(
            base,
            settings,
            points,
            engine,
            ResultCache(args.cache or None),
            None if args.no_progress else progress_bar,
        )
    except ValueError as error:
        print(f"\nff envelope: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(
            f"\nff envelope: interrupted; finished tasks are cached in {args.cache!r}: run again to resume",
            file=sys.stderr,
        )
        return 130
    finally:
        engine.close()
    if not args.no_progress:
        sys.stderr.write("\n")
    envelope["engine"] = engine.description
    envelope["wall_time"] = time.perf_counter() - began
    pathlib.Path(args.json).write_text(json.dumps(envelope, indent=1))
    if args.csv:
        write_csv(envelope, args.csv)
    if args.png:
        write_png(envelope, args.png)
    print(table(envelope))
    for note in envelope["notes"]:
        print(f"note: {note}")
    print(
        f"{len(envelope['points'])} points, {envelope['tasks']} tasks ({envelope['computed']} computed, "
        f"{envelope['cached']} from the cache) on {engine.description} in {envelope['wall_time']:.1f} s"
    )
    return 0
