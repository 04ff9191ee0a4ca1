"""The progress bar the planner's command-line tools draw on stderr (``ff optimize``, ``ff envelope``).

>>> progress_line(1, 3, "1/3 starts")
'\\r[##########....................] 1/3 starts'
"""

from __future__ import annotations

import sys

WIDTH = 30
"""Characters of the bar."""


def progress_line(done: int, total: int, text: str) -> str:
    """``\\r[#####.....] text``: ``done`` of ``total`` as a bar, then ``text``, redrawn in place."""
    filled = done * WIDTH // max(1, total)
    return f"\r[{'#' * filled}{'.' * (WIDTH - filled)}] {text}"


def show_progress(done: int, total: int, text: str) -> None:
    """:func:`progress_line` on stderr."""
    sys.stderr.write(progress_line(done, total, text))
    sys.stderr.flush()
