"""The packet delayer's jitter (faults.nfqueue, issue 20's packet-level link) keeps the link a FIFO and
within its spread: sampled 20000 times over five of its draws' periods (at least a minute), a later
packet is always released later, and every delay lies in delay * [1 - jitter, 1 + jitter] — for the
delays of `make faults`, ff link's largest, and the widest jitter.
ROS-free, no root: the holder's schedule only (the kernel side is measured by `make faults`' datagrams)."""

import numpy as np
import pytest

from faults.nfqueue import FifoJitter, knot_period
from ff_teleop.link import LinkDirection


@pytest.mark.parametrize("delay", [0.05, 0.3, 3.5, 60.0])
@pytest.mark.parametrize("jitter", [0.0, 0.1, 0.5, 1.0])
def test_the_jittered_link_is_a_fifo_within_its_spread(delay, jitter):
    schedule = FifoJitter(LinkDirection(delay, jitter, 0.0), seed=7, start=100.0)
    arrivals = 100.0 + np.linspace(0.0, max(60.0, 5 * knot_period(delay, jitter)), 20000)
    delays = np.array([schedule.delay(t) for t in arrivals])
    assert np.all(np.diff(arrivals + delays) > 0.0)  # FIFO: no packet overtakes the one before it
    assert delays.min() >= delay * (1 - jitter) - 1e-12 and delays.max() <= delay * (1 + jitter) + 1e-12
    if jitter:  # and it does vary: over five draws it spans more than half its spread
        assert np.ptp(delays) > delay * jitter


def test_the_same_seed_draws_the_same_delays():
    direction = LinkDirection(3.5, 0.1, 0.0)
    one, two = FifoJitter(direction, 3, 0.0), FifoJitter(direction, 3, 0.0)
    assert [one.delay(t) for t in range(20)] == [two.delay(t) for t in range(20)]
