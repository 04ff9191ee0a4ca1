"""`make bench`: run every bench/bench_*.py (each has ``run() -> list[dict]``) and print one table each.

Usage: python bench/run_all.py [--markdown PATH] [NAME ...]   (NAME = kinematics, kinematics_node, bag, teleop, ...)

With ``--markdown PATH`` (``make bench`` writes docs/benchmarks.md) each benchmark's measured table is also
written into PATH, as a section of its own between ``<!-- bench_NAME -->`` and ``<!-- /bench_NAME -->``
headed by when, on what and at what load it ran. The page is rewritten after each benchmark: a section of
a benchmark that ran is replaced, everything else on the page (the other benchmarks' sections, the prose
around them) is kept, and a benchmark without a section yet gets one at the end. So the page's numbers are
the ones the benchmarks printed, never typed by hand, and a run of a few benchmarks updates only theirs.
BLAS runs on one thread (unless OPENBLAS_NUM_THREADS is set), as in the nodes and the planner's workers.
"""

from __future__ import annotations

import argparse
import datetime
import importlib
import os
import pathlib
import re
import subprocess
import sys
import time

from ff_kinematics.fast_linalg import single_threaded_blas

HERE = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))


def format_table(rows: list[dict]) -> str:
    if not rows:
        return "(no rows)"
    columns = _columns(rows)
    cells = [[_cell(row.get(column, "")) for column in columns] for row in rows]
    widths = [max(len(column), *(len(line[i]) for line in cells)) for i, column in enumerate(columns)]
    lines = [" | ".join(column.ljust(width) for column, width in zip(columns, widths, strict=True))]
    lines.append("-|-".join("-" * width for width in widths))
    lines += [
        " | ".join(cell.ljust(width) for cell, width in zip(line, widths, strict=True)) for line in cells
    ]
    return "\n".join(lines)


def markdown_table(rows: list[dict]) -> str:
    """The rows as a Markdown table: every key of any row a column, in first-seen order; ``|`` and ``*``
    escaped (a cell is one table cell, and J* no emphasis)."""
    if not rows:
        return "(no rows)"
    columns = _columns(rows)

    def line(cells) -> str:
        escaped = (_cell(cell).replace("|", "\\|").replace("*", "\\*").replace("\n", " ") for cell in cells)
        return "| " + " | ".join(escaped) + " |"

    return "\n".join(
        [line(columns), "|" + "---|" * len(columns)] + [line(row.get(c, "") for c in columns) for row in rows]
    )


def _columns(rows: list[dict]) -> list[str]:
    return list(dict.fromkeys(key for row in rows for key in row))


def _cell(value) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def machine() -> str:
    """What the numbers were measured on: CPU model and count, and the commit."""
    model = "unknown CPU"
    try:
        for line in pathlib.Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        commit = subprocess.run(
            ["git", "-C", str(HERE), "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        commit = "unknown"
    return f"{os.cpu_count()} × {model}, commit {commit}"


def markdown_section(name: str, rows: list[dict], seconds: float, loads: tuple[float, float], on: str) -> str:
    """One benchmark's section of the page, between its markers."""
    when = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    return (
        f"<!-- {name} -->\n### {name}\n\n"
        f"Measured {when} on {on}, in {seconds:.1f} s, 1-minute load average {loads[0]:.1f} at the start and "
        f"{loads[1]:.1f} at the end.\n\n{markdown_table(rows)}\n<!-- /{name} -->"
    )


def with_section(page: str, name: str, section: str) -> str:
    """``page`` with benchmark ``name``'s section replaced by ``section`` (appended if it has none)."""
    pattern = re.compile(rf"<!-- {re.escape(name)} -->.*?<!-- /{re.escape(name)} -->", re.DOTALL)
    if pattern.search(page):
        return pattern.sub(lambda _: section, page, count=1)
    return page.rstrip("\n") + "\n\n" + section + "\n"


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("names", nargs="*", metavar="NAME", help="benchmarks to run (default: all)")
    parser.add_argument(
        "--markdown", type=pathlib.Path, metavar="PATH", help="write the tables into PATH too"
    )
    args = parser.parse_args(argv)
    modules = sorted(path.stem for path in HERE.glob("bench_*.py"))
    unknown = sorted(set(args.names) - {m.removeprefix("bench_") for m in modules})
    if unknown:
        parser.error(
            f"no benchmark {', '.join(unknown)}; there are {[m.removeprefix('bench_') for m in modules]}"
        )
    selected = [m for m in modules if not args.names or m.removeprefix("bench_") in args.names]
    # BLAS on one thread, as in the suite's nodes and planner workers: threaded, OpenBLAS's LAPACK waits for
    # its threads on the 6x6 problems (the tracking step took 5.4-6.3 ms against 0.9 ms single-threaded on
    # a machine at load 12), and the figures would measure the machine's load more than the code.
    single_threaded_blas()
    on = machine()
    for module_name in selected:
        load_before = os.getloadavg()[0]
        start = time.perf_counter()
        rows = importlib.import_module(module_name).run()
        seconds = time.perf_counter() - start
        print(f"\n## {module_name} ({seconds:.1f} s)\n")
        print(format_table(rows), flush=True)
        if args.markdown:
            page = args.markdown.read_text() if args.markdown.exists() else "# Benchmarks\n"
            section = markdown_section(module_name, rows, seconds, (load_before, os.getloadavg()[0]), on)
            args.markdown.write_text(with_section(page, module_name, section))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
