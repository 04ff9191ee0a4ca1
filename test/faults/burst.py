"""The recorders through one long partition: per topic and host, what the host's DDS readers received
(a counting subscriber, :mod:`faults.counter`, beside the recorder) against what the host's bag holds.

Robot host: ff_sim, ff_teleop, the robot probe, a recorder, a counter; operator host: the view probe, the
operator station commanding throughout, a recorder, a counter. After ``--settle`` s of recording the link
is cut for ``--partition`` s, then healed; once the reliable writers' resends have come (the view probe
has every robot sequence number, or ``--resend-timeout`` passed) the sequence writers stop, wait for
every acknowledgement, and everything stops.

    python -m faults.burst [--partition 10] [--work DIR] [--domain 81]
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys
import tempfile
import time

from faults import scenarios as sc
from faults.hosts import has_root
from faults.suite import TwoHostSuite, probes, python_module, recorders, robot_nodes, start_sequences


def counters(work: pathlib.Path, keep_all: bool = False) -> list:
    return [
        python_module(f"counter_{host}", host, "faults.counter", "^ready", "--output",
                      str(work / f"counted_{host}.json"), *(["--keep-all"] if keep_all else []), observer=True)
        for host in ("robot", "operator")
    ]  # fmt: skip


def bag_keys(bag: pathlib.Path) -> dict[str, set[tuple[int, int]]]:
    """Per topic, the (sequence, publish time) of every message in the bag."""
    from ff_bag.reader import BagReader

    keys: dict[str, set] = {}
    with BagReader(bag) as reader:
        for record in reader.messages():
            keys.setdefault(record.topic, set()).add((record.sequence, record.publish_time))
    return keys


def compare(counted: dict, bag: dict, t_heal: int) -> dict[str, tuple[int, int, list[float]]]:
    """Per topic: (messages the host's counter received since the bag's first on that topic, of them missing
    from the bag, when those were sent: s after healing). The counter may have subscribed a topic before the
    recorder did (both volatile)."""
    rows = {}
    for topic, received in sorted(counted.items()):
        first = min((t for _, t in bag.get(topic, ())), default=None)
        got = {(seq & 0xFFFFFFFF, t) for seq, t in received if first is not None and t >= first}
        missing = sorted(round((t - t_heal) * 1e-9, 2) for _, t in got - bag.get(topic, set()))
        rows[topic] = (len(got), len(missing), missing)
    return rows


def run(
    work: pathlib.Path,
    seconds: float,
    settle: float,
    resend_timeout: float,
    domain: int,
    keep_all: bool,
    loss_after: tuple[float, float] = (0.0, 0.0),
):
    specs = [
        *recorders(work),
        *counters(work, keep_all),
        *robot_nodes(kinematics=True, planner=True),
        *probes(),
    ]
    with TwoHostSuite(work, specs, domain_id=domain) as s:
        start_sequences(s, subscribers=5)  # two recorders, two counters, the other host's probe
        s["probe_operator"].wait_for_line(r"twist_subscribers [1-9]", timeout=60.0)
        sc.start_commanding(s)
        time.sleep(settle)  # recording before the fault, as make faults' earlier rows do
        t_cut = s.partition()
        time.sleep(seconds)
        t_heal = s.heal()
        if loss_after[0]:  # a flaky link after the partition: repairs are lost too, and take longer
            s.loss(loss_after[0])
            time.sleep(loss_after[1])
            s.heal()
        view = s["probe_view"]
        newest_before = max(int(r[3]) for r in view.observations["seq"])

        def every_number():  # the robot's numbers without a gap, up to one sent after healing
            seen = {int(r[3]) for r in view.observations["seq"]}
            return max(seen) > newest_before + seconds * 100 and len(seen) == max(seen) + 1

        try:
            view.wait(
                every_number,
                resend_timeout,
                "every robot sequence number resent",
            )
        except AssertionError as error:
            print(f"resend incomplete: {str(error).splitlines()[0]}", flush=True)
        t_resent = s.mark("resent")
        sc.stop_commanding(s)
        for name in ("probe_robot", "probe_view"):
            s[name].send("seq_end")
        ended = [
            s[name].wait_for_line("^sequence_ended", timeout=60.0).split()
            for name in ("probe_robot", "probe_view")
        ]
        s.mark("sequences ended")
        for host in ("robot", "operator"):
            s[f"counter_{host}"].send("quit")
            s.stop(f"counter_{host}")
            s.stop(f"recorder_{host}")
    result = {"partition": (t_heal - t_cut) * 1e-9, "resent_after": (t_resent - t_heal) * 1e-9,
              "sent": {"robot": int(ended[0][2]), "operator": int(ended[1][2])},
              "acknowledged": [w[3] == "True" for w in ended],
              "events": [((t - t_heal) * 1e-9, label) for t, label in s.events]}  # fmt: skip
    for host in ("robot", "operator"):
        counted = json.loads((work / f"counted_{host}.json").read_text())
        result[host] = compare(counted, bag_keys(work / f"bag_{host}"), t_heal)
    (work / "burst.json").write_text(json.dumps(result))
    return result


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--partition", type=float, default=10.0)
    parser.add_argument("--settle", type=float, default=20.0)
    parser.add_argument("--resend-timeout", type=float, default=30.0)
    parser.add_argument("--domain", type=int, default=81)
    parser.add_argument("--keep-all", action="store_true", help="the counters subscribe keep-all")
    parser.add_argument(
        "--loss-after",
        type=float,
        nargs=2,
        default=(0.0, 0.0),
        metavar=("PERCENT", "S"),
        help="after healing, PERCENT loss for S seconds before the link is clean",
    )
    parser.add_argument("--work", type=pathlib.Path)
    args = parser.parse_args(argv)
    if not has_root("python -m faults.burst"):
        return 2
    work = args.work or pathlib.Path(tempfile.mkdtemp(prefix="ff_burst_"))
    result = run(
        work,
        args.partition,
        args.settle,
        args.resend_timeout,
        args.domain,
        args.keep_all,
        tuple(args.loss_after),
    )
    print(
        f"partition {result['partition']:.2f} s; resends complete {result['resent_after']:.1f} s after healing; "
        f"sent {result['sent']}; all acknowledged {result['acknowledged']}"
    )
    for host in ("robot", "operator"):
        for topic, (received, missing, when) in result[host].items():
            if received:
                print(f"{host:9} {topic:40} received {received:6}  not in the bag {missing:5}  {when[:6]}")
    lost = sum(row[1] for host in ("robot", "operator") for row in result[host].values())
    print(f"{lost} messages received but not recorded; bags and logs in {work}")
    return 1 if lost else 0


if __name__ == "__main__":
    sys.exit(main())
