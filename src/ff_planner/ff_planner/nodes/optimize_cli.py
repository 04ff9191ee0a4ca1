"""`ff optimize`: ask the running planner node for the optimal initial configuration.

By default it sends an ``~/optimize`` action goal and draws a progress bar (on stderr) from the
feedback; ``--no-progress`` calls the ``~/optimize_initial_configuration`` service instead. It prints
the table of the paper's Figure 4 (or, with ``--json``, the response as JSON for scripts) and writes
plots: the arc per start, and for the best start the joint rates, manipulability, distance and base
attitude along the tracked arc (recomputed here with the core's tracking simulation of the problem the
node solved, which the response carries).

ROS is imported inside the functions, so ``ff --help`` stays fast and the core stays importable
without it.
"""

from __future__ import annotations

import json
import math
import pathlib
import sys

from ff_planner.progress import show_progress

DEG = math.pi / 180.0


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "optimize",
        help="optimal initial configuration of the chaser (paper section 5), from the planner node",
        description=__doc__.split("\n\n")[0],
    )
    parser.add_argument("--node", default="/ff_planner", help="planner node name (default /ff_planner)")
    parser.add_argument(
        "--guess", action="append", default=[], metavar="Q1,...,Q7", help="an initial guess (rad); repeatable"
    )
    parser.add_argument(
        "--no-figure4", action="store_true", help="do not start from the paper's Figure-4 sets"
    )
    parser.add_argument("--samples", type=int, help="space-filling starts (default: the node's)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the space-filling sample")
    parser.add_argument("--method", default="", help="SLSQP (default), COBYQA, COBYLA or Nelder-Mead")
    parser.add_argument("--max-iterations", type=int, default=0, help="per start (default: the node's)")
    parser.add_argument("--dt", type=float, help="tracking step (s) of the cost (default: the node's)")
    parser.add_argument("--max-arc", type=float, help="arc cap (deg), default 360")
    parser.add_argument("--spin-rate", type=float, help="target spin rate (deg/s), default 4")
    parser.add_argument(
        "--tumble",
        type=float,
        nargs=3,
        metavar=("WX", "WY", "WZ"),
        help="a torque-free tumble: the target's initial angular velocity (deg/s, target frame)",
    )
    parser.add_argument("--radius", type=float, help="docking circle radius (m), default 0.4")
    parser.add_argument("--docking-position", type=float, nargs=3, metavar=("X", "Y", "Z"), help="m, world")
    parser.add_argument("--max-joint-rate", type=float, help="deg/s, default 5")
    parser.add_argument("--min-distance", type=float, help="m, default 0.5")
    parser.add_argument("--min-manipulability", type=float, help="default 1e-3")
    parser.add_argument("--json", action="store_true", help="print the response as JSON on stdout")
    parser.add_argument("--no-progress", action="store_true", help="call the service (no progress bar)")
    parser.add_argument("--plots", default="optimize_plots", help="directory for the PNG plots ('' for none)")
    parser.add_argument("--timeout", type=float, default=600.0, help="s to wait for the answer")
    parser.set_defaults(func=run)


def build_request(args, request):
    """Fill an OptimizeInitialConfiguration request or Optimize goal (same fields) from the arguments."""
    for text in args.guess:
        values = [float(v) for v in text.replace(",", " ").split()]
        if len(values) != 7:
            raise ValueError(f"--guess needs 7 joint values, got {len(values)}: {text!r}")
        request.initial_guesses.extend(values)
    request.skip_figure4_sets = args.no_figure4
    if args.samples is not None:
        request.sample_starts = [args.samples]
    if args.seed < 0:
        raise ValueError("--seed must be >= 0")
    request.seed = args.seed
    request.method = args.method
    request.max_iterations = max(0, args.max_iterations)
    scalars = {
        "dt": args.dt,
        "max_arc_deg": args.max_arc,
        "spin_rate": None if args.spin_rate is None else args.spin_rate * DEG,
        "radius": args.radius,
        "max_joint_rate": None if args.max_joint_rate is None else args.max_joint_rate * DEG,
        "min_distance": args.min_distance,
        "min_manipulability": args.min_manipulability,
    }
    for name, value in scalars.items():
        if value is not None:
            setattr(request, name, [float(value)])
    if args.tumble is not None:
        request.initial_angular_velocity = [float(v) * DEG for v in args.tumble]
    if args.docking_position is not None:
        request.docking_position = [float(v) for v in args.docking_position]
    return request


