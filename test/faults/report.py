"""docs/faults.md: the table (fault, bound, worst measured, messages lost), the figures, and the soak.

`make faults` writes ``docs/faults.json`` and the fault figures, `make soak` writes ``docs/soak.json``
and its figure; either then rewrites docs/faults.md from both files, so each keeps the other's numbers.
"""

from __future__ import annotations

import json
import math
import pathlib

import numpy as np

from faults import measure as m

BEFORE_FIX = "537c62c"  # main before issue 13's fix


def summary(finding: m.Finding) -> dict:
    """The finding without its time series: what docs/faults.json keeps."""
    kept = {
        k: v
        for k, v in finding.values.items()
        if k not in ("series", "events") and not isinstance(v, np.ndarray)
    }
    return {
        "fault": finding.fault,
        "bound": finding.bound,
        "measured": finding.measured,
        "lost": finding.lost,
        "holds": bool(finding.holds),
        "numbers": json.loads(json.dumps(kept, default=float)),
    }


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def figure_partitions(findings, path: pathlib.Path) -> bool:
    rows = [
        f
        for f in findings
        if f.fault.startswith(("partition", "operator station stops", "partition 3 s"))
        and "series" in f.values
    ]
    if not rows:
        return False
    plt = _plt()
    figure, axes = plt.subplots(len(rows), 1, figsize=(11, 2.4 * len(rows)), squeeze=False)
    for axis, finding in zip(axes[:, 0], rows, strict=True):
        series, events = finding.values["series"], finding.values["events"]
        t0 = events.get("cut")
        t = (series["cmd_t"] - t0) * m.NS
        axis.plot(t, np.degrees(series["cmd_max"]), label="largest joint command (deg/s)")
        for key, style in (("twist_rel", "|"), ("twist_be", "+")):
            received, stamps = series[key]
            if len(received):
                age = (received - stamps) * m.NS
                axis.plot((received - t0) * m.NS, np.minimum(age, 6.0), style, markersize=4,
                          label=f"twist arrivals at a {'reliable' if key == 'twist_rel' else 'best-effort'} reader: age (s)")  # fmt: skip
        for name, when in events.items():
            axis.axvline((when - t0) * m.NS, color="k", linestyle=":", linewidth=0.8)
            axis.text((when - t0) * m.NS, axis.get_ylim()[1] * 0.9, f" {name}", fontsize=7)
        if "last arrival" in events:
            bound = (events.get("in effect", events["last arrival"]) - t0) * m.NS + m.STOP_BOUND
            axis.axvline(bound, color="r", linestyle="--", linewidth=0.8)
        axis.set_title(finding.fault, fontsize=9)
        axis.grid(True, alpha=0.3)
        axis.set_ylabel("deg/s | s")
    axes[0, 0].legend(fontsize=7, loc="upper right")
    axes[-1, 0].set_xlabel("s from the cut (red dashed: the stop bound after the last twist took effect)")
    figure.tight_layout()
    figure.savefig(path, dpi=90)
    plt.close(figure)
    return True


def figure_loss(findings, path: pathlib.Path) -> bool:
    rows = [f for f in findings if f.fault.startswith("loss") and "error" in f.values]
    if not rows:
        return False
    plt = _plt()
    figure, (left, right) = plt.subplots(1, 2, figsize=(12, 4))
    for finding in rows:
        left.plot(
            finding.values["error_t"],
            1e3 * finding.values["error"],
            label=finding.fault.replace(" of packets (both ways)", ""),
        )
    left.set_xlabel("s since the operator started")
    left.set_ylabel("ee position off the no-loss run (mm)")
    left.grid(True, alpha=0.3)
    left.legend(fontsize=8)
    labels = [f.fault.replace(" of packets (both ways)", "") for f in rows]
    x = np.arange(len(rows))
    bars = [
        ("ff_teleop cycles halted", [100 * f.values["stale_fraction"] for f in rows]),
        (
            "twist: reliable reader",
            [
                100 * f.values["twist_readers"]["twist_rel"]["stale_fraction"]
                if "reliable" in f.fault
                else np.nan
                for f in rows
            ],
        ),
        (
            "twist: best-effort reader",
            [100 * f.values["twist_readers"]["twist_be"]["stale_fraction"] for f in rows],
        ),
        ("view: reliable reader", [100 * f.values["views"]["js_rel"]["stale_fraction"] for f in rows]),
        ("view: best-effort reader", [100 * f.values["views"]["js_be"]["stale_fraction"] for f in rows]),
    ]
    width = 0.16
    for i, (label, values) in enumerate(bars):
        right.bar(x + (i - 2) * width, values, width, label=label)
    right.set_xticks(x, labels)
    right.set_ylabel("% of the time older than the timeout (0.1 s)")
    right.legend(fontsize=7)
    right.grid(True, axis="y", alpha=0.3)
    figure.tight_layout()
    figure.savefig(path, dpi=90)
    plt.close(figure)
    return True


