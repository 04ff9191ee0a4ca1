"""`make capture`: `ff capture`'s runs from the planned and the naive start, and the sweep of the closing speed
and of the tracking error at the closing (docs/capture.md).

Each run is :func:`ff_bringup.capture.run`; the two starts' runs are written with their bags (``bag_root``),
the sweep's runs (from the planned start, a standoff of 2 s of closing, 1 s after the latch) and the stabilise
runs (the planned start, ff_teleop's stabilise law after the latch, tecsas and tecsas_rw: `ff capture
--stabilise`) without. The runs go to a pool of ``workers`` processes. Writes the JSON (``runs``: one summary
per start, the fields of `ff capture --json`; ``sweep``: one row per swept run; ``stabilise``: one summary per
chaser, with its ``robot``), the PNG of the two runs against time (contact force,
relative speed at the grasp point, base rate), a second PNG of the sweep (``<png>_sweep.png``), and the
measured section of the Markdown page (between its markers; the rest of the page is prose).

    python -m ff_bringup.capture_study --json docs/capture.json --png docs/capture.png \\
        --markdown docs/capture.md --bag-root bags [--workers 2]
"""

from __future__ import annotations

import argparse
import concurrent.futures
import datetime
import json
import pathlib
import sys

import numpy as np

from ff_bringup import capture

CLOSING_SPEEDS = (0.005, 0.01, 0.02, 0.05)  # m/s, the sweep's closing speeds (at no lateral error)
LATERAL_ERRORS = (0.0, 0.004, 0.008, 0.012)  # m, the sweep's tracking errors at the closing (at 1 cm/s)
SWEEP = dict(after=1.0, settle=0.5)  # the sweep's shorter runs
SWEEP_CLOSING_TIME = 2.0  # s: the standoff is the closing speed's 2 s (2 cm at least), so the arm reaches it
STABILISE_AFTER = {"tecsas": 5.0, "tecsas_rw": 40.0}
"""s after the latch of the stabilise runs: tecsas settles as the arm stops (2 s); tecsas_rw's wheels, at their
0.2 N m, take some 31 s to absorb the 4 deg/s target's momentum (docs/capture.md)."""
BEGIN, END = "<!-- capture:measured -->", "<!-- /capture:measured -->"


def one_run(scenario: capture.Scenario, start, bag: pathlib.Path | None) -> tuple[dict, dict]:
    """A run (in a worker): its summary and its series for the figure (time, force, speed, base rate)."""
    summary, series, _ = capture.run(scenario, *start)
    if bag is not None:
        capture.write_bag(series, bag)
        summary["bag"] = str(bag)
    curves = {
        "time": np.asarray(series.time),
        "force": series.force(),
        "relative_speed": np.asarray(series.relative_speed),
        "base_rate": np.asarray(series.base_rate),
        "reason": series.reason,
        "grasp_commanded_s": series.grasp_commanded_s,
        "first_impact_impulse_ns": first_impact_impulse(np.asarray(series.time), series.force()),
    }
    return summary, curves


def first_impact_impulse(time: np.ndarray, force: np.ndarray) -> float:
    """N s: the integral of the force (trapezoids) over the first contact episode, from the first contact to
    the first sample without one (the bounce, or the push that follows, excluded)."""
    touching = np.flatnonzero(force > 0.0)
    if touching.size == 0:
        return 0.0
    first = touching[0]
    start = max(first - 1, 0)  # the last sample before the contact
    free = np.flatnonzero(force[first:] == 0.0)
    last = first + (free[0] if free.size else force.size - first - 1)
    return float(np.trapezoid(force[start : last + 1], time[start : last + 1]))


def sweep_row(scenario: capture.Scenario, summary: dict, curves: dict) -> dict:
    return {
        "closing_speed_mm_s": 1e3 * scenario.closing_speed,
        "lateral_error_mm": 1e3 * scenario.lateral_error,
        "captured": summary["captured"],
        "first_contact_speed_mm_s": summary["first_contact"]["relative_speed_mm_s"],
        "peak_force_n": summary["contact"]["peak_force_n"],
        "impulse_ns": summary["contact"]["impulse_ns"],
        "duration_s": summary["contact"]["duration_s"],
        "first_impact_impulse_ns": curves["first_impact_impulse_ns"],
        "outcome": curves["reason"],
    }


def plot_runs(curves: dict[str, dict], path: pathlib.Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    for name, curve in curves.items():
        t = curve["time"]
        axes[0].plot(t, curve["force"], label=name, lw=0.8)
        axes[1].plot(t, 1e3 * curve["relative_speed"], label=name, lw=0.8)
        axes[2].plot(t, np.degrees(curve["base_rate"]), label=name, lw=0.8)
    axes[0].set_ylabel("contact force (N)")
    axes[1].set_ylabel("relative speed at the\ngrasp point (mm/s)")
    axes[2].set_ylabel("base rate (deg/s)")
    axes[2].set_xlabel("time (s)")
    axes[0].set_title("ff capture: planned and naive start, MuJoCo plant, scripted operator")
    for axis in axes:
        axis.grid(alpha=0.3)
        axis.legend()
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)