def result_to_dict(result) -> dict:
    """The response (or action result) as plain JSON-able data."""
    starts = [
        {
            "origin": row.origin,
            "initial_joint_positions": list(row.initial_joint_positions),
            "initial_arc_deg": row.initial_arc_deg,
            "joint_positions": list(row.joint_positions),
            "arc_deg": row.arc_deg,
            "stop_reason": row.stop_reason,
            "stop_time": row.stop_time,
            "evaluations": row.evaluations,
            "iterations": row.iterations,
            "compute_time": row.compute_time,
            "cpu_time": row.cpu_time,
            "message": row.message,
        }
        for row in result.starts
    ]
    return {
        "success": result.success,
        "message": result.message,
        "joint_names": list(result.joint_names),
        "joint_positions": list(result.joint_positions),
        "base_pose": list(result.base_pose),
        "target_pose": list(result.target_pose),
        "target_angular_velocity": list(result.target_angular_velocity),
        "arc_deg": result.arc_deg,
        "stop_reason": result.stop_reason,
        "stop_time": result.stop_time,
        "starts": starts,
        "evaluations": result.evaluations,
        "compute_time": result.compute_time,
        "problem": json.loads(result.problem) if result.problem else None,
    }


def figure4_table(answer: dict) -> str:
    """The per-start table laid out as the paper's Figure 4: one column per start."""
    starts = answer["starts"]
    if not starts:
        return "(no start finished)"
    names = [row["origin"] for row in starts]
    lines = [["rad", *names]]
    for j, joint in enumerate(answer["joint_names"] or [f"joint{k + 1}" for k in range(7)]):
        lines.append([joint, *(f"{row['joint_positions'][j]:.3f}" for row in starts)])
    lines.append(["Length (deg.)", *(f"{row['arc_deg']:.1f}" for row in starts)])
    lines.append(["from guess (deg.)", *(f"{row['initial_arc_deg']:.1f}" for row in starts)])
    lines.append(["stop reason", *(row["stop_reason"] for row in starts)])
    lines.append(["evaluations", *(str(row["evaluations"]) for row in starts)])
    lines.append(["time (s)", *(f"{row['compute_time']:.1f}" for row in starts)])
    widths = [max(len(line[i]) for line in lines) for i in range(len(lines[0]))]
    return "\n".join(
        "  ".join(cell.rjust(width) for cell, width in zip(line, widths, strict=True)) for line in lines
    )