def figure_delay(findings, path: pathlib.Path) -> bool:
    rows = [f for f in findings if f.fault.startswith("delay") and "latency" in f.values]
    if not rows:
        return False
    plt = _plt()
    figure, axis = plt.subplots(figsize=(8, 3.2))
    for finding in rows:
        axis.hist(1e3 * finding.values["latency"], bins=60, alpha=0.6, label=finding.fault)
    axis.axvline(
        1e3 * m.INCOMING_COMMAND_TIMEOUT, color="r", linestyle="--", label="incoming_command_timeout"
    )
    axis.set_xlabel("twist latency, stamp to arrival on the robot host (ms)")
    axis.set_ylabel("twists")
    axis.legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=90)
    plt.close(figure)
    return True


def _table(rows: list[dict], before: dict[str, dict] | None = None) -> list[str]:
    head = "| fault | bound | worst measured | messages lost | holds | load |"
    lines = [head, "| --- | --- | --- | --- | --- | --- |"]
    for row in rows:
        measured = row["measured"]
        if before and row["fault"] in before:
            measured += f" — **before the fix ({BEFORE_FIX}):** {before[row['fault']]['measured']}"
        lines.append(
            f"| {row['fault']} | {row['bound']} | {measured} | {row['lost']} | {'yes' if row['holds'] else '**NO**'} "
            f"| {row['numbers'].get('load', float('nan')):.1f} |"
        )
    return lines


def kept_rows(rows: list[dict], sessions) -> list[dict]:
    """The rows of ``faults.json`` a run of ``sessions`` keeps: those of the sessions it does not run. A
    row without a session is from before rows had one, so of a session other than ``delayed``."""
    ran = set(sessions)
    if ran - {"delayed"}:
        return [row for row in rows if row["numbers"].get("session") not in (*ran, None)]
    return [row for row in rows if row["numbers"].get("session") not in ran]


def write(target: pathlib.Path, findings, context: dict, sessions=None) -> None:
    """Save this run's findings and figures next to ``target``, then rewrite ``target``. A run of some
    ``sessions`` only keeps the rows of the others from the ``faults.json`` there (a row without a session
    is from before rows had one: of a session other than ``delayed``), and its figures, which it leaves."""
    docs = target.parent
    docs.mkdir(parents=True, exist_ok=True)
    previous = json.loads((docs / "faults.json").read_text()) if (docs / "faults.json").exists() else None
    kept = [] if previous is None or sessions is None else kept_rows(previous["findings"], sessions)
    if kept:
        figures = dict.fromkeys(previous.get("figures", []), True)
        context = {**context, "kept": {"rows": len(kept), "date": previous["context"].get("date")}}
    else:
        figures = {
            "faults_partitions.png": figure_partitions(findings, docs / "faults_partitions.png"),
            "faults_loss.png": figure_loss(findings, docs / "faults_loss.png"),
            "faults_delay.png": figure_delay(findings, docs / "faults_delay.png"),
        }
    data = {
        "context": context,
        "findings": kept + [summary(f) for f in findings],
        "figures": [k for k, v in figures.items() if v],
    }
    (docs / "faults.json").write_text(json.dumps(data, indent=1, default=float))
    render(docs)


