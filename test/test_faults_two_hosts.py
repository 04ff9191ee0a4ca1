"""Operator and robot on two hosts (network namespaces, a veth pair, faults by nftables): the short versions
of issue 13's faults, each against its bound. `make faults` runs all of them and writes docs/faults.md.

Root is needed for namespaces and nftables (CI runs as root); without it these tests are skipped with
that reason, and `make faults` fails saying so. The bounds come from ff_teleop's and ff_sim's parameters
(faults.measure); the times are the probes' own observations (rmw receive and source timestamps).
"""

import os
import signal
import subprocess
import sys
import time

import pytest

pytestmark = pytest.mark.skipif(
    os.geteuid() != 0, reason="two-host fault tests need root (network namespaces, nftables); CI runs as root"
)

from faults import measure as m  # noqa: E402
from faults import scenarios as sc  # noqa: E402
from faults import soak  # noqa: E402
from faults.hosts import TwoHosts, creator, namespaces, ours  # noqa: E402
from faults.suite import TwoHostSuite, probes, recorders, robot_nodes, start_sequences  # noqa: E402
from ff_teleop.link import LinkDirection  # noqa: E402

# The delayed link of the short version: ETS-VII's one-way delay up, a geostationary relay's down,
# jittered and lossy as `make faults`' delayed session.
LONG_UPLINK, DOWNLINK = LinkDirection(3.5, 0.1, 0.01), LinkDirection(0.25, 0.1, 0.01)


@pytest.fixture(scope="module")
def two_hosts(tmp_path_factory):
    work = tmp_path_factory.mktemp("faults")
    with TwoHostSuite(work, [*recorders(work), *robot_nodes(), *probes()]) as suite:
        start_sequences(suite)
        suite["probe_operator"].wait_for_line(r"twist_subscribers [1-9]", timeout=60.0)
        suite["probe_robot"].wait_for_observation("status", 10, timeout=60.0)
        suite["probe_robot"].wait_for_observation("js", 10, timeout=60.0)
        yield suite
    assert suite.hosts.leftovers() == []


def test_a_partition_stops_the_arm_and_nothing_sent_before_it_moves_it_after(two_hosts):
    """The operator commands, the link is cut for 2 s: the joint commands reach zero within
    incoming_command_timeout + stop_time + one cycle of the last twist that arrived; then fresh
    twists move the arm again."""
    (finding,) = sc.partition_while_commanding(two_hosts, 2.0)
    values = finding.values
    assert values["stopped"] and values["stop_latency"] <= m.STOP_BOUND, finding.measured
    assert values["late_moving"] == 0, finding.measured
    assert "no command" in values["stale_reason"] or "stamped" in values["stale_reason"]
    assert values["resume_latency"] < 1.0, finding.measured


def test_twists_resent_after_a_partition_never_move_the_arm(two_hosts):
    """The defect of issue 13: a station that stops publishing during a 3 s partition, its last twists
    non-zero, its reliable writer alive: on healing the writer resends them; none may drive the arm.
    (On main before the fix: 31 non-zero joint commands, 0.30 s of motion.)"""
    (finding,) = sc.stale_after_healing(two_hosts, 3.0, "stop")
    resent = finding.values["resent"]["twist_rel"]
    assert len(resent) >= 1 and min(resent) > 3.0, f"the writer resent nothing old: {finding.measured}"
    assert finding.values["nonzero_after_heal"] == 0, finding.measured


def test_at_20_percent_loss_the_arm_follows_within_the_rate_limit(two_hosts, robot_model):
    baseline = sc.commanded_run(two_hosts, 4.0)
    lossy = sc.commanded_run(two_hosts, 4.0, 20)
    finding = sc.analyse_loss(lossy, baseline, robot_model)
    values = finding.values
    assert lossy["dropped"] > 100, "the fault dropped nothing"
    # Best effort at 50 Hz: halting needs 5 twists lost in a row, 0.2**5 = 3e-4 of the time if the
    # station's timer kept time; on a loaded 2-core machine its jitter adds (measured 0-2.7 %).
    assert values["stale_fraction"] < 0.05, finding.measured
    assert values["finite"] and values["peak"] <= m.RATE_LIMIT * (1 + 1e-9), finding.measured
    assert values["error"].max() < 0.005, finding.measured  # m: 20 % of 4 s at 1.1 cm/s would be 9 mm


