"""What "tracked" means, for a prediction and for a run alike: one definition of the tracked arc and of
why tracking stopped (docs/planner.md, "Tracked arc: one definition").

Tracking begins at the first sample: the instant the tracking step and the target's motion start together,
the end-effector on the docking point (the planner's t = 0; in a run, the instant ff_sim sets the target
turning once ff_teleop tracks). It ends at the first instant a constraint of the paper's Figure 3 is
exceeded — a joint past its limit, a joint rate past its limit (the resolver has to scale the rates, so the
end-effector falls behind the docking point), the chaser-target distance below its minimum, the
manipulability below its minimum — or the resolver refuses the state (halted at a singularity, an input it
cannot use). Each constraint is a margin g >= 0 inside (:data:`CONSTRAINTS` order); the crossing g = 0 is
interpolated linearly between the last sample inside and the first outside. The tracked arc is the angle
the target turned through from the start to that instant (the docking point's arc on its circle), linear
between samples. A sequence that ends inside did not stop: its arc is the one turned until its last sample.

The planner's :class:`~ff_planner.cost.TrackingCost` (hence the envelope, which runs it) calls
:func:`crossing` at every step of its simulation and stops there; the demo calls :func:`tracked_span` over a
recorded run's statuses. A prediction and a run are so compared on the same terms.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from collections.abc import Sequence

import numpy as np


class StopReason(enum.Enum):
    """Why tracking ended (the constraint that was exceeded first, or the arc cap)."""

    JOINT_LIMIT = "joint_limit"
    JOINT_RATE = "joint_rate"
    DISTANCE = "distance"
    MANIPULABILITY = "manipulability"
    ARC_CAP = "arc_cap"
    RESOLVER = "resolver"
    """The resolver refused the state (e.g. the pure pseudo-inverse (2) does not exist there)."""


CONSTRAINTS = (StopReason.JOINT_LIMIT, StopReason.JOINT_RATE, StopReason.DISTANCE, StopReason.MANIPULABILITY)
"""Order of the entries of a margin vector: rad to the nearest joint limit, 1 - rate/limit of the fastest
joint, m of chaser-target distance above its minimum, manipulability above its minimum."""


def zero_fraction(before: float, after: float) -> float:
    """Where in [0, 1] a margin going linearly from ``before`` >= 0 to ``after`` < 0 crosses zero.

    An unknown ``before`` (inf: inside by an amount not measured) puts the crossing at the end of the step.

    >>> zero_fraction(0.25, -0.25)
    0.5
    >>> zero_fraction(math.inf, -0.1)
    1.0
    """
    return before / (before - after) if math.isfinite(before) else 1.0


def crossing(previous: Sequence[float] | None, margins: Sequence[float]) -> tuple[float, int] | None:
    """The first constraint exceeded in the step from the margins ``previous`` to ``margins``: (fraction of
    the step in [0, 1] at which it crosses zero, its index in :data:`CONSTRAINTS`), or None while every margin
    is >= 0. At the first sample (``previous`` None) a violation is at fraction 0: the most violated one.

    >>> crossing([0.2, 0.1, 1.0, 0.5], [0.1, -0.1, 0.9, 0.5])  # the rate margin halfway through the step
    (0.5, 1)
    >>> crossing(None, [0.2, 0.1, -0.3, -0.01])
    (0.0, 2)
    >>> crossing([0.2, 0.1, 1.0, 0.5], [0.1, 0.05, 0.9, 0.5]) is None
    True
    """
    violated = [i for i, margin in enumerate(margins) if margin < 0.0]
    if not violated:
        return None
    if previous is None:
        return 0.0, min(violated, key=lambda i: margins[i])
    return min((zero_fraction(previous[i], margins[i]), i) for i in violated)


@dataclasses.dataclass(frozen=True)
class TrackedSpan:
    """How far a sequence of samples tracked: its window and why it ended."""

    start_time: float
    """s, the first sample's time: tracking and the target's motion begin."""
    stop_time: float
    """s, the constraint's crossing (interpolated), the refused sample, or the last sample."""
    arc_deg: float
    """The angle (deg) the target turned through from ``start_time`` to ``stop_time``."""
    stop_reason: StopReason | None
    """The constraint exceeded first, RESOLVER for a refused state; None: the sequence ended inside."""
    end: int
    """Index of the first sample after the window (the samples ``[0, end)`` are inside it)."""

    @property
    def duration(self) -> float:
        """s tracked."""
        return self.stop_time - self.start_time


def tracked_span(time, turned, margins, refused=None) -> TrackedSpan:
    """The tracked span of samples at ``time`` (K,) s, increasing: ``turned`` (K,) rad the target's
    accumulated rotation, ``margins`` (K, 4) in :data:`CONSTRAINTS` order (inf: inside, not measured),
    ``refused`` (K,) bool the samples whose state the resolver refused.

    >>> t = np.arange(5.0)
    >>> rate = np.array([0.5, 0.4, 0.2, -0.2, -0.5])  # 1 - rate/limit, crossing at t = 2.5
    >>> margins = np.column_stack([np.ones(5), rate, np.ones(5), np.ones(5)])
    >>> span = tracked_span(t, np.radians(4.0) * t, margins)
    >>> span.stop_reason.value, span.stop_time, round(span.arc_deg, 6), span.end
    ('joint_rate', 2.5, 10.0, 3)
    >>> tracked_span(t, np.radians(4.0) * t, np.ones((5, 4))).stop_reason is None
    True
    """
    time, turned = np.asarray(time, dtype=float), np.asarray(turned, dtype=float)
    margins = np.asarray(margins, dtype=float)
    if time.size == 0 or margins.shape != (time.size, len(CONSTRAINTS)) or turned.shape != time.shape:
        raise ValueError(
            f"need K > 0 samples: time (K,), turned (K,), margins (K, {len(CONSTRAINTS)}); got "
            f"{time.shape}, {turned.shape}, {margins.shape}"
        )
    refused = np.zeros(time.size, dtype=bool) if refused is None else np.asarray(refused, dtype=bool)
    stop, reason, end = float(time[-1]), None, time.size
    previous = None
    for k, row in enumerate(margins.tolist()):
        if refused[k]:
            stop, reason, end = float(time[k]), StopReason.RESOLVER, k
            break
        hit = crossing(previous, row)
        if hit is not None:
            fraction, i = hit
            before = time[k - 1] if k else time[k]
            stop, reason, end = float(before + fraction * (time[k] - before)), CONSTRAINTS[i], k
            break
        previous = row
    arc = math.degrees(float(np.interp(stop, time, turned)) - float(turned[0]))
    return TrackedSpan(float(time[0]), stop, arc, reason, max(end, 1))