def render(docs: pathlib.Path) -> None:
    """docs/faults.md from docs/faults.json, docs/faults_before_fix.json and docs/soak.json (those present)."""
    faults = json.loads((docs / "faults.json").read_text()) if (docs / "faults.json").exists() else None
    before_file = docs / "faults_before_fix.json"
    before = (
        {row["fault"]: row for row in json.loads(before_file.read_text())["findings"]}
        if before_file.exists()
        else None
    )
    soak = json.loads((docs / "soak.json").read_text()) if (docs / "soak.json").exists() else None
    template = (pathlib.Path(__file__).parent / "faults_template.md").read_text()
    table = "\n".join(_table(faults["findings"], before)) if faults else "(`make faults` has not run yet)"
    context = faults["context"] if faults else {}
    figures = "\n\n".join(f"![{name}]({name})" for name in (faults or {}).get("figures", []))
    text = template.format(
        table=table,
        run=(
            f"{context.get('date')}: {len(faults['findings'])} faults in {context.get('elapsed', 0) / 60:.1f} min, "
            f"load average {', '.join(f'{v:.1f}' for v in context.get('load', []))} (2 cores, shared with other work)"
            + (
                f"; {context['kept']['rows']} of them kept from the run of {context['kept']['date']}"
                if "kept" in context
                else ""
            )
        )
        if faults
        else "",
        figures=figures,
        soak=soak_section(soak),
        qos=qos_section(faults["findings"]) if faults else "(`make faults` has not run yet)",
    )
    (docs / "faults.md").write_text(text)


def qos_section(findings: list[dict]) -> str:
    """Under each loss level: how often the newest twist (robot host) and the newest joint state (operator
    host) were older than the timeout, for a reliable and a best-effort reader of the same run."""
    rows = [f for f in findings if f["fault"].startswith("loss")]
    resend = [
        f for f in findings if "stops publishing" in f["fault"] and f["fault"].endswith(", stamped twists")
    ]
    lines = [
        "Measured in the same runs: the same writer read by a reliable (depth 10) and a best-effort (depth 1)",
        "reader. The station's writer is best effort except in the run marked so; a reliable reader matches",
        "no best-effort writer (n/a). The view's writer (ff_sim) is reliable.",
        "",
        "| run | ff_teleop cycles halted | newest twist > 0.1 s old: reliable reader | best-effort reader "
        "| newest joint state > 0.1 s old on the operator host: reliable reader | best-effort reader "
        "| worst view age: reliable | best effort |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for f in rows:
        n = f["numbers"]
        views, twists = n["views"], n["twist_readers"]
        reliable = (
            f"{100 * twists['twist_rel']['stale_fraction']:.2f} %" if "reliable" in f["fault"] else "n/a"
        )
        lines.append(
            f"| {f['fault'].removeprefix('loss ').replace(' of packets (both ways)', '')} "
            f"| {100 * n['stale_fraction']:.2f} % | {reliable} | {100 * twists['twist_be']['stale_fraction']:.2f} % "
            f"| {100 * views['js_rel']['stale_fraction']:.2f} % | {100 * views['js_be']['stale_fraction']:.2f} % "
            f"| {1e3 * views['js_rel']['max_age']:.0f} ms | {1e3 * views['js_be']['max_age']:.0f} ms |"
        )
    for f in resend:
        r = f["numbers"]["resent"]
        lines += ["", f"After a 3 s partition with a reliable station writer that stopped during it: "
                  f"{len(r['twist_rel'])} twists resent to a reliable reader, {len(r['twist_be'])} to a "
                  "best-effort reader."]  # fmt: skip
    return "\n".join(lines)


def soak_section(soak: dict | None) -> str:
    if not soak:
        return "(`make soak` has not run yet)"
    lines = [
        f"{soak['date']}: {soak['duration'] / 60:.1f} min of the approach with the scripted operator station, "
        f"faults every {soak['fault_period']:g} s ({', '.join(soak['faults'])}); load average "
        f"{', '.join(f'{v:.1f}' for v in soak['load'])}.",
        "",
        "| node | RSS at start (MiB) | RSS at end (MiB) | RSS slope (MiB/h) | CPU (% of one core) |",
        "| --- | --- | --- | --- | --- |",
    ]
    for name, row in soak["processes"].items():
        lines.append(
            f"| {name} | {row['rss_start']:.1f} | {row['rss_end']:.1f} | {row['rss_slope']:+.2f} | {row['cpu']:.1f} |"
        )
    lines += [
        "",
        "| measure | value |",
        "| --- | --- |",
    ]
    lines += [f"| {k} | {v} |" for k, v in soak["measures"].items()]
    lines += ["", "![soak](soak.png)"]
    return "\n".join(lines)


def fmt(value: float, unit: str = "") -> str:
    return f"{value:.3g}{unit}" if math.isfinite(value) else "inf"