def test_a_frozen_simulator_halts_the_arm_within_the_state_timeout(two_hosts):
    (finding,) = sc.freeze_sim(two_hosts, 0.5)
    # state_timeout + one cycle after the last state's arrival (ff_teleop counts from the middleware's receive
    # time, as the probe's here), and one more for the instant it acts: a busy executor acts up to a cycle late.
    assert finding.values["halt_latency"] <= m.HALT_BOUND + m.CYCLE, finding.measured
    assert "stale" in finding.measured, finding.measured


def test_a_killed_teleop_stops_the_joints_and_its_restart_commands_again(two_hosts):
    """ff_teleop SIGKILLed while commanding: ff_sim's watchdog (its command_timeout, 0.5 s) stops the joints;
    the restarted ff_teleop rejoins and the arm is commanded again."""
    for _ in range(3):  # killed while its last command was a halt, ff_teleop stopped the joints itself
        (finding,) = sc.freeze_teleop(two_hosts, 1.0, kill=True)
        if finding.values["moving"]:
            break
    assert finding.values["moving"], finding.measured
    stop = finding.values["stop_latency"]
    # The watchdog, not something else: not before its timeout; its steps may run late on a busy machine
    # (docs/faults.md reports the measured value against command_timeout + two steps).
    assert m.SIM_COMMAND_TIMEOUT - m.SIM_CYCLE <= stop <= m.SIM_COMMAND_TIMEOUT + 5 * m.SIM_CYCLE, (
        finding.measured
    )
    assert finding.values["resume"] < 30.0, finding.measured


def test_the_recorders_lost_nothing(two_hosts):
    (finding,) = sc.recorded_everything(two_hosts, "the faults above")
    values = finding.values
    assert values["robot_sent"] > 1000 and values["operator_sent"] > 1000
    assert values["lost_robot"] == 0 and values["lost_operator"] == 0, finding.measured
    assert values["missed"] == 0 and values["missed_robot"] == 0, finding.measured
    assert not any(values["gaps"].values()), values["gaps"]
    # The soak's reading of the robot host's bag (`make soak` runs it only at its end): the chaser, at rest
    # at every reset, keeps zero momentum, recomputed with Pinocchio from the recorded states.
    bag = soak.analyse_bag(two_hosts.workdir / "bag_robot")
    assert bag["teleop_cycles"] > 1000 and bag["sim_cycles"] > 1000, bag
    series = bag["momentum"]
    assert len(series.time) > 1000
    assert series.linear_momentum.max() < 1e-9 and series.angular_momentum.max() < 1e-9, bag


def test_an_interrupted_run_leaves_nothing_behind():
    """SIGTERM a harness that holds two hosts: it tears them down; SIGKILL one: the next run sweeps them."""
    holder = [sys.executable, "-c", "from faults.hosts import TwoHosts\nimport sys, time\n"
              "with TwoHosts() as h:\n    print(h.operator.namespace, flush=True)\n    time.sleep(60)"]  # fmt: skip
    for sig in (signal.SIGTERM, signal.SIGKILL):
        process = subprocess.Popen(holder, stdout=subprocess.PIPE, text=True, cwd=os.path.dirname(__file__))
        name = process.stdout.readline().strip()
        assert name in namespaces()
        process.send_signal(sig)
        process.wait(30)
        if sig == signal.SIGKILL:
            assert name in namespaces()  # nothing could run: the next run's sweep removes it
            with TwoHosts():
                pass
        assert not [n for n in ours(namespaces()) if creator(n) == process.pid]


def test_the_delayed_link_is_a_fifo_that_loses_only_its_loss(tmp_path):
    """The packet-level link of issue 20 alone (no DDS): 3.5 s ± 10 % up and 0.25 s ± 10 % down, 1 % loss
    each, measured by numbered datagrams, not by the holders: none reordered or duplicated, each delay
    within its direction's spread, and nothing lost but what the holders dropped, about as often as set.
    (Flying ff_teleop over it is `make faults`' delayed session: over a minute of processes starting.)"""
    with TwoHostSuite(tmp_path, []) as suite, sc.DelayedLink(suite, LONG_UPLINK, DOWNLINK) as link:
        time.sleep(2.0)  # the datagrams' traffic (the fault's duration, not a wait for an effect)
    assert sc.link_honest(link), sc.link_report(link)
    for name in ("uplink", "downlink"):
        measured = link.measured[name]
        assert measured["datagrams"]["lost"] <= measured["holder"]["dropped"], sc.link_report(link)
    assert suite.hosts.leftovers() == []


@pytest.fixture(scope="module")
def robot_model():
    from ff_kinematics import FreeFloatingRobot

    return FreeFloatingRobot.reference("tecsas")
