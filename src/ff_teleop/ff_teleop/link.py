"""A delayed, jittered, lossy link, without ROS: the delay line of ``ff link`` (the one-host ground–orbit
link of issue 20), and the summary of the delays it measured.

Each message entering a :class:`DelayLine` is lost with probability ``loss`` (independently: Bernoulli),
or else held for ``delay * (1 + u)``, u uniform on [-jitter, jitter] (independent per message, so
messages may overtake one another, as on a real jittered link when jitter exceeds their spacing), both
drawn from one seeded generator: a run is reproduced by its seed. The line only schedules; its caller
sends each message when :meth:`DelayLine.due` returns it.

    >>> line = DelayLine(delay=0.5, jitter=0.1, loss=0.0, seed=1)
    >>> release = line.push("a", now=10.0)
    >>> 10.45 <= release <= 10.55
    True
    >>> line.due(10.4), line.due(10.6)
    ([], ['a'])
"""

from __future__ import annotations

import dataclasses
import heapq
import itertools

import numpy as np

from ff_kinematics.parameters import check_fields, parameter

MAX_HELD = 1_000_000
"""Most messages a line holds at once (10 s of 100 kHz); past it a new message is dropped and counted,
so memory stays bounded whatever the senders do."""


@dataclasses.dataclass(frozen=True)
class LinkDirection:
    """One direction of the link (uplink: operator to robot; downlink: robot to operator)."""

    delay: float = parameter(
        0.0,
        "one-way delay (a geostationary relay about 0.3 s, ETS-VII's and ROTEX's link up to 3.5 s; at "
        "most 60 s)",
        unit="s",
        minimum=0.0,
        maximum=60.0,
    )
    jitter: float = parameter(
        0.0,
        "spread of the delay as a fraction of it: each message's delay is uniform on "
        "delay * [1 - jitter, 1 + jitter]",
        minimum=0.0,
        maximum=1.0,
    )
    loss: float = parameter(0.0, "probability that a message is lost", minimum=0.0, maximum=1.0)

    def __post_init__(self):
        check_fields(self)


class DelayLine:
    """Messages in, the same messages out after their drawn delays (or never: lost)."""

    def __init__(self, delay: float = 0.0, jitter: float = 0.0, loss: float = 0.0, seed: int | None = None):
        self.direction = LinkDirection(delay, jitter, loss)
        self._random = np.random.default_rng(seed)
        self._held: list[tuple[float, int, object]] = []  # (release, order, message): a heap
        self._order = itertools.count()
        self.received = self.lost = self.dropped = 0

    def draw(self) -> float | None:
        """The next message's delay (s), or None: it is lost."""
        direction = self.direction
        lost, spread = self._random.random(), self._random.uniform(-1.0, 1.0)
        if lost < direction.loss:
            return None
        return direction.delay * (1.0 + direction.jitter * spread)

    def push(self, message, now: float) -> float | None:
        """Take ``message`` at ``now`` (s); its release time, or None when it is lost (or dropped: the line
        holds :data:`MAX_HELD` already)."""
        self.received += 1
        delay = self.draw()
        if delay is None:
            self.lost += 1
            return None
        if len(self._held) >= MAX_HELD:
            self.dropped += 1
            return None
        release = now + delay
        heapq.heappush(self._held, (release, next(self._order), message))
        return release

    def due(self, now: float) -> list:
        """The messages whose release time is ``now`` or earlier, in release order; they leave the line."""
        out = []
        while self._held and self._held[0][0] <= now:
            out.append(heapq.heappop(self._held)[2])
        return out

    def next_release(self) -> float | None:
        """When the next held message is due (None: none held)."""
        return self._held[0][0] if self._held else None

    def __len__(self) -> int:
        return len(self._held)


def delay_summary(delays) -> dict:
    """Count, mean, median, 5th and 95th percentiles, min and max of measured delays (s), as reported
    next to a result.

    >>> delay_summary([0.1, 0.2, 0.3])["median_s"]
    0.2
    >>> delay_summary([])
    {'count': 0}
    """
    delays = np.asarray(delays, dtype=float)
    if delays.size == 0:
        return {"count": 0}
    p5, median, p95 = np.percentile(delays, [5, 50, 95])
    return {
        "count": int(delays.size),
        "mean_s": round(float(delays.mean()), 6),
        "median_s": round(float(median), 6),
        "p5_s": round(float(p5), 6),
        "p95_s": round(float(p95), 6),
        "min_s": round(float(delays.min()), 6),
        "max_s": round(float(delays.max()), 6),
    }
