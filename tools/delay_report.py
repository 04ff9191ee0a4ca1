"""`make delay`'s report: the `ff delay-trials` results with and without prediction merged into
``PREFIX.json``, tabulated in ``PREFIX.md`` and plotted in ``PREFIX.png`` (fraction reached and median
time to tolerance against round trip, both curves), with the prediction's drift under model error of
``ff delay-trials --model-error`` (an input whose document holds ``model_error``) as a second table.

    python tools/delay_report.py prediction.json no_prediction.json model_error.json docs/delay
"""

from __future__ import annotations

import json
import pathlib
import sys


def load(paths) -> tuple[list[dict], dict]:
    rows, settings = [], {}
    for path in paths:
        document = json.loads(pathlib.Path(path).read_text())
        if "model_error" in document:
            settings["model_error"] = document["model_error"]
        if "results" not in document:
            continue
        rows.extend(document["results"])
        settings.update(operator=document["operator"], link=document["link"])
    rows.sort(key=lambda row: (not row["prediction"], row["round_trip_s"]))
    return rows, settings


def markdown(rows: list[dict], settings: dict) -> str:
    link, operator = settings["link"], settings["operator"]
    lines = [
        "# Delay trials (issue 20)",
        "",
        "Written by `make delay` (`ff delay-trials`, see [teleop.md](teleop.md#delay-trials)): the demo's approach "
        "flown by the scripted operator over a simulated ground–orbit link, half the round trip each way, "
        f"jitter {link['jitter']:g}, loss {link['loss']:g}, runs seeded from {link['seed']}; the operator acts "
        "on the predicted display (prediction) or on the delayed telemetry. Reached: the tool within 1 cm "
        "and 3 deg of the docking point's grasp pose, held 2 s, within 60 s. Operator: reaction "
        f"{operator['reaction_delay']:g} s, gain {operator['gain']:g} 1/s, at most {operator['max_speed']:g} m/s, "
        f"tremor {operator['linear_noise']:g} m/s per axis.",
        "",
        "| round trip (s) | prediction | reached | fraction | median time to tolerance (s) | halts | "
        "max joint rate (deg/s) | uplink delay median [min, max] (s) | downlink delay median [min, max] (s) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        delays = []
        for way in ("uplink_delay", "downlink_delay"):
            d = row[way]
            delays.append(f"{d['median_s']:.3f} [{d['min_s']:.3f}, {d['max_s']:.3f}]" if d["count"] else "—")
        median = row["median_time_to_tolerance_s"]
        lines.append(
            f"| {row['round_trip_s']:g} | {'yes' if row['prediction'] else 'no'} | {row['reached']}/{row['runs']} | "
            f"{row['reached_fraction']:.2f} | {'—' if median is None else f'{median:.2f}'} | {row['halts']} | "
            f"{row['max_joint_rate_deg_s']:.2f} | {delays[0]} | {delays[1]} |"
        )
    longest = max(row["round_trip_s"] for row in rows)
    at_longest = {row["prediction"]: row for row in rows if row["round_trip_s"] == longest}
    said = [
        f"{'with' if prediction else 'without'} prediction {row['reached']} of {row['runs']} runs reached"
        for prediction, row in sorted(at_longest.items(), reverse=True)
    ]
    lines += ["", f"At {longest:g} s round trip: {'; '.join(said)}.", ""]
    lines += ["![fraction reached and time to tolerance against round trip](delay.png)", ""]
    if "model_error" in settings:
        lines += drift_table(settings["model_error"])
    return "\n".join(lines)


def drift_table(drift: dict) -> list[str]:
    lines = [
        "## The prediction's drift under model error",
        "",
        "`ff delay-trials --model-error` (`ff_teleop.prediction.model_error_drift`): the target's predicted "
        "present against the truth, both by Euler's equations from the same telemetry, when the predictor "
        f"is told a spin rate off by ±{100 * drift['spin_rate_error']:g} % or its target's principal moments "
        f"are each off by ±{100 * drift['inertia_error']:g} % (all eight sign combinations; both: all "
        "sixteen), the worst over the signs; the docking point's position error (mm) and the target's "
        "orientation error (deg), at the end of the downlink delay (half the round trip: the predicted "
        "present) and of the round trip (the forecast for when a command sent now arrives). Spin: the "
        f"demo's {drift['spin_rate_deg_s']:g} deg/s about the major axis; tumble: the same rate "
        f"{drift['tumble_tilt_deg']:g} deg off it, so that the target nutates.",
        "",
        "| round trip (s) | motion | horizon (s) | spin rate: mm | deg | inertia: mm | deg | both: mm | deg |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for row in drift["rows"]:
        horizon = f"{row['horizon_s']:g} ({row['horizon']})"
        lines.append(
            f"| {row['round_trip_s']:g} | {row['motion']} | {horizon} | "
            + " | ".join(
                f"{row[f'{case}_position_mm']:.2f} | {row[f'{case}_angle_deg']:.3f}"
                for case in ("spin_rate", "inertia", "both")
            )
            + " |"
        )
    return [*lines, ""]


def plot(rows: list[dict], path: pathlib.Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, (fraction, duration) = plt.subplots(1, 2, figsize=(10, 4))
    for prediction, style in ((True, "o-"), (False, "s--")):
        mine = [row for row in rows if row["prediction"] is prediction]
        label = "with prediction" if prediction else "without prediction"
        trips = [row["round_trip_s"] for row in mine]
        fraction.plot(trips, [row["reached_fraction"] for row in mine], style, label=label)
        timed = [row for row in mine if row["median_time_to_tolerance_s"] is not None]
        duration.plot(
            [row["round_trip_s"] for row in timed],
            [row["median_time_to_tolerance_s"] for row in timed],
            style,
            label=label,
        )
    fraction.set(xlabel="round trip (s)", ylabel="fraction of runs reached", ylim=(-0.05, 1.05))
    duration.set(xlabel="round trip (s)", ylabel="median time to tolerance (s), runs reached")
    for axes in (fraction, duration):
        axes.grid(True)
        axes.legend()
    figure.tight_layout()
    figure.savefig(path, dpi=100)


def main(argv: list[str]) -> int:
    *inputs, prefix = argv
    prefix = pathlib.Path(prefix)
    rows, settings = load(inputs)
    prefix.with_suffix(".json").write_text(json.dumps({**settings, "results": rows}, indent=2) + "\n")
    prefix.with_suffix(".md").write_text(markdown(rows, settings))
    plot(rows, prefix.with_suffix(".png"))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
