"""`make faults`: every fault of issue 13 on two hosts, measured, written to docs/faults.md with figures.

    python -m faults [--report docs/faults.md] [--work DIR] [--sessions link processes recorders]
                     [--teleop-from REV]

Needs root (network namespaces, veth, nftables); without it, it says so and exits 2. ``--teleop-from REV``
runs ff_teleop's node as it was at git revision REV (e.g. main before the fix), to reproduce a defect;
its report goes to the work directory, not to docs/.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import os
import pathlib
import subprocess
import sys
import tempfile
import time

from faults import report
from faults import scenarios as sc
from faults.hosts import has_root
from faults.measure import Finding
from faults.suite import NodeSpec, TwoHostSuite, probes, recorders, robot_nodes, start_sequences
from ff_teleop.link import LinkDirection

REPO = pathlib.Path(__file__).resolve().parents[2]
SESSIONS = ("link", "processes", "recorders", "delayed")
# The delayed link's session: (uplink, downlink) one-way delays, s — a geostationary relay (0.6 s round
# trip), and ETS-VII's and ROTEX's 7 s round trip — each with this jitter (a fraction) and loss.
DELAYED_LINKS = ((0.3, 0.25), (3.5, 3.0))
LINK_JITTER, LINK_LOSS = 0.1, 0.01


def old_teleop(spec: NodeSpec, revision: str, work: pathlib.Path) -> NodeSpec:
    """The same node, its module taken from git at ``revision``."""
    source = subprocess.run(
        ["git", "-C", str(REPO), "show", f"{revision}:src/ff_teleop/ff_teleop/nodes/teleop_node.py"],
        capture_output=True, text=True, check=True,
    ).stdout  # fmt: skip
    path = work / f"teleop_node_{revision}.py"
    path.write_text(source)
    ros_args = spec.argv[spec.argv.index("--ros-args") :]
    runner = f"import runpy; runpy.run_path({str(path)!r})['main']()"
    return NodeSpec(
        spec.name, spec.host, (sys.executable, "-c", runner, *ros_args), spec.ready, spec.niceness
    )


def ready(s: TwoHostSuite) -> None:
    start_sequences(s)
    s["probe_operator"].wait_for_line(r"twist_subscribers [1-9]", timeout=60.0)
    s["probe_robot"].wait_for_observation("status", 10, timeout=60.0)


def link_session(work, nodes, say, twist_qos) -> list:
    from ff_kinematics import FreeFloatingRobot

    robot_model = FreeFloatingRobot.reference("tecsas")
    findings = []
    with TwoHostSuite(work, [*recorders(work), *nodes, *probes(twist_qos)]) as s:
        ready(s)
        for seconds in (0.3, 2.0, 10.0):
            findings += say(lambda seconds=seconds: sc.partition_while_commanding(s, seconds))
        findings += say(lambda: sc.stale_after_healing(s, 3.0, "stop"))
        findings += say(lambda: sc.stale_after_healing(s, 3.0, "stop", stamped=False))
        findings += say(lambda: sc.stale_after_healing(s, 3.0, "kill"))
        for delay in (0.05, 0.2):
            findings += say(lambda delay=delay: sc.delayed_link(s, delay))
        findings += say(lambda: sc.late_service_request(s, "pause true"))
        findings += say(lambda: sc.late_service_request(s, "mode track"))
        baseline = sc.clean_baseline(s, 15.0)
        findings += say(lambda: [sc.analyse_loss(baseline, baseline, robot_model)])
        for percent in (5, 20, 50):
            findings += say(
                lambda percent=percent: [
                    sc.analyse_loss(sc.commanded_run(s, 15.0, percent), baseline, robot_model)
                ]
            )
        # QoS evidence: the same loss, the twists from a reliable writer, read by a reliable and a best-effort reader.
        findings += say(
            [sc.analyse_loss(sc.commanded_run(s, 15.0, 20, reliable_writer=True), baseline, robot_model)]
        )
        for name in ("recorder_robot", "recorder_operator"):
            sc.freeze_recorder(s, name)
        findings += say(
            lambda: sc.recorded_everything(s, "every fault above and a 1 s SIGSTOP of each recorder")
        )
    return findings


def measured_over(link, rows: list) -> list:
    """``rows``, each with the delays ``link`` measured while it ran."""
    for row in rows:
        row.measured += f"; link measured: {sc.link_brief(link)}"
        row.values["link"] = link.measured
    return rows


def delayed_session(work, nodes, say, twist_qos) -> list:
    """ff_teleop flown over the packet-level delayed link, its ``expected_link_delay`` the uplink's
    largest delay (restarted for each link, before the link is delayed)."""
    from ff_kinematics import FreeFloatingRobot

    robot_model = FreeFloatingRobot.reference("tecsas")
    findings = []
    with TwoHostSuite(work, [*nodes, *probes(twist_qos)]) as s:
        s["probe_robot"].wait_for_observation("target", 10, timeout=60.0)
        teleop = s.specs["ff_teleop"]
        for seed, (up, down) in enumerate(DELAYED_LINKS):
            uplink = LinkDirection(up, LINK_JITTER, LINK_LOSS)
            downlink = LinkDirection(down, LINK_JITTER, LINK_LOSS)
            expected = up * (1.0 + LINK_JITTER)
            s.specs["ff_teleop"] = dataclasses.replace(
                teleop, argv=(*teleop.argv, "-p", f"expected_link_delay:={expected:.6g}")
            )
            s.restart("ff_teleop")
            s["probe_robot"].wait_for_observation("status", 10, timeout=60.0)
            over = f"the delayed link ({sc.describe(uplink)} up)"
            with sc.DelayedLink(s, uplink, downlink, seed=4 * seed) as link:
                rows = say(lambda link=link: sc.delayed_twist(s, link))
                rows += say(lambda link=link: sc.silent_link_tracking(s, link, robot_model))
            findings += measured_over(link, rows) + say([sc.link_finding(link, "the two rows above")])
            # A link of its own for the partition: the datagrams it drops are no loss of the link's.
            with sc.DelayedLink(s, uplink, downlink, seed=4 * seed + 2) as link:
                rows = say(lambda e=expected, o=over: sc.partition_while_commanding(s, e + 2.0, e, o))
            findings += measured_over(link, rows)
    return findings


def processes_session(work, nodes, say, twist_qos) -> list:
    findings = []
    with TwoHostSuite(work, [*recorders(work), *nodes, *probes(twist_qos)]) as s:
        ready(s)
        for kill in (False, True):
            findings += say(lambda kill=kill: sc.freeze_sim(s, kill=kill))
            findings += say(lambda kill=kill: sc.freeze_teleop(s, kill=kill))
            findings += say(lambda kill=kill: sc.freeze_kinematics(s, kill=kill))
            findings += say(lambda kill=kill: sc.freeze_operator(s, kill=kill))
        findings += say(lambda: sc.planner_request_fails(s, kill=False, action=False))
        findings += say(lambda: sc.planner_request_fails(s, kill=False, action=True))
        findings += say(lambda: sc.planner_request_fails(s, kill=True, action=False))
        findings += say(lambda: sc.planner_request_fails(s, kill=True, action=True))
        findings += say(lambda: sc.planner_answers_after_restart(s))
        findings += say(
            lambda: sc.recorded_everything(s, "the process faults above (ff_sim, ff_teleop restarted)")
        )
    return findings


def recorders_session(work, say) -> list:
    findings = []
    with TwoHostSuite(work, [*recorders(work), *probes()]) as s:
        start_sequences(s)
        s["probe_view"].wait_for_observation("seq", 100, timeout=60.0)
        for host in ("robot", "operator"):
            findings += say(lambda host=host: sc.kill_recorder(s, host))
    return findings


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--report", type=pathlib.Path, default=REPO / "docs" / "faults.md")
    parser.add_argument(
        "--work", type=pathlib.Path, help="where bags and logs go (default: a new temporary directory)"
    )
    parser.add_argument("--sessions", nargs="+", choices=SESSIONS, default=list(SESSIONS))
    parser.add_argument("--teleop-from", metavar="REV", help="run ff_teleop as it was at this git revision")
    args = parser.parse_args(argv)
    if not has_root("make faults"):
        return 2
    work = args.work or pathlib.Path(tempfile.mkdtemp(prefix="ff_faults_"))
    work.mkdir(parents=True, exist_ok=True)
    started = time.monotonic()

    def say(found):
        if callable(found):  # a scenario that raises is a failed row, not the end of the run
            try:
                found = found()
            except Exception as error:
                called = [n for n in found.__code__.co_names if n not in ("sc", "s")]
                found = [
                    Finding(
                        f"scenario {'.'.join(called)}", "runs to its end", f"raised {error!r}", holds=False
                    )
                ]
        for finding in found:
            finding.values["load"] = os.getloadavg()[0]  # the machine is shared: each row says how busy
            print(
                f"[{'holds' if finding.holds else 'FAILS'}] {finding.fault}: {finding.measured}", flush=True
            )
        return found

    nodes = robot_nodes(kinematics=True, planner=True)
    if args.teleop_from:
        nodes = [old_teleop(n, args.teleop_from, work) if n.name == "ff_teleop" else n for n in nodes]
    # The old node subscribes ~/twist_cmds reliable: a best-effort station would not reach it.
    twist_qos = "reliable" if args.teleop_from else "best_effort"
    findings = []
    load = [os.getloadavg()[0]]
    for session in args.sessions:
        print(f"--- {session} (load {os.getloadavg()[0]:.1f})", flush=True)
        if session == "link":
            link_nodes = [n for n in nodes if n.name in ("ff_sim", "ff_teleop")]
            findings += link_session(work / "link", link_nodes, say, twist_qos)
        elif session == "processes":
            findings += processes_session(work / "processes", nodes, say, twist_qos)
        elif session == "delayed":
            link_nodes = [n for n in nodes if n.name in ("ff_sim", "ff_teleop")]
            findings += delayed_session(work / "delayed", link_nodes, say, twist_qos)
        else:
            findings += recorders_session(work / "recorders", say)
        for finding in findings:
            finding.values.setdefault("session", session)
        load.append(os.getloadavg()[0])
    elapsed = time.monotonic() - started
    target = args.report if not args.teleop_from else work / "faults.md"
    context = {
        "date": datetime.datetime.now().isoformat(timespec="seconds"),
        "load": load,
        "elapsed": elapsed,
        "teleop_from": args.teleop_from,
        "work": str(work),
    }
    report.write(target, findings, context, sessions=args.sessions)
    (work / "findings.json").write_text(json.dumps([report.summary(f) for f in findings], indent=1))
    failed = [f for f in findings if not f.holds]
    print(f"{len(findings) - len(failed)} of {len(findings)} hold; report {target}; bags and logs in {work}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