def plot_sweep(rows: list[dict], path: pathlib.Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(2, 2, figsize=(9, 6.5))
    speeds = [r for r in rows if r["lateral_error_mm"] == 0]
    errors = [r for r in rows if r["closing_speed_mm_s"] == 10]
    columns = (
        ("closing_speed_mm_s", "commanded closing speed (mm/s); labels: speed at contact", speeds),
        ("lateral_error_mm", "tracking error at the closing (mm), 10 mm/s", errors),
    )
    for column, (key, label, chosen) in enumerate(columns):
        x = [r[key] for r in chosen]
        axes[0, column].plot(x, [r["peak_force_n"] for r in chosen], "o-")
        axes[0, column].set_ylabel("peak force (N)")
        if column == 0:
            for r in chosen:
                axes[0, column].annotate(f"{r['first_contact_speed_mm_s']:.1f}", (r[key], r["peak_force_n"]))
        axes[1, column].plot(x, [r["first_impact_impulse_ns"] for r in chosen], "o-", label="first impact")
        axes[1, column].plot(x, [r["impulse_ns"] for r in chosen], "s--", label="to the latch")
        axes[1, column].set_ylabel("impulse (N s)")
        axes[1, column].legend()
        for row in (0, 1):
            for r in chosen:
                if not r["captured"]:
                    axes[row, column].axvline(r[key], color="r", lw=0.8)
            axes[row, column].set_xlabel(label)
            axes[row, column].grid(alpha=0.3)
    figure.suptitle("impact against contact speed and tracking error (planned start; red: not captured)")
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)


