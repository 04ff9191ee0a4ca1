"""How old an operator's command is: by its arrival and, when it is stamped, by its stamp.

Across a link that fails, arrival alone is not enough. A reliable DDS writer resends its history when
a partition heals, and a process that was frozen takes its queued messages on waking: such a command
*arrives* now but was *sent* seconds ago. Its stamp says so. A command is therefore as old as the
larger of the time since it arrived and the time since it was stamped, the stamp moved onto this
node's clock by ``clock_offset`` (this host's clock minus the operator host's, e.g. as chrony or PTP
reports it; 0 when the clocks are synchronised or both are one host).

A stamp further in the future than the timeout is as untrustworthy as an old one (the offset is wrong,
or the sender's clock jumped): such a command is stale too, for otherwise a resent command could pass
for fresh. A zero stamp is a sender that did not stamp: stale, with a reason saying so.

Over a link with a known one-way delay (``expected_delay``, ff_teleop's ``expected_link_delay``: a
ground–orbit link of 0.3 to 3.5 s) a command is *meant* to be that old: by its stamp it stays fresh while
within ``expected_delay + timeout``; the other rules are unchanged (by arrival within ``timeout``, not
further in the future than ``timeout``). And it takes effect when it is due (:func:`due_at`): at its stamp
plus the expected delay, so that the arm replays the operator's timing shifted by a constant delay and
each command drives it for the interval it was sent for, not for the time between two arrivals.

    >>> staleness(now=10.0, arrival=9.95, stamp=9.94, timeout=0.1)
    CommandAge(age=0.06, reason='')
    >>> staleness(now=10.0, arrival=9.99, stamp=6.0, timeout=0.1).reason   # resent after a partition
    'command stamped 4.000 s ago (arrived 0.010 s ago; command_clock_offset 0 s)'
    >>> staleness(now=10.0, arrival=9.99, stamp=9.4, timeout=0.1, expected_delay=0.6)   # a 0.6 s link
    CommandAge(age=0.01, reason='')
"""

from __future__ import annotations

from typing import NamedTuple


class CommandAge(NamedTuple):
    age: float  # s: the larger of the time since arrival and the time since the stamp less the expected
    # link delay: the age the timeout is held against (inf: none)
    reason: str  # "" while fresh, else why the command is stale


def staleness(
    now: float,
    arrival: float | None,
    stamp: float | None,
    timeout: float,
    clock_offset: float = 0.0,
    expected_delay: float = 0.0,
) -> CommandAge:
    """Age of a command received at ``arrival`` and stamped ``stamp`` (None: unstamped), all in s.

    ``now`` and ``arrival`` are on this node's clock, ``stamp`` on the sender's; ``clock_offset`` is
    added to the stamp to bring it onto this node's clock. Stale when older than ``timeout`` by its
    arrival, older than ``expected_delay + timeout`` by its stamp, or stamped more than ``timeout`` in
    the future.
    """
    if arrival is None:
        return CommandAge(float("inf"), "no command received")
    since_arrival = round(now - arrival, 9)
    if stamp is None:
        reason = f"no command for {since_arrival:.3f} s" if since_arrival > timeout else ""
        return CommandAge(since_arrival, reason)
    if stamp == 0.0:
        return CommandAge(float("inf"), "command has a zero stamp: stamp it with the sender's clock")
    since_stamp = round(now - (stamp + clock_offset), 9)
    age = max(since_arrival, round(since_stamp - expected_delay, 9))
    if since_arrival > timeout:  # the commands stopped coming: the plain reason
        reason = f"no command for {since_arrival:.3f} s"
    elif since_stamp > expected_delay + timeout:
        link = f"; expected_link_delay {expected_delay:g} s" if expected_delay else ""
        reason = (
            f"command stamped {since_stamp:.3f} s ago (arrived {since_arrival:.3f} s ago; "
            f"command_clock_offset {clock_offset:g} s{link})"
        )
    elif since_stamp < -timeout:
        reason = f"command stamped {-since_stamp:.3f} s in the future: check command_clock_offset ({clock_offset:g} s)"
    else:
        reason = ""
    return CommandAge(age, reason)


def due_at(
    arrival: float,
    stamp: float | None,
    timeout: float,
    clock_offset: float = 0.0,
    expected_delay: float = 0.0,
) -> float:
    """When a command received at ``arrival`` and stamped ``stamp`` takes effect (this node's clock, s).

    At its stamp (on this clock) plus ``expected_delay``: the link's jitter below the expected delay is
    taken out, and the commands drive the arm for the intervals between their stamps, the operator's
    timing; one that arrives later than that (the link slower than expected) takes effect on arrival, for
    what is left of its interval (it goes stale ``expected_delay + timeout`` after its stamp). Never held
    longer than ``expected_delay`` after it arrived; an unstamped command, a zero stamp, and one stamped
    more than ``timeout`` in the future (to be judged stale at once) take effect on arrival. With
    ``expected_delay`` 0 every command takes effect on arrival.

    >>> due_at(arrival=10.3, stamp=10.0, timeout=0.1, expected_delay=0.6)   # 0.3 s early: held 0.3 s
    10.6
    >>> due_at(arrival=10.8, stamp=10.0, timeout=0.1, expected_delay=0.6)   # 0.2 s late: at once
    10.8
    >>> due_at(arrival=10.0, stamp=10.05, timeout=0.1, expected_delay=0.0)  # no delay expected: at once
    10.0
    """
    if stamp is None or stamp == 0.0 or stamp + clock_offset - arrival > timeout:
        return arrival
    return round(max(arrival, min(stamp + clock_offset, arrival) + expected_delay), 9)


def went_stale_at(now: float, previous_tick: float | None, age: float, timeout: float) -> float:
    """When a command that is ``age`` old at ``now`` went stale: ``timeout`` after it was last fresh,
    but not before the previous cycle (a node that was not running cannot have ramped meanwhile).

    Anchoring the stop ramp there, not at the cycle that noticed, makes the stop end within
    ``timeout + stop_time + one cycle`` of the command's arrival instead of a cycle later.

    >>> went_stale_at(now=1.0, previous_tick=0.99, age=0.105, timeout=0.1)
    0.995
    >>> went_stale_at(now=1.0, previous_tick=0.99, age=4.0, timeout=0.1)   # stale long ago: not before 0.99
    0.99
    """
    became_stale = now - (age - timeout)
    return round(became_stale if previous_tick is None else max(became_stale, previous_tick), 9)
