"""The `ff` command: one entry point for the suite's tools (PyPI has no ros2cli).

Each subcommand lives in its own module, which exposes ``register(subparsers)`` adding its
parser and setting ``func`` (called with the parsed arguments, returning an exit code).
Modules are imported lazily so that ``ff --help`` stays fast and a tool's heavy
dependencies (Pinocchio, matplotlib) load only when that tool runs.
"""

import argparse
import contextlib
import importlib
import os
import sys

# (subcommand, module that registers it); order is the order of `ff --help`.
SUBCOMMAND_MODULES = (
    ("launch", "ff_bringup.launch"),
    ("record", "ff_bag.cli"),
    ("play", "ff_bag.cli"),
    ("bag", "ff_bag.cli"),
    ("optimize", "ff_planner.nodes.optimize_cli"),
    ("envelope", "ff_planner.envelope_cli"),
    ("regions", "ff_kinematics.singular_regions.cli"),
    ("params", "ff_bringup.parameters_cli"),
    ("console", "ff_console.cli"),
    ("link", "ff_bringup.link"),
    ("delay-trials", "ff_bringup.delay_trials"),
    ("capture", "ff_bringup.capture"),
)


def build_parser(argv: list[str]) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ff", description="Tools of the ff free-floating tele-operation suite."
    )
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    wanted = argv[0] if argv and not argv[0].startswith("-") else None
    registered = set()
    for name, module_name in SUBCOMMAND_MODULES:
        if module_name in registered or (wanted is not None and wanted != name):
            continue
        importlib.import_module(module_name).register(subparsers)
        registered.add(module_name)
    if wanted is not None and not registered:
        parser.error(f"unknown command {wanted!r}; known: {', '.join(n for n, _ in SUBCOMMAND_MODULES)}")
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    args = build_parser(argv).parse_args(argv)
    with quiet_when_output_closed():
        return int(args.func(args) or 0)


@contextlib.contextmanager
def quiet_when_output_closed():
    """``ff ... | head``: when the reader closes the pipe, stop quietly (exit 0), as a Unix tool does,
    instead of a BrokenPipeError traceback (the recipe of the Python docs: the interpreter's own final
    flush must not hit the closed pipe again)."""
    try:
        yield
        sys.stdout.flush()
    except BrokenPipeError:
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        raise SystemExit(0) from None


if __name__ == "__main__":
    sys.exit(main())