def measured_section(
    runs: list[dict],
    rows: list[dict],
    reasons: dict[str, str],
    impacts: str,
    seconds: float,
    stabilised: list[dict],
) -> str:
    lines = [
        f"Measured by `make capture` ({datetime.date.today().isoformat()}, {seconds:.0f} s wall): the two "
        "starts' runs (10 cm standoff closed at 10 mm/s, 1 cm overtravel, 5 s after the latch).",
        "",
        "| | planned | naive |",
        "|---|---|---|",
    ]
    by = {r["start"]: r for r in runs}
    p, n = by["planned"], by["naive"]

    def row(label, get, fmt):
        values = []
        for run in (p, n):
            value = get(run)
            values.append("—" if value is None else fmt.format(value))
        lines.append(f"| {label} | {values[0]} | {values[1]} |")

    row("captured", lambda r: r["captured"], "{}")
    row("latched at (s)", lambda r: r["capture_time_s"], "{:.2f}")
    row("first contact at (s)", lambda r: r["first_contact"]["time_s"], "{:.3f}")
    row(
        "relative speed at first contact (mm/s)",
        lambda r: r["first_contact"]["relative_speed_mm_s"],
        "{:.2f}",
    )
    row(
        "relative rate at first contact (deg/s)",
        lambda r: r["first_contact"]["relative_rate_deg_s"],
        "{:.4f}",
    )
    row("peak contact force (N)", lambda r: r["contact"]["peak_force_n"], "{:.0f}")
    row("impulse (N s)", lambda r: r["contact"]["impulse_ns"], "{:.2f}")
    row("time in contact before the latch (s)", lambda r: r["contact"]["duration_s"], "{:.3f}")
    for key, label in (
        ("linear", "linear momentum change (N s)"),
        ("angular", "angular momentum change (N m s)"),
    ):
        row(
            label,
            lambda r, key=key: float(np.linalg.norm(np.subtract(r["momentum"][f"{key}_after"], r["momentum"][f"{key}_before"]))),
            "{:.1e}",
        )  # fmt: skip
        row(
            f"  of a total of ({key})",
            lambda r, key=key: float(np.linalg.norm(r["momentum"][f"{key}_before"])),
            "{:.3g}",
        )
    row("base rate 5 s after the latch (deg/s)", lambda r: r["after"]["base_rate_deg_s"], "{:.3f}")
    row("target rate then (deg/s)", lambda r: r["after"]["target_rate_deg_s"], "{:.3f}")
    row("relative rate then (deg/s)", lambda r: r["after"]["relative_rate_deg_s"], "{:.1e}")
    lines += ["", *(f"- {name}: {reason}" for name, reason in reasons.items()), ""]
    lines += [f"- first impact's impulse (the first contact episode): {impacts}", ""]
    lines += [
        "The sweep (planned start, a standoff of 2 s of closing and 2 cm at least, 1 s after the latch):",
        "",
        "| closing speed (mm/s) | tracking error at the closing (mm) | captured | contact speed (mm/s) | peak force (N) | impulse to the latch (N s) | first impact's impulse (N s) | contact (s) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        speed = r["first_contact_speed_mm_s"]
        lines.append(
            f"| {r['closing_speed_mm_s']:.0f} | {r['lateral_error_mm']:.0f} | {r['captured']} | "
            f"{'—' if speed is None else f'{speed:.1f}'} | {r['peak_force_n']:.0f} | {r['impulse_ns']:.2f} | "
            f"{r['first_impact_impulse_ns']:.2f} | "
            f"{r['duration_s']:.3f} |"
        )
    return "\n".join([*lines, "", stabilise_section(stabilised)])


def stabilise_section(stabilised: list[dict]) -> str:
    """The stabilise runs' table: what the grasped system settles to, against momentum conservation (I^-1 h
    from MuJoCo's state), and with wheels their speeds against their limits."""
    lines = [
        "The stabilise runs (planned start, the same approach, ff_teleop's stabilise law from the latch on):",
        "",
        "| robot | latched at (s) | run after the latch (s) | base rate at the end (deg/s) | I^-1 h (deg/s) | "
        "gap (deg/s) | bus at rest after the latch (s) | wheels at the end (rad/s) | of their limit (rad/s) | "
        "needed / limit | bus rate the wheels leave (deg/s) | angular momentum before → after (N m s) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for run in stabilised:
        after, momentum = run["after"], run["momentum"]
        rest, wheels = after["bus_rest_time_s"], after.get("wheel_speed_rad_s")
        before, end = (float(np.linalg.norm(momentum[f"angular_{k}"])) for k in ("before", "after"))
        wheel_cells = ["—"] * 4
        if wheels is not None:
            wheel_cells = [
                ", ".join(f"{w:.1f}" for w in wheels),
                f"{after['wheel_speed_limit_rad_s'][0]:.0f}",
                f"{after['wheel_speed_ratio']:.3f}",
                f"{after['bus_rate_left_deg_s']:.1e}",
            ]
        cells = [
            run["robot"],
            f"{run['capture_time_s']:.2f}",
            f"{STABILISE_AFTER[run['robot']]:g}",
            f"{after['base_rate_deg_s']:.4g}",
            f"{after['rigid_rate_deg_s']:.4f}" + ("" if wheels is None else " (wheels locked)"),
            f"{after['rate_gap_deg_s']:.1e}" if wheels is None else "—",  # the wheels turn: not one body
            "never" if rest is None else f"{rest:.1f}",
            *wheel_cells,
            f"{before:.5f} → {end:.5f}",
        ]
        lines.append(f"| {' | '.join(cells)} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=pathlib.Path, required=True)
    parser.add_argument("--png", type=pathlib.Path, required=True)
    parser.add_argument("--markdown", type=pathlib.Path, required=True)
    parser.add_argument("--bag-root", type=pathlib.Path, default=pathlib.Path("bags"))
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args(argv)
    if not args.markdown.is_file():
        print(
            f"capture_study: {args.markdown} not found: give a page with a {BEGIN} ... {END} section",
            file=sys.stderr,
        )
        return 2
    text = args.markdown.read_text()
    if BEGIN not in text or END not in text:
        print(f"capture_study: {args.markdown} has no {BEGIN} ... {END} section", file=sys.stderr)
        return 2
    began = datetime.datetime.now()
    stamp = began.strftime("%Y%m%d_%H%M%S")
    planned = capture.start_configuration("planned")
    starts = {"planned": planned, "naive": capture.start_configuration("naive")}
    sweep = [
        capture.Scenario("planned", closing_speed=v, standoff=max(0.02, SWEEP_CLOSING_TIME * v), **SWEEP)
        for v in CLOSING_SPEEDS
    ]
    sweep += [
        capture.Scenario("planned", lateral_error=e, standoff=0.02, **SWEEP) for e in LATERAL_ERRORS if e
    ]
    with concurrent.futures.ProcessPoolExecutor(args.workers) as pool:
        main_runs = {
            name: pool.submit(
                one_run, capture.Scenario(name), start, args.bag_root / f"capture_{stamp}_{name}"
            )
            for name, start in starts.items()
        }
        stabilise_runs = {
            robot: pool.submit(
                one_run, capture.Scenario(robot=robot, stabilise=True, after=after), planned, None
            )
            for robot, after in STABILISE_AFTER.items()
        }
        sweep_runs = [pool.submit(one_run, scenario, planned, None) for scenario in sweep]
        results = {name: future.result() for name, future in main_runs.items()}
        rows = [sweep_row(s, *f.result()) for s, f in zip(sweep, sweep_runs, strict=True)]
        stabilised = [{"robot": robot, **f.result()[0]} for robot, f in stabilise_runs.items()]
    seconds = (datetime.datetime.now() - began).total_seconds()
    runs = [summary for summary, _ in results.values()]
    args.json.write_text(json.dumps({"runs": runs, "sweep": rows, "stabilise": stabilised}, indent=1) + "\n")
    plot_runs({name: curves for name, (_, curves) in results.items()}, args.png)
    plot_sweep(rows, args.png.with_name(args.png.stem + "_sweep.png"))
    reasons = {name: curves["reason"] for name, (_, curves) in results.items()}
    impacts = ", ".join(f"{name} {c['first_impact_impulse_ns']:.2f} N s" for name, (_, c) in results.items())
    head, rest = text.split(BEGIN, 1)
    tail = rest.split(END, 1)[1]
    args.markdown.write_text(
        f"{head}{BEGIN}\n{measured_section(runs, rows, reasons, impacts, seconds, stabilised)}\n{END}{tail}"
    )
    print(json.dumps(runs, indent=1))
    print(f"capture_study: {seconds:.0f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