def write_plots(answer: dict, directory: pathlib.Path) -> list[pathlib.Path]:
    """Arc per start, and the best start's tracked arc (joint rates, manipulability, distance, attitude)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from ff_planner.cost import TrackingCost
    from ff_planner.problem import PlanningProblem

    directory.mkdir(parents=True, exist_ok=True)
    starts = answer["starts"]
    figure, axis = plt.subplots(figsize=(max(6.0, 0.9 * len(starts)), 4.0))
    positions = np.arange(len(starts))
    axis.bar(positions - 0.2, [row["initial_arc_deg"] for row in starts], 0.4, label="initial guess")
    axis.bar(positions + 0.2, [row["arc_deg"] for row in starts], 0.4, label="optimised")
    axis.set_xticks(positions, [row["origin"] for row in starts], rotation=30, ha="right")
    axis.set_ylabel("arc tracked (deg)")
    axis.set_title("Arc per start (paper Figure 4)")
    axis.legend()
    figure.tight_layout()
    arcs_path = directory / "optimize_arcs.png"
    figure.savefig(arcs_path, dpi=110)
    plt.close(figure)

    problem = PlanningProblem(**answer["problem"]["problem"])
    cost = TrackingCost(problem)
    trajectory = cost.trajectory(answer["joint_positions"])
    arc = np.array([cost.motion.arc_deg(t) for t in trajectory.time])
    figure, axes = plt.subplots(4, 1, figsize=(8.0, 10.0), sharex=True)
    axes[0].plot(arc, np.degrees(trajectory.joint_rates))
    axes[0].axhline(np.degrees(problem.max_joint_rate), color="k", linestyle="--", linewidth=0.8)
    axes[0].axhline(-np.degrees(problem.max_joint_rate), color="k", linestyle="--", linewidth=0.8)
    axes[0].set_ylabel("joint rates (deg/s)")
    axes[0].legend(answer["joint_names"], fontsize=7, ncol=4)
    axes[1].plot(arc, trajectory.manipulability)
    axes[1].axhline(problem.min_manipulability, color="k", linestyle="--", linewidth=0.8)
    axes[1].set_ylabel("manipulability (5)")
    axes[2].plot(arc, trajectory.distance)
    axes[2].axhline(problem.min_distance, color="k", linestyle="--", linewidth=0.8)
    axes[2].set_ylabel("chaser-target distance (m)")
    axes[3].plot(arc, np.degrees(trajectory.base_attitude_change))
    axes[3].set_ylabel("base attitude change (deg)")
    axes[3].set_xlabel("arc: angle the target turned (deg)")
    result = trajectory.result
    axes[0].set_title(f"Best start: {result.arc_deg:.1f} deg, stopped by {result.stop_reason.value}")
    figure.tight_layout()
    best_path = directory / "optimize_best_tracking.png"
    figure.savefig(best_path, dpi=110)
    plt.close(figure)
    return [arcs_path, best_path]


def _progress(feedback) -> None:
    show_progress(
        feedback.finished_starts,
        feedback.total_starts,
        f"{feedback.finished_starts}/{feedback.total_starts} starts, best {feedback.best_arc_deg:.1f} deg, "
        f"{feedback.evaluations} evaluations",
    )


def call_planner(args):
    """Send the request (action with progress, or service) and return the result message."""
    import rclpy
    from rclpy.action import ActionClient

    from ff_msgs.action import Optimize
    from ff_msgs.srv import OptimizeInitialConfiguration

    rclpy.init()
    node = rclpy.create_node("ff_optimize_cli")
    try:
        node_name = "/" + args.node.strip("/")
        if args.no_progress:
            client = node.create_client(
                OptimizeInitialConfiguration, f"{node_name}/optimize_initial_configuration"
            )
            if not client.wait_for_service(timeout_sec=min(args.timeout, 30.0)):
                raise TimeoutError(f"no service {node_name}/optimize_initial_configuration")
            future = client.call_async(build_request(args, OptimizeInitialConfiguration.Request()))
        else:
            client = ActionClient(node, Optimize, f"{node_name}/optimize")
            if not client.wait_for_server(timeout_sec=min(args.timeout, 30.0)):
                raise TimeoutError(f"no action server {node_name}/optimize")
            goal_future = client.send_goal_async(
                build_request(args, Optimize.Goal()), feedback_callback=lambda m: _progress(m.feedback)
            )
            rclpy.spin_until_future_complete(node, goal_future, timeout_sec=30.0)
            if not goal_future.done() or not goal_future.result().accepted:
                raise RuntimeError("the planner did not accept the goal")
            future = goal_future.result().get_result_async()
        rclpy.spin_until_future_complete(node, future, timeout_sec=args.timeout)
        if not future.done():
            raise TimeoutError(f"no answer within {args.timeout} s")
        if not args.no_progress:
            sys.stderr.write("\n")
            return future.result().result
        return future.result()
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def run(args) -> int:
    try:
        result = call_planner(args)
    except (ValueError, TimeoutError, RuntimeError) as error:
        print(f"ff optimize: {error}", file=sys.stderr)
        return 2
    answer = result_to_dict(result)
    if args.json:
        print(json.dumps(answer))
    if not answer["success"]:
        print(f"ff optimize: {answer['message']}", file=sys.stderr)
        return 1
    out = sys.stderr if args.json else sys.stdout
    print(figure4_table(answer), file=out)
    print(
        f"\nbest q0 (rad): {[round(v, 4) for v in answer['joint_positions']]}\n"
        f"base pose: {[round(v, 4) for v in answer['base_pose']]}\n"
        f"arc {answer['arc_deg']:.1f} deg, stopped by {answer['stop_reason']} at {answer['stop_time']:.1f} s; "
        f"{answer['evaluations']} evaluations in {answer['compute_time']:.1f} s",
        file=out,
    )
    if args.plots:
        for path in write_plots(answer, pathlib.Path(args.plots)):
            print(f"wrote {path}", file=out)
    return 0
